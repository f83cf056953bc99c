// The A2C loss of a flat actor-critic (Mnih et al. 2016), as the continuous flat baseline learns it: the policy
// gradient on n-step advantages, the value regression and an entropy bonus,
//   L = -mean(A ln pi(a|s)) + c_V mean((R - V)^2) - c_H mean(H),   A = R - V (no gradient through A).
#pragma once

#include <torch/torch.h>

namespace msol::algos {

struct A2cLoss {
  torch::Tensor total;                    // what is differentiated
  torch::Tensor policy, value, entropy;  // the three means, for logs
};

// log_prob, value, returns, entropy: [B] each.
A2cLoss a2c_loss(const torch::Tensor& log_prob, const torch::Tensor& value, const torch::Tensor& returns,
                 const torch::Tensor& entropy, double value_coef, double entropy_coef);

}  // namespace msol::algos
