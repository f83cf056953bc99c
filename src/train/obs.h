// Observation tensors from the engine's contiguous buffers (no copy: views valid until the next step), and
// dense observations for the networks that take them (MLSH, Option-Critic).
#pragma once

#include <torch/torch.h>

#include <cstring>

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

// Dense observations of every env ([N, obs_dim] floats), also for one-hot envs.
inline void write_dense_obs(const envs::VecEnv& env, float* out) { env.write_dense_obs(out); }
// The dense last observation of env i's episode that ended at the last step.
inline void write_dense_final_obs(const envs::VecEnv& env, int i, float* out) {
  const envs::EnvSpec& s = env.spec();
  if (!env.one_hot()) {
    std::memcpy(out, env.final_obs() + size_t(i) * size_t(s.obs_dim), size_t(s.obs_dim) * sizeof(float));
    return;
  }
  std::memset(out, 0, size_t(s.obs_dim) * sizeof(float));
  const int64_t* idx = env.final_obs_index() + size_t(i) * size_t(s.obs_active);
  for (int k = 0; k < s.obs_active; ++k) out[idx[k]] = 1.0f;
}

}  // namespace msol::train
