// The flat Gaussian actor-critic: uniform fan-in initialisation from an explicit generator, per-task heads
// gathered by each row's task.
#include "models/gaussian_policy.h"

#include <torch/torch.h>

#include <cmath>
#include <utility>

#include "models/policy_init.h"

namespace msol::models {

using init::uniform_fan_in;

GaussianActorCritic::GaussianActorCritic(const GaussianActorCriticShape& shape, at::Generator& init) : shape_(shape) {
  const int64_t d = shape.obs_dim, h = shape.hidden, h2 = shape.hidden2;
  w1_ = register_parameter("w1", uniform_fan_in({d, h}, d, 1.0, init));
  b1_ = register_parameter("b1", torch::zeros({h}));
  w2_ = register_parameter("w2", uniform_fan_in({h, h2}, h, 1.0, init));
  b2_ = register_parameter("b2", torch::zeros({h2}));
  reset_heads(shape.tasks, init);
}

void GaussianActorCritic::reset_heads(int tasks, at::Generator& init) {
  shape_.tasks = tasks;
  const int64_t t = tasks, h2 = shape_.hidden2, a = shape_.action_dim;
  // Small action means at the start (forces near 0, exploration from the log-std), a value head at full scale.
  auto put = [this](const char* name, at::Tensor value) { return init::put_parameter(*this, name, std::move(value)); };
  mean_w_ = put("mean_w", uniform_fan_in({t, h2, a}, h2, 0.01, init));
  mean_b_ = put("mean_b", torch::zeros({t, a}));
  log_std_ = put("log_std", torch::full({t, a}, shape_.initial_log_std));
  value_w_ = put("value_w", uniform_fan_in({t, h2}, h2, 1.0, init));
  value_b_ = put("value_b", torch::zeros({t}));
}

GaussianActorCritic::Out GaussianActorCritic::forward(const at::Tensor& obs, const at::Tensor& tasks) {
  const at::Tensor x = torch::tanh(torch::addmm(b2_, torch::tanh(torch::addmm(b1_, obs, w1_)), w2_));  // [N, H2]
  Out out;
  out.dist.mean = torch::bmm(x.unsqueeze(1), mean_w_.index_select(0, tasks)).squeeze(1) + mean_b_.index_select(0, tasks);
  out.dist.log_std = log_std_.index_select(0, tasks);
  out.value = (x * value_w_.index_select(0, tasks)).sum(-1) + value_b_.index_select(0, tasks);
  return out;
}

}  // namespace msol::models
