// Which goal each option reaches on Moving Bandits and on point-bandits: every option runs alone (greedy actions,
// no master, no termination) for a number of steps on fresh episodes, and we record which of the two goals the
// agent ends nearest to and whether it ends within the reward radius. Collapsed options (paper section 4.5) show
// up as all options ending at the same goal.
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace msol::algos {
class MlshPolicyImpl;
}
namespace msol::models {
class HierarchicalPolicyImpl;
class ActionBounds;
}

namespace msol::train {

struct OptionGoal {
  int option = 0;
  int episodes = 0;
  double nearest_goal0 = 0.0, nearest_goal1 = 0.0;  // fraction of episodes ending nearer to goal 0 / goal 1
  double within_goal0 = 0.0, within_goal1 = 0.0;    // fraction ending inside the reward radius of goal 0 / 1
};

// Greedy actions of option `option` for `rows` dense observations of obs_dim floats each.
using OptionActor = std::function<void(const float* obs, int64_t rows, int obs_dim, int option, int64_t* actions)>;

// The same with continuous actions: action_dim floats per row, within the family's bounds.
using ContinuousOptionActor =
    std::function<void(const float* obs, int64_t rows, int obs_dim, int option, float* actions)>;

// Runs `episodes` fresh episodes per option, `steps` steps each, seeded from (seed, stream).
std::vector<OptionGoal> moving_bandits_option_goals(const OptionActor& act, int options, int episodes, int steps,
                                                    bool plus_action, uint64_t seed, uint64_t stream);
// The same on point-bandits (the MuJoCo point mass; its goal radius).
std::vector<OptionGoal> point_bandits_option_goals(const ContinuousOptionActor& act, int options, int episodes,
                                                   int steps, uint64_t seed, uint64_t stream);
nlohmann::json option_goals_json(const std::vector<OptionGoal>& goals);

// Moving Bandits' outcome measure : an option is dead when it
// ends within the reward radius of neither goal in more than half of its episodes; the options collapsed when
// they all end nearest to the same goal.
struct OptionGoalVerdict {
  std::vector<int> dead;    // options that reach no goal
  bool same_goal = false;   // every option ends nearest to one goal
  bool alarm() const { return same_goal || !dead.empty(); }
  std::string text;         // one line: what is wrong, or "each option reaches its own goal"
};
OptionGoalVerdict option_goal_verdict(const std::vector<OptionGoal>& goals);
nlohmann::json option_goal_verdict_json(const OptionGoalVerdict& verdict);

// MLSH: sub-policy k alone. MSOL: the option prior p^L(a|s, z=k) alone.
OptionActor mlsh_subpolicy_actor(algos::MlshPolicyImpl& policy);
// MLSH with continuous actions: sub-policy k's tanh(mean), mapped onto the bounds.
ContinuousOptionActor mlsh_continuous_subpolicy_actor(algos::MlshPolicyImpl& policy, const models::ActionBounds& bounds);
OptionActor msol_prior_actor(models::HierarchicalPolicyImpl& policy);

}  // namespace msol::train
