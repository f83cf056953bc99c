// The MSOL objective (paper section 3 and appendix B; docs/FIDELITY.md, "The construction we follow"): the regularised reward,
// n-step returns and the A2C loss with the prior distillation and entropy terms. Distral is the same
// machinery with one option and no master or termination terms.
#pragma once

#include <torch/torch.h>

#include "algos/returns.h"
#include "models/hierarchical_policy.h"

namespace msol::algos {

// Eq. (9) as the authors ran it (the q^H/p^H term is dropped; the entropy bonus takes its role):
//   R_reg = r + beta * [ln p^L(a|s,z) - ln q^L(a|s,z)] + beta * [ln p^T(b) - ln q^T(b|s,z_prev)] * mask
// mask = 0 at episode starts, where b = 1 is forced rather than sampled.
torch::Tensor regularised_reward(const torch::Tensor& reward, const torch::Tensor& action_log_ratio,
                                 const torch::Tensor& termination_log_ratio, const torch::Tensor& mask, double beta);

// logp[i, index[i]] for every row i: the log-probability of each row's sample.
torch::Tensor pick(const torch::Tensor& logp, const torch::Tensor& index);

// ln p^T(b) of the fixed Bernoulli termination prior used during option learning: p^T(b=0) = alpha.
torch::Tensor fixed_termination_prior_logp(const torch::Tensor& b, double alpha);

// One update's samples, rows task-major and aligned.
struct MsolBatch {
  torch::Tensor obs;       // int64 [B, K] indices or float [B, D]
  torch::Tensor z_prev;    // int64 [B], num_options = no option (episode start)
  torch::Tensor b;         // float [B], 1 = terminated (forced at episode start)
  torch::Tensor z;         // int64 [B]
  torch::Tensor a;         // int64 [B]
  torch::Tensor b_tilde;   // int64 [B], 1 = a fresh master sample z' differs from z_prev
  torch::Tensor mask;      // float [B], 0 at episode starts
  torch::Tensor returns;   // float [B]
};

struct MsolCoefficients {
  double value = 0.5;    // lambda_V (2 lambda_V = 1 in the paper)
  double prior = 1.0;    // lambda_P
  double entropy = 0.1;  // lambda_H
  bool hierarchical = true;  // false: Distral, no master or termination terms at all
  bool learn_priors = true;  // false at transfer: priors are frozen, no distillation term
  bool action_entropy = true;  // Gaussian options: false leaves the action's entropy out of H (optim.action_entropy)
  bool squashed_entropy = false;  // Gaussian options: the action's entropy after tanh (models::squashed_entropy_at)
};

// Optional scaling of the policy term's advantages: with `task` defined ([B] int64 task of each row, `tasks`
// of them), standardised within each task (zero mean, unit std over its rows), so that every task's policy
// gradient has one scale; the value term keeps the raw advantage.
struct PolicyAdvantage {
  torch::Tensor task;
  int tasks = 0;
};
// x [B] standardised within each task of `task` [B] (population std, + 1e-8).
torch::Tensor standardize_per_task(const torch::Tensor& x, const torch::Tensor& task, int tasks);

// Scalar loss terms, for logging; `total` is what is differentiated.
struct MsolLoss {
  torch::Tensor total;
  torch::Tensor value;           // mean 0.5 A^2 (before lambda_V)
  torch::Tensor policy;          // mean -A (ln q^L + b ln q^H + mask ln q^T)
  torch::Tensor prior;           // mean -(ln p^L(a) + mask ln p^T(b~))
  torch::Tensor entropy;         // mean (H_a + mask H_b + b H_z)
};

// Per-row pieces of the loss, shared by the A2C loss below and the PPO update (algos/msol_ppo.h).
struct MsolTerms {
  torch::Tensor value;      // V(s_t, z_{t-1})                                   [B]
  torch::Tensor log_q;      // ln q^L(a|s,z) + b ln q^H(z|s) + mask ln q^T(b|s,z_prev): the sample's log-probability
  torch::Tensor entropy;    // H_a + mask H_b + b H_z (per sample, masked per sample)
  torch::Tensor prior_nll;  // -(ln p^L(a|s,z) + mask ln p^T(b~|s,z_prev)); undefined unless learn_priors
};
MsolTerms msol_terms(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c);

// The loss of the per-row terms with returns [B] (what msol_loss computes after msol_terms; the Gaussian options
// of algos/gaussian_msol.h build their terms otherwise and share this).
MsolLoss msol_loss_from_terms(const MsolTerms& terms, const torch::Tensor& returns, const MsolCoefficients& c,
                              const PolicyAdvantage& scale = {});

// Appendix B: L = lambda_V A^2 - A^- (ln q^L + b ln q^H + mask ln q^T)
//               + lambda_P (-ln p^L(a) - mask ln p^T(b~)) - lambda_H (H_a + mask H_b + b H_z),
// averaged over tasks, steps and envs. Entropies are per sample and masked per sample.
MsolLoss msol_loss(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c);

// msol_loss with a hand-derived backward pass through the heads and the loss: one autograd node in place of
// about a hundred (algos/msol_fused_loss.cpp). The same forward operations, so the same values; gradients
// equal up to float rounding (their sums run in another order). Tied posteriors (hard options) and primitive
// actions take msol_loss itself.
MsolLoss msol_loss_fused(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c);

// msol_terms through the same node: the per-row terms with the heads' backward derived by hand, for losses
// built on them with autograd (PPO, algos/msol_ppo.h). Same values as msol_terms; gradients equal up to float
// rounding. Tied posteriors, primitive actions and passes without autograd take msol_terms itself.
MsolTerms msol_terms_fused(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c);

}  // namespace msol::algos
