// Diagonal Gaussian actions squashed by tanh, the distribution of an option's continuous actions: sampling with an
// explicit generator, log-probabilities with tanh's log-determinant, the entropy before squashing, and closed-form
// KLs (one bijection applied to both distributions leaves their KL unchanged, so the squashed KL is the Gaussians').
#pragma once

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>

#include <vector>

namespace msol::models {

// A batch of diagonal Gaussians over [..., D]: log_std broadcasts against mean (one learned vector per option).
struct SquashedGaussian {
  at::Tensor mean, log_std;
};

struct GaussianSample {
  at::Tensor action;    // tanh(u), in (-1, 1)
  at::Tensor pre_tanh;  // u = mean + exp(log_std) * eps, eps ~ N(0, I) drawn from the generator
};

// One draw per row of mean's leading dimensions, without gradient.
GaussianSample sample_squashed(const SquashedGaussian& d, at::Generator& gen);
// The most likely squashed action, tanh(mean) (deterministic evaluation).
at::Tensor mode_squashed(const SquashedGaussian& d);

// log pi(tanh(u)) summed over D: log N(u; mean, std) - log(1 - tanh(u)^2), the log-determinant in the stable form
// 2 (log 2 - u - softplus(-2u)), finite for any u. Shape [...] (D summed).
at::Tensor squashed_log_prob(const SquashedGaussian& d, const at::Tensor& pre_tanh);
// log N(u; mean, std) summed over D, without the log-determinant: the log-ratio of two squashed Gaussians at one
// action is the difference of these (the log-determinant cancels). Shape [...].
at::Tensor gaussian_log_prob(const SquashedGaussian& d, const at::Tensor& pre_tanh);
// The pre-tanh value of an action in [-1, 1]: atanh, clamped 1e-6 inside the bounds.
at::Tensor pre_tanh_of(const at::Tensor& action);

// The entropy of the Gaussian before squashing, sum_d (log std_d + 0.5 log(2 pi e)): the bonus that methods
// maximise (the squashed entropy has no closed form; it differs by E[log-determinant]).
at::Tensor gaussian_entropy(const SquashedGaussian& d);
// The entropy of the squashed action tanh(u) at a draw u, one reparameterised sample: gaussian_entropy(d) +
// sum_d log(1 - tanh(mean + std eps)^2) with eps = (u - mean) / std held fixed. Its expectation is the squashed
// distribution's entropy (at most D log 2); its gradient pulls a saturated mean back towards the range where
// tanh still moves, which the pre-squash entropy cannot see. Shape [...].
at::Tensor squashed_entropy_at(const SquashedGaussian& d, const at::Tensor& pre_tanh);
// KL(p || q) summed over D, exact also for the squashed distributions:
// sum_d log(s_q / s_p) + (s_p^2 + (m_p - m_q)^2) / (2 s_q^2) - 1/2.
at::Tensor gaussian_kl(const SquashedGaussian& p, const SquashedGaussian& q);

// A family's action bounds: squashed actions in (-1, 1) mapped affinely onto [low, high] per component, clamped so
// that rounding cannot step outside them.
class ActionBounds {
 public:
  ActionBounds(const std::vector<float>& low, const std::vector<float>& high);
  at::Tensor to_bounds(const at::Tensor& squashed) const;  // [..., D]

 private:
  at::Tensor low_, half_width_;
};

}  // namespace msol::models
