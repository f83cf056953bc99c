// A flat actor-critic for continuous actions: a shared two-layer tanh torso over the observation and, per task, a
// squashed-Gaussian action head (mean from the torso, one learned log-std vector) and a value head. Every weight
// is drawn from the generator given, so a run's networks follow from its seed.
#pragma once

#include <torch/nn/module.h>

#include "models/gaussian.h"

namespace msol::models {

struct GaussianActorCriticShape {
  int obs_dim = 0, action_dim = 0, tasks = 0;
  int hidden = 64, hidden2 = 64;
  double initial_log_std = -0.5;
};

class GaussianActorCritic : public torch::nn::Module {
 public:
  GaussianActorCritic(const GaussianActorCriticShape& shape, at::Generator& init);

  struct Out {
    SquashedGaussian dist;  // [N, A] each
    at::Tensor value;       // [N]
  };
  // For observations [N, D] of envs of tasks [N] (int64).
  Out forward(const at::Tensor& obs, const at::Tensor& tasks);
  // Fresh heads for `tasks` tasks (a transfer to new tasks keeps the torso).
  void reset_heads(int tasks, at::Generator& init);
  const GaussianActorCriticShape& shape() const { return shape_; }

 private:
  GaussianActorCriticShape shape_;
  at::Tensor w1_, b1_, w2_, b2_;                          // torso: [D, H], [H], [H, H2], [H2]
  at::Tensor mean_w_, mean_b_, log_std_, value_w_, value_b_;  // heads: [T, H2, A], [T, A], [T, A], [T, H2], [T]
};

}  // namespace msol::models
