// Option-Critic as a method of the run loop: task-id slots, the A2C-style phase learner (n-step rollouts over
// all tasks' envs, one RMSprop step per rollout), its greedy actor for the evaluation driver, and the registry
// hooks.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "algos/option_critic.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "io/config.h"
#include "models/mlp.h"
#include "train/checkpoint.h"
#include "train/evaluate.h"
#include "train/registry.h"
#include "train/run_config.h"

namespace msol::train {

// The task id the network sees: training tasks take slots 0..T-1 in their order; a test task takes the slot of
// the training task of the same name (the same task, e.g. Taxi's transfer phase with the passenger outside),
// or a new slot after them if it was never trained on (env.split = "gen": the 4 held-out tasks get slots 8-11,
// whose first-layer columns were never updated: the network has never seen these ids).
struct TaskSlots {
  std::vector<std::string> names;        // by slot
  std::vector<int64_t> train, test;      // slot of each task of the phase
  int count() const { return int(names.size()); }
};
TaskSlots task_slots(const envs::TaskFamily& family);

struct OptionCriticLearnerSettings {
  algos::OptionCriticSettings oc;
  int n_steps = 5;
  double gamma = 0.95;
  double lr = 1e-3, rms_alpha = 0.99, rms_eps = 5e-5, max_grad_norm = 0.5;
  bool truncation_bootstrap = true;
};
OptionCriticLearnerSettings option_critic_settings(const io::Config& config, const RunConfig& rc, bool transfer);

class OptionCriticLearner {
 public:
  // slots: the task-id slot of each task of the engine's phase.
  OptionCriticLearner(models::OptionCriticNet net, const envs::TaskFamily& family, envs::Phase phase, int envs_per_task,
                      std::vector<int64_t> slots, const OptionCriticLearnerSettings& settings, uint64_t seed,
                      uint64_t stream, at::Generator& gen);

  // Sums of one update, float64 [kStatSlots + m]: critic, policy, termination and entropy losses, the number of
  // non-initial steps where the option ended and of non-initial steps, then the steps run by each option.
  // Kept as a tensor so that the caller reads them once per metrics row.
  enum Stat : int64_t { kCritic, kPolicy, kTermination, kEntropy, kTerminations, kDecisions, kStatSlots };
  // One rollout of n_steps per env and one gradient step.
  torch::Tensor update();
  envs::VecEnv& engine() { return env_; }
  // The last rollout, time-major: observations [S, N, D], each row's task slot [S*N], options [S, N], b [S, N]
  // (1 where an option was chosen) and done [S, N] (the episode ended with the step): for the option diagnostics.
  struct RolloutView {
    torch::Tensor obs, row_slots, z, b, done;
  };
  RolloutView last_rollout() const { return {obs_, row_slots_, z_, b_, done_}; }
  int64_t frames_per_update() const { return int64_t(env_.envs_per_task()) * settings_.n_steps; }
  // The optimiser, the engine, each env's current option and the last truncated observations: what a checkpoint
  // needs to continue the phase exactly (the RNG is the run's, saved by the method's learner).
  void save(CheckpointWriter& out);
  void load(const Checkpoint& in);

 private:
  void rollout();

  models::OptionCriticNet net_;
  OptionCriticLearnerSettings settings_;
  envs::VecEnv env_;
  at::Generator& gen_;
  std::unique_ptr<torch::optim::RMSprop> opt_;
  torch::Tensor slots_;       // int64 [N]
  torch::Tensor row_slots_;   // int64 [S*N]
  torch::Tensor obs_, final_obs_buf_;         // [S, N, D], [N, D]
  torch::Tensor z_prev_, z_, a_, b_, mask_, reward_, done_;  // [S, N]
  torch::Tensor z_cur_;       // int64 [N]
  torch::Tensor next_obs_;    // [N, D]
};

// Greedy evaluation: b = [beta > 0.5], the option argmax Q (no epsilon), action argmax pi.
EvalResult evaluate_option_critic(models::OptionCriticNetImpl& net, const envs::TaskFamily& family, envs::Phase phase,
                                  const std::vector<int64_t>& slots, int episodes_per_task, uint64_t seed,
                                  uint64_t stream);

void add_option_critic_keys(io::ConfigSchema& schema);
void check_option_critic(const io::Config& config, const RunConfig& rc);
std::unique_ptr<Method> make_option_critic_method(const MethodContext& ctx);

}  // namespace msol::train
