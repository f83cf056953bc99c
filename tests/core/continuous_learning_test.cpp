// Short learning runs with continuous actions on point-bandits (the MuJoCo point mass with Moving Bandits' tasks):
// flat A2C learns from scratch, and MSOL's Gaussian options, learnt on the training tasks, transfer to the test
// tasks faster than flat A2C learns them.
#include <gtest/gtest.h>

#include <filesystem>

#include "test_support.h"
#include "train/run_loop.h"
#include "update_rows.h"

namespace msol {
namespace {
namespace fs = std::filesystem;
using testing::config_from;
using testing::fresh_dir;
using testing::read_csv;

train::RunSummary run_quietly(const io::Config& config, const fs::path& dir) {
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = dir.string();
  return train::run(config, o);
}

// From the random policy's 1.6 to 13.4-20.7 of about 39 after 30k frames per task on seeds 1-5 (gamma 0.95,
// 2026-12-22; 8.4-12.7 at gamma 0.99).
TEST(Learning, FlatA2cWithContinuousActionsOnPointBanditsLearnsFromScratch) {
  const fs::path dir = fresh_dir("learn_flat_continuous");
  const train::RunSummary s = run_quietly(config_from("point-bandits-flat.toml", {"transfer.frames_per_task=30000"}), dir);
  const auto rows = testing::update_rows(read_csv(dir / "metrics.csv"));
  EXPECT_LT(std::stod(rows.front().at("train_return")), 3.0);
  EXPECT_GT(s.transfer->final_eval_return, 5.0);
  EXPECT_GT(s.transfer->eval_optimal_return, 30.0);  // the scripted controller's return from the same starts
  fs::remove_all(dir);
}

// 60k frames per task of option learning, then 10k of transfer: 20.7, 19.7, 20.6 on seeds 1-3 (the tasks of
// one goal at the optimum: the options drive to a goal from the start), where flat A2C is at 1.1-2.7 after the
// same 10k (seeds 1-5; gamma 0.95, 2026-12-22). After 30k flat is at 13.4-20.7, too close to compare.
TEST(Learning, MsolGaussianOptionsOnPointBanditsTransferFasterThanFlatA2cLearns) {
  const fs::path dir = fresh_dir("learn_msol_continuous");
  const train::RunSummary msol = run_quietly(
      config_from("point-bandits-msol.toml", {"train.frames_per_task=60000", "transfer.frames_per_task=10000"}),
      dir / "msol");
  const train::RunSummary flat =
      run_quietly(config_from("point-bandits-flat.toml", {"transfer.frames_per_task=10000"}), dir / "flat");
  const auto rows = testing::update_rows(read_csv(dir / "msol" / "metrics.csv"));
  EXPECT_LT(std::stod(rows.front().at("train_return")), 3.0);
  EXPECT_GT(msol.train->final_eval_return, 10.0);
  EXPECT_GT(msol.transfer->final_eval_return, 15.0);
  EXPECT_GT(msol.transfer->final_eval_return, flat.transfer->final_eval_return + 3.0);
  fs::remove_all(dir);
}

// The same with PPO (20-step rollouts, 4 epochs of 4 minibatches, Adam 3e-4): 20.6 on seed 1 after 60k + 10k
// frames per task (gamma 0.95, 2026-12-22). In the long suite (about 50 s on a loaded machine).
TEST(Learning, MsolGaussianOptionsWithPpoOnPointBanditsTransferFasterThanFlatA2cLearns) {
  const fs::path dir = fresh_dir("learn_msol_ppo_continuous");
  const train::RunSummary msol = run_quietly(
      config_from("point-bandits-msol-ppo.toml", {"train.frames_per_task=60000", "transfer.frames_per_task=10000"}),
      dir / "msol");
  const train::RunSummary flat =
      run_quietly(config_from("point-bandits-flat.toml", {"transfer.frames_per_task=10000"}), dir / "flat");
  EXPECT_GT(msol.train->final_eval_return, 10.0);
  EXPECT_GT(msol.transfer->final_eval_return, 15.0);
  EXPECT_GT(msol.transfer->final_eval_return, flat.transfer->final_eval_return + 3.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
