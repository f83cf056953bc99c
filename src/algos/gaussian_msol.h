// MSOL and Distral with Gaussian options (models/gaussian_options.h): one decision step (b ~ q^T, z ~ q^H when b
// = 1, u ~ N(q^L), a = tanh(u)) with the regularised reward's log-ratios, and the loss terms of appendix B for
// Gaussian actions. The regularised reward takes the sampled action's log-ratio ln p^L(a) - ln q^L(a), in which
// the tanh log-determinant cancels; the action entropy is the Gaussian's before squashing (closed form). The
// loss itself is the discrete one (algos/msol.h, msol_loss_from_terms) on these terms.
#pragma once

#include <torch/torch.h>

#include "algos/msol.h"
#include "algos/msol_act.h"
#include "models/gaussian_options.h"

namespace msol::algos {

struct GaussianDecision {
  torch::Tensor b, z, b_tilde, mask, master_entropy;  // as Decision (algos/msol_act.h)
  torch::Tensor pre_tanh;                             // float [N, A]: u; the mode (mean) when greedy
  torch::Tensor action;                               // tanh(u), in (-1, 1)
  torch::Tensor action_log_ratio;                     // ln p^L(u|s,z) - ln q^L(u|s,z)
  torch::Tensor termination_log_ratio;                // (ln p^T(b) - ln q^T(b|s,z_prev)) * mask
};

// z_prev: int64 [N] with `options` at episode starts; start: float [N], 1 where obs begins an episode.
// options.hierarchical false: Distral (one option, no termination or master). options.rows is not read.
GaussianDecision decide_gaussian(models::GaussianOptionPass& pass, const torch::Tensor& z_prev, const torch::Tensor& start,
                                 const ActOptions& options, at::Generator& gen);

// The regularised reward's log-ratios for steps already taken (b, z, u given) under the pass's parameters: what
// decide_gaussian computes at sampling time, re-computed before every PPO epoch. Shapes [N].
LogRatios gaussian_log_ratios(models::GaussianOptionPass& pass, const torch::Tensor& z_prev, const torch::Tensor& b,
                              const torch::Tensor& z, const torch::Tensor& pre_tanh, const torch::Tensor& mask,
                              const ActOptions& options);

// One update's samples, rows aligned with the pass's observations.
struct GaussianMsolBatch {
  torch::Tensor z_prev, b, z, pre_tanh, b_tilde, mask, returns;
};
// The per-row terms (value, ln q of the sample, entropy, prior NLL) for msol_loss_from_terms.
MsolTerms gaussian_msol_terms(models::GaussianOptionPass& pass, const GaussianMsolBatch& batch,
                              const MsolCoefficients& c);

}  // namespace msol::algos
