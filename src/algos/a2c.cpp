// The flat A2C loss (a2c.h).
#include "algos/a2c.h"

namespace msol::algos {

A2cLoss a2c_loss(const torch::Tensor& log_prob, const torch::Tensor& value, const torch::Tensor& returns,
                 const torch::Tensor& entropy, double value_coef, double entropy_coef) {
  A2cLoss out;
  const torch::Tensor advantage = returns - value.detach();
  out.policy = -(log_prob * advantage).mean();
  out.value = (returns - value).square().mean();
  out.entropy = entropy.mean();
  out.total = out.policy + value_coef * out.value - entropy_coef * out.entropy;
  return out;
}

}  // namespace msol::algos
