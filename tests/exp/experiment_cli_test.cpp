// `msol experiment` as a user runs it: a tiny experiment end to end (parallel runs, tables, figure), a rerun that
// skips what has finished, and a launch killed mid-way whose rerun completes with the same tables as an
// uninterrupted launch.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "../common/shell.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using io::testing::TempDir;
using testing::slurp;
using testing::write_tiny_experiments;

using Result = msol::testing::ShellResult;
Result run(const std::string& args) { return msol::testing::run_msol(args); }

int count_lines(const std::string& s) { return int(std::count(s.begin(), s.end(), '\n')); }

// The tiny experiments (exp_fixture.h) in a fresh folder, and the arguments of a launch of `name` with `flags` into
// its out/.
struct TinyLaunch {
  TempDir tmp;
  fs::path dir = write_tiny_experiments(tmp.path());
  fs::path out = tmp.path() / "out";
  std::string args;
  explicit TinyLaunch(const std::string& name, const std::string& flags)
      : args("experiment " + name + " --experiments " + dir.string() + " --out " + out.string() + " " + flags) {}
};

// Launches again in the foreground: it exits 0 and says `said` (e.g. "2 runs finished now").
void expect_launch_again(const TinyLaunch& l, const std::string& said) {
  const Result again = run(l.args);
  ASSERT_EQ(again.status, 0) << again.out;
  EXPECT_NE(again.out.find(said), std::string::npos) << again.out;
}

TEST(ExperimentCli, ATinyExperimentRunsItsSeedsInParallelAndWritesTablesAndAFigure) {
  const TinyLaunch launch("tiny", "--jobs 2 --quiet");
  const fs::path& out = launch.out;
  const Result r = run(launch.args);
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("8 runs finished now, 0 already finished, 0 failed"), std::string::npos) << r.out;
  const fs::path results = out / "results" / "tiny";
  const std::string table = slurp(results / "table.csv");
  EXPECT_EQ(count_lines(table), 4) << table;  // header + soft, hard, flat
  for (const char* m : {"\"soft\"", "\"hard\"", "\"flat\""}) {
    const auto at = table.find(m);
    ASSERT_NE(at, std::string::npos) << table;
    EXPECT_NE(table.substr(at).find(",transfer,false,2,2,300,"), std::string::npos) << table;  // 2 of 2 seeds, 300 frames
  }
  EXPECT_GT(count_lines(slurp(results / "curves.csv")), 3);
  EXPECT_NE(slurp(results / "table.md").find("| soft | 2/2 | 300 |"), std::string::npos) << slurp(results / "table.md");
  if (std::system("/usr/bin/python3 -c 'import matplotlib' 2>/dev/null") == 0) {
    EXPECT_GT(fs::file_size(results / "tiny.png"), 1000u);
    EXPECT_GT(fs::file_size(results / "tiny.svg"), 1000u);
  }
  // The soft and hard transfers started from their seed's one training run.
  EXPECT_NE(slurp(out / "runs" / "hard" / "seed2" / "run.json").find((out / "runs" / "train" / "seed2").string()),
            std::string::npos);

  expect_launch_again(launch, "0 runs finished now, 8 already finished");
  EXPECT_EQ(slurp(results / "table.csv"), table);

  // `status` plans the launch again from its record (OUT/launch.json): no flags but the folder.
  const Result status = run("experiment status tiny --out " + out.string());
  ASSERT_EQ(status.status, 0) << status.out;
  EXPECT_NE(status.out.find("8 runs: 8 finished"), std::string::npos) << status.out;
}

TEST(ExperimentCli, ASlurmLaunchWhereSlurmIsMissingSaysSoAndLeavesNothingQueued) {
  TempDir tmp;
  const fs::path dir = write_tiny_experiments(tmp.path());
  const fs::path out = tmp.path() / "out";
  const Result r = msol::testing::shell("env PATH=/nonexistent " + std::string(MSOL_BINARY) + " experiment tiny "
                                        "--experiments " + dir.string() + " --out " + out.string() + " --launcher slurm");
  EXPECT_NE(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("sbatch failed (is Slurm installed?)"), std::string::npos) << r.out;
  EXPECT_EQ(count_lines(r.out), 1) << r.out;
  EXPECT_FALSE(fs::exists(out / "status"));  // no run recorded as queued
  EXPECT_FALSE(fs::exists(out / "runs"));
}

// With --jobs 2 each run's speed is measured alone (the one-process figure) and with two copies at once (the
// --jobs figure: runs side by side slow each other down).
TEST(ExperimentCli, PlanPrintsEveryRunWithItsFramesAndPredictedTimeWithoutRunning) {
  TempDir tmp;
  const fs::path dir = write_tiny_experiments(tmp.path());
  const fs::path out = tmp.path() / "out";
  const Result r = run("experiment tiny --experiments " + dir.string() + " --out " + out.string() +
                       " --seeds 3 --budget-scale 2 --jobs 2 --plan");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("4 runs, "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("with --jobs 2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("train                                  3 msol"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("14k"), std::string::npos) << r.out;  // 1200 frames x 12 tasks of training
  EXPECT_FALSE(fs::exists(out / "runs"));
  const int side_by_side = std::min(2, int(std::max(1u, std::thread::hardware_concurrency())));
  EXPECT_NE(r.out.find("measured alone and " + std::to_string(side_by_side) + " side by side"), std::string::npos) << r.out;
  std::ifstream f(out / "speeds.json");
  ASSERT_TRUE(f) << "no speeds.json";
  const nlohmann::json speeds = nlohmann::json::parse(f);
  std::map<int, int> measured;  // copies -> entries
  for (const auto& [key, v] : speeds.items()) {
    EXPECT_GT(v.at("fps").get<double>(), 0.0) << key;
    ++measured[v.at("side_by_side").get<int>()];
  }
  EXPECT_GT(measured[1], 0) << speeds.dump();
  if (side_by_side > 1) {
    EXPECT_EQ(measured[side_by_side], measured[1]) << speeds.dump();
  }
}

TEST(ExperimentCli, BadArgumentsGetOneLineAndANonZeroExit) {
  TempDir tmp;
  const fs::path dir = write_tiny_experiments(tmp.path());
  const std::string base = "experiment --experiments " + dir.string() + " --out " + (tmp.path() / "out").string() + " ";
  Result r = run(base + "fig9");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("unknown experiment 'fig9' (known: tiny, tiny-train, all)"), std::string::npos) << r.out;
  r = run(base + "tiny --seeds 1,x");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("--seeds 1,x"), std::string::npos) << r.out;
  r = run(base + "tiny --budget-scale -1");
  EXPECT_NE(r.status, 0);
}

// Pids of the processes whose command line mentions `needle`.
std::vector<pid_t> processes_with(const std::string& needle) {
  std::vector<pid_t> out;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmd = slurp(e.path() / "cmdline");
    std::replace(cmd.begin(), cmd.end(), '\0', ' ');
    if (cmd.find(needle) != std::string::npos) out.push_back(pid_t(std::stoi(name)));
  }
  return out;
}

TEST(ExperimentCli, AKilledLaunchRerunCompletesWithTheTablesOfAnUninterruptedOne) {
  TempDir tmp;
  const fs::path dir = write_tiny_experiments(tmp.path());
  // Ten times the tiny budgets: runs long enough to be killed in the middle.
  const std::string common = "experiment tiny --experiments " + dir.string() + " --jobs 2 --quiet --budget-scale 10 --seeds 1 ";
  const fs::path whole = tmp.path() / "whole", killed = tmp.path() / "killed";
  const Result a = run(common + "--out " + whole.string());
  ASSERT_EQ(a.status, 0) << a.out;

  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string cmd = std::string(MSOL_BINARY) + " " + common + "--out " + killed.string() + " >/dev/null 2>&1";
    execl("/bin/sh", "sh", "-c", ("exec " + cmd).c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // Kill the launcher once the training run has finished and a transfer is under way.
  const fs::path train_done = killed / "runs" / "train" / "seed1" / "summary.json";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(3);
  bool transfer_started = false;
  while (std::chrono::steady_clock::now() < deadline && !transfer_started) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    transfer_started = fs::exists(train_done) && (fs::exists(killed / "runs" / "soft" / "seed1" / "metrics.csv") ||
                                                  fs::exists(killed / "runs" / "hard" / "seed1" / "metrics.csv"));
  }
  ASSERT_TRUE(transfer_started) << "the launch did not reach its transfers";
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  // The children stop at their next update (SIGTERM from their dying parent) and keep a checkpoint.
  for (int i = 0; i < 600 && !processes_with(killed.string()).empty(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(processes_with(killed.string()).empty());
  int unfinished = 0;
  for (const char* id : {"soft", "hard", "flat"})
    if (!fs::exists(killed / "runs" / id / "seed1" / "summary.json")) ++unfinished;
  ASSERT_GT(unfinished, 0) << "every run finished before the kill: nothing was interrupted";

  const Result b = run(common + "--out " + killed.string());
  ASSERT_EQ(b.status, 0) << b.out;
  EXPECT_NE(b.out.find(std::to_string(unfinished) + " runs finished now, " + std::to_string(4 - unfinished) +
                       " already finished"), std::string::npos) << b.out;
  for (const char* f : {"table.csv", "curves.csv"})
    EXPECT_EQ(slurp(killed / "results" / "tiny" / f), slurp(whole / "results" / "tiny" / f)) << f;
}

// `msol experiment ARGS` started in a process group of its own, as a shell starts a foreground job.
pid_t start_job(const std::string& args) {
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    const std::string cmd = "exec " + std::string(MSOL_BINARY) + " " + args + " >/dev/null 2>&1";
    execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  setpgid(pid, pid);
  return pid;
}

// The status records of OUT/status that are files: run -> record.
std::map<std::string, nlohmann::json> status_records(const fs::path& out) {
  std::map<std::string, nlohmann::json> records;
  if (!fs::exists(out / "status")) return records;
  for (const auto& e : fs::directory_iterator(out / "status")) {
    if (!e.is_regular_file()) continue;
    try {
      records[e.path().stem().string()] = nlohmann::json::parse(slurp(e.path()));
    } catch (const nlohmann::json::exception&) {  // being replaced
    }
  }
  return records;
}

int running_records(const fs::path& out) {
  int n = 0;
  for (const auto& [run, j] : status_records(out)) n += j.value("state", "") == "running";
  return n;
}

template <class F>
bool wait_until(F done, int seconds) {
  for (int i = 0; i < seconds * 20; ++i) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// Both runs of a launch into `out` are recorded running and their processes (and the launcher's) exist.
bool both_running(const fs::path& out) {
  return wait_until([&] { return running_records(out) == 2 && processes_with(out.string()).size() >= 3; }, 120);
}

int exit_code(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }

std::optional<int> wait_exit(pid_t pid, int seconds) {
  int status = 0;
  for (int i = 0; i < seconds * 20; ++i) {
    if (waitpid(pid, &status, WNOHANG) == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return std::nullopt;
}

// A terminal's Ctrl-C goes to its foreground process group: the launcher's children are not in it, so that none
// exits before the launcher has asked it to stop (and is recorded failed); each stops at its next update.
TEST(ExperimentCli, ACtrlCOnTheTerminalReachesTheLauncherAloneWhichStopsItsRunsAsInterrupted) {
  const TinyLaunch launch("tiny-train", "--jobs 2 --quiet --budget-scale 10");
  const fs::path& out = launch.out;
  const pid_t job = start_job(launch.args);
  ASSERT_TRUE(both_running(out));
  for (const auto& [run, j] : status_records(out)) {
    const pid_t child = pid_t(j.at("pid").get<int64_t>());
    EXPECT_NE(getpgid(child), job) << run << ": the run is in the launcher's process group";
  }
  kill(-job, SIGINT);
  EXPECT_EQ(wait_exit(job, 120), std::optional<int>(128 + SIGINT));
  for (const auto& [run, j] : status_records(out)) EXPECT_EQ(j.value("state", ""), "interrupted") << run << j.dump();
  expect_launch_again(launch, "2 runs finished now, 0 already finished");
}

// A second Ctrl-C ends the launch at once: the launcher dies of the signal instead of waiting for its runs, which
// get SIGTERM as their own second signal (the launcher's death) and end too; a launch again continues.
TEST(ExperimentCli, ASecondCtrlCEndsTheLaunchAtOnceAndALaunchAgainContinues) {
  const TinyLaunch launch("tiny-train", "--jobs 2 --quiet --budget-scale 10");
  const fs::path& out = launch.out;
  const pid_t job = start_job(launch.args);
  ASSERT_TRUE(both_running(out));
  kill(-job, SIGINT);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  kill(-job, SIGINT);
  int status = 0;
  waitpid(job, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGINT) << "the launcher exited " << exit_code(status);
  EXPECT_TRUE(wait_until([&] { return processes_with(out.string()).empty(); }, 30));
  expect_launch_again(launch, "2 runs finished now");
}

// An error of the launcher itself (here its status records cannot be written) stops its children and waits for
// them before it exits: none runs on unsupervised, none is left recorded as running.
TEST(ExperimentCli, ALaunchThatFailsStopsItsRunsAndRecordsThemBeforeItExits) {
  const TinyLaunch launch("tiny", "--jobs 2 --quiet --budget-scale 10 --seeds 1");
  const fs::path& out = launch.out;
  const pid_t job = start_job(launch.args);
  ASSERT_TRUE(wait_until([&] { return running_records(out) == 2; }, 120));
  const fs::path flat = out / "status" / "flat-seed1.json";
  fs::remove(flat);
  fs::create_directories(flat / "in-the-way");
  const std::optional<int> status = wait_exit(job, 300);
  const std::vector<pid_t> left = processes_with(out.string());
  ASSERT_TRUE(status.has_value());
  EXPECT_NE(*status, 0);
  EXPECT_TRUE(left.empty()) << left.size() << " process(es) of the launch still run after it exited";
  EXPECT_EQ(running_records(out), 0);
}

// A run killed after its final checkpoint and before its summary.json is finished from that checkpoint by the
// next launch (not refused as finished by `msol train --resume`), and the runs that start from it run.
TEST(ExperimentCli, ARunKilledBeforeItsSummaryIsFinishedByTheNextLaunchAndItsTransfersRun) {
  const TinyLaunch launch("tiny", "--jobs 2 --quiet --seeds 1");
  const fs::path& out = launch.out;
  ASSERT_EQ(run(launch.args).status, 0);
  const std::string table = slurp(out / "results" / "tiny" / "table.csv");
  const std::string summary = slurp(out / "runs" / "train" / "seed1" / "summary.json");
  fs::remove(out / "runs" / "train" / "seed1" / "summary.json");
  for (const char* id : {"soft", "hard"}) fs::remove_all(out / "runs" / id);
  expect_launch_again(launch, "3 runs finished now, 1 already finished");
  EXPECT_EQ(slurp(out / "runs" / "train" / "seed1" / "summary.json"), summary);
  EXPECT_EQ(slurp(out / "results" / "tiny" / "table.csv"), table);
}

}  // namespace
}  // namespace msol::exp
