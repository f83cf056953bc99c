// The Gaussian option policy: torsos, per-task heads gathered by each row's task, shared priors, and the transfer
// and task-reset surgery. Every weight is drawn from the generator given (uniform in +-gain / sqrt(fan_in)).
#include "models/gaussian_options.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <cmath>
#include <utility>

#include "models/policy_init.h"

namespace msol::models {
namespace {

using init::uniform_fan_in;

// Log-stds are kept within [-5, 2] where they are read: a std of e^-5 = 0.007 of the unit action range is as
// precise as a force needs, and the regularised reward's log-ratios stay finite.
at::Tensor bounded_log_std(const at::Tensor& log_std) { return log_std.clamp(-5.0, 2.0); }

// Per-row products with per-task weights: x [B, F] with w[task] [F, out] and b[task] [out].
at::Tensor task_linear(const at::Tensor& x, const at::Tensor& w, const at::Tensor& b, const at::Tensor& tasks) {
  return torch::bmm(x.unsqueeze(1), w.index_select(0, tasks)).squeeze(1) + b.index_select(0, tasks);
}

// The action heads' gain: small means at the start, so that the first forces come from the log-std alone.
constexpr double kMeanGain = 0.01;

}  // namespace

at::Tensor GaussianOptionPolicy::put(const std::string& name, at::Tensor value) {
  return init::put_parameter(*this, name, std::move(value));
}

GaussianOptionPolicy::Torso GaussianOptionPolicy::make_torso(const std::string& prefix, at::Generator& init) {
  const int64_t d = shape_.obs_dim, h = shape_.hidden, h2 = shape_.hidden2, f = shape_.features, m = shape_.options;
  Torso t;
  t.w1 = put(prefix + "w1", uniform_fan_in({d, h}, d, 1.0, init));
  t.b1 = put(prefix + "b1", torch::zeros({h}));
  t.w2 = put(prefix + "w2", uniform_fan_in({h, h2}, h, 1.0, init));
  t.b2 = put(prefix + "b2", torch::zeros({h2}));
  t.last_w = put(prefix + "last_w", uniform_fan_in({h2, f}, h2, 1.0, init));
  t.last_b = put(prefix + "last_b", torch::zeros({f}));
  // One vector per option and one for "no option", of about the state part's scale, so that options differ
  // from the first update.
  t.option_vec = put(prefix + "option_vec", uniform_fan_in({m + 1, f}, 1, 0.5, init));
  return t;
}

GaussianOptionPolicy::GaussianOptionPolicy(const GaussianOptionShape& shape, at::Generator& init) : shape_(shape) {
  if (shape.obs_dim <= 0 || shape.action_dim <= 0 || shape.options <= 0 || shape.tasks <= 0 || shape.hidden <= 0 ||
      shape.hidden2 <= 0 || shape.features <= 0)
    throw std::invalid_argument(fmt::format(
        "Gaussian options: obs_dim {}, action_dim {}, options {}, tasks {}, hidden {}, hidden2 {}, features {} must "
        "all be positive", shape.obs_dim, shape.action_dim, shape.options, shape.tasks, shape.hidden, shape.hidden2,
        shape.features));
  torsos_.push_back(make_torso("torso0_", init));
  if (shape.separate_value) {
    torsos_.push_back(make_torso("value_torso_", init));
    role_torso_[Value] = 1;
  }
  if (shape.obs_norm) obs_norm_ = ObsNormalizer(*this, shape.obs_dim, shape.clip_obs);
  const int64_t f = shape.features, a = shape.action_dim, m = shape.options;
  if (shape.per_option_heads) {
    heads_.prior_mean_w = put("prior_mean_w", uniform_fan_in({m, f, a}, f, kMeanGain, init));
    heads_.prior_mean_b = put("prior_mean_b", torch::zeros({m, a}));
  } else {
    heads_.prior_mean_w = put("prior_mean_w", uniform_fan_in({f, a}, f, kMeanGain, init));
    heads_.prior_mean_b = put("prior_mean_b", torch::zeros({a}));
  }
  heads_.prior_log_std = put("prior_log_std", torch::full({m, a}, shape.initial_log_std));
  heads_.prior_termination_w = put("prior_termination_w", uniform_fan_in({f, 2}, f, kMeanGain, init));
  // Logits (continue, end) whose softmax is (1 - p, p): zeros at p = 0.5.
  const double p_end = shape.initial_termination;
  heads_.prior_termination_b = put("prior_termination_b", p_end == 0.5 ? torch::zeros({2})
                                                                       : torch::tensor({std::log1p(-p_end), std::log(p_end)}));
  fresh_task_heads(shape.tasks, init);
}

void GaussianOptionPolicy::fresh_task_heads(int tasks, at::Generator& init) {
  shape_.tasks = tasks;
  const int64_t t = tasks, f = shape_.features, a = shape_.action_dim, m = shape_.options;
  heads_.master_w = put("master_w", uniform_fan_in({t, f, m}, f, kMeanGain, init));
  heads_.master_b = put("master_b", torch::zeros({t, m}));
  heads_.value_w = put("value_w", uniform_fan_in({t, f}, f, 1.0, init));
  heads_.value_b = put("value_b", torch::zeros({t}));
  // The posteriors start as the priors (their KL terms start at zero); copy_posteriors_from_priors fills them.
  heads_.termination_w = put("termination_w", torch::zeros({t, f, 2}));
  heads_.termination_b = put("termination_b", torch::zeros({t, 2}));
  heads_.mean_w = put("mean_w", shape_.per_option_heads ? torch::zeros({t, m, f, a}) : torch::zeros({t, f, a}));
  heads_.mean_b = put("mean_b", shape_.per_option_heads ? torch::zeros({t, m, a}) : torch::zeros({t, a}));
  heads_.log_std = put("log_std", torch::zeros({t, m, a}));
  for (int k = 0; k < tasks; ++k) copy_posteriors_from_priors(k);
}

void GaussianOptionPolicy::copy_posteriors_from_priors(int task) {
  torch::NoGradGuard no_grad;
  heads_.termination_w[task].copy_(heads_.prior_termination_w);
  heads_.termination_b[task].copy_(heads_.prior_termination_b);
  heads_.mean_w[task].copy_(heads_.prior_mean_w);
  heads_.mean_b[task].copy_(heads_.prior_mean_b);
  heads_.log_std[task].copy_(heads_.prior_log_std);
}

void GaussianOptionPolicy::reset_task(int task, at::Generator& init) {
  if (task < 0 || task >= shape_.tasks)
    throw std::out_of_range(fmt::format("Gaussian options: task {} to reset, of {}", task, shape_.tasks));
  torch::NoGradGuard no_grad;
  const int64_t f = shape_.features, m = shape_.options;
  heads_.master_w[task].copy_(uniform_fan_in({f, m}, f, kMeanGain, init));
  heads_.master_b[task].zero_();
  heads_.value_w[task].copy_(uniform_fan_in({f}, f, 1.0, init));
  heads_.value_b[task].zero_();
  copy_posteriors_from_priors(task);
}

void GaussianOptionPolicy::prepare_transfer(const TransferSetup& setup, at::Generator& init) {
  if (setup.split_torsos) {
    // Copies of the trained torso: the prior's (frozen below), the options' and the master's.
    for (int k = 1; k <= 2; ++k) {
      const std::string prefix = fmt::format("torso{}_", k);
      Torso copy = make_torso(prefix, init);  // registered; its values replaced by the trained ones
      const bool fresh = k == 2 && setup.reinit_master;
      if (!fresh) {
        torch::NoGradGuard no_grad;
        const Torso& from = torsos_[0];
        for (auto [to, src] : {std::pair{&copy.w1, &from.w1}, {&copy.b1, &from.b1}, {&copy.w2, &from.w2},
                               {&copy.b2, &from.b2}, {&copy.last_w, &from.last_w}, {&copy.last_b, &from.last_b},
                               {&copy.option_vec, &from.option_vec}})
          to->copy_(*src);
      }
      torsos_.push_back(copy);
    }
    const int n = int(torsos_.size());  // the copies are the last two; a separate value torso stays where it was
    role_torso_ = {0, n - 2, n - 1, shape_.separate_value ? role_torso_[Value] : n - 1};
    for (const at::Tensor& p : {torsos_[0].w1, torsos_[0].b1, torsos_[0].w2, torsos_[0].b2, torsos_[0].last_w,
                                torsos_[0].last_b, torsos_[0].option_vec})
      p.requires_grad_(false);
  }
  fresh_task_heads(setup.tasks, init);
  for (at::Tensor* p : {&heads_.prior_mean_w, &heads_.prior_mean_b, &heads_.prior_log_std, &heads_.prior_termination_w,
                        &heads_.prior_termination_b})
    p->requires_grad_(false);
  priors_frozen_ = true;
  tied_ = setup.tie_posteriors;
}

std::vector<at::Tensor> GaussianOptionPolicy::trainable_parameters() {
  std::vector<at::Tensor> out;
  for (const at::Tensor& p : parameters()) {
    if (!p.requires_grad()) continue;
    // Tied posteriors are the priors: their own heads are unused, and not trained.
    if (tied_ && (p.is_same(heads_.termination_w) || p.is_same(heads_.termination_b) || p.is_same(heads_.mean_w) ||
                  p.is_same(heads_.mean_b) || p.is_same(heads_.log_std)))
      continue;
    out.push_back(p);
  }
  return out;
}

std::vector<at::Tensor> GaussianOptionPolicy::task_head_parameters() {
  return {heads_.master_w, heads_.master_b, heads_.termination_w, heads_.termination_b, heads_.value_w,
          heads_.value_b,  heads_.mean_w,   heads_.mean_b,        heads_.log_std};
}

GaussianOptionPass::GaussianOptionPass(GaussianOptionPolicy& policy, const at::Tensor& obs, const at::Tensor& tasks)
    : policy_(policy), obs_(policy.normalize(obs)), tasks_(tasks),
      no_option_(torch::full({obs.size(0)}, policy.shape().options, torch::kInt64)),
      state_part_(policy.torsos_.size()) {}

at::Tensor GaussianOptionPass::features(GaussianOptionPolicy::Role role, const at::Tensor& option) {
  const int k = policy_.role_torso_[size_t(role)];
  for (const Cached& c : cache_)
    if (c.torso == k && c.option == option.unsafeGetTensorImpl()) return c.features;
  const GaussianOptionPolicy::Torso& t = policy_.torsos_[size_t(k)];
  if (!state_part_[size_t(k)]) {
    const at::Tensor h = torch::tanh(torch::addmm(t.b2, torch::tanh(torch::addmm(t.b1, obs_, t.w1)), t.w2));
    state_part_[size_t(k)] = torch::addmm(t.last_b, h, t.last_w);
  }
  at::Tensor f = torch::tanh(*state_part_[size_t(k)] + t.option_vec.index_select(0, option));
  keep_alive_.push_back(option);  // the cache keys on the tensor's identity
  cache_.push_back({k, option.unsafeGetTensorImpl(), f});
  return f;
}

at::Tensor GaussianOptionPass::master_logp() {
  const auto& h = policy_.heads_;
  return torch::log_softmax(task_linear(features(GaussianOptionPolicy::Master, no_option_), h.master_w, h.master_b, tasks_), -1);
}

at::Tensor GaussianOptionPass::termination_logp(const at::Tensor& z_prev) {
  if (policy_.tied_) return prior_termination_logp(z_prev);
  const auto& h = policy_.heads_;
  return torch::log_softmax(
      task_linear(features(GaussianOptionPolicy::Option, z_prev), h.termination_w, h.termination_b, tasks_), -1);
}

at::Tensor GaussianOptionPass::value(const at::Tensor& z_prev) {
  const auto& h = policy_.heads_;
  return (features(GaussianOptionPolicy::Value, z_prev) * h.value_w.index_select(0, tasks_)).sum(-1) +
         h.value_b.index_select(0, tasks_);
}

SquashedGaussian GaussianOptionPass::option(const at::Tensor& z) {
  if (policy_.tied_) return prior_option(z);
  const auto& h = policy_.heads_;
  SquashedGaussian d;
  const at::Tensor f = features(GaussianOptionPolicy::Option, z);
  if (policy_.shape().per_option_heads)
    d.mean = torch::bmm(f.unsqueeze(1), h.mean_w.index({tasks_, z})).squeeze(1) + h.mean_b.index({tasks_, z});
  else
    d.mean = task_linear(f, h.mean_w, h.mean_b, tasks_);
  d.log_std = bounded_log_std(h.log_std.index({tasks_, z}));
  return d;
}

at::Tensor GaussianOptionPass::prior_features(const at::Tensor& z) {
  const at::Tensor f = features(GaussianOptionPolicy::Prior, z);
  return policy_.shape().prior_trains_torso ? f : f.detach();
}

SquashedGaussian GaussianOptionPass::prior_option(const at::Tensor& z) {
  const auto& h = policy_.heads_;
  SquashedGaussian d;
  const at::Tensor f = prior_features(z);
  if (policy_.shape().per_option_heads)
    d.mean = torch::bmm(f.unsqueeze(1), h.prior_mean_w.index_select(0, z)).squeeze(1) + h.prior_mean_b.index_select(0, z);
  else
    d.mean = torch::addmm(h.prior_mean_b, f, h.prior_mean_w);
  d.log_std = bounded_log_std(h.prior_log_std.index_select(0, z));
  return d;
}

at::Tensor GaussianOptionPass::prior_termination_logp(const at::Tensor& z_prev) {
  const auto& h = policy_.heads_;
  return torch::log_softmax(
      torch::addmm(h.prior_termination_b, prior_features(z_prev), h.prior_termination_w), -1);
}

}  // namespace msol::models
