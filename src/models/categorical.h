// Sampling from a batch of categorical distributions given as log-probabilities, with an explicit generator
// (every method's sampler: MSOL's b, z and a, MLSH's masters and sub-policies, Option-Critic's actions).
#pragma once

#include <torch/torch.h>

namespace msol::models {

// The rows of logp within all the rows of one draw: a rank of a run across processes holds rows first ..
// first+B-1 of `total`, and draws the uniforms of every row (the same numbers as one process) to use its own.
struct RowSlice {
  int64_t first = 0, total = 0;  // total 0: logp's rows are all the rows
};

// One index per row of logp [B, K], by inverse CDF with one uniform draw per row (NaN rows give 0).
torch::Tensor sample_categorical(const torch::Tensor& logp, at::Generator& gen, RowSlice rows = {});

}  // namespace msol::models
