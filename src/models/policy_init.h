// The policy's initialisation, shared by its encoder, heads and priors: orthogonal weights with the gains of
// docs/FIDELITY.md, "The construction we follow", zero biases, and parameter copies between modules of the same layout; for the Gaussian
// networks, uniform fan-in draws from an explicit generator and parameters registered once, replaced in place.
#pragma once

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace msol::models::init {

inline const double kEncoderGain = std::sqrt(2.0);
inline constexpr double kPolicyGain = 0.01;
inline constexpr double kValueGain = 1.0;

// Orthogonal [out, in] weight with the given gain, zero bias (docs/FIDELITY.md, "The construction we follow").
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

// Uniform in +-gain / sqrt(fan_in), drawn from `gen`.
inline torch::Tensor uniform_fan_in(at::IntArrayRef sizes, int64_t fan_in, double gain, at::Generator& gen) {
  const double bound = gain / std::sqrt(double(fan_in));
  return (torch::rand(sizes, gen) * 2.0 - 1.0) * bound;
}

// An [rows, cols] orthogonal matrix times `gain` drawn from `gen`, as torch.nn.init.orthogonal_ makes it: the Q
// of a normal matrix's QR, its columns' signs set by R's diagonal (transposed when rows < cols).
inline torch::Tensor orthogonal_from(int64_t rows, int64_t cols, double gain, at::Generator& gen) {
  const int64_t big = std::max(rows, cols), small = std::min(rows, cols);
  const torch::Tensor a = torch::randn({big, small}, gen);
  auto [q, r] = torch::linalg_qr(a);
  q = q * torch::sign(torch::diagonal(r)).unsqueeze(0);
  if (rows < cols) q = q.t();
  return (gain * q).contiguous();
}

// A parameter registered once: later calls (a transfer's heads for another number of tasks) replace its data and
// keep the tensor, which the module and the caller's handles share. The dictionary named_parameters() returns is
// a temporary, so the tensor is copied out of it (a reference into it would dangle).
inline torch::Tensor put_parameter(torch::nn::Module& module, const std::string& name, torch::Tensor value) {
  auto params = module.named_parameters(false);
  if (const torch::Tensor* existing = params.find(name)) {
    torch::NoGradGuard no_grad;
    torch::Tensor p = *existing;
    p.set_data(value);
    // The old value's gradient belongs to it (and may not have the new shape: fresh heads for another number of
    // tasks); the next backward starts the new value's.
    p.mutable_grad() = torch::Tensor();
    return p;
  }
  return module.register_parameter(name, value);
}

}  // namespace msol::models::init
