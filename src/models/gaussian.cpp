// Squashed diagonal Gaussians: a few whole-tensor ops each, so that a batch of envs and tasks costs one call.
#include "models/gaussian.h"

#include <torch/torch.h>

#include <cmath>

namespace msol::models {
namespace {
constexpr double kHalfLog2Pi = 0.91893853320467274178;  // 0.5 log(2 pi)
constexpr double kLog2 = 0.69314718055994530942;
constexpr double kEdge = 1.0 - 1e-6;
}  // namespace

GaussianSample sample_squashed(const SquashedGaussian& d, at::Generator& gen) {
  torch::NoGradGuard no_grad;
  const at::Tensor eps = at::randn(d.mean.sizes(), gen, d.mean.options());
  GaussianSample s;
  s.pre_tanh = d.mean + d.log_std.exp() * eps;
  s.action = s.pre_tanh.tanh();
  return s;
}

at::Tensor mode_squashed(const SquashedGaussian& d) { return d.mean.tanh(); }

namespace {
at::Tensor gaussian_log_density(const SquashedGaussian& d, const at::Tensor& u) {  // per component
  const at::Tensor z = (u - d.mean) * (-d.log_std).exp();
  return -0.5 * z.square() - d.log_std - kHalfLog2Pi;
}
}  // namespace

at::Tensor gaussian_log_prob(const SquashedGaussian& d, const at::Tensor& u) { return gaussian_log_density(d, u).sum(-1); }

at::Tensor squashed_log_prob(const SquashedGaussian& d, const at::Tensor& u) {
  const at::Tensor log_det = 2.0 * (kLog2 - u - torch::softplus(-2.0 * u));  // log(1 - tanh(u)^2)
  return (gaussian_log_density(d, u) - log_det).sum(-1);
}

at::Tensor pre_tanh_of(const at::Tensor& action) { return action.clamp(-kEdge, kEdge).atanh(); }

at::Tensor gaussian_entropy(const SquashedGaussian& d) {
  return (d.log_std + (kHalfLog2Pi + 0.5)).expand_as(d.mean).sum(-1);
}

at::Tensor squashed_entropy_at(const SquashedGaussian& d, const at::Tensor& u) {
  const at::Tensor std = d.log_std.exp();
  const at::Tensor eps = ((u - d.mean) / std).detach();
  const at::Tensor u_rep = d.mean + std * eps;  // u, differentiable in mean and std
  const at::Tensor log_det = 2.0 * (kLog2 - u_rep - torch::softplus(-2.0 * u_rep));  // log(1 - tanh(u)^2)
  return gaussian_entropy(d) + log_det.sum(-1);
}

at::Tensor gaussian_kl(const SquashedGaussian& p, const SquashedGaussian& q) {
  const at::Tensor var_ratio = (2.0 * (p.log_std - q.log_std)).exp();
  const at::Tensor mean_term = (p.mean - q.mean).square() * (-2.0 * q.log_std).exp();
  return (q.log_std - p.log_std + 0.5 * (var_ratio + mean_term) - 0.5).sum(-1);
}

ActionBounds::ActionBounds(const std::vector<float>& low, const std::vector<float>& high)
    : low_(torch::tensor(low)), half_width_(0.5 * (torch::tensor(high) - torch::tensor(low))) {}

at::Tensor ActionBounds::to_bounds(const at::Tensor& squashed) const {
  return torch::min(torch::max(low_ + (squashed + 1.0) * half_width_, low_), low_ + 2.0 * half_width_);
}

}  // namespace msol::models
