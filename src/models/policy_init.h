// The policy's initialisation, shared by its encoder, heads and priors: orthogonal weights with the gains of
// REFERENCE.md section 2, zero biases, and parameter copies between modules of the same layout.
#pragma once

#include <torch/torch.h>

#include <cmath>

namespace msol::models::init {

inline const double kEncoderGain = std::sqrt(2.0);
inline constexpr double kPolicyGain = 0.01;
inline constexpr double kValueGain = 1.0;

// Orthogonal [out, in] weight with the given gain, zero bias (REFERENCE.md section 2).
inline void init_linear(torch::nn::Linear& l, double gain) {
  torch::NoGradGuard g;
  torch::nn::init::orthogonal_(l->weight, gain);
  torch::nn::init::zeros_(l->bias);
}

inline torch::Tensor orthogonal(int64_t out, int64_t in, double gain) {
  torch::Tensor w = torch::empty({out, in});
  torch::nn::init::orthogonal_(w, gain);
  return w;
}

inline void copy_parameters(torch::nn::Module& from, torch::nn::Module& to) {
  torch::NoGradGuard g;
  auto src = from.named_parameters(true);
  for (auto& p : to.named_parameters(true)) p.value().copy_(src[p.key()]);
}

}  // namespace msol::models::init
