// The flat Gaussian actor-critic: weights from an explicit generator (uniform fan-in or orthogonal), per-task
// heads gathered by each row's task, the running observation statistics.
#include "models/gaussian_policy.h"

#include <torch/torch.h>

#include <cmath>
#include <utility>

#include "models/policy_init.h"

namespace msol::models {

using init::uniform_fan_in;

namespace {

// A hidden layer's [in, out] weight: uniform fan-in (gain 1), or orthogonal with SB3's hidden gain sqrt(2).
at::Tensor layer_weight(const GaussianActorCriticShape& s, int64_t in, int64_t out, at::Generator& gen) {
  if (!s.orthogonal) return uniform_fan_in({in, out}, in, 1.0, gen);
  return init::orthogonal_from(out, in, std::sqrt(2.0), gen).t().contiguous();
}

at::Tensor torso(const at::Tensor& obs, const at::Tensor& w1, const at::Tensor& b1, const at::Tensor& w2,
                 const at::Tensor& b2) {
  return torch::tanh(torch::addmm(b2, torch::tanh(torch::addmm(b1, obs, w1)), w2));
}
}  // namespace

GaussianActorCritic::GaussianActorCritic(const GaussianActorCriticShape& shape, at::Generator& init) : shape_(shape) {
  const int64_t d = shape.obs_dim, h = shape.hidden, h2 = shape.hidden2;
  w1_ = register_parameter("w1", layer_weight(shape, d, h, init));
  b1_ = register_parameter("b1", torch::zeros({h}));
  w2_ = register_parameter("w2", layer_weight(shape, h, h2, init));
  b2_ = register_parameter("b2", torch::zeros({h2}));
  if (shape.separate_value) {
    vw1_ = register_parameter("vw1", layer_weight(shape, d, h, init));
    vb1_ = register_parameter("vb1", torch::zeros({h}));
    vw2_ = register_parameter("vw2", layer_weight(shape, h, h2, init));
    vb2_ = register_parameter("vb2", torch::zeros({h2}));
  }
  if (shape.obs_norm) obs_norm_ = ObsNormalizer(*this, int(d), shape.clip_obs);
  reset_heads(shape.tasks, init);
}

void GaussianActorCritic::reset_heads(int tasks, at::Generator& init) {
  shape_.tasks = tasks;
  const int64_t t = tasks, h2 = shape_.hidden2, a = shape_.action_dim;
  // Small action means at the start (forces near 0, exploration from the log-std), a value head at full scale.
  auto put = [this](const char* name, at::Tensor value) { return init::put_parameter(*this, name, std::move(value)); };
  at::Tensor mean_w, value_w;
  if (shape_.orthogonal) {
    std::vector<at::Tensor> means, values;
    for (int64_t k = 0; k < t; ++k) {
      means.push_back(init::orthogonal_from(a, h2, 0.01, init).t());
      values.push_back(init::orthogonal_from(1, h2, 1.0, init).view({h2}));
    }
    mean_w = torch::stack(means).contiguous();
    value_w = torch::stack(values).contiguous();
  } else {
    mean_w = uniform_fan_in({t, h2, a}, h2, 0.01, init);
    value_w = uniform_fan_in({t, h2}, h2, 1.0, init);
  }
  mean_w_ = put("mean_w", mean_w);
  mean_b_ = put("mean_b", torch::zeros({t, a}));
  log_std_ = put("log_std", torch::full({t, a}, shape_.initial_log_std));
  value_w_ = put("value_w", value_w);
  value_b_ = put("value_b", torch::zeros({t}));
}

GaussianActorCritic::Out GaussianActorCritic::forward(const at::Tensor& obs, const at::Tensor& tasks, bool with_value) {
  const at::Tensor x = torso(obs, w1_, b1_, w2_, b2_);  // [N, H2]
  Out out;
  out.dist.mean = torch::bmm(x.unsqueeze(1), mean_w_.index_select(0, tasks)).squeeze(1) + mean_b_.index_select(0, tasks);
  out.dist.log_std = log_std_.index_select(0, tasks);
  if (with_value) {
    const at::Tensor xv = shape_.separate_value ? torso(obs, vw1_, vb1_, vw2_, vb2_) : x;
    out.value = (xv * value_w_.index_select(0, tasks)).sum(-1) + value_b_.index_select(0, tasks);
  }
  return out;
}

at::Tensor GaussianActorCritic::normalize(const at::Tensor& raw) const { return obs_norm_.normalize(raw); }

void GaussianActorCritic::observe(const at::Tensor& raw) { obs_norm_.observe(raw); }

UnitAction GaussianActorCritic::act(const SquashedGaussian& dist, bool greedy, at::Generator& gen) const {
  torch::NoGradGuard no_grad;
  UnitAction a;
  a.draw = greedy ? dist.mean : sample_squashed(dist, gen).pre_tanh;  // the Gaussian's draw, squashed or not
  a.action = shape_.squash ? a.draw.tanh() : a.draw.clamp(-1.0, 1.0);
  return a;
}

at::Tensor GaussianActorCritic::log_prob(const SquashedGaussian& dist, const at::Tensor& draw) const {
  return shape_.squash ? squashed_log_prob(dist, draw) : gaussian_log_prob(dist, draw);
}

}  // namespace msol::models
