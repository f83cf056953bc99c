// Proximal Policy Optimisation (Schulman et al. 2017) as a reusable piece: GAE (Schulman et al. 2016), the
// clipped surrogate with value and entropy terms, and epochs of minibatch steps over rows that may belong to
// several independent networks ("groups": MLSH's per-task masters or its sub-policies; one group for a
// single network).
//
// Rows of one update are laid out [G, C]: group g holds counts[g] valid rows, the rest are padding (mask 0).
// Each minibatch takes a share of every group's rows, and every loss is a mean within a group, summed over
// groups, so that each network's gradient is what it would get on its own.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <vector>

namespace msol::algos {

struct PpoSettings {
  double clip = 0.2;             // epsilon of the clipped surrogate
  int epochs = 10;
  int minibatches = 1;           // per epoch, when minibatch_rows is 0
  int64_t minibatch_rows = 0;    // > 0: rows per group per minibatch (the number of minibatches follows)
  double value_coef = 1.0;       // c_V
  double entropy_coef = 0.0;     // c_H
  bool normalize_advantages = true;  // per group, over the update's rows
  double max_grad_norm = 0.0;    // 0: no clipping
};

// GAE(gamma, lambda), eq. (11)-(16) of Schulman et al. 2016, for [S, N] sequences (time-major, one column per
// env):  delta_t = r_t + gamma (1 - d_t) V'_t - V_t,   A_t = delta_t + gamma lambda (1 - d_t) A_{t+1},
// with A_S = 0 and the lambda-return R_t = A_t + V_t as the value target. V'_t is the value of the state after
// step t (next_values), d_t = 1 when the episode ended at step t; a time-limit truncation is folded into r_t as
// gamma V(s_T) beforehand (algos::bootstrap_truncated) and counts as d_t = 1. Padding rows with
// r = V = V' = 0 and d = 1 give A = 0 and cut nothing before them.
struct Advantages {
  torch::Tensor advantages, returns;  // [S, N]
};
Advantages gae(const torch::Tensor& rewards, const torch::Tensor& values, const torch::Tensor& next_values,
               const torch::Tensor& dones, double gamma, double lambda);
// V'_t = V_{t+1}, and V'_{S-1} = bootstrap ([N]).
torch::Tensor shifted_values(const torch::Tensor& values, const torch::Tensor& bootstrap);

// Rows of one update grouped by network: index[g, c] is the row id (into the flat batch) of group g's c-th row.
struct GroupedRows {
  torch::Tensor index;  // int64 [G, C], padding holds row 0
  torch::Tensor mask;   // float [G, C], 1 for valid rows
  std::vector<int64_t> counts;
  int groups() const { return int(counts.size()); }
  // Gathers x ([rows, ...]) into [G, C, ...].
  torch::Tensor gather(const torch::Tensor& x) const;
  // Writes grouped values ([G, C, ...]) back into out ([rows, ...]) at the valid rows.
  void scatter_into(torch::Tensor& out, const torch::Tensor& grouped) const;
};
// group_of_row[r] in [0, groups) or -1 (row belongs to no group); rows keep their order within a group.
GroupedRows group_rows(const int64_t* group_of_row, int64_t rows, int groups);

// Advantages standardised within each group over its valid rows; padding stays 0.
torch::Tensor normalize_per_group(const torch::Tensor& advantages, const torch::Tensor& mask);

// One minibatch: position[g, p] indexes the C axis of the grouped data; weight = mask / (rows of g in it).
struct Minibatch {
  torch::Tensor position;  // int64 [G, P]
  torch::Tensor mask;      // float [G, P]
  torch::Tensor weight;    // float [G, P]
};
// One epoch's minibatches: each group's valid rows shuffled (gen) and split into `count` nearly equal parts;
// minibatch j holds part j of every group.
std::vector<Minibatch> epoch_minibatches(const std::vector<int64_t>& counts, int count, at::Generator& gen);
// The number of minibatches per epoch the settings ask for (at least 1).
int minibatch_count(const std::vector<int64_t>& counts, const PpoSettings& settings);

// What the loss needs per row; all [G, P] (or any shape, all alike). weight: per-group mean weights.
struct PpoSamples {
  torch::Tensor new_logp, old_logp, advantages;
  torch::Tensor values, returns;  // undefined: no value term
  torch::Tensor entropy;          // undefined: no entropy term
  torch::Tensor penalty;          // undefined: none; else a further per-row term minimised (MSOL's prior NLL)
  double penalty_coef = 0.0;
  torch::Tensor weight;
};

// `total` is differentiated (with respect to new_logp, values, entropy and penalty); the rest, summed over the
// groups present and divided by their number, are for logs.
struct PpoLoss {
  torch::Tensor total;
  double policy = 0.0, value = 0.0, entropy = 0.0, penalty = 0.0, clip_fraction = 0.0, approx_kl = 0.0;
};
// Eq. (7) of Schulman et al. 2017 with the value and entropy terms of eq. (9), as a loss to minimise:
//   L = sum w [ -min(rho A, clip(rho, 1-eps, 1+eps) A) + c_V (V - R)^2 - c_H H + c_P penalty ],
//   rho = exp(ln pi - ln pi_old).
// One autograd node whose forward and backward are float loops over the rows (the loss as tensor operations is
// ~45 operations and ~20 autograd nodes per minibatch, most of a small network's step). Its gradient is that of
// the tensor expression, ties included: where min's two sides are equal each gets half, and clip passes the
// gradient at its bounds. The sums run in double. tests/core/ppo_test.cpp holds the tensor expression it equals.
PpoLoss ppo_loss(const PpoSamples& s, const PpoSettings& settings);

// Means of the logged terms over an update's minibatch steps.
struct PpoStats {
  double policy = 0.0, value = 0.0, entropy = 0.0, clip_fraction = 0.0, approx_kl = 0.0;
  int64_t steps = 0;
};
// settings.epochs epochs of minibatch steps: loss_fn(minibatch) -> loss, backward, optional norm clip, step.
// The logged terms are averaged over the steps in double.
PpoStats ppo_update(const std::vector<int64_t>& counts, const PpoSettings& settings, torch::optim::Optimizer& optimizer,
                    const std::vector<torch::Tensor>& params, at::Generator& gen,
                    const std::function<PpoLoss(const Minibatch&)>& loss_fn);

}  // namespace msol::algos
