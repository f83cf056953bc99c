// Truncation bootstrap and k-step returns.
#include "algos/returns.h"

namespace msol::algos {

torch::Tensor bootstrap_truncated(const torch::Tensor& reward, const torch::Tensor& final_value,
                                  const torch::Tensor& truncated, double gamma) {
  return reward + gamma * final_value * truncated;
}

torch::Tensor n_step_returns(const torch::Tensor& rewards, const torch::Tensor& dones, const torch::Tensor& bootstrap,
                             double gamma) {
  const int64_t steps = rewards.size(0);
  torch::Tensor out = torch::empty_like(rewards);
  torch::Tensor g = bootstrap;
  for (int64_t t = steps - 1; t >= 0; --t) {
    g = rewards[t] + gamma * g * (1.0 - dones[t]);
    out[t].copy_(g);
  }
  return out;
}

}  // namespace msol::algos
