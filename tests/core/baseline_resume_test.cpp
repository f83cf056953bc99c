// Interrupted baseline runs (MLSH on Moving Bandits, Option-Critic on Taxi): stopped as by SIGTERM, or killed
// after a periodic checkpoint, and resumed, they end bitwise like an uninterrupted run of the same seed: the
// metrics rows (but for fps and elapsed_s), the final parameters of both phases and summary.json (but for its
// timings). Finished runs, other directories and checkpoints of the earlier layout are refused by --from and --resume.
#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "io/checkpoint_file.h"
#include "io/config.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;


// A baseline with tiny budgets: several metrics rows, evaluations and periodic checkpoints per phase.
struct Baseline {
  std::string config_file;
  std::vector<std::string> sets;
  std::string name;
  io::Config config(const std::vector<std::string>& more = {}) const {
    std::vector<std::string> all = sets;
    all.insert(all.end(), more.begin(), more.end());
    return testing::config_from(config_file, all);
  }
};

// 9 training rollouts (3 task iterations of 2 warm-up + 1 joint) and 5 transfer rollouts of 45 steps (90 frames
// per task): episodes of 50 steps and sub-policy choices every 10 run on across rollouts. A metrics row every 2
// rollouts (and at evaluations, every 3), a checkpoint every 2.
const Baseline kMlsh{"moving-bandits-mlsh.toml",
                     {"train.frames_per_task=810", "transfer.frames_per_task=450", "mlsh.rollout_steps=45",
                      "env.envs_per_task=2", "mlsh.warmup=2", "mlsh.joint=1", "mlsh.epochs=1", "log.interval_frames=180",
                      "eval.interval_frames=270", "eval.episodes_per_task=2", "log.checkpoint_interval_frames=180",
                      "mlsh.goal_episodes=5"},
                     "mlsh"};

// The same schedule with continuous actions on point-bandits (3 tasks): the pre-tanh draws, the log-std vectors
// and the MuJoCo engine state cross the checkpoints.
const Baseline kMlshContinuous{"point-bandits-mlsh.toml",
                               {"train.frames_per_task=810", "transfer.frames_per_task=450", "mlsh.rollout_steps=45",
                                "env.envs_per_task=2", "env.bandit_tasks=3", "mlsh.warmup=2", "mlsh.joint=1",
                                "mlsh.epochs=1", "log.interval_frames=180", "eval.interval_frames=270",
                                "eval.episodes_per_task=2", "log.checkpoint_interval_frames=180",
                                "mlsh.goal_episodes=5"},
                               "mlsh"};

// 40 training and 20 transfer updates (15 frames per task each); a metrics row every 4, a checkpoint every 10.
const Baseline kOptionCritic{"taxi-option-critic.toml",
                             {"train.frames_per_task=600", "transfer.frames_per_task=300", "log.interval_frames=60",
                              "eval.interval_frames=300", "eval.episodes_per_task=2",
                              "log.checkpoint_interval_frames=150", "model.hidden=32", "model.hidden2=16"},
                             "option-critic"};

fs::path fresh(const std::string& name) { return testing::fresh_dir("baseline_resume_" + name); }

train::RunOptions quiet_options(const fs::path& dir) {
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = dir.string();
  return o;
}

// `msol train --resume DIR`: the run's own config.toml, and stop_after updates of this invocation (< 0: none).
void resume(const fs::path& dir, int64_t stop_after = -1) {
  io::Config config(train::run_config_schema());
  config.merge_file((dir / "config.toml").string());
  train::RunOptions o = quiet_options(dir);
  o.resume = true;
  o.stop_after_updates = stop_after;
  train::run(config, o);
}

// Expects the invocation to stop with a checkpoint and the message that tells how to continue.
void expect_stop(const std::function<void()>& invocation, const fs::path& dir) {
  try {
    invocation();
    ADD_FAILURE() << "the run was not interrupted";
  } catch (const train::Interrupted& e) {
    EXPECT_EQ(e.signal, SIGTERM);
    EXPECT_NE(std::string(e.what()).find("continue with: msol train --resume " + dir.string()), std::string::npos)
        << e.what();
  }
}

// The message of the std::runtime_error that resuming dir throws.
std::string resume_error(const fs::path& dir) {
  try {
    resume(dir);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

std::vector<std::map<std::string, std::string>> rows_without_timing(const fs::path& dir) {
  std::vector<std::map<std::string, std::string>> rows = testing::read_csv(dir / "metrics.csv");
  for (auto& row : rows) {
    row.erase("fps");
    row.erase("elapsed_s");
  }
  return rows;
}

void drop_timing(nlohmann::json& j) {
  if (!j.is_object()) return;
  j.erase("fps");
  j.erase("seconds");
  for (auto& [key, value] : j.items()) drop_timing(value);
}

nlohmann::json summary_without_timing(const fs::path& dir) {
  std::ifstream f(dir / "summary.json");
  nlohmann::json j = nlohmann::json::parse(f);
  drop_timing(j);
  return j;
}

void expect_same_run(const Baseline& algo, const fs::path& a, const fs::path& b) {
  EXPECT_EQ(rows_without_timing(a), rows_without_timing(b));
  for (const char* file : {"train-final.ckpt", "transfer-final.ckpt"})
    EXPECT_TRUE(testing::same_networks(a / "checkpoints" / file, b / "checkpoints" / file)) << algo.name << " " << file;
  EXPECT_EQ(summary_without_timing(a), summary_without_timing(b));
}

// The newest periodic checkpoint of a phase (the one a stop writes).
fs::path newest(const fs::path& dir, const std::string& phase) {
  const std::vector<std::string> files = io::list_checkpoints((dir / "checkpoints").string(), phase);
  return files.empty() ? fs::path() : fs::path(files.back());
}

// Stops after `first` updates (mid-training), resumes and stops after `second` more (past the end of training,
// into the transfer), resumes to the end: the same run as without interruptions; then both are finished.
void expect_stopped_twice_like_uninterrupted(const Baseline& algo, const std::string& name, int64_t first,
                                             int64_t second) {
  const fs::path a = fresh(name + "_a"), b = fresh(name + "_b");
  train::run(algo.config(), quiet_options(a));
  train::RunOptions o = quiet_options(b);
  o.stop_after_updates = first;
  expect_stop([&] { train::run(algo.config(), o); }, b);
  EXPECT_FALSE(newest(b, "train").empty());
  expect_stop([&] { resume(b, second); }, b);
  EXPECT_TRUE(fs::exists(b / "checkpoints" / "train-final.ckpt"));
  EXPECT_FALSE(newest(b, "transfer").empty());
  resume(b);
  expect_same_run(algo, a, b);
  for (const fs::path& done : {a, b}) EXPECT_NE(resume_error(done).find("nothing to resume"), std::string::npos);
  fs::remove_all(a);
  fs::remove_all(b);
}

// As if killed (SIGKILL) after `stop` updates: the checkpoint the stop wrote is removed, so that the run resumes
// from an earlier one (`phase`'s periodic checkpoint, or train-final when there is none of the transfer) at run
// step resumed_step and drops the metrics rows logged after it.
void expect_killed_like_uninterrupted(const Baseline& algo, const std::string& name, int64_t stop,
                                      const std::string& phase, int64_t resumed_step) {
  const fs::path a = fresh(name + "_a"), b = fresh(name + "_b");
  train::run(algo.config(), quiet_options(a));
  train::RunOptions o = quiet_options(b);
  o.stop_after_updates = stop;
  expect_stop([&] { train::run(algo.config(), o); }, b);
  fs::remove(newest(b, phase));
  EXPECT_GT(std::stoll(testing::read_csv(b / "metrics.csv").back().at("step")), resumed_step);
  resume(b);
  expect_same_run(algo, a, b);
  fs::remove_all(a);
  fs::remove_all(b);
}

TEST(MlshResume, StoppedMidTrainingAndMidTransferEndsBitwiseLikeTheUninterruptedRun) {
  // Stops after rollout 5 (inside the second task iteration, one rollout in the metrics window) and after
  // transfer rollout 1.
  expect_stopped_twice_like_uninterrupted(kMlsh, "mlsh_stop", 5, 5);
}

TEST(MlshResume, ContinuousActionsStoppedMidTrainingAndMidTransferEndBitwiseLikeTheUninterruptedRun) {
  expect_stopped_twice_like_uninterrupted(kMlshContinuous, "mlsh_continuous_stop", 5, 5);
}

TEST(MlshResume, KilledAfterAPeriodicCheckpointResumesFromItAndDropsTheLaterRows) {
  // Killed after rollout 8: resumes from rollout 6, where the third task iteration re-initialises the masters.
  expect_killed_like_uninterrupted(kMlsh, "mlsh_kill", 8, "train", 6);
}

TEST(OptionCriticResume, StoppedMidTrainingAndMidTransferEndsBitwiseLikeTheUninterruptedRun) {
  // Stops after update 13 and after transfer update 8.
  expect_stopped_twice_like_uninterrupted(kOptionCritic, "oc_stop", 13, 35);
}

TEST(OptionCriticResume, KilledBeforeTheFirstTransferCheckpointStartsTheTransferFromTrainFinal) {
  expect_killed_like_uninterrupted(kOptionCritic, "oc_kill", 45, "transfer", 40);
}

TEST(BaselineResume, DirectoriesThatAreNoRunAndFinishedTrainingOnlyRunsAreRefused) {
  const fs::path empty = fresh("empty");
  fs::create_directories(empty);
  train::RunOptions o = quiet_options(empty);
  o.resume = true;
  for (const Baseline* algo : {&kMlsh, &kOptionCritic}) {
    try {
      train::run(algo->config(), o);
      ADD_FAILURE() << "resumed a directory without config.toml";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("not a run directory"), std::string::npos) << e.what();
    }
  }
  const fs::path trained = fresh("trained");
  train::run(kOptionCritic.config({"phases=train", "train.frames_per_task=150"}), quiet_options(trained));
  EXPECT_NE(resume_error(trained).find("nothing to resume"), std::string::npos);
  fs::remove_all(empty);
  fs::remove_all(trained);
}

// A checkpoint as the layout-1 builds wrote it (kind "msol-mlsh", the network under "module").
void make_layout_1(const fs::path& file) {
  io::CheckpointBlob blob = io::read_checkpoint(file.string());
  blob.kind = "msol-mlsh";
  blob.meta.erase("layout");
  io::write_checkpoint_atomic(file.string(), blob);
}

TEST(BaselineResume, CheckpointsOfTheEarlierLayoutAreRefusedNamingTheLayoutForFromAndResume) {
  const fs::path trained = fresh("old_trained"), moved = fresh("old_transfer");
  train::run(kMlsh.config({"phases=train"}), quiet_options(trained));
  make_layout_1(trained / "checkpoints" / "train-final.ckpt");
  train::RunOptions o = quiet_options(moved);
  o.from_checkpoint = trained.string();
  try {
    train::run(kMlsh.config({"phases=transfer"}), o);
    FAIL() << "a layout-1 checkpoint started a transfer";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("layout 1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("train it again"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(moved)) << "a refused --from must not leave a run directory";
  // The same run, as if killed after its last periodic checkpoint.
  fs::remove(trained / "checkpoints" / "train-final.ckpt");
  make_layout_1(newest(trained, "train"));
  EXPECT_NE(resume_error(trained).find("layout 1"), std::string::npos) << resume_error(trained);
  fs::remove_all(trained);
  fs::remove_all(moved);
}

}  // namespace
}  // namespace msol
