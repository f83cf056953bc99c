// The status of a planned run, from its directory, its status record and the Slurm queue: what
// `msol experiment status` prints and what a Slurm submission refuses to submit twice.
#include <gtest/gtest.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "exp/status.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using testing::Planned;
using testing::write;

using Queue = std::optional<std::map<std::string, std::string>>;
const Queue kEmptyQueue = std::map<std::string, std::string>{};  // a queue that lists nothing

RunStatusRow status_of(const Plan& plan, const std::string& id, int seed, const Queue& queue) {
  const int i = plan.index_of(id, seed);
  for (const auto& row : run_statuses(plan, queue))
    if (int(row.run) == i) return row;
  ADD_FAILURE() << id << " seed " << seed << " is not planned";
  return {};
}

TEST(ExperimentStatus, ARunIsFinishedOnceItsSummaryExistsWhateverItsRecordSays) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  const PlannedRun& run = plan.runs[size_t(plan.index_of("train", 1))];
  record_status(plan, run, {"running", "7_0", "node1", 0, ""});
  write(run.dir / "config.toml", "");
  write(run.dir / "summary.json", "{}");
  EXPECT_EQ(status_of(plan, "train", 1, kEmptyQueue).status, RunStatus::Finished);
}

TEST(ExperimentStatus, SlurmElementsAreQueuedOrRunningWhileTheQueueListsThem) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  record_status(plan, plan.runs[size_t(plan.index_of("train", 1))], {"queued", "7_0", "", 0, ""});
  record_status(plan, plan.runs[size_t(plan.index_of("train", 2))], {"running", "7_1", "node1", 42, ""});
  write(plan.runs[size_t(plan.index_of("train", 2))].dir / "config.toml", "");
  const Queue queue = std::map<std::string, std::string>{{"7_0", "PENDING"}, {"7_1", "RUNNING"}};
  EXPECT_EQ(status_of(plan, "train", 1, queue).status, RunStatus::Queued);
  const RunStatusRow running = status_of(plan, "train", 2, queue);
  EXPECT_EQ(running.status, RunStatus::Running);
  EXPECT_NE(running.detail.find("Slurm job 7_1 on node1"), std::string::npos) << running.detail;
  // Without a queue to ask (squeue missing), the record is believed.
  EXPECT_EQ(status_of(plan, "train", 1, std::nullopt).status, RunStatus::Queued);
  EXPECT_EQ(status_of(plan, "train", 2, std::nullopt).status, RunStatus::Running);
}

TEST(ExperimentStatus, AnElementGoneFromTheQueueIsInterruptedIfItStartedAndNotStartedOtherwise) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  const PlannedRun& started = plan.runs[size_t(plan.index_of("train", 1))];
  record_status(plan, started, {"running", "7_0", "node1", 0, ""});
  write(started.dir / "config.toml", "");
  record_status(plan, plan.runs[size_t(plan.index_of("flat", 1))], {"queued", "7_2", "", 0, ""});
  const RunStatusRow killed = status_of(plan, "train", 1, kEmptyQueue);
  EXPECT_EQ(killed.status, RunStatus::Interrupted);
  EXPECT_NE(killed.detail.find("resume"), std::string::npos) << killed.detail;
  const RunStatusRow cancelled = status_of(plan, "flat", 1, kEmptyQueue);
  EXPECT_EQ(cancelled.status, RunStatus::NotStarted);
  EXPECT_NE(cancelled.detail.find("left the queue before it started"), std::string::npos) << cancelled.detail;
}

TEST(ExperimentStatus, ALocalRunIsRunningWhileItsProcessLives) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  const PlannedRun& run = plan.runs[size_t(plan.index_of("train", 1))];
  write(run.dir / "config.toml", "");
  record_status(plan, run, {"running", "", this_host(), int64_t(getpid()), ""});
  EXPECT_EQ(status_of(plan, "train", 1, std::nullopt).status, RunStatus::Running);
  record_status(plan, run, {"running", "", this_host(), int64_t(1) << 30, ""});  // no such process
  EXPECT_EQ(status_of(plan, "train", 1, std::nullopt).status, RunStatus::Interrupted);
}

// A record of a run's process whose pid another process has taken since (the run was killed, the pid reused)
// is told apart by the process's start time: the run is interrupted, not running, and blocks no launch.
TEST(ExperimentStatus, ARunningRecordWhosePidAnotherProcessHasTakenIsInterrupted) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  const PlannedRun& run = plan.runs[size_t(plan.index_of("train", 1))];
  write(run.dir / "config.toml", "");
  // This test's own pid, alive, but with another process's start time.
  write(status_file(plan, run), nlohmann::json{{"state", "running"}, {"job", ""}, {"host", this_host()},
                                               {"pid", int64_t(getpid())}, {"detail", ""}, {"started", 1}}.dump());
  EXPECT_EQ(status_of(plan, "train", 1, std::nullopt).status, RunStatus::Interrupted);
  EXPECT_TRUE(live_runs(plan, std::nullopt).empty());
}

TEST(ExperimentStatus, AFailedRunShowsWhyAndARunNeverLaunchedIsNotStarted) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  record_status(plan, plan.runs[size_t(plan.index_of("soft", 1))],
                {"failed", "8_0", "node1", 0, "its dependency train/seed1 did not finish"});
  const RunStatusRow failed = status_of(plan, "soft", 1, kEmptyQueue);
  EXPECT_EQ(failed.status, RunStatus::Failed);
  EXPECT_EQ(failed.detail, "its dependency train/seed1 did not finish");
  EXPECT_EQ(status_of(plan, "hard", 2, kEmptyQueue).status, RunStatus::NotStarted);
}

}  // namespace
}  // namespace msol::exp
