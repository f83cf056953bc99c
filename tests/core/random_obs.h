// Random observations for a policy config, shared by the policy and sampler tests.
#pragma once

#include <torch/torch.h>

#include <vector>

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

}  // namespace msol::testing
