// Running a command as a user would in a shell, for the tests of the command line: its exit status and its
// output (stdout and stderr together).
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace msol::testing {

struct ShellResult {
  int status = -1;  // the exit status; -1 if the command did not exit normally
  std::string out;
};

inline ShellResult shell(const std::string& cmd) {
  ShellResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

// `msol ARGS` of the build under test.
inline ShellResult run_msol(const std::string& args) { return shell(std::string(MSOL_BINARY) + " " + args); }

}  // namespace msol::testing
