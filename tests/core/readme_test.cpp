// The README's commands run as written: every line of its ```bash blocks is run in a scratch directory that has
// the repository's build/msol, configs/, experiments/ and scripts/, with the training budgets cut (train and
// transfer at 2,000 frames per task, an experiment at --budget-scale 0.001) and stdin closed. A line whose
// comment says [by hand] is one this test cannot run (apt, the keyboard, the test suite itself) and is skipped.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../common/shell.h"
#include "../io/temp_dir.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

const fs::path kSource = MSOL_SOURCE_DIR;

struct Command {
  int line = 0;
  std::string text;
  bool by_hand = false;
};

// The lines of the file's ```bash blocks (blank lines and whole-line comments left out).
std::vector<Command> fenced_commands(const fs::path& file) {
  std::ifstream in(file);
  std::vector<Command> out;
  std::string line;
  bool inside = false;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.rfind("```", 0) == 0) {
      inside = !inside && line.rfind("```bash", 0) == 0;
      continue;
    }
    const size_t first = line.find_first_not_of(' ');
    if (!inside || first == std::string::npos || line[first] == '#') continue;
    out.push_back(Command{n, line, line.find("[by hand]") != std::string::npos});
  }
  return out;
}

// The line without its trailing comment (a '#' after a blank, outside quotes).
std::string without_comment(const std::string& line) {
  char quote = 0;
  for (size_t i = 0; i < line.size(); ++i) {
    const char ch = line[i];
    if (quote) {
      if (ch == quote) quote = 0;
    } else if (ch == '\'' || ch == '"') {
      quote = ch;
    } else if (ch == '#' && i > 0 && (line[i - 1] == ' ' || line[i - 1] == '\t')) {
      return line.substr(0, line.find_last_not_of(" \t", i - 1) + 1);
    }
  }
  return line;
}

// The command with its budgets cut: appended --set keys win over the line's own (the last --set of a key wins).
std::string with_budget_cut(const std::string& line) {
  const std::string command = without_comment(line);
  if (command.find("msol train ") != std::string::npos)
    return command + " --set train.frames_per_task=2000 --set transfer.frames_per_task=2000 --quiet";
  if (command.find("msol experiment ") != std::string::npos) return command + " --budget-scale 0.001 --quiet";
  return command;
}

TEST(Readme, ATrailingCommentIsCutOffButAHashInQuotesIsKept) {
  EXPECT_EQ(without_comment("build/msol envs   # families"), "build/msol envs");
  EXPECT_EQ(without_comment("echo '# not a comment' x"), "echo '# not a comment' x");
  EXPECT_EQ(with_budget_cut("build/msol train configs/quick.toml --out runs/quick   # 16 s"),
            "build/msol train configs/quick.toml --out runs/quick --set train.frames_per_task=2000 --set "
            "transfer.frames_per_task=2000 --quiet");
}

TEST(Readme, FencedCommandsAreFoundAndTheOnesNotRunAreMarked) {
  const std::vector<Command> commands = fenced_commands(kSource / "README.md");
  int by_hand = 0;
  for (const Command& c : commands) by_hand += c.by_hand;
  EXPECT_GE(commands.size() - size_t(by_hand), 6u) << "the README's quick start has fewer commands than it did";
  // apt (scripts/setup.sh), the test suite itself (scripts/test.sh) and the keyboard (msol play without --actions).
  EXPECT_LE(by_hand, 3);
  for (const Command& c : commands) {
    if (c.text.find("setup.sh") != std::string::npos || c.text.find("test.sh") != std::string::npos) {
      EXPECT_TRUE(c.by_hand) << "README.md:" << c.line << " needs apt or is the suite itself: mark it [by hand]";
    }
  }
}

TEST(Readme, EveryFencedCommandRunsAsWrittenWithItsBudgetCut) {
  io::testing::TempDir scratch;
  fs::create_directories(scratch.path() / "build");
  fs::create_symlink(MSOL_BINARY, scratch.path() / "build" / "msol");
  for (const char* folder : {"configs", "experiments", "scripts"})
    fs::create_directory_symlink(kSource / folder, scratch.path() / folder);
  for (const Command& c : fenced_commands(kSource / "README.md")) {
    if (c.by_hand) continue;
    const auto r = testing::shell("cd " + scratch.path().string() + " && " + with_budget_cut(c.text) + " < /dev/null");
    EXPECT_EQ(r.status, 0) << "README.md:" << c.line << ": " << c.text << "\n" << r.out;
  }
}

}  // namespace
}  // namespace msol
