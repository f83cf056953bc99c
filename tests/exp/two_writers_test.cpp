// No run directory with two writers: a Slurm element whose run another process holds leaves it alone, two
// submissions at once queue each run once (in folders of their own), and a directory written by another launch
// since planning (another config, or started from another run) is refused under the lock.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <nlohmann/json.hpp>
#include <thread>

#include "exp/slurm.h"
#include "exp/status.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using testing::Planned;
using testing::slurp;
using testing::write;

// A child process that holds an exclusive flock on `file` until killed (as a run's process holds its lock).
pid_t hold_lock(const fs::path& file) {
  fs::create_directories(file.parent_path());
  int ready[2];
  EXPECT_EQ(pipe(ready), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = open(file.c_str(), O_RDWR | O_CREAT, 0644);
    const bool locked = fd >= 0 && flock(fd, LOCK_EX) == 0;
    const ssize_t w = ::write(ready[1], locked ? "1" : "0", 1);
    (void)w;
    for (;;) pause();
  }
  close(ready[1]);
  char c = 0;
  EXPECT_EQ(read(ready[0], &c, 1), 1);
  close(ready[0]);
  EXPECT_EQ(c, '1');
  return pid;
}

void stop(pid_t pid) {
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
}

TEST(TwoWriters, AnElementWhoseRunAnotherProcessHoldsLeavesItsDirectoryAndItsRecordAlone) {
  Planned p;
  Plan plan = p.plan({"tiny-train"}, PlanOptions{{1}, 1.0, {}});
  write_planned_configs(plan);
  const PlannedRun& r = plan.runs[0];
  const fs::path manifest = p.tmp.path() / "level0.json";
  const nlohmann::json entry = {{"label", r.label()}, {"dir", r.dir.string()}, {"config", r.config_file.string()},
                                {"from", ""}, {"from_label", ""}, {"log", (p.tmp.path() / "run.log").string()},
                                {"status", status_file(plan, r).string()}};
  write(manifest, nlohmann::json{{"msol", MSOL_BINARY}, {"runs", {entry}}}.dump());
  record_status(status_file(plan, r), {"running", "5_0", "node7", 1234, ""});
  const std::string before = slurp(status_file(plan, r));
  // The run's lock as a launch's or an earlier element's run holds it: OUT/locks/<id>-seed<S>.lock.
  const pid_t holder = hold_lock(plan.options.out / "locks" / "train-seed1.lock");
  const int status = run_element(manifest, 0);
  stop(holder);
  EXPECT_NE(status, 0);
  EXPECT_FALSE(fs::exists(r.dir)) << "the element ran the run that another process holds";
  EXPECT_EQ(slurp(status_file(plan, r)), before);
}

// Fake sbatch, scontrol and squeue: sbatch takes a second (two submissions overlap) and logs each call.
fs::path fake_slurm(const fs::path& dir) {
  write(dir / "sbatch", "#!/bin/sh\necho \"$@\" >> " + (dir / "sbatch.calls").string() + "\nsleep 1\necho $$\n");
  write(dir / "scontrol", "#!/bin/sh\nexit 0\n");
  write(dir / "scancel", "#!/bin/sh\nexit 0\n");
  write(dir / "squeue", "#!/bin/sh\nexit 1\n");  // no queue to ask: the records are believed
  for (const char* f : {"sbatch", "scontrol", "scancel", "squeue"})
    fs::permissions(dir / f, fs::perms::owner_all | fs::perms::group_read | fs::perms::others_read);
  return dir;
}

TEST(TwoWriters, TwoSubmissionsAtOnceQueueEachRunOnceInFoldersOfTheirOwn) {
  Planned p;
  const fs::path bin = fake_slurm(p.tmp.path() / "bin");
  pid_t pids[2];
  for (pid_t& pid : pids) {
    pid = fork();
    if (pid != 0) continue;
    setenv("PATH", (bin.string() + ":" + std::getenv("PATH")).c_str(), 1);
    try {
      Plan plan = p.plan({"tiny-train"});
      SlurmOptions o;
      o.msol_binary = MSOL_BINARY;
      o.sbatch = (bin / "sbatch").string();
      o.scontrol = (bin / "scontrol").string();
      o.scancel = (bin / "scancel").string();
      submit_slurm(plan, o);
      _exit(0);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%s\n", e.what());
      _exit(std::string(e.what()).find("still queued or running") != std::string::npos ? 3 : 4);
    }
  }
  int codes[2];
  for (int k = 0; k < 2; ++k) {
    int st = 0;
    waitpid(pids[k], &st, 0);
    codes[k] = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }
  EXPECT_EQ(std::min(codes[0], codes[1]), 0);
  EXPECT_EQ(std::max(codes[0], codes[1]), 3) << "both submissions queued the runs";
  const std::string calls = slurp(bin / "sbatch.calls");
  EXPECT_EQ(std::count(calls.begin(), calls.end(), '\n'), 2) << calls;  // one array, one aggregation
  EXPECT_TRUE(fs::exists(p.tmp.path() / "out/slurm/1/level0.json"));
  EXPECT_FALSE(fs::exists(p.tmp.path() / "out/slurm/2/level0.json"));
}

TEST(TwoWriters, ARunStartedFromAnotherRunThanPlannedIsRefused) {
  Planned p;
  const Plan plan = p.plan({"tiny"}, PlanOptions{{1}, 1.0, {}});
  const PlannedRun& soft = plan.runs[size_t(plan.index_of("soft", 1))];
  write(soft.dir / "config.toml", soft.config_toml);
  write(soft.dir / "run.json", nlohmann::json{{"from", "/elsewhere/runs/train/seed1"}}.dump());
  try {
    p.plan({"tiny"}, PlanOptions{{1}, 1.0, {}});
    FAIL() << "planned over a transfer that started from another run";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("was started from /elsewhere/runs/train/seed1"), std::string::npos) << e.what();
  }
  // Started from the planned run: planned as interrupted.
  write(soft.dir / "run.json", nlohmann::json{{"from", plan.runs[size_t(soft.depends_on)].dir.string()}}.dump());
  EXPECT_EQ(p.plan({"tiny"}, PlanOptions{{1}, 1.0, {}}).runs[size_t(plan.index_of("soft", 1))].state,
            RunState::Interrupted);
}

TEST(TwoWriters, ADirectoryWrittenWithAnotherConfigSincePlanningIsRefusedWhenStatesAreReadAgain) {
  Planned p;
  Plan plan = p.plan({"tiny"}, PlanOptions{{1}, 1.0, {}});
  const PlannedRun& flat = plan.runs[size_t(plan.index_of("flat", 1))];
  // Another launch (another --budget-scale) started the run after this plan was made.
  write(flat.dir / "config.toml", p.plan({"tiny"}, PlanOptions{{1}, 2.0, {}}).runs[size_t(plan.index_of("flat", 1))].config_toml);
  try {
    refresh_states(plan);
    FAIL() << "a run of another config was taken as this plan's";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("was run with"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace msol::exp
