// Option diagnostics in real runs: the columns of MSOL, MLSH and Option-Critic in metrics.csv and summary.json,
// the collapse threshold key, and the collapse measure on identical priors and on priors that reach different
// Moving Bandits goals.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "test_support.h"
#include "update_rows.h"
#include "methods/msol_method.h"
#include "diag/option_goals.h"
#include "diag/option_stats.h"
#include "train/run_loop.h"
#include "train/run_phases.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

const std::vector<std::string> kSmallDiagnostics = {
    "model.hidden=32", "model.hidden2=16", "model.option_embed=8", "model.features=32", "train.frames_per_task=600",
    "transfer.frames_per_task=300", "log.interval_frames=60", "eval.interval_frames=300", "eval.episodes_per_task=2",
    "log.checkpoint_interval_frames=300", "threads=1"};

struct RunOutput {
  std::vector<std::map<std::string, std::string>> rows;
  nlohmann::json summary;
};

RunOutput run(const std::string& name, const std::string& config, std::vector<std::string> sets) {
  std::vector<std::string> all = kSmallDiagnostics;
  all.insert(all.end(), sets.begin(), sets.end());
  train::RunOptions o;
  o.out_dir = testing::fresh_dir(name).string();
  o.quiet = true;
  train::run(testing::config_from(config, all), o);
  RunOutput out{testing::update_rows(testing::read_csv(fs::path(o.out_dir) / "metrics.csv")), nullptr};
  std::ifstream f(fs::path(o.out_dir) / "summary.json");
  out.summary = nlohmann::json::parse(f);
  fs::remove_all(o.out_dir);
  return out;
}

double cell(const std::map<std::string, std::string>& row, const std::string& column) {
  const auto it = row.find(column);
  if (it == row.end()) throw std::runtime_error("no column " + column);
  return it->second == "nan" ? std::nan("") : std::stod(it->second);
}

TEST(OptionDiagnostics, MsolTaxiRowsHaveSharesSummingToOneRatesAndTheAlarmInTheSummary) {
  const RunOutput r = run("diag_msol", "taxi-msol.toml", {});
  ASSERT_FALSE(r.rows.empty());
  for (const auto& row : r.rows) {
    double shares = 0.0;
    for (int k = 0; k < 4; ++k) {
      shares += cell(row, fmt::format("option_share_{}", k));
      const double rate = cell(row, fmt::format("option_termination_rate_{}", k));
      if (!std::isnan(rate)) {
        EXPECT_TRUE(rate >= 0.0 && rate <= 1.0) << rate;
      }
      const double duration = cell(row, fmt::format("option_duration_{}", k));
      if (!std::isnan(duration)) {
        EXPECT_GE(duration, 1.0);
      }
      if (cell(row, fmt::format("option_share_{}", k)) > 0) {
        EXPECT_FALSE(std::isnan(cell(row, fmt::format("option_kl_{}", k))));
      }
    }
    EXPECT_NEAR(shares, 1.0, 1e-9);
    EXPECT_GE(cell(row, "option_master_entropy"), 0.0);
    EXPECT_LE(cell(row, "option_master_entropy"), std::log(4.0) + 1e-6);
    const double distance = cell(row, "option_distance_min");
    EXPECT_TRUE(distance >= 0.0 && distance <= 1.0);
    EXPECT_EQ(cell(row, "option_collapse"), distance < train::kDefaultCollapseThreshold ? 1.0 : 0.0);
    EXPECT_LT(cell(row, "option_closest_a"), cell(row, "option_closest_b"));
  }
  for (const char* phase : {"train", "transfer"}) {
    const nlohmann::json& c = r.summary.at("phases").at(phase).at("options").at("collapse");
    EXPECT_EQ(c.at("threshold").get<double>(), train::kDefaultCollapseThreshold);
    EXPECT_EQ(c.at("closest").at("options").size(), 2u);
    const bool below = c.at("closest_used").at("distance").get<double>() < train::kDefaultCollapseThreshold;
    EXPECT_EQ(c.at("fired").get<bool>(), below && c.at("armed").get<bool>());
    EXPECT_GT(c.at("rows_measured").get<int64_t>(), 0);
    EXPECT_EQ(r.summary.at("phases").at(phase).at("options").at("share").size(), 4u);
  }
}

// A checkpoint holds the whole alarm: a run resumed after its last metrics row reports the alarm as it was.
// Gaussian options (point-bandits) have the same columns and summary: the collapse measure is the Gaussian bound
// of their priors, and summary.json says which goal each prior reaches alone.
TEST(OptionDiagnostics, MsolWithContinuousActionsHasTheSameColumnsTheGaussianMeasureAndTheOptionGoals) {
  const RunOutput r =
      run("diag_msol_point", "point-bandits-msol.toml", {"env.bandit_tasks=3", "env.envs_per_task=2"});
  ASSERT_FALSE(r.rows.empty());
  for (const auto& row : r.rows) {
    const double shares = cell(row, "option_share_0") + cell(row, "option_share_1");
    EXPECT_NEAR(shares, 1.0, 1e-9);
    for (int k = 0; k < 2; ++k)
      if (cell(row, fmt::format("option_share_{}", k)) > 0) {
        EXPECT_FALSE(std::isnan(cell(row, fmt::format("option_kl_{}", k))));
        EXPECT_GE(cell(row, fmt::format("option_duration_{}", k)), 1.0);
      }
    EXPECT_GE(cell(row, "option_master_entropy"), 0.0);
    EXPECT_LE(cell(row, "option_master_entropy"), std::log(2.0) + 1e-6);
    const double distance = cell(row, "option_distance_min");
    EXPECT_TRUE(distance >= 0.0 && distance <= 1.0) << distance;
    EXPECT_EQ(cell(row, "option_collapse"), distance < train::kDefaultCollapseThreshold ? 1.0 : 0.0);
  }
  for (const char* phase : {"train", "transfer"})
    EXPECT_GT(r.summary.at("phases").at(phase).at("options").at("collapse").at("rows_measured").get<int64_t>(), 0);
  ASSERT_EQ(r.summary.at("option_goals").size(), 2u);
  EXPECT_EQ(r.summary.at("option_goals")[0].at("episodes").get<int>(), 100);
  EXPECT_TRUE(r.summary.contains("option_goal_verdict"));
  // Distral's one option has none of them.
  const RunOutput d = run("diag_distral_point", "point-bandits-distral.toml", {"env.bandit_tasks=3", "env.envs_per_task=2"});
  EXPECT_EQ(d.rows.front().count("option_share_0"), 0u);
  EXPECT_FALSE(d.summary.contains("option_goals"));
}

TEST(OptionDiagnostics, TheLoopStateCarriesTheWholeCollapseAlarmThroughACheckpoint) {
  const train::RunConfig rc = train::resolve_run_config(testing::config_from("taxi-msol.toml", {}));
  train::loop::LoopState s(rc);
  s.alarm.armed = true;
  s.alarm.on = true;
  s.alarm.rows_fired = 3;
  s.alarm.rows_measured = 7;
  s.alarm.last = {1, 3, 0.0125};
  const train::loop::LoopState back = train::loop::LoopState::from_json(nlohmann::json::parse(s.to_json().dump()), rc);
  EXPECT_TRUE(back.alarm.armed);
  EXPECT_TRUE(back.alarm.on);
  EXPECT_EQ(back.alarm.rows_fired, 3);
  EXPECT_EQ(back.alarm.rows_measured, 7);
  EXPECT_EQ(back.alarm.last.a, 1);
  EXPECT_EQ(back.alarm.last.b, 3);
  EXPECT_DOUBLE_EQ(back.alarm.last.distance, 0.0125);
  // A checkpoint written before these entries existed reads as an alarm that is off.
  nlohmann::json old = s.to_json();
  old.erase("collapse_on");
  old.erase("collapse_last");
  EXPECT_FALSE(train::loop::LoopState::from_json(old, rc).alarm.on);
}

TEST(OptionDiagnostics, TheThresholdKeyDecidesWhenTheAlarmFires) {
  // Armed from the first row (no warm-up): a threshold of 1 fires at every row, 0 never.
  const RunOutput always =
      run("diag_always", "taxi-msol.toml", {"phases=train", "log.collapse_threshold=1", "log.collapse_warmup=0"});
  const RunOutput never = run("diag_never", "taxi-msol.toml", {"phases=train", "log.collapse_threshold=0"});
  const nlohmann::json& a = always.summary.at("phases").at("train").at("options").at("collapse");
  const nlohmann::json& n = never.summary.at("phases").at("train").at("options").at("collapse");
  EXPECT_TRUE(a.at("fired").get<bool>());
  EXPECT_EQ(a.at("rows_fired"), a.at("rows_measured"));
  EXPECT_FALSE(n.at("fired").get<bool>());
  EXPECT_EQ(n.at("rows_fired").get<int64_t>(), 0);
  for (const auto& row : always.rows) EXPECT_EQ(cell(row, "option_collapse"), 1.0);
}

TEST(OptionDiagnostics, TheAlarmWaitsForTheWarmUpShareOfThePhase) {
  // Options never farther apart than 1: the alarm arms only at half the phase, so it fires on the later rows.
  const RunOutput r =
      run("diag_warmup", "taxi-msol.toml", {"phases=train", "log.collapse_threshold=1", "log.collapse_warmup=0.5"});
  const nlohmann::json& c = r.summary.at("phases").at("train").at("options").at("collapse");
  EXPECT_TRUE(c.at("armed").get<bool>());
  EXPECT_TRUE(c.at("fired").get<bool>());
  const int64_t fired = c.at("rows_fired").get<int64_t>(), measured = c.at("rows_measured").get<int64_t>();
  EXPECT_GT(fired, 0);
  EXPECT_LT(fired, measured);
  EXPECT_NEAR(double(fired) / double(measured), 0.5, 0.2);
}

TEST(OptionDiagnostics, MlshSubPoliciesRunForExactlyTheFixedDurationOfTen) {
  const RunOutput r = run("diag_mlsh", "moving-bandits-mlsh.toml",
                          {"env.bandit_tasks=3", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1",
                           "mlsh.epochs=2", "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=3",
                           "mlsh.goal_episodes=4", "train.frames_per_task=600", "transfer.frames_per_task=120"});
  int measured = 0;
  for (const auto& row : r.rows) {
    EXPECT_NEAR(cell(row, "option_share_0") + cell(row, "option_share_1"), 1.0, 1e-9);
    for (int k = 0; k < 2; ++k) {
      // Moving Bandits' 50-step episodes hold five whole activations: none is cut short.
      const double duration = cell(row, fmt::format("option_duration_{}", k));
      if (std::isnan(duration)) continue;
      EXPECT_EQ(duration, 10.0);
      ++measured;
    }
    EXPECT_GT(cell(row, "option_master_entropy"), 0.0);
  }
  EXPECT_GT(measured, 0);
  EXPECT_FALSE(r.summary.at("phases").at("train").at("options").at("collapse").at("closest").is_null());
}

TEST(OptionDiagnostics, OptionCriticHasSharesRatesAndTheCollapseMeasureButNoKlOrMasterEntropy) {
  const RunOutput r = run("diag_oc", "taxi-option-critic.toml", {"phases=train"});
  ASSERT_FALSE(r.rows.empty());
  EXPECT_EQ(r.rows.front().count("option_kl_0"), 0u);
  EXPECT_EQ(r.rows.front().count("option_master_entropy"), 0u);
  for (const auto& row : r.rows) {
    double shares = 0.0;
    for (int k = 0; k < 4; ++k) shares += cell(row, fmt::format("option_share_{}", k));
    EXPECT_NEAR(shares, 1.0, 1e-9);
    EXPECT_NEAR(cell(row, "option_share_0"), cell(row, "usage_0"), 1e-12);  // the same count, two names
    EXPECT_FALSE(std::isnan(cell(row, "option_distance_min")));
  }
}

TEST(OptionDiagnostics, DistralHasNoOptionColumns) {
  const RunOutput r = run("diag_distral", "taxi-distral-action.toml", {"phases=train"});
  EXPECT_EQ(r.rows.front().count("option_share_0"), 0u);
  EXPECT_TRUE(r.summary.at("phases").at("train").at("options").is_null());
}

// Moving Bandits MSOL policy (configs/moving-bandits-msol.toml's layers, 10 tasks).
models::PolicyConfig bandit_policy_config() {
  models::PolicyConfig c;
  c.obs_dim = 6;
  c.obs_active = 0;
  c.num_actions = 5;
  c.num_options = 2;
  c.num_tasks = 10;
  c.hidden = 64;
  c.hidden2 = 0;
  c.option_embed = 64;
  c.features = 64;
  return c;
}

// The action that moves the agent towards goal `goal` along its longer axis (0 inside the reward radius).
torch::Tensor towards_goal(const torch::Tensor& obs, int goal) {
  const torch::Tensor dx = obs.select(1, 2 + 2 * goal) - obs.select(1, 0);
  const torch::Tensor dy = obs.select(1, 3 + 2 * goal) - obs.select(1, 1);
  const torch::Tensor along_x = torch::where(dx > 0, torch::full_like(dx, 1), torch::full_like(dx, 2));
  const torch::Tensor along_y = torch::where(dy > 0, torch::full_like(dy, 3), torch::full_like(dy, 4));
  const torch::Tensor move = torch::where(dx.abs() >= dy.abs(), along_x, along_y);
  const double radius = 40.0 / 400.0;
  return torch::where(dx * dx + dy * dy < radius * radius, torch::zeros_like(move), move).to(torch::kInt64);
}

// Priors taught by imitation that option k walks to goal k: what MSOL learns on Moving Bandits (README: option 0
// ends nearest goal 0 in 100% of episodes, option 1 goal 1 in 99%), in a second instead of 0.6M frames per task.
models::HierarchicalPolicy priors_for_different_goals() {
  torch::manual_seed(5);
  models::HierarchicalPolicy policy(bandit_policy_config());
  torch::optim::Adam opt(policy->parameters(), torch::optim::AdamOptions(3e-3));
  for (int step = 0; step < 600; ++step) {
    torch::Tensor obs = torch::rand({500, 6});
    obs.slice(1, 0, 2).mul_(0.5).add_(0.25);  // the agent stays near the middle of the arena
    models::PolicyPass pass(*policy, obs);
    torch::Tensor loss = torch::zeros({});
    std::vector<torch::Tensor> options;
    for (int k = 0; k < 2; ++k) {
      options.push_back(torch::full({500}, k, torch::kInt64));
      loss = loss + torch::nll_loss(pass.prior_action_logp(options.back()), towards_goal(obs, k));
    }
    opt.zero_grad();
    loss.backward();
    opt.step();
  }
  return policy;
}

// The states each option's prior visits on Moving Bandits (option i % 2 in env i), 50 steps of 30 envs.
torch::Tensor visited_states(models::HierarchicalPolicyImpl& policy) {
  const auto family = envs::make_family("moving-bandits");
  envs::VecEnv env(*family, envs::Phase::Train, 3, 1, 0);
  env.reset();
  const int n = env.num_envs();
  const train::OptionActor actor = train::msol_prior_actor(policy);
  std::vector<torch::Tensor> states;
  std::vector<int64_t> actions(static_cast<size_t>(n));
  for (int t = 0; t < 50; ++t) {
    torch::Tensor obs = torch::zeros({n, 6});
    env.write_dense_obs(obs.data_ptr<float>());
    states.push_back(obs);
    for (int i = 0; i < n; ++i) actor(obs[i].data_ptr<float>(), 1, 6, i % 2, &actions[size_t(i)]);
    env.step(actions.data());
  }
  return torch::cat(states);
}

TEST(CollapseAlarm, DoesNotFireOnPriorsThatReachDifferentMovingBanditsGoals) {
  models::HierarchicalPolicy policy = priors_for_different_goals();
  const std::vector<train::OptionGoal> goals =
      train::moving_bandits_option_goals(train::msol_prior_actor(*policy), 2, 50, 50, false, 1, 200);
  ASSERT_GT(goals[0].nearest_goal0, 0.9) << "the taught option 0 does not reach goal 0";
  ASSERT_GT(goals[1].nearest_goal1, 0.9) << "the taught option 1 does not reach goal 1";
  const train::OptionDistances d = train::prior_option_distances(*policy, visited_states(*policy));
  EXPECT_GT(d.closest.distance, 0.3);
  EXPECT_FALSE(train::collapsed(d.closest, train::kDefaultCollapseThreshold));
}

TEST(CollapseAlarm, FiresOnTwoIdenticalPriors) {
  models::HierarchicalPolicy policy = priors_for_different_goals();
  {
    // The option vector c_z = W_o (E onehot(z) + b): equal columns of E make option 1's prior option 0's.
    torch::NoGradGuard no_grad;
    torch::Tensor embed = policy->encoder(0)->named_parameters()["option_embed.weight"];
    embed.select(1, 1).copy_(embed.select(1, 0));
  }
  const train::OptionDistances d = train::prior_option_distances(*policy, visited_states(*policy));
  EXPECT_EQ(d.closest.a, 0);
  EXPECT_EQ(d.closest.b, 1);
  EXPECT_NEAR(d.closest.distance, 0.0, 1e-6);
  EXPECT_TRUE(train::collapsed(d.closest, train::kDefaultCollapseThreshold));
  // Where the options end says the same: both at goal 0.
  const train::OptionGoalVerdict v = train::option_goal_verdict(
      train::moving_bandits_option_goals(train::msol_prior_actor(*policy), 2, 50, 50, false, 1, 200));
  EXPECT_TRUE(v.same_goal);
  EXPECT_TRUE(v.alarm());
}

TEST(DeadFeatures, ALastHiddenLayerPushedBelowZeroIsDeadAndAFreshOneIsNot) {
  models::HierarchicalPolicy policy = priors_for_different_goals();
  const torch::Tensor states = visited_states(*policy);
  EXPECT_LT(train::dead_feature_share(*policy, states), 0.5);
  {
    // A bias of -100 on the last hidden layer: relu(...) is zero at every state and option.
    torch::NoGradGuard no_grad;
    for (auto& p : policy->encoder(0)->named_parameters())
      if (p.key() == "last_bias") p.value().fill_(-100.0f);
  }
  EXPECT_DOUBLE_EQ(train::dead_feature_share(*policy, states), 1.0);
}

// point-bandits: scripted options that steer the point mass (proportional-derivative, as the family's reference)
// to goal target(k); the observation is position, velocity, goal 0, goal 1.
train::ContinuousOptionActor steer_to(std::vector<int> target) {
  return [target](const float* obs, int64_t rows, int dim, int option, float* actions) {
    for (int64_t r = 0; r < rows; ++r) {
      const float* o = obs + r * dim;
      const int g = target[size_t(option)];
      for (int axis = 0; axis < 2; ++axis)
        actions[r * 2 + axis] =
            std::clamp(6.0f * (o[4 + 2 * g + axis] - o[axis]) - 2.0f * o[2 + axis], -1.0f, 1.0f);
    }
  };
}

TEST(OptionGoals, PointBanditsOptionsSteeredToTheirOwnGoalsEndThereAndToOneGoalCollapse) {
  const std::vector<train::OptionGoal> own = train::point_bandits_option_goals(steer_to({0, 1}), 2, 40, 50, 1, 200);
  ASSERT_EQ(own.size(), 2u);
  EXPECT_EQ(own[0].episodes, 40);
  EXPECT_GT(own[0].nearest_goal0, 0.9);
  EXPECT_GT(own[0].within_goal0, 0.9);
  EXPECT_GT(own[1].nearest_goal1, 0.9);
  EXPECT_GT(own[1].within_goal1, 0.9);
  EXPECT_FALSE(train::option_goal_verdict(own).alarm());
  const train::OptionGoalVerdict one = train::option_goal_verdict(
      train::point_bandits_option_goals(steer_to({1, 1}), 2, 40, 50, 1, 200));
  EXPECT_TRUE(one.same_goal);
  EXPECT_EQ(one.text, "every option ends nearest to goal 1");
  // Standing still reaches no goal.
  const auto still = [](const float*, int64_t rows, int, int, float* actions) { std::fill_n(actions, rows * 2, 0.0f); };
  EXPECT_EQ(train::option_goal_verdict(train::point_bandits_option_goals(still, 2, 40, 50, 1, 200)).dead,
            (std::vector<int>{0, 1}));
}

train::OptionGoal goal(int option, double nearest0, double within0, double within1) {
  return {option, 100, nearest0, 1.0 - nearest0, within0, within1};
}

TEST(OptionGoalVerdict, SilentWhenEachOptionReachesItsOwnGoal) {
  const train::OptionGoalVerdict v = train::option_goal_verdict({goal(0, 0.99, 1.0, 0.05), goal(1, 0.02, 0.05, 1.0)});
  EXPECT_FALSE(v.alarm());
  EXPECT_TRUE(v.dead.empty());
  EXPECT_EQ(v.text, "each option reaches its own goal");
}

TEST(OptionGoalVerdict, NamesAnOptionThatReachesNoGoal) {
  // Option 1 wanders: inside a radius in 3% of its episodes (the failure the collapse measure cannot see).
  const train::OptionGoalVerdict v = train::option_goal_verdict({goal(0, 0.99, 1.0, 0.05), goal(1, 0.4, 0.02, 0.01)});
  EXPECT_TRUE(v.alarm());
  EXPECT_EQ(v.dead, std::vector<int>{1});
  EXPECT_FALSE(v.same_goal);
  EXPECT_EQ(v.text, "option 1 reaches no goal (within the radius in 3% of its episodes)");
}

TEST(OptionGoalVerdict, NamesOptionsThatAllEndAtOneGoal) {
  const train::OptionGoalVerdict v = train::option_goal_verdict({goal(0, 0.99, 1.0, 0.05), goal(1, 0.9, 0.8, 0.1)});
  EXPECT_TRUE(v.same_goal);
  EXPECT_TRUE(v.dead.empty());
  EXPECT_EQ(v.text, "every option ends nearest to goal 0");
}

}  // namespace
}  // namespace msol
