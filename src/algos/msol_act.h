// One decision step of the hierarchical policy (paper Fig. 1 and algorithm 1): b ~ q^T(.|s, z_prev) (b = 1 at
// episode start), z ~ q^H(.|s) when b = 1 else z_prev, a ~ q^L(.|s, z); plus the log-ratios of the
// regularised reward and the distillation target b~. Used by the rollout (sampling) and evaluation (argmax).
#pragma once

#include <torch/torch.h>

#include "models/categorical.h"
#include "models/hierarchical_policy.h"

namespace msol::algos {

struct ActOptions {
  bool hierarchical = true;     // false: Distral, one option and no termination
  bool greedy = false;          // argmax for b, z and a (deterministic evaluation)
  bool fixed_termination_prior = true;  // option learning: p^T is Bernoulli(alpha); transfer: learned p^T_theta
  double termination_alpha = 0.95;
  models::RowSlice rows;        // a rank of a run across processes: its rows of every draw (models/categorical.h)
};

struct Decision {
  torch::Tensor b;                      // float [N]: 1 = previous option terminated
  torch::Tensor z;                      // int64 [N]
  torch::Tensor a;                      // int64 [N]
  torch::Tensor b_tilde;                // int64 [N]: a fresh master sample differs from z_prev
  torch::Tensor action_log_ratio;       // ln p^L(a|s,z) - ln q^L(a|s,z)
  torch::Tensor termination_log_ratio;  // ln p^T(b) - ln q^T(b|s,z_prev), 0 where masked
  torch::Tensor mask;                   // float [N]: 0 at episode starts
  torch::Tensor master_entropy;         // H(q^H(.|s)) [N], for the diagnostics; 0 without hierarchy
};

// obs: the current observations (task-major rows); z_prev: int64 [N] with num_options at episode starts;
// start: float [N], 1 where this observation begins an episode.
// Without gradients (the rollout, evaluation) this is decide_rows, otherwise decide_tensors.
Decision decide(models::PolicyPass& pass, const torch::Tensor& z_prev,
                const torch::Tensor& start, const ActOptions& options, at::Generator& gen);
// The straightforward implementation: the policy's heads as LibTorch operations on the whole batch.
Decision decide_tensors(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& start,
                        const ActOptions& options, at::Generator& gen);
// The same decision row by row in plain float code (models/row_kernels.h) on the encoders' outputs: the same
// uniform draws and sampling rule, so the same choices up to float rounding of the heads (sums in another
// order), and about a tenth of the time on a rollout step. No gradients.
Decision decide_rows(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& start,
                     const ActOptions& options, at::Generator& gen);

// The regularised reward's log-ratios for steps already taken (b, z, a given), under the policy's current
// parameters: what decide() computed at sampling time, re-computed between PPO epochs.
struct LogRatios {
  torch::Tensor action;       // ln p^L(a|s,z) - ln q^L(a|s,z)
  torch::Tensor termination;  // (ln p^T(b) - ln q^T(b|s,z_prev)) * mask; 0 without hierarchy
};
LogRatios log_ratios(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& b,
                     const torch::Tensor& z, const torch::Tensor& a, const torch::Tensor& mask, const ActOptions& options);

// What PPO's targets need of steps already taken, under the current parameters, row by row in plain float code
// (as decide_rows): V(s, z_prev), the sample's ln q = ln q^L(a|s,z) + b ln q^H(z|s) + mask ln q^T(b|s,z_prev)
// (msol_terms' log_q) and the log-ratios. The same values as msol_terms and log_ratios up to float rounding.
struct StepScores {
  torch::Tensor value, log_q;  // [N]
  LogRatios ratios;
};
// Whether score_rows serves this pass: autograd off, untied posteriors, no primitive actions.
bool scores_by_rows(models::PolicyPass& pass);
StepScores score_rows(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& b,
                      const torch::Tensor& z, const torch::Tensor& a, const torch::Tensor& mask,
                      const ActOptions& options);


}  // namespace msol::algos
