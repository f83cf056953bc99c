// Sampling from a batch of categorical distributions given as log-probabilities, with an explicit generator
// (every method's sampler: MSOL's b, z and a, MLSH's masters and sub-policies, Option-Critic's actions).
#pragma once

#include <torch/torch.h>

namespace msol::models {

// One index per row of logp [B, K], by inverse CDF with one uniform draw per row (NaN rows give 0).
torch::Tensor sample_categorical(const torch::Tensor& logp, at::Generator& gen);

}  // namespace msol::models
