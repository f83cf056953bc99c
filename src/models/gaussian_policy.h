// A flat actor-critic for continuous actions: a two-layer tanh torso over the observation and, per task, a
// diagonal-Gaussian action head (mean from the torso, one learned log-std vector) and a value head. Every weight
// is drawn from the generator given, so a run's networks follow from its seed. Two forms:
//   the project's first (the defaults): one torso shared by actions and values, tanh-squashed actions, uniform
//     fan-in weights, log-std -0.5;
//   Stable-Baselines3's PPO MlpPolicy (model.value_network = "separate", model.action_squash = "clip",
//     model.init = "orthogonal", model.initial_log_std = 0): a second torso for the value, Gaussian actions clipped
//     to the bounds (the log-probability is the Gaussian's), orthogonal weights with gains sqrt(2), 0.01 (action
//     mean) and 1 (value).
// With obs_norm, it also keeps the running mean and variance of the observations it is trained on (buffers, so
// they travel in every checkpoint) and reads observations standardised by them (algos/running_norm.h).
#pragma once

#include <torch/nn/module.h>

#include "models/gaussian.h"
#include "models/obs_norm.h"

namespace msol::models {

struct GaussianActorCriticShape {
  int obs_dim = 0, action_dim = 0, tasks = 0;
  int hidden = 64, hidden2 = 64;
  double initial_log_std = -0.5;
  bool separate_value = false;  // a torso of its own for the value
  bool squash = true;           // tanh-squashed actions; false: Gaussian draws clipped to [-1, 1]
  bool orthogonal = false;      // orthogonal weights (SB3's gains); false: uniform fan-in
  bool obs_norm = false;        // running observation statistics (buffers obs_mean, obs_var, obs_count)
  double clip_obs = 10.0;
};

// A draw (or the greedy choice) of one action per row, in the unit box [-1, 1]^A.
struct UnitAction {
  at::Tensor action;  // [N, A] in [-1, 1]
  at::Tensor draw;    // what the log-probability is of: u before tanh (squash) or before the clip
};

class GaussianActorCritic : public torch::nn::Module {
 public:
  GaussianActorCritic(const GaussianActorCriticShape& shape, at::Generator& init);

  struct Out {
    SquashedGaussian dist;  // [N, A] each
    at::Tensor value;       // [N]; undefined when forward(..., false)
  };
  // For standardised observations [N, D] (normalize()) of envs of tasks [N] (int64); with_value false skips the
  // value (acting needs none).
  Out forward(const at::Tensor& obs, const at::Tensor& tasks, bool with_value = true);
  // Observations standardised by the running statistics and clipped to +-clip_obs (a copy; without obs_norm,
  // the observations themselves).
  at::Tensor normalize(const at::Tensor& raw) const;
  // Merges raw observations [N, D] into the running statistics (training only; nothing without obs_norm).
  void observe(const at::Tensor& raw);
  // One action per row: greedy is the mean (squashed or clipped), else a draw from gen.
  UnitAction act(const SquashedGaussian& dist, bool greedy, at::Generator& gen) const;
  // log pi of the draws act() returned, summed over the action's components: [N].
  at::Tensor log_prob(const SquashedGaussian& dist, const at::Tensor& draw) const;
  // Fresh heads for `tasks` tasks (a transfer to new tasks keeps the torso).
  void reset_heads(int tasks, at::Generator& init);
  const GaussianActorCriticShape& shape() const { return shape_; }

 private:
  GaussianActorCriticShape shape_;
  at::Tensor w1_, b1_, w2_, b2_;                              // torso: [D, H], [H], [H, H2], [H2]
  at::Tensor vw1_, vb1_, vw2_, vb2_;                          // the value's own torso (separate_value)
  at::Tensor mean_w_, mean_b_, log_std_, value_w_, value_b_;  // heads: [T, H2, A], [T, A], [T, A], [T, H2], [T]
  ObsNormalizer obs_norm_;                                    // buffers obs_mean, obs_var, obs_count (obs_norm)
};

}  // namespace msol::models
