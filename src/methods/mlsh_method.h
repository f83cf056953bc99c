// MLSH as a method of the run loop: settings from the mlsh.* keys, the phase learner (rollouts with
// fixed-duration sub-policy choices, the warm-up / joint schedule, PPO for both levels), its greedy actor for
// the evaluation driver, and the registry hooks. On a MuJoCo family the sub-policies are squashed Gaussians
// (algos/mlsh.h) and actions are mapped onto the family's bounds.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "algos/mlsh.h"
#include "algos/ppo.h"
#include "envs/task_family.h"
#include "models/gaussian.h"
#include "envs/vec_env.h"
#include "io/config.h"
#include "train/checkpoint.h"
#include "train/evaluate.h"
#include "train/registry.h"

namespace msol::train {

// The defaults are the mlsh.* keys' (bound once in mlsh_method.cpp): the reference implementation's settings.
struct MlshSettings {
  int subpolicies = 2;      // model.options
  int duration = 10;        // N: steps between the master's choices
  double epsilon = 0.1;     // probability of a uniformly random sub-policy instead of the master's choice
  int rollout_steps = 2000; // T: steps per env per rollout
  int hidden = 32, layers = 2;
  algos::MlshSchedule schedule;  // W = 9 warm-up, U = 1 joint rollouts, staggered over the tasks
  // Both levels share clip, epochs, value and entropy coefficients; masters step per 64 decisions per task,
  // sub-policies in 15 minibatches per epoch; no gradient clipping.
  algos::PpoSettings master_ppo{0.2, 10, 1, 64, 1.0, 0.0, true, 0.0};
  algos::PpoSettings subpolicy_ppo{0.2, 10, 15, 0, 1.0, 0.0, true, 0.0};
  double master_lr = 1e-2, subpolicy_lr = 3e-5;  // openai/mlsh: master.py passes optim_stepsize=3e-5
  algos::MlshReturnSettings returns;  // gamma 0.99, GAE lambda 0.98
  int diagnostic_episodes = 100;
};
MlshSettings mlsh_settings(const io::Config& config);

// One phase of MLSH on one engine (training: the training tasks with the schedule; transfer: the test tasks,
// sub-policies frozen). The policy's masters must already match the engine's tasks.
class MlshLearner {
 public:
  MlshLearner(algos::MlshPolicy policy, const envs::TaskFamily& family, envs::Phase phase, int envs_per_task,
              const MlshSettings& settings, bool transfer, uint64_t seed, uint64_t stream, at::Generator& gen);

  struct Report {
    algos::MlshSchedule::Step step;  // staggered: whether any master was re-initialised, any task was joint
    int masters_reset = 0, tasks = 1;  // masters re-initialised at this rollout, of how many
    algos::PpoStats master, subpolicy;
    std::vector<double> usage;  // fraction of this rollout's decisions that chose each sub-policy
  };
  // Rollout number `rollout` of the phase: re-initialise the masters the schedule says, collect T steps per env,
  // update what the schedule says.
  Report iterate(int64_t rollout);
  // Collects one rollout with the current networks (no update).
  void collect();

  const algos::MlshRollout& rollout() const { return rollout_; }
  // float [S*N]: the entropy of the master's distribution at the rollout's decision rows (0 elsewhere).
  const torch::Tensor& master_entropy() const { return master_entropy_; }
  envs::VecEnv& engine() { return env_; }
  int64_t frames_per_rollout() const { return int64_t(env_.envs_per_task()) * settings_.rollout_steps; }
  // Both optimisers (lockstep: the masters' one since their last re-initialisation), the engine and each env's active
  // sub-policy and steps to its next choice: what a checkpoint needs to continue the phase exactly (the RNG is
  // the run's, saved by the method's learner).
  void save(CheckpointWriter& out);
  void load(const Checkpoint& in);

 private:
  void new_master_optimizer();
  void standardise(const torch::Tensor& obs_t);  // in place, [N, D]
  Report iterate_staggered(int64_t rollout);
  std::vector<double> usage() const;  // each sub-policy's share of the last rollout's decisions

  algos::MlshPolicy policy_;
  MlshSettings settings_;
  bool transfer_;
  envs::VecEnv env_;
  at::Generator& gen_;
  algos::MlshRollout rollout_;
  torch::Tensor z_cur_;       // int64 [N]: the active sub-policy
  torch::Tensor steps_left_;  // int64 [N]: steps until the master chooses again
  torch::Tensor master_entropy_;
  std::unique_ptr<torch::optim::Adam> master_opt_, subpolicy_opt_;
  std::optional<models::ActionBounds> bounds_;  // continuous actions: the family's bounds
};

// Greedy evaluation: the master (no epsilon) every `duration` steps, greedy actions. termination_rate is the
// fraction of non-initial steps where the master chose.
EvalResult evaluate_mlsh(algos::MlshPolicyImpl& policy, const envs::TaskFamily& family, envs::Phase phase,
                         int episodes_per_task, int duration, uint64_t seed, uint64_t stream);

void add_mlsh_keys(io::ConfigSchema& schema);
void check_mlsh(const io::Config& config, const RunConfig& rc);
std::unique_ptr<Method> make_mlsh_method(const MethodContext& ctx);

}  // namespace msol::train
