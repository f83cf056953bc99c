// MSOL's two update strategies on one rollout, each with its own optimiser: A2C (k-step returns bootstrapped
// with V(s_{t+k}, z_{t+k-1}), the loss of appendix B, one clipped RMSprop step) and PPO (algos/msol_ppo.h:
// clipped-surrogate epochs with the regularised reward re-computed per epoch, Adam). MSOL, Distral and flat
// A2C are the same learner with either strategy.
#pragma once

#include <torch/torch.h>

#include <functional>
#include <memory>
#include <vector>

#include "algos/msol.h"
#include "algos/msol_act.h"
#include "algos/msol_ppo.h"
#include "models/hierarchical_policy.h"

namespace msol::algos {

// What one update needs besides the rollout: this update's coefficients and the rollout's targets.
struct MsolStep {
  double beta = 0.0;             // of the regularised reward (PPO re-computes it)
  MsolCoefficients coef;         // entropy = this update's lambda_H
  ActOptions act;                // which termination prior the reward uses
  torch::Tensor regularised_reward;  // [S, N] as sampled (A2C's reward)
  torch::Tensor bootstrap;           // [N] V(s_{t+k}, z_{t+k-1}) as sampled (A2C)
};

// Scalar tensors (detached): read them once per metrics row.
struct MsolUpdateStats {
  torch::Tensor value, policy, prior, entropy, grad_norm;
};

class MsolUpdater {
 public:
  virtual ~MsolUpdater() = default;
  virtual torch::optim::Optimizer& optimizer() = 0;
  virtual MsolUpdateStats update(models::HierarchicalPolicyImpl& policy, const MsolRollout& rollout,
                                 const MsolStep& step, at::Generator& gen) = 0;
};

struct A2cSettings {
  double lr = 1e-3, rms_alpha = 0.99, rms_eps = 5e-5, max_grad_norm = 0.5, gamma = 0.95;
  // A run across processes: sums the parameters' gradients over the ranks after backward, before the clip
  // (dist/distributed.h); empty in one process.
  std::function<void(const std::vector<torch::Tensor>& params)> reduce_gradients;
};
std::unique_ptr<MsolUpdater> make_a2c_updater(std::vector<torch::Tensor> params, const A2cSettings& settings);

// options: everything but the per-update beta, entropy, coefficients and act (taken from MsolStep).
std::unique_ptr<MsolUpdater> make_ppo_updater(std::vector<torch::Tensor> params, double lr, double adam_eps,
                                              const MsolPpoOptions& options);

}  // namespace msol::algos
