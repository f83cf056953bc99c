// The flat Gaussian actor-critic: uniform fan-in initialisation from an explicit generator, per-task heads
// gathered by each row's task.
#include "models/gaussian_policy.h"

#include <torch/torch.h>

#include <cmath>

namespace msol::models {
namespace {

// Uniform in +-gain / sqrt(fan_in), from `gen`.
at::Tensor uniform_init(at::IntArrayRef sizes, int64_t fan_in, double gain, at::Generator& gen) {
  const double bound = gain / std::sqrt(double(fan_in));
  return (torch::rand(sizes, gen) * 2.0 - 1.0) * bound;
}

}  // namespace

GaussianActorCritic::GaussianActorCritic(const GaussianActorCriticShape& shape, at::Generator& init) : shape_(shape) {
  const int64_t d = shape.obs_dim, h = shape.hidden, h2 = shape.hidden2;
  w1_ = register_parameter("w1", uniform_init({d, h}, d, 1.0, init));
  b1_ = register_parameter("b1", torch::zeros({h}));
  w2_ = register_parameter("w2", uniform_init({h, h2}, h, 1.0, init));
  b2_ = register_parameter("b2", torch::zeros({h2}));
  reset_heads(shape.tasks, init);
}

void GaussianActorCritic::reset_heads(int tasks, at::Generator& init) {
  shape_.tasks = tasks;
  const int64_t t = tasks, h2 = shape_.hidden2, a = shape_.action_dim;
  // Small action means at the start (forces near 0, exploration from the log-std), a value head at full scale.
  // The registered tensor keeps its identity (set_data); the dictionary named_parameters() returns is a
  // temporary, so the tensor is copied out of it (a reference into it would dangle).
  auto put = [this](const char* name, at::Tensor value) {
    auto params = named_parameters(false);
    if (const at::Tensor* existing = params.find(name)) {
      torch::NoGradGuard no_grad;
      at::Tensor p = *existing;
      p.set_data(value);
      return p;
    }
    return register_parameter(name, value);
  };
  mean_w_ = put("mean_w", uniform_init({t, h2, a}, h2, 0.01, init));
  mean_b_ = put("mean_b", torch::zeros({t, a}));
  log_std_ = put("log_std", torch::full({t, a}, shape_.initial_log_std));
  value_w_ = put("value_w", uniform_init({t, h2}, h2, 1.0, init));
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
