// The chaos test of issue 29 over the local launcher: a tiny experiment is launched, one process of the launch
// (the launcher or one of its runs) is SIGKILLed at a random time, the launch is run again until it ends, and its
// tables must be byte-identical to those of an uninterrupted launch, every round, with every run directory written
// by one process at a time (metrics.csv's steps strictly increase). MSOL_CHAOS_ROUNDS rounds (default 3; the
// issue's 20 with MSOL_CHAOS_ROUNDS=20), MSOL_CHAOS_SEED their generator's seed (printed).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <random>
#include <sstream>
#include <thread>

#include "../common/shell.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using testing::slurp;

std::vector<pid_t> launch_processes(const fs::path& out) {
  std::vector<pid_t> pids;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmd = slurp(e.path() / "cmdline");
    std::replace(cmd.begin(), cmd.end(), '\0', ' ');
    if (cmd.find(out.string() + " ") != std::string::npos || cmd.find(out.string() + "/") != std::string::npos)
      pids.push_back(pid_t(std::stoi(name)));
  }
  return pids;
}

// Every metrics.csv under OUT/runs has strictly increasing steps: no two writers, no rows left from a killed attempt.
void expect_one_writer(const fs::path& out) {
  for (const auto& e : fs::recursive_directory_iterator(out / "runs")) {
    if (e.path().filename() != "metrics.csv") continue;
    std::istringstream rows(slurp(e.path()));
    std::string line;
    std::getline(rows, line);
    long previous = -1;
    while (std::getline(rows, line)) {
      const long step = std::atol(line.substr(0, line.find(',')).c_str());
      EXPECT_GT(step, previous) << e.path() << ": " << line;
      previous = step;
    }
  }
}

TEST(Chaos, RandomKillsOfALaunchOrItsRunsEndInTheTablesOfAnUninterruptedLaunch) {
  io::testing::TempDir tmp;
  const fs::path dir = testing::write_tiny_experiments(tmp.path());
  const std::string common = std::string(MSOL_BINARY) + " experiment tiny --experiments " + dir.string() +
                             " --jobs 2 --quiet --budget-scale 4 --seeds 1 --out ";
  const auto whole = msol::testing::shell(common + (tmp.path() / "whole").string());
  ASSERT_EQ(whole.status, 0) << whole.out;
  const char* rounds_env = std::getenv("MSOL_CHAOS_ROUNDS");
  const char* seed_env = std::getenv("MSOL_CHAOS_SEED");
  const int rounds = rounds_env ? std::atoi(rounds_env) : 3;
  const unsigned seed = seed_env ? unsigned(std::atoi(seed_env)) : std::random_device{}();
  std::printf("chaos: %d rounds, MSOL_CHAOS_SEED=%u\n", rounds, seed);
  std::mt19937 rng(seed);
  for (int round = 1; round <= rounds; ++round) {
    const fs::path out = tmp.path() / ("round" + std::to_string(round));
    const pid_t job = fork();
    if (job == 0) {
      execl("/bin/sh", "sh", "-c", ("exec " + common + out.string() + " >/dev/null 2>&1").c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    const int wait_ms = std::uniform_int_distribution<int>(300, 6000)(rng);
    std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms));
    const std::vector<pid_t> alive = launch_processes(out);
    std::string victim = "nothing (the launch had ended)";
    if (!alive.empty()) {
      const pid_t pid = alive[std::uniform_int_distribution<size_t>(0, alive.size() - 1)(rng)];
      victim = pid == job ? "the launcher" : "run process " + std::to_string(pid);
      kill(pid, SIGKILL);
    }
    int status = 0;
    waitpid(job, &status, 0);
    std::printf("chaos round %d: SIGKILL to %s after %d ms\n", round, victim.c_str(), wait_ms);
    msol::testing::ShellResult again;
    for (int attempt = 0; attempt < 3 && again.status != 0; ++attempt) again = msol::testing::shell(common + out.string());
    ASSERT_EQ(again.status, 0) << "round " << round << " (seed " << seed << "): " << again.out;
    for (const char* f : {"table.csv", "curves.csv"})
      EXPECT_EQ(slurp(out / "results" / "tiny" / f), slurp(tmp.path() / "whole" / "results" / "tiny" / f))
          << "round " << round << " (seed " << seed << "): " << f;
    expect_one_writer(out);
  }
}

}  // namespace
}  // namespace msol::exp
