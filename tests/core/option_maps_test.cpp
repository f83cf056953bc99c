// render-options' data (paper Fig. 3): per cell, the arrow is the argmax of the option's prior there and the
// shading its termination probability, computed here independently from the observation layout of
// docs/ENVIRONMENTS.md (one-hot index pas*36 + (y-1)*6 + (x-1)); a task's posteriors likewise; Moving Bandits paths
// start at the agent's start; with continuous actions (point-bandits) each option's first step is its prior's mean
// force, recomputed here on a fresh environment, and the master's episode is drawn too.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "inspect/option_maps.h"
#include "test_support.h"
#include "envs/task_family.h"
#include "models/gaussian_options.h"
#include "methods/gaussian_msol_method.h"
#include "methods/msol_method.h"
#include "train/run_config.h"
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

TEST(OptionMaps, PointBanditsPathsFollowEachGaussianOptionsMeanForceAndTheMastersEpisode) {
  const fs::path run = trained_run("option-maps-pb", "point-bandits-msol.toml");
  const train::OptionMaps maps = train::option_maps({run.string(), "train", -1});
  ASSERT_EQ(maps.layouts.size(), 4u);
  EXPECT_DOUBLE_EQ(maps.goal_radius, 0.25);
  EXPECT_EQ(maps.master_task, "goal0-0");
  // The first step of option z from layout 0, computed independently: the prior's mean force from the start.
  io::Config config(train::run_config_schema());
  config.merge_file((run / "config.toml").string());
  const train::RunConfig rc = train::resolve_run_config(config);
  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const auto policy = train::load_gaussian_options(rc, *family, (run / "checkpoints" / "train-final.ckpt").string());
  envs::Rng rng(envs::derive_seed(rc.seed, 900));
  auto start = family->make_env(0, envs::Phase::Train);
  start->reset(rng);
  torch::Tensor obs = torch::empty({1, family->spec().obs_dim});
  start->write_obs(obs.data_ptr<float>());
  for (const auto& l : maps.layouts) {
    EXPECT_TRUE(l.has_goals);
    ASSERT_EQ(l.paths.size(), 2u);
    for (const auto& p : l.paths) {
      ASSERT_EQ(p.size(), 51u);  // the start and 50 steps
      EXPECT_EQ(p.front(), (std::pair<double, double>{0.0, 0.0}));
    }
    ASSERT_EQ(l.master_path.size(), 51u);
    ASSERT_EQ(l.master_options.size(), 50u);
    for (int z : l.master_options) EXPECT_TRUE(z == 0 || z == 1) << z;
  }
  EXPECT_EQ(maps.layouts[0].goals[0].first, [&] {
    for (const auto& [k, v] : start->readable_state())
      if (k == "g0x") return v;
    return -99.0;
  }());
  for (int z = 0; z < 2; ++z) {
    torch::NoGradGuard no_grad;
    models::GaussianOptionPass pass(*policy, obs, torch::zeros({1}, torch::kInt64));
    const torch::Tensor force = pass.prior_option(torch::full({1}, int64_t(z), torch::kInt64)).mean.tanh().contiguous();
    auto env = family->make_env(0, envs::Phase::Train);
    env->load_state(start->save_state());
    env->step_continuous(force.data_ptr<float>(), rng);
    const auto state = env->readable_state();
    // render-options maps the force from (-1, 1) to the bounds in float: the last bits of the force may differ.
    EXPECT_NEAR(maps.layouts[0].paths[size_t(z)][1].first, state[0].second, 1e-8) << z;
    EXPECT_NEAR(maps.layouts[0].paths[size_t(z)][1].second, state[1].second, 1e-8) << z;
  }
  const std::string dir = (run / "maps").string();
  train::write_option_maps(maps, dir);
  EXPECT_TRUE(fs::exists(fs::path(dir) / "option-paths.csv"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "option-master.csv"));
  fs::remove_all(run);
}

}  // namespace
}  // namespace msol
