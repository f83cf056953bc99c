// PPO as the optimiser of MSOL's posteriors (paper appendix B and algorithm 1): epochs of clipped-surrogate
// minibatch steps on one rollout, where the regularised reward R_reg = r + beta [ln p^L - ln q^L] +
// beta [ln p^T - ln q^T] depends on the posteriors being optimised and is therefore re-computed, with the GAE
// advantages and lambda-returns, before every epoch ("the advantage function must be updated after each
// epoch"). The sample's probability is the joint q^L(a|s,z) q^H(z|s)^b q^T(b|s,z_prev)^mask; the value,
// entropy and prior-distillation terms are those of the A2C loss (algos/msol.h).
#pragma once

#include <torch/torch.h>

#include <functional>
#include <vector>

#include "algos/msol.h"
#include "algos/msol_act.h"
#include "algos/ppo.h"
#include "models/hierarchical_policy.h"

namespace msol::algos {

// One rollout of the phase loop, time-major [S, N]; the N columns are task-major (task t owns N/T of them).
struct MsolRollout {
  int tasks = 1;
  torch::Tensor obs;                     // [S, N, K] int64 indices or [S, N, D] float
  torch::Tensor z_prev, z, a, b_tilde;   // int64 [S, N]
  torch::Tensor b, mask, reward, done;   // float [S, N]; reward: the environment's, + gamma V(s_T) at truncations
                                         // (valued when sampled; not re-computed)
  torch::Tensor last_obs, last_z_prev;   // the state after the rollout and its z_prev: [N, ...], [N]
  // The rollout's state tables, when they are still those of the current parameters (StateTableCache::current):
  // the A2C update reads the encoders' activations from them. Null: the update encodes its rows itself.
  const models::StateTables* tables = nullptr;
};

struct MsolPpoOptions {
  PpoSettings ppo;          // clip, epochs, minibatches, value_coef (c_V), normalize_advantages, max_grad_norm
  double gamma = 0.95, gae_lambda = 0.95;
  double beta = 0.0;               // of the regularised reward
  double entropy_coef = 0.0;       // lambda_H
  MsolCoefficients coef;    // hierarchical, learn_priors, prior (lambda_P)
  ActOptions act;                  // which termination prior the reward uses
  // Test seam: called before each epoch's minibatches with the regularised reward [S, N] it is based on.
  std::function<void(int epoch, const torch::Tensor& regularised_reward)> on_epoch;
};

// Means over the update's minibatch steps (scalar tensors, detached; read them once per metrics row).
struct MsolPpoStats {
  torch::Tensor value;  // 0.5 (V - R)^2, as the A2C loss logs it
  torch::Tensor policy, prior, entropy, clip_fraction, approx_kl, grad_norm;
};

// Advantages and lambda-returns under the policy's current parameters, task-major [T*S*E] rows.
struct MsolTargets {
  torch::Tensor regularised_reward;   // [S, N]
  torch::Tensor advantages, returns;  // task-major rows
  torch::Tensor log_q;                // the samples' log-probabilities (before the first epoch: PPO's old ones)
};
MsolTargets msol_targets(models::HierarchicalPolicyImpl& policy, const MsolRollout& rollout,
                         const MsolBatch& rows, const MsolPpoOptions& options);

// [S, T*E, ...] -> [T*S*E, ...]: the rows of a task contiguous, as the per-task heads need.
torch::Tensor to_task_major(const torch::Tensor& x, int tasks);
// The rollout's rows laid out task-major (returns left undefined).
MsolBatch task_major_rows(const MsolRollout& rollout);

MsolPpoStats msol_ppo_update(models::HierarchicalPolicyImpl& policy, const MsolRollout& rollout,
                             const MsolPpoOptions& options, torch::optim::Optimizer& optimizer,
                             const std::vector<torch::Tensor>& params, at::Generator& gen);

}  // namespace msol::algos
