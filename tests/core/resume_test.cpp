// Interrupted runs: a run stopped (as by SIGTERM) or killed (SIGKILL) and resumed ends bitwise like an
// uninterrupted run of the same seed (one thread); same seed, same metrics.
#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "io/config.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

fs::path fresh(const std::string& name) { return testing::fresh_dir("resume_" + name); }

const std::vector<std::string> kSmallResume = {
    "train.frames_per_task=1500", "transfer.frames_per_task=900", "log.interval_frames=150", "eval.interval_frames=300",
    "log.checkpoint_interval_frames=300", "model.hidden=64", "model.hidden2=32", "model.features=64",
    "model.option_embed=16", "eval.episodes_per_task=2", "train.task_reset_interval=30"};

io::Config small_config() { return testing::config_from("taxi-msol.toml", kSmallResume); }

void expect_same_parameters(const fs::path& a, const fs::path& b, const std::string& file) {
  EXPECT_TRUE(testing::same_networks(a / "checkpoints" / file, b / "checkpoints" / file)) << file;
}

TEST(Determinism, SameSeedAndThreadCountGiveBitwiseIdenticalMetricsAndParameters) {
  const fs::path a = fresh("det_a"), b = fresh("det_b");
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = a.string();
  train::run(small_config(), o);
  o.out_dir = b.string();
  train::run(small_config(), o);
  EXPECT_EQ(testing::metrics_without_timing(a / "metrics.csv"), testing::metrics_without_timing(b / "metrics.csv"));
  expect_same_parameters(a, b, "transfer-final.ckpt");
  fs::remove_all(a);
  fs::remove_all(b);
}

// A config and where to stop it: `first` updates into the run, then `second` more after resuming.
struct StopCase {
  std::string name, file;
  std::vector<std::string> sets;
  int64_t first, second;
  bool trains;
  bool networks = true;  // false: a method without parameters (nothing to compare but its metrics and returns)
};

void PrintTo(const StopCase& c, std::ostream* os) { *os << c.name; }

class ResumeStopped : public ::testing::TestWithParam<StopCase> {};

TEST_P(ResumeStopped, StoppedTwiceAndResumedEndsBitwiseLikeTheUninterruptedRun) {
  const StopCase& c = GetParam();
  std::vector<std::string> sets = kSmallResume;
  sets.insert(sets.end(), c.sets.begin(), c.sets.end());
  const io::Config config = testing::config_from(c.file, sets);
  const fs::path a = fresh("stop_a_" + c.name), b = fresh("stop_b_" + c.name);
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = a.string();
  train::run(config, o);

  o.out_dir = b.string();
  o.stop_after_updates = c.first;
  EXPECT_THROW(train::run(config, o), train::Interrupted);
  io::Config resumed(train::run_config_schema());
  resumed.merge_file((b / "config.toml").string());
  o.resume = true;
  o.stop_after_updates = c.second;
  EXPECT_THROW(train::run(resumed, o), train::Interrupted);
  o.stop_after_updates = -1;
  train::run(resumed, o);

  EXPECT_EQ(testing::metrics_without_timing(a / "metrics.csv"), testing::metrics_without_timing(b / "metrics.csv"));
  if (c.trains && c.networks) expect_same_parameters(a, b, "train-final.ckpt");
  if (c.networks) expect_same_parameters(a, b, "transfer-final.ckpt");
  std::ifstream sa(a / "summary.json"), sb(b / "summary.json");
  const auto ja = nlohmann::json::parse(sa), jb = nlohmann::json::parse(sb);
  EXPECT_EQ(ja.at("train_return"), jb.at("train_return"));
  EXPECT_EQ(ja.at("transfer_return"), jb.at("transfer_return"));
  fs::remove_all(a);
  fs::remove_all(b);
}

// MSOL with A2C: stopped mid-training, between checkpoints, then past the end of training into the transfer
// (100 train updates). With PPO (25 train updates of 20 steps; Adam and the minibatch shuffles must resume too,
// and a task reset zeroes Adam's rows). Flat A2C: the transfer phase alone (60 updates). Random forces on the
// MuJoCo point mass: float actions, and the simulations' states in the checkpoint. MSOL's Gaussian options on it:
// 37 train updates with task resets every 10, stopped in training, then past its end into the transfer; with PPO
// (9 train updates of 20 steps, Adam's rows zeroed by a task reset every 3, the minibatch shuffles resumed).
INSTANTIATE_TEST_SUITE_P(
    Methods, ResumeStopped,
    ::testing::Values(StopCase{"msol_a2c", "taxi-msol.toml", {}, 37, 80, true},
                      StopCase{"msol_ppo", "taxi-msol-ppo.toml", {"train.task_reset_interval=8", "ppo.epochs=2"}, 11,
                               20, true},
                      StopCase{"flat", "taxi-flat.toml", {}, 23, 25, false},
                      StopCase{"random_point_bandits", "point-bandits-random.toml", {}, 37, 80, true, false},
                      StopCase{"flat_point_bandits", "point-bandits-flat.toml", {"model.hidden=16", "model.hidden2=16"},
                               7, 11, false},
                      StopCase{"msol_point_bandits", "point-bandits-msol.toml",
                               {"model.hidden=16", "model.hidden2=16", "model.features=16", "train.task_reset_interval=10"},
                               20, 30, true},
                      StopCase{"flat_ppo_point_bandits", "point-bandits-flat-ppo.toml",
                               {"model.hidden=16", "model.hidden2=16", "ppo.epochs=2"}, 2, 2, false},
                      // Observation statistics, the reward scale and per-minibatch advantages (SB3's PPO) resume too.
                      StopCase{"flat_ppo_ant", "ant-flat-ppo.toml",
                               {"model.hidden=16", "model.hidden2=16", "optim.n_steps=32", "ppo.minibatches=4",
                                "ppo.epochs=2", "env.time_limit=60"},
                               5, 7, false},
                      // The Gaussian options' observation statistics travel in the checkpoint too.
                      StopCase{"msol_point_bandits_obs_norm", "point-bandits-msol.toml",
                               {"model.hidden=16", "model.hidden2=16", "model.features=16", "normalize.obs=true"},
                               20, 30, true},
                      // ... and their reward scaling's return statistics (normalize.reward).
                      StopCase{"msol_point_bandits_reward_norm", "point-bandits-msol.toml",
                               {"model.hidden=16", "model.hidden2=16", "model.features=16", "normalize.reward=true"},
                               20, 30, true},
                      StopCase{"msol_ppo_point_bandits", "point-bandits-msol-ppo.toml",
                               {"model.hidden=16", "model.hidden2=16", "model.features=16", "train.task_reset_interval=3",
                                "ppo.epochs=2"},
                               5, 6, true}),
    [](const ::testing::TestParamInfo<StopCase>& p) { return p.param.name; });

// normalize.obs on Gaussian options: the statistics learn from option learning's observations (and are in the
// checkpoint) and stay as they are through the transfer, so that the frozen priors read what they were trained on.
TEST(ObservationStatistics, GaussianOptionsLearnThemInOptionLearningAndFreezeThemAtTransfer) {
  const fs::path a = fresh("obs_norm_options");
  std::vector<std::string> sets = kSmallResume;
  for (const char* s : {"model.hidden=16", "model.hidden2=16", "model.features=16", "normalize.obs=true"})
    sets.emplace_back(s);
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = a.string();
  train::run(testing::config_from("point-bandits-msol.toml", sets), o);
  const auto trained = testing::network_tensors(a / "checkpoints" / "train-final.ckpt");
  const auto transferred = testing::network_tensors(a / "checkpoints" / "transfer-final.ckpt");
  for (const char* name : {"obs_mean", "obs_var", "obs_count"}) {
    ASSERT_TRUE(trained.count(name) && transferred.count(name)) << name;
    EXPECT_TRUE(torch::equal(trained.at(name), transferred.at(name))) << name << " changed in the transfer";
  }
  // Every acting step of option learning went into them: 37 updates (1500 frames per task in whole rollouts of 5
  // steps x 8 envs) x 40 x 10 tasks = 14,800 rows, on the count's start of 1e-4; the goals' coordinates are uniform
  // in [-1, 1]: variance about 1/3.
  EXPECT_NEAR(trained.at("obs_count").item<double>(), 14800.0001, 1e-6);
  const torch::Tensor var = trained.at("obs_var");
  for (int j = 4; j < 8; ++j) EXPECT_NEAR(var[j].item<double>(), 1.0 / 3.0, 0.05) << "goal coordinate " << j;
  fs::remove_all(a);
}

// normalize.reward on Gaussian options: every step's rewards of every env go through the return's statistics
// (which each phase starts afresh and keeps in its checkpoints), and what the options learn from changes with it.
TEST(RewardScaling, GaussianOptionsScaleEveryStepsRewardsPerPhaseAndLearnFromTheScaledOnes) {
  const fs::path a = fresh("reward_norm_options"), b = fresh("reward_norm_options_off");
  std::vector<std::string> sets = kSmallResume;
  for (const char* s : {"model.hidden=16", "model.hidden2=16", "model.features=16"}) sets.emplace_back(s);
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = b.string();
  train::run(testing::config_from("point-bandits-msol.toml", sets), o);
  sets.emplace_back("normalize.reward=true");
  o.out_dir = a.string();
  train::run(testing::config_from("point-bandits-msol.toml", sets), o);
  auto scale_state = [&](const char* file, int64_t envs) {
    torch::Tensor st = torch::zeros({3 + envs}, torch::kFloat64);
    train::Checkpoint::read((a / "checkpoints" / file).string()).load_tensor("reward_scale", st);
    return st;
  };
  // Option learning: 37 updates of 5 steps x 80 envs (10 tasks x 8) = 14,800 returns on the count's 1e-4; the
  // transfer's own: 22 updates (900 frames per task) x 5 steps x 80 envs (10 test tasks x 8).
  const torch::Tensor train = scale_state("train-final.ckpt", 80), transfer = scale_state("transfer-final.ckpt", 80);
  EXPECT_NEAR(train[2].item<double>(), 14800.0001, 1e-6);
  EXPECT_NEAR(transfer[2].item<double>(), 22 * 5 * 80 + 1e-4, 1e-6);
  EXPECT_GT(train[1].item<double>(), 0.0);
  EXPECT_FALSE(testing::same_networks(a / "checkpoints" / "train-final.ckpt", b / "checkpoints" / "train-final.ckpt"));
  // The reported returns are the environment's own: the first evaluation (before any update) is the same.
  const auto with = testing::read_csv(a / "metrics.csv"), without = testing::read_csv(b / "metrics.csv");
  ASSERT_FALSE(with.empty());
  EXPECT_EQ(with.front().at("eval_return"), without.front().at("eval_return"));
  fs::remove_all(a);
  fs::remove_all(b);
}

bool io_no_ckpt(const fs::path& run) {
  const fs::path ck = run / "checkpoints";
  if (!fs::exists(ck)) return true;
  for (const auto& e : fs::directory_iterator(ck))
    if (e.path().extension() == ".ckpt") return false;
  return true;
}

int run_binary(const std::string& args) {
  const std::string cmd = std::string(MSOL_BINARY) + " " + args + " >/dev/null 2>&1";
  const int st = std::system(cmd.c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

TEST(Resume, KilledWithSigkillAndResumedEndsLikeTheUninterruptedRun) {
  const fs::path a = fresh("kill_a"), b = fresh("kill_b");
  std::string sets;
  for (const auto& s : kSmallResume) sets += " --set " + s;
  sets += " --set train.frames_per_task=15000 --set transfer.frames_per_task=1500";
  const std::string cfg = std::string(MSOL_SOURCE_DIR) + "/configs/taxi-msol.toml";
  ASSERT_EQ(run_binary("train " + cfg + sets + " --quiet --out " + a.string()), 0);

  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string out = b.string();
    std::vector<std::string> argv_s = {MSOL_BINARY, "train", cfg};
    std::stringstream ss(sets);
    for (std::string w; ss >> w;) argv_s.push_back(w);
    for (const char* w : {"--quiet", "--out"}) argv_s.push_back(w);
    argv_s.push_back(out);
    std::vector<char*> argv;
    for (auto& w : argv_s) argv.push_back(w.data());
    argv.push_back(nullptr);
    freopen("/dev/null", "w", stdout);
    freopen("/dev/null", "w", stderr);
    execv(MSOL_BINARY, argv.data());
    _exit(127);
  }
  // Kill once the first periodic checkpoint exists (or the run is over).
  for (int i = 0; i < 600 && io_no_ckpt(b); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before it could be killed";
  ASSERT_FALSE(fs::exists(b / "checkpoints" / "train-final.ckpt"));
  EXPECT_EQ(run_binary("train --quiet --resume " + b.string()), 0);
  EXPECT_EQ(testing::metrics_without_timing(a / "metrics.csv"), testing::metrics_without_timing(b / "metrics.csv"));
  expect_same_parameters(a, b, "transfer-final.ckpt");
  fs::remove_all(a);
  fs::remove_all(b);
}

// Killed after writing its last phase's final checkpoint and before summary.json: --resume finishes the run from
// that checkpoint (the summary it would have written) instead of refusing it as finished, and refuses it after.
TEST(Resume, ARunKilledBetweenItsFinalCheckpointAndItsSummaryIsFinishedByResume) {
  const fs::path a = fresh("final_no_summary");
  std::string sets;
  for (const auto& s : kSmallResume) sets += " --set " + s;
  const std::string cfg = std::string(MSOL_SOURCE_DIR) + "/configs/taxi-msol.toml";
  ASSERT_EQ(run_binary("train " + cfg + sets + " --quiet --out " + a.string()), 0);
  std::ifstream in(a / "summary.json");
  const std::string summary((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const std::string metrics = testing::metrics_without_timing(a / "metrics.csv");
  fs::remove(a / "summary.json");
  EXPECT_EQ(run_binary("train --quiet --resume " + a.string()), 0);
  std::ifstream again(a / "summary.json");
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(again)), std::istreambuf_iterator<char>()), summary);
  EXPECT_EQ(testing::metrics_without_timing(a / "metrics.csv"), metrics);
  EXPECT_NE(run_binary("train --quiet --resume " + a.string()), 0);  // now it has finished
  fs::remove_all(a);
}

}  // namespace
}  // namespace msol
