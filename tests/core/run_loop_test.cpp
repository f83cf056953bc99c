// The run loop's guards, for every method: a diverged run (non-finite loss or parameter) stops with a message
// and never rotates a good checkpoint out, and `--resume` recovers from the last good one; a write that fails
// (a checkpoint, a metrics row) stops the run naming the path, keeps what was written before, and the run
// resumes to the same end as an uninterrupted one.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "io/checkpoint_file.h"
#include "io/fs.h"
#include "envs/task_family.h"
#include "train/registry.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

struct MethodCase {
  std::string name, config;
  std::vector<std::string> sets;
  int64_t poison_after;  // updates: after the first periodic checkpoint, before the next metrics row
};

const std::vector<std::string> kSmallLoop = {
    "model.hidden=32", "model.hidden2=16", "model.option_embed=8", "model.features=32", "train.frames_per_task=600",
    "transfer.frames_per_task=300", "log.interval_frames=60", "eval.interval_frames=300", "eval.episodes_per_task=2",
    "log.checkpoint_interval_frames=150", "threads=1"};

// Checkpoints every 10 updates (15 frames per task each; MLSH: every 3 rollouts of 60), rows every 4 (MLSH: 1).
const std::vector<MethodCase>& cases() {
  static const std::vector<MethodCase> all = {
      {"msol_a2c", "taxi-msol.toml", {"train.task_reset_interval=10"}, 13},
      {"msol_ppo", "taxi-msol-ppo.toml", {"train.frames_per_task=1200"}, 4},
      {"distral", "taxi-distral.toml", {}, 13},
      {"flat", "taxi-flat.toml", {}, 13},
      {"mlsh", "moving-bandits-mlsh.toml",
       {"env.bandit_tasks=3", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1", "mlsh.epochs=2",
        "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=3", "mlsh.goal_episodes=4"},
       4},
      {"mlsh_point_bandits", "point-bandits-mlsh.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=3", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1",
        "mlsh.epochs=2", "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=3", "mlsh.goal_episodes=4"},
       4},
      // Continuous actions: a NaN parameter first shows as a NaN action the engine refuses.
      {"msol_point_bandits", "point-bandits-msol.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=3", "train.task_reset_interval=20"}, 13},
      {"flat_point_bandits", "point-bandits-flat.toml", {"env.bandit_tasks=3", "env.envs_per_task=3"}, 13},
      {"flat_ppo_ant", "ant-flat-ppo.toml", {"optim.n_steps=15", "ppo.minibatches=3", "ppo.epochs=2", "env.time_limit=40"},
       13},
      {"option_critic", "taxi-option-critic.toml", {}, 13},
      {"random", "taxi-random.toml", {}, 13},
  };
  return all;
}

io::Config config_of(const MethodCase& m) {
  std::vector<std::string> sets = kSmallLoop;
  sets.insert(sets.end(), m.sets.begin(), m.sets.end());
  return testing::config_from(m.config, sets);
}

// The phase whose periodic checkpoints the guards' tests look at: the first the config runs.
std::string first_phase(const MethodCase& m) {
  return config_of(m).get_string("phases") == "transfer" ? "transfer" : "train";
}

// A method added to the registry without a case here fails this test: add its line to cases().
TEST(RunLoopCases, CoverEveryMethodOfTheRegistry) {
  std::set<std::string> covered;
  for (const MethodCase& m : cases()) covered.insert(config_of(m).get_string("algo"));
  for (const std::string& name : train::method_names())
    EXPECT_TRUE(covered.count(name)) << "algo = \"" << name << "\" has no case in cases()";
}

train::RunOptions quiet(const fs::path& dir) {
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  return o;
}

void resume(const fs::path& dir) {
  io::Config c(train::run_config_schema());
  c.merge_file((dir / "config.toml").string());
  train::RunOptions o = quiet(dir);
  o.resume = true;
  train::run(c, o);
}

void expect_same_end(const fs::path& a, const fs::path& b) {
  EXPECT_EQ(testing::metrics_without_timing(a / "metrics.csv"), testing::metrics_without_timing(b / "metrics.csv"));
  for (const char* file : {"train-final.ckpt", "transfer-final.ckpt"}) {
    if (!fs::exists(a / "checkpoints" / file)) continue;
    const fs::path ca = a / "checkpoints" / file, cb = b / "checkpoints" / file;
    if (testing::network_tensors(ca).empty()) {  // a method without parameters (random): nothing to compare
      EXPECT_TRUE(testing::network_tensors(cb).empty()) << file;
      continue;
    }
    EXPECT_TRUE(testing::same_networks(ca, cb)) << file;
  }
}

std::string stop_message(const std::function<void()>& f) {
  try {
    f();
  } catch (const train::RunStopped& e) {
    return e.what();
  }
  return "(the run did not stop)";
}

bool all_finite(const fs::path& checkpoint) {
  for (const auto& [name, t] : testing::network_tensors(checkpoint))
    if (t.is_floating_point() && !torch::isfinite(t).all().item<bool>()) return false;
  return true;
}

class RunLoopGuards : public ::testing::TestWithParam<MethodCase> {};

TEST_P(RunLoopGuards, ADivergedRunStopsKeepsItsGoodCheckpointsAndResumesFromThem) {
  const MethodCase& m = GetParam();
  {
    const io::Config c = config_of(m);
    const train::RunConfig rc = train::resolve_run_config(c);
    const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
    const auto method = train::method_info(rc.algo).make({c, rc, *family});
    method->init(train::Start::Fresh, nullptr, "");
    if (method->model().parameters().empty()) GTEST_SKIP() << m.name << " has no parameters to diverge";
  }
  const fs::path clean = testing::fresh_dir("diverge_clean_" + m.name), dir = testing::fresh_dir("diverge_" + m.name);
  train::run(config_of(m), quiet(clean));
  train::RunOptions o = quiet(dir);
  o.poison_after_updates = m.poison_after;
  const std::string msg = stop_message([&] { train::run(config_of(m), o); });
  EXPECT_NE(msg.find("diverged: non-finite"), std::string::npos) << msg;
  EXPECT_NE(msg.find("--resume " + dir.string()), std::string::npos) << msg;
  const auto kept = io::list_checkpoints((dir / "checkpoints").string(), first_phase(m));
  ASSERT_FALSE(kept.empty()) << "the good checkpoint before the divergence is gone";
  for (const auto& k : kept) EXPECT_TRUE(all_finite(k)) << k << " holds non-finite parameters";
  EXPECT_FALSE(fs::exists(dir / "summary.json"));
  // The NaN came from outside the learner: resumed, the run replays from its last good checkpoint exactly.
  resume(dir);
  expect_same_end(clean, dir);
  fs::remove_all(clean);
  fs::remove_all(dir);
}

TEST_P(RunLoopGuards, AFailedCheckpointWriteStopsNamingThePathAndTheRunResumesToTheSameEnd) {
  const MethodCase& m = GetParam();
  const fs::path clean = testing::fresh_dir("ckfail_clean_" + m.name), dir = testing::fresh_dir("ckfail_" + m.name);
  train::run(config_of(m), quiet(clean));
  const std::string phase = first_phase(m);
  io::inject_write_failure("checkpoints/" + phase + "-", 1);  // the first periodic checkpoint is written, not the second
  const std::string msg = stop_message([&] { train::run(config_of(m), quiet(dir)); });
  io::inject_write_failure("");
  EXPECT_NE(msg.find("cannot write '" + (dir / "checkpoints").string()), std::string::npos) << msg;
  EXPECT_NE(msg.find("--resume"), std::string::npos) << msg;
  const auto kept = io::list_checkpoints((dir / "checkpoints").string(), phase);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_NO_THROW(io::read_checkpoint(kept.front()));
  EXPECT_FALSE(testing::read_csv(dir / "metrics.csv").empty()) << "the metrics written before were lost";
  resume(dir);
  expect_same_end(clean, dir);
  fs::remove_all(clean);
  fs::remove_all(dir);
}

TEST_P(RunLoopGuards, AFailedMetricsWriteStopsNamingTheFileKeepsEarlierRowsAndTheRunResumesToTheSameEnd) {
  const MethodCase& m = GetParam();
  const fs::path clean = testing::fresh_dir("csvfail_clean_" + m.name), dir = testing::fresh_dir("csvfail_" + m.name);
  train::run(config_of(m), quiet(clean));
  io::inject_write_failure("metrics.csv", 3);  // the header and 2 rows are written; the 3rd row is cut in half
  const std::string msg = stop_message([&] { train::run(config_of(m), quiet(dir)); });
  io::inject_write_failure("");
  EXPECT_NE(msg.find("metrics file '" + (dir / "metrics.csv").string() + "'"), std::string::npos) << msg;
  EXPECT_EQ(testing::read_csv(dir / "metrics.csv").size(), 3u) << "2 whole rows and the torn one";
  resume(dir);
  expect_same_end(clean, dir);
  fs::remove_all(clean);
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(EveryMethod, RunLoopGuards, ::testing::ValuesIn(cases()),
                         [](const auto& param_info) { return param_info.param.name; });

void PrintTo(const MethodCase& m, std::ostream* os) { *os << m.name; }

TEST(RunLoopCli, AFullDiskStopsTheCommandWithOneLineNamingTheFileAndExitCode1) {
  const fs::path dir = testing::fresh_dir("cli_full_disk");
  std::string cmd = std::string("MSOL_INJECT_WRITE_FAILURE=metrics.csv:3 ") + MSOL_BINARY + " train " + MSOL_SOURCE_DIR +
                    "/configs/taxi-msol.toml --quiet --out " + dir.string();
  for (const auto& s : kSmallLoop) cmd += " --set " + s;
  cmd += " 2>" + (dir.string() + ".err");
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  std::ifstream f(dir.string() + ".err");
  std::string first, second;
  std::getline(f, first);
  EXPECT_FALSE(std::getline(f, second)) << "more than one line: " << second;
  EXPECT_EQ(first.rfind("msol: error: ", 0), 0u) << first;
  EXPECT_NE(first.find("metrics.csv"), std::string::npos) << first;
  EXPECT_NE(first.find("msol train --resume " + dir.string()), std::string::npos) << first;
  fs::remove_all(dir);
  fs::remove(dir.string() + ".err");
}

}  // namespace
}  // namespace msol
