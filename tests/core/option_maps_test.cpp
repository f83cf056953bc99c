// render-options' data (paper Fig. 3): per cell, the arrow is the argmax of the option's prior there and the
// shading its termination probability, computed here independently from the observation layout of
// REFERENCE.md (one-hot index pas*36 + (y-1)*6 + (x-1)); a task's posteriors likewise; Moving Bandits paths
// start at the agent's start.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "inspect/option_maps.h"
#include "test_support.h"
#include "train/msol_method.h"
#include "train/run_loop.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

const std::vector<std::string> kTiny = {"model.hidden=32", "model.hidden2=16", "model.features=32", "model.option_embed=8",
                                        "train.frames_per_task=600", "log.interval_frames=150", "eval.interval_frames=300",
                                        "eval.episodes_per_task=2", "phases=train"};

fs::path trained_run(const std::string& name, const std::string& config) {
  const fs::path dir = testing::fresh_dir(name);
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  train::run(testing::config_from(config, kTiny), o);
  return dir;
}

// The option's distributions on the one state `index`, evaluated alone (row `task` of a task-major batch).
struct OneState {
  int argmax;
  double prob, termination;
};
OneState on_state(models::HierarchicalPolicyImpl& policy, int64_t index, int z, int task) {
  torch::NoGradGuard no_grad;
  const int tasks = policy.config().num_tasks;
  const torch::Tensor obs = torch::full({tasks, 1}, index, torch::kInt64);
  models::PolicyPass pass(policy, obs);
  const torch::Tensor option = torch::full({tasks}, int64_t(z), torch::kInt64);
  const int row = task < 0 ? 0 : task;
  const torch::Tensor a = (task < 0 ? pass.prior_action_logp(option) : pass.action_logp(option))[row];
  const torch::Tensor b = (task < 0 ? pass.prior_termination_logp(option) : pass.termination_logp(option))[row];
  return {int(a.argmax().item<int64_t>()), a.max().exp().item<double>(), b[1].exp().item<double>()};
}

TEST(OptionMaps, EachCellsArrowIsTheArgmaxOfTheOptionsPriorThereAndItsShadeTheTerminationPrior) {
  const fs::path run = trained_run("option-maps-taxi", "taxi-msol.toml");
  const train::OptionMaps maps = train::option_maps({run.string(), "train", -1});
  EXPECT_EQ(maps.policy, "priors");
  EXPECT_EQ(maps.num_options, 4);
  EXPECT_EQ(maps.map_rows.size(), 8u);
  EXPECT_EQ(maps.map_rows[1], "#R.#..G#");
  ASSERT_EQ(maps.cells.size(), 4u * 2u * 30u);  // options x passenger x walkable cells
  train::MsolCheckpoint ck = train::load_msol_checkpoint((run / "checkpoints" / "train-final.ckpt").string());
  for (const train::OptionCell& c : maps.cells) {
    const int64_t index = (c.passenger ? 36 : 0) + (c.y - 1) * 6 + (c.x - 1);
    const OneState s = on_state(*ck.policy, index, c.option, -1);
    EXPECT_EQ(c.action, s.argmax) << "option " << c.option << " at (" << c.x << "," << c.y << ")";
    EXPECT_NEAR(c.action_prob, s.prob, 1e-5);
    EXPECT_NEAR(c.termination, s.termination, 1e-5);
  }
}

TEST(OptionMaps, ATasksPosteriorsAreDrawnWhenATaskIsGivenAndAWrongTaskIsRefused) {
  const fs::path run = trained_run("option-maps-task", "taxi-msol.toml");
  const train::OptionMaps maps = train::option_maps({run.string(), "train", 5});
  EXPECT_EQ(maps.policy, "task G-B posteriors");
  train::MsolCheckpoint ck = train::load_msol_checkpoint((run / "checkpoints" / "train-final.ckpt").string());
  for (size_t i = 0; i < maps.cells.size(); i += 7) {
    const train::OptionCell& c = maps.cells[i];
    const OneState s = on_state(*ck.policy, (c.passenger ? 36 : 0) + (c.y - 1) * 6 + (c.x - 1), c.option, 5);
    EXPECT_EQ(c.action, s.argmax);
    EXPECT_NEAR(c.termination, s.termination, 1e-5);
  }
  EXPECT_THROW(train::option_maps({run.string(), "train", 12}), std::runtime_error);
  EXPECT_THROW(train::option_maps({run.string(), "transfer", -1}), std::runtime_error);  // no transfer phase ran
  EXPECT_THROW(train::option_maps({(run / "nope").string(), "train", -1}), std::runtime_error);
}

TEST(OptionMaps, MovingBanditsPathsStartAtTheStartAndFollowEachOption) {
  const fs::path run = trained_run("option-maps-mb", "moving-bandits-msol.toml");
  const train::OptionMaps maps = train::option_maps({run.string(), "train", -1});
  EXPECT_TRUE(maps.cells.empty());
  ASSERT_EQ(maps.layouts.size(), 4u);
  for (const auto& l : maps.layouts) {
    ASSERT_EQ(l.paths.size(), 2u);
    for (const auto& p : l.paths) {
      ASSERT_EQ(p.size(), 51u);  // the start and 50 steps
      EXPECT_EQ(p.front(), (std::pair<double, double>{200.0, 200.0}));
      for (size_t t = 1; t < p.size(); ++t)  // each step moves by 20 in x or y, or not at all
        EXPECT_LE(std::abs(p[t].first - p[t - 1].first) + std::abs(p[t].second - p[t - 1].second), 20.0 + 1e-9);
    }
  }
  const std::string dir = (run / "maps").string();
  train::write_option_maps(maps, dir);
  EXPECT_TRUE(fs::exists(fs::path(dir) / "option-paths.csv"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "option-maps.json"));
}

}  // namespace
}  // namespace msol
