// A method written as a policy: it says how to act and, if it learns, how to update from the last rollout; the
// base here keeps the rest of the run loop's contract for it (the engine, the run's RNG, n-step rollouts, the
// metrics window, checkpoints, the evaluation with its own generator, --from and --resume). The recipe is in
// docs/ARCHITECTURE.md; methods/random_method.cpp is the smallest method written on it.
#pragma once

#include <torch/torch.h>

#include <algorithm>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "diag/option_stats.h"
#include "train/checkpoint.h"
#include "train/registry.h"
#include "train/run_loop.h"  // Method, complete: the factories return it

namespace msol::algos {
class RewardScaler;
}

namespace msol::train {

// The last rollout of a phase, time-major: S = optim.n_steps steps of the N envs of the phase's tasks
// (contiguous by task, env.envs_per_task each).
struct Rollout {
  torch::Tensor obs;         // float [S, N, D]: the dense observation acted on
  torch::Tensor actions;     // int64 [S, N]; a continuous family's: float [S, N, A], A = action_dim
  torch::Tensor rewards;     // float [S, N]
  torch::Tensor done;        // float [S, N]: 1 where the episode ended with the step (terminated or truncated)
  torch::Tensor terminated;  // float [S, N]: 1 where it ended by the task itself, not by the time limit
  torch::Tensor final_obs;   // float [S, N, D]: the episode's last observation where done (else zeros)
  torch::Tensor next_obs;    // float [N, D]: the observation after the last step (the first of a new episode)
  torch::Tensor tasks;       // int64 [N]: each env's task, 0 .. tasks-1 of the phase
};

// The sizes a policy is made for.
struct PolicyShape {
  int obs_dim = 0, num_actions = 0;  // num_actions 0: continuous actions
  int train_tasks = 0, test_tasks = 0;
  int action_dim = 0;                           // floats per action of a continuous family, else 0
  std::vector<float> action_low, action_high;  // their bounds (action_dim each)
};

// What a policy acts on: the observations of N envs, their tasks and their episode starts.
struct ActInput {
  const torch::Tensor& obs;    // float [N, D], dense
  const torch::Tensor& tasks;  // int64 [N], 0 .. tasks-1 of the phase
  const torch::Tensor& start;  // float [N]: 1 where obs is the first observation of an episode
  bool evaluation = false;
};

// What a method on this base writes.
class RolloutPolicy {
 public:
  virtual ~RolloutPolicy() = default;
  // Its networks, saved in every checkpoint and loaded by --resume and --from; may hold no parameters.
  virtual torch::nn::Module& model() = 0;
  // One action per env, int64 [N] (a continuous family: float [N, A] within the bounds, which the environment
  // checks), for the phase's envs as `in` describes them. `in.evaluation` is true in the greedy evaluation (its
  // own engine and envs); `gen` is then the evaluation's own generator, else the run's (draw only from `gen`, so
  // that a run repeats from its seed and resumes bitwise).
  virtual torch::Tensor act(const ActInput& in, at::Generator& gen) = 0;
  // After an evaluation's act, policies with options may say per env whether it took a decision (1 where the
  // previous option could end) and whether the option ended: the evaluation's termination rate. Default: none.
  virtual void evaluation_flags(float* decision, float* ended, int n) const {
    std::fill_n(decision, n, 0.0f);
    std::fill_n(ended, n, 0.0f);
  }
  // Learning, optional: the metrics.csv columns update() returns, and one update from the last rollout.
  virtual std::vector<std::string> update_columns() const { return {}; }
  virtual std::vector<double> update(const Rollout&) { return {}; }
  // Before each rollout of a phase, with the phase's update index 0, 1, ... (schedules, task resets).
  virtual void before_rollout(int64_t update) { (void)update; }
  // Whether a transfer-only run needs --from (a trained run to transfer), as MSOL's options do.
  virtual bool transfer_needs_training() const { return false; }
  // Before a transfer phase that starts afresh, for `tasks` test tasks (new heads, a fresh optimiser).
  virtual void before_transfer(int tasks) { (void)tasks; }
  // Options, optional (diag/option_stats.h): which diagnostics columns follow update_columns() in metrics.csv
  // (options = 0, the default: none), and at each metrics row the window's report. The policy keeps its own
  // OptionStats, feeds it in update() and saves it with its state.
  virtual OptionColumnSet option_column_set() const { return {}; }
  virtual OptionReport take_option_report() { return {}; }
  // summary.json's entries of the method (an option-goal diagnostic, ...). Default: none.
  virtual nlohmann::json summary_extra() { return nlohmann::json::object(); }
  // Its state besides the networks (optimisers, counters): written into every checkpoint, read on --resume.
  virtual void save(CheckpointWriter& out) { (void)out; }
  virtual void load(const Checkpoint& in) { (void)in; }
};

// Makes the policy of a run; `init` is the generator its networks start from (seeded from the run's seed).
using PolicyFactory =
    std::function<std::unique_ptr<RolloutPolicy>(const MethodContext& ctx, const PolicyShape& shape, at::Generator& init)>;

// The run loop's Method for a policy: the registry line's `make` is
// `[](const MethodContext& c) { return make_rollout_method(c, "NAME", make_my_policy); }`.
std::unique_ptr<Method> make_rollout_method(const MethodContext& ctx, const std::string& name, PolicyFactory factory);

// Loads a checkpoint's networks into `model` for inspection (msol watch, Python); a layout that does not fit
// throws std::runtime_error("checkpoint 'PATH' does not fit the run's config: ...").
void load_inspected_model(const Checkpoint& checkpoint, torch::nn::Module& model);

// A phase's optimiser for a policy on this base: Adam with ppo.adam_eps under optim.method = "ppo", else RMSprop
// with optim.rms_alpha and optim.rms_eps; `lr` the phase's.
std::unique_ptr<torch::optim::Optimizer> phase_optimizer(const RunConfig& rc, const std::vector<torch::Tensor>& params,
                                                         double lr);

// The rollout's rewards [S, N] divided step by step, in time order, by `scaler` (normalize.reward: the running
// std of each env's discounted return); the rollout's own rewards when there is no scaler.
torch::Tensor scaled_rewards(algos::RewardScaler* scaler, const Rollout& r);

}  // namespace msol::train
