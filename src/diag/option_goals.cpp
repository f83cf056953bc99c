// The Moving Bandits option-goal diagnostic and its adapters for MLSH sub-policies and MSOL option priors.
#include "diag/option_goals.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <cstring>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "algos/mlsh.h"
#include "envs/moving_bandits.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "models/gaussian.h"
#include "models/hierarchical_policy.h"

namespace msol::train {

namespace {

// Each option alone on `episodes` envs of make_env for `steps` steps (step: one greedy step of the option on
// every env); the same episodes (goal draws) for every option, since the stream does not depend on it.
std::vector<OptionGoal> option_goals(const std::function<std::unique_ptr<envs::Env>()>& make_env, double radius_squared,
                                     int options, int episodes, int steps, uint64_t seed, uint64_t stream,
                                     const std::function<void(envs::VecEnv&, int)>& step) {
  std::vector<OptionGoal> out;
  for (int option = 0; option < options; ++option) {
    std::vector<std::unique_ptr<envs::Env>> list;
    for (int e = 0; e < episodes; ++e) list.push_back(make_env());
    envs::VecEnv env(std::move(list), episodes, seed, stream);
    env.reset();
    for (int t = 0; t < steps; ++t) step(env, option);
    int nearest0 = 0, within0 = 0, within1 = 0;
    for (int e = 0; e < episodes; ++e) {
      double x = 0, y = 0, g0x = 0, g0y = 0, g1x = 0, g1y = 0;
      for (const auto& [name, value] : env.env(e).readable_state()) {
        if (name == "x") x = value;
        if (name == "y") y = value;
        if (name == "g0x") g0x = value;
        if (name == "g0y") g0y = value;
        if (name == "g1x") g1x = value;
        if (name == "g1y") g1y = value;
      }
      const double d0 = (x - g0x) * (x - g0x) + (y - g0y) * (y - g0y);
      const double d1 = (x - g1x) * (x - g1x) + (y - g1y) * (y - g1y);
      nearest0 += d0 <= d1;
      within0 += d0 < radius_squared;
      within1 += d1 < radius_squared;
    }
    OptionGoal g;
    g.option = option;
    g.episodes = episodes;
    g.nearest_goal0 = double(nearest0) / episodes;
    g.nearest_goal1 = double(episodes - nearest0) / episodes;
    g.within_goal0 = double(within0) / episodes;
    g.within_goal1 = double(within1) / episodes;
    out.push_back(g);
  }
  return out;
}

}  // namespace

std::vector<OptionGoal> moving_bandits_option_goals(const OptionActor& act, int options, int episodes, int steps,
                                                    bool plus_action, uint64_t seed, uint64_t stream) {
  // A time limit past the horizon, so that the engine does not reset the episode we measure.
  const auto make_env = [&] {
    return std::make_unique<envs::MovingBanditsEnv>(envs::MovingBanditsConfig{0, plus_action, steps + 1});
  };
  std::vector<int64_t> actions(size_t(episodes), 0);
  return option_goals(make_env, envs::MovingBanditsEnv::kRadiusSquared, options, episodes, steps, seed, stream,
                      [&](envs::VecEnv& env, int option) {
                        act(env.obs(), episodes, env.spec().obs_dim, option, actions.data());
                        env.step(actions.data());
                      });
}

std::vector<OptionGoal> point_bandits_option_goals(const ContinuousOptionActor& act, int options, int episodes,
                                                   int steps, uint64_t seed, uint64_t stream) {
  envs::FamilySettings settings;
  settings.time_limit = steps + 1;  // past the horizon, as above
  const std::unique_ptr<envs::TaskFamily> family = envs::make_family("point-bandits", settings);
  const double radius = family->goal_radius();
  std::vector<float> actions(size_t(episodes) * size_t(family->spec().action_dim), 0.0f);
  std::vector<float> obs;
  return option_goals([&] { return family->make_env(0, envs::Phase::Train); }, radius * radius, options, episodes,
                      steps, seed, stream, [&](envs::VecEnv& env, int option) {
                        const int dim = env.spec().obs_dim;
                        obs.resize(size_t(episodes) * size_t(dim));
                        env.write_dense_obs(obs.data());
                        act(obs.data(), episodes, dim, option, actions.data());
                        env.step(actions.data());
                      });
}

nlohmann::json option_goals_json(const std::vector<OptionGoal>& goals) {
  nlohmann::json a = nlohmann::json::array();
  for (const OptionGoal& g : goals)
    a.push_back({{"option", g.option}, {"episodes", g.episodes}, {"nearest_goal0", g.nearest_goal0},
                 {"nearest_goal1", g.nearest_goal1}, {"within_goal0", g.within_goal0}, {"within_goal1", g.within_goal1}});
  return a;
}

namespace {
torch::Tensor obs_tensor(const float* obs, int64_t rows, int dim) {
  return torch::from_blob(const_cast<float*>(obs), {rows, dim}, torch::kFloat);
}
void write_actions(const torch::Tensor& a, int64_t* out) {
  const torch::Tensor c = a.contiguous();
  std::memcpy(out, c.data_ptr<int64_t>(), size_t(c.numel()) * sizeof(int64_t));
}
}  // namespace

OptionActor mlsh_subpolicy_actor(algos::MlshPolicyImpl& policy) {
  return [&policy](const float* obs, int64_t rows, int dim, int option, int64_t* actions) {
    torch::NoGradGuard g;
    const torch::Tensor z = torch::full({rows}, option, torch::kInt64);
    write_actions(policy.subpolicy_logp(obs_tensor(obs, rows, dim), z).argmax(-1), actions);
  };
}

ContinuousOptionActor mlsh_continuous_subpolicy_actor(algos::MlshPolicyImpl& policy, const models::ActionBounds& bounds) {
  return [&policy, &bounds](const float* obs, int64_t rows, int dim, int option, float* actions) {
    torch::NoGradGuard g;
    const torch::Tensor z = torch::full({rows}, option, torch::kInt64);
    const torch::Tensor x = policy.normalize(obs_tensor(obs, rows, dim));  // as the sub-policies were trained
    const torch::Tensor a = bounds.to_bounds(models::mode_squashed(policy.subpolicy_gaussian(x, z))).contiguous();
    std::memcpy(actions, a.data_ptr<float>(), size_t(a.numel()) * sizeof(float));
  };
}

OptionActor msol_prior_actor(models::HierarchicalPolicyImpl& policy) {
  return [&policy](const float* obs, int64_t rows, int dim, int option, int64_t* actions) {
    torch::NoGradGuard g;
    models::PolicyPass pass(policy, obs_tensor(obs, rows, dim));
    const torch::Tensor z = torch::full({rows}, option, torch::kInt64);
    write_actions(pass.prior_action_logp(z).argmax(-1), actions);
  };
}

OptionGoalVerdict option_goal_verdict(const std::vector<OptionGoal>& goals) {
  OptionGoalVerdict v;
  std::set<int> nearest;
  for (const OptionGoal& g : goals) {
    const double within = g.within_goal0 + g.within_goal1;
    if (within < 0.5) v.dead.push_back(g.option);
    nearest.insert(g.nearest_goal0 >= g.nearest_goal1 ? 0 : 1);
  }
  v.same_goal = goals.size() >= 2 && nearest.size() == 1;
  std::vector<std::string> what;
  for (int k : v.dead) {
    double within = 0.0;
    for (const OptionGoal& g : goals)
      if (g.option == k) within = g.within_goal0 + g.within_goal1;
    what.push_back(fmt::format("option {} reaches no goal (within the radius in {:.0f}% of its episodes)", k,
                               100.0 * within));
  }
  if (v.same_goal) what.push_back(fmt::format("every option ends nearest to goal {}", *nearest.begin()));
  if (what.empty()) {
    v.text = "each option reaches its own goal";
  } else {
    for (const auto& w : what) v.text += (v.text.empty() ? "" : "; ") + w;
  }
  return v;
}

nlohmann::json option_goal_verdict_json(const OptionGoalVerdict& v) {
  return {{"dead_options", v.dead}, {"same_goal", v.same_goal}, {"alarm", v.alarm()}, {"text", v.text}};
}

}  // namespace msol::train
