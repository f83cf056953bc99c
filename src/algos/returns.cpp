// Truncation bootstrap and k-step returns.
#include "algos/returns.h"

#include <vector>

namespace msol::algos {

torch::Tensor bootstrap_truncated(const torch::Tensor& reward, const torch::Tensor& final_value,
                                  const torch::Tensor& truncated, double gamma) {
  return reward + gamma * final_value * truncated;
}

torch::Tensor n_step_returns(const torch::Tensor& rewards, const torch::Tensor& dones, const torch::Tensor& bootstrap,
                             double gamma) {
  const int64_t steps = rewards.size(0);
  const bool differentiable = torch::GradMode::is_enabled() &&
                              (rewards.requires_grad() || dones.requires_grad() || bootstrap.requires_grad());
  if (!differentiable && rewards.dim() == 2 && rewards.scalar_type() == torch::kFloat &&
      dones.scalar_type() == torch::kFloat && bootstrap.scalar_type() == torch::kFloat &&
      dones.sizes() == rewards.sizes() && bootstrap.dim() == 1 && bootstrap.size(0) == rewards.size(1)) {
    // The loop below, row by row in floats: r + (g * gamma) * (1 - done), rounded as the tensor operations round.
    const torch::Tensor r_t = rewards.contiguous(), d_t = dones.contiguous();
    const int64_t n = rewards.size(1);
    torch::Tensor out = torch::empty({steps, n});
    std::vector<float> g(static_cast<size_t>(n));
    const auto boot = bootstrap.accessor<float, 1>();
    for (int64_t i = 0; i < n; ++i) g[size_t(i)] = boot[i];
    const float gm = float(gamma), *r = r_t.data_ptr<float>(), *d = d_t.data_ptr<float>();
    float* o = out.data_ptr<float>();
    for (int64_t t = steps - 1; t >= 0; --t)
      for (int64_t i = 0; i < n; ++i) {
        float& gi = g[size_t(i)];
        gi = r[t * n + i] + (gi * gm) * (1.0f - d[t * n + i]);
        o[t * n + i] = gi;
      }
    return out;
  }
  torch::Tensor out = torch::empty_like(rewards);
  torch::Tensor g = bootstrap;
  for (int64_t t = steps - 1; t >= 0; --t) {
    g = rewards[t] + gamma * g * (1.0 - dones[t]);
    out[t].copy_(g);
  }
  return out;
}

}  // namespace msol::algos
