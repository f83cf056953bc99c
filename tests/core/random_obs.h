// Random observations and MSOL batches for a policy config, shared by the policy, sampler and loss tests.
#pragma once

#include <torch/torch.h>

#include <vector>

#include "algos/msol.h"
#include "models/hierarchical_policy.h"

namespace msol::testing {

// Valid one-hot index lists: like the environments' (state, last action) layout, the hot entries of a row lie in
// disjoint ranges, so they never coincide. Dense configs get N(0, 1) rows.
inline torch::Tensor random_obs(const models::PolicyConfig& c, int64_t rows) {
  if (c.obs_active == 0) return torch::randn({rows, c.obs_dim});
  const int64_t span = c.obs_dim / c.obs_active;
  std::vector<torch::Tensor> cols;
  for (int k = 0; k < c.obs_active; ++k) cols.push_back(torch::randint(k * span, (k + 1) * span, {rows}, torch::kInt64));
  return torch::stack(cols, 1);
}

// A batch of the A2C loss with random rows: one-hot configs get state indices (one hot entry), dense ones N(0, 1).
inline algos::MsolBatch random_batch(const models::PolicyConfig& c, int options, int64_t rows) {
  algos::MsolBatch b;
  b.obs = c.obs_active == 0 ? torch::randn({rows, c.obs_dim})
                            : torch::randint(0, c.obs_dim, {rows, 1}, torch::kInt64);
  b.z_prev = torch::randint(0, options + 1, {rows}, torch::kInt64);  // includes "no option"
  b.mask = (b.z_prev < options).to(torch::kFloat);
  b.b = torch::maximum((torch::rand({rows}) < 0.4).to(torch::kFloat), 1.0 - b.mask);
  b.z = torch::randint(0, options, {rows}, torch::kInt64);
  b.a = torch::randint(0, c.num_actions, {rows}, torch::kInt64);
  b.b_tilde = torch::randint(0, 2, {rows}, torch::kInt64);
  b.returns = torch::randn({rows});
  return b;
}

}  // namespace msol::testing
