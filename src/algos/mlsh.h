// Meta Learning of Shared Hierarchies (Frans et al. 2018; docs/FIDELITY.md, "The construction we follow"): a master per task picks one
// of m sub-policies every N steps (fixed duration; with probability epsilon a uniformly random one), the
// sub-policies are shared exactly by all tasks, and both are trained with PPO on T-step rollouts. A task
// iteration re-initialises the masters, then runs W warm-up rollouts that update the masters only and U joint
// rollouts that update masters and sub-policies. At transfer the sub-policies are frozen (hard options) and
// fresh masters learn the new tasks.
//
// The master is trained on its own semi-MDP: one transition per decision, its reward the sum of the N
// environment rewards, discounted by gamma per decision. Each sub-policy treats the master as part of the
// environment: a step's advantage is GAE over environment steps with the value V_{z_t}(s_t) of the sub-policy
// active at that step (ours: MLSH's paper leaves the sub-policies' critics unspecified).
//
// With continuous actions (a MuJoCo family) each sub-policy is a tanh-squashed diagonal Gaussian
// (models/gaussian.h): its network gives the mean, a learned log-std vector per sub-policy (zeros at the start, as
// the reference's MlpPolicy) the spread; rollouts keep the pre-tanh draw, and PPO uses the squashed log-density
// and the Gaussian's entropy.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "algos/ppo.h"
#include "models/gaussian.h"
#include "models/mlp.h"
#include "models/obs_norm.h"

namespace msol::algos {

struct MlshNetConfig {
  int obs_dim = 0;
  int num_actions = 0;  // discrete actions; 0 with continuous ones
  int num_subpolicies = 2;
  int num_tasks = 1;
  int hidden = 32, layers = 2;  // 2x32 tanh for every network
  int action_dim = 0;           // continuous: floats per action; 0 with discrete ones
  bool obs_norm = false;        // continuous: running observation statistics (buffers obs_mean, obs_var, obs_count)
  double clip_obs = 10.0;       // standardised observations clipped to +-this
  bool continuous() const { return action_dim > 0; }
};

// Masters (one policy and one value network per task) and sub-policies (one policy and one value network
// each, shared by all tasks). Observations are dense, rows task-major (rows of task k are k*R .. k*R+R-1).
class MlshPolicyImpl : public torch::nn::Module {
 public:
  MlshPolicyImpl(const MlshNetConfig& config, at::Generator& gen);
  const MlshNetConfig& config() const { return config_; }

  // A fresh master and master value network for every task (the start of a task iteration).
  void reset_masters(at::Generator& gen);
  // The same for task `task` alone (its own iteration starts: the staggered schedule).
  void reset_master(int task, at::Generator& gen);
  // Transfer: masters for num_tasks new tasks; the sub-policies are kept.
  void replace_masters(int num_tasks, at::Generator& gen);

  torch::Tensor master_logp(const torch::Tensor& obs);                            // [N, m]
  torch::Tensor master_value(const torch::Tensor& obs);                           // [N]
  torch::Tensor subpolicy_logp(const torch::Tensor& obs, const torch::Tensor& z);  // [N, A]; discrete actions
  models::SquashedGaussian subpolicy_gaussian(const torch::Tensor& obs, const torch::Tensor& z);  // [N, A]; continuous
  torch::Tensor subpolicy_value(const torch::Tensor& obs, const torch::Tensor& z); // [N]

  // Rows grouped by sub-policy, x [m, C, D], with their actions (int64 [m, C], or the pre-tanh draws [m, C, A]
  // with continuous actions): each row's log-probability and entropy under its own sub-policy, [m, C] each.
  struct ActionTerms {
    torch::Tensor logp, entropy;
  };
  ActionTerms subpolicy_terms(const torch::Tensor& x, const torch::Tensor& action);

  std::vector<torch::Tensor> master_parameters();
  std::vector<torch::Tensor> subpolicy_parameters();

  // With obs_norm every network sees observations standardised by running statistics, learnt while the
  // sub-policies learn and frozen at transfer (as the Gaussian options'); the rollout stores them standardised
  // at collection time (SB3's VecNormalize). Without obs_norm normalize() returns its input.
  bool obs_norm() const { return obs_norm_.enabled(); }
  torch::Tensor normalize(const torch::Tensor& raw) const { return obs_norm_.normalize(raw); }
  void observe(const torch::Tensor& raw) { obs_norm_.observe(raw); }

  models::GroupedMlp master_{nullptr}, master_value_{nullptr};       // groups = tasks
  models::GroupedMlp subpolicy_{nullptr}, subpolicy_value_{nullptr}; // groups = sub-policies
  torch::Tensor subpolicy_log_std_;  // [m, A]: continuous actions only (undefined otherwise)

 private:
  void build_masters(int num_tasks, at::Generator& gen);
  MlshNetConfig config_;
  models::ObsNormalizer obs_norm_;
};
TORCH_MODULE(MlshPolicy);

// Which rollouts update what. Training, lockstep (every task alike): rollout r is at position r mod (W + U) of
// its task iteration; position 0 re-initialises the masters, every rollout updates the masters, positions >= W
// also the sub-policies. Staggered (openai/mlsh master.py, the default): every task starts its first iteration
// at rollout 0, but task k's first iteration is offset(k) = k (W + U) / tasks rollouts longer (warm-up), so
// that the tasks' joint rollouts are spread over the period and the sub-policies step at nearly every rollout,
// on the data of the tasks then in their joint phase. Transfer: the masters learn on every rollout, nothing is
// re-initialised, the sub-policies never change.
struct MlshSchedule {
  int warmup = 9, joint = 1;
  bool staggered = true;
  struct Step {
    bool reset_masters = false, update_masters = true, update_subpolicies = false;
  };
  Step at(int64_t rollout, bool transfer) const;  // lockstep
  // Task `task` of `tasks` at rollout `rollout` (staggered; with staggered = false, at()).
  Step at_task(int64_t rollout, int task, int tasks, bool transfer) const;
  int64_t offset(int task, int tasks) const;  // the extra warm-up rollouts of task's first iteration
};

// The master's choice per row: argmax (greedy) or a sample of master_logp; then, unless greedy, with
// probability epsilon a uniformly random sub-policy instead.
torch::Tensor choose_subpolicies(const torch::Tensor& master_logp, double epsilon, bool greedy, at::Generator& gen);

// One rollout of S steps of N envs, time-major [S, N, ...]; float flags are 0/1.
struct MlshRollout {
  torch::Tensor obs;        // float [S, N, D]: the observation acted on
  torch::Tensor final_obs;  // float [S, N, D]: the last observation of an episode truncated at this step
  torch::Tensor z;          // int64 [S, N]: active sub-policy
  torch::Tensor a;          // int64 [S, N]: the action; continuous: float [S, N, A], the pre-tanh draw
  torch::Tensor decision;   // float [S, N]: 1 where the master chose z at this step
  torch::Tensor reward, terminated, truncated;  // float [S, N]
  torch::Tensor next_obs;   // float [N, D]: observation after the last step
  void allocate(int64_t steps, int64_t envs, int64_t obs_dim, int64_t action_dim = 0);  // action_dim > 0: continuous
};

// The master's semi-MDP transitions of a rollout, [K, N] (K the most decisions of any env), padded with
// reward = value = next_value = 0, done = 1 and row = -1. Macro step k of env i starts at its k-th decision
// (row t*N + i); its reward is the sum of the rewards until the next decision, done if the episode ended
// there, next_value the master's value at the next decision or bootstrap[i] after the rollout. Steps before
// an env's first decision belong to a macro step of the previous rollout and are not used.
struct MacroSteps {
  torch::Tensor reward, value, next_value, done;  // float [K, N]
  torch::Tensor row;                              // int64 [K, N]
};
// decision, reward, done: [S, N]; value: [S, N] (read at decision rows); bootstrap: [N].
MacroSteps macro_steps(const torch::Tensor& decision, const torch::Tensor& reward, const torch::Tensor& done,
                       const torch::Tensor& value, const torch::Tensor& bootstrap);

struct MlshReturnSettings {
  double gamma = 0.99, lambda = 0.98;
  bool truncation_bootstrap = true;
};

// PPO inputs of one rollout for both levels, grouped by network (tasks for the masters, sub-policies).
struct MlshTargets {
  GroupedRows master_rows;  // decision rows by task
  torch::Tensor master_obs, master_choice, master_old_logp, master_advantages, master_returns;  // [T, C, ...]
  GroupedRows sub_rows;     // every row, by active sub-policy
  torch::Tensor sub_obs, sub_action, sub_old_logp, sub_advantages, sub_returns;  // [m, C, ...]; sub_action as a
  // Per-step values for logs and tests, [S, N].
  torch::Tensor sub_step_advantages, sub_step_returns;
};
// With `subpolicy_tasks` (one flag per task), only the rows of the flagged tasks become sub-policy targets (the
// tasks in their joint phase); advantages are computed over every row either way.
MlshTargets mlsh_targets(MlshPolicyImpl& policy, const MlshRollout& rollout, const MlshReturnSettings& settings,
                         const std::vector<char>* subpolicy_tasks = nullptr);

// PPO on the masters (per-task minibatches) or on the sub-policies with the targets of one rollout.
PpoStats update_masters(MlshPolicyImpl& policy, const MlshTargets& targets, const PpoSettings& settings,
                        torch::optim::Optimizer& optimizer, at::Generator& gen);
PpoStats update_subpolicies(MlshPolicyImpl& policy, const MlshTargets& targets, const PpoSettings& settings,
                            torch::optim::Optimizer& optimizer, at::Generator& gen);

}  // namespace msol::algos
