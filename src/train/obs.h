// Observation tensors from the engine's contiguous buffers (no copy: views valid until the next step).
#pragma once

#include <torch/torch.h>

#include "envs/vec_env.h"

namespace msol::train {

inline torch::Tensor obs_view(const envs::VecEnv& env) {
  const int64_t n = env.num_envs();
  if (env.one_hot())
    return torch::from_blob(const_cast<int64_t*>(env.obs_index()), {n, env.spec().obs_active}, torch::kInt64);
  return torch::from_blob(const_cast<float*>(env.obs()), {n, env.spec().obs_dim}, torch::kFloat);
}

inline torch::Tensor final_obs_view(const envs::VecEnv& env) {
  const int64_t n = env.num_envs();
  if (env.one_hot())
    return torch::from_blob(const_cast<int64_t*>(env.final_obs_index()), {n, env.spec().obs_active}, torch::kInt64);
  return torch::from_blob(const_cast<float*>(env.final_obs()), {n, env.spec().obs_dim}, torch::kFloat);
}

inline torch::Tensor flags_view(const uint8_t* flags, int64_t n) {
  return torch::from_blob(const_cast<uint8_t*>(flags), {n}, torch::kUInt8).to(torch::kFloat);
}

}  // namespace msol::train
