// Running observation statistics of a continuous-action network, kept as the network's buffers (obs_mean,
// obs_var, obs_count: checkpoints, `msol watch` and Python read them with it): standardise what the network sees,
// and merge the observations it is trained on into the statistics (algos/running_norm.h; SB3's VecNormalize).
#pragma once

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>

namespace msol::models {

class ObsNormalizer {
 public:
  ObsNormalizer() = default;  // disabled: normalize() returns its input, observe() does nothing
  // Registers the buffers on `owner` for `dim` columns, starting at mean 0, variance 1, count 1e-4.
  ObsNormalizer(torch::nn::Module& owner, int dim, double clip);
  bool enabled() const { return mean_.defined(); }
  // (raw - mean) / sqrt(var + 1e-8), clipped to +-clip, as a copy ([N, D] float); raw itself when disabled.
  at::Tensor normalize(const at::Tensor& raw) const;
  void observe(const at::Tensor& raw);

 private:
  at::Tensor mean_, var_, count_;  // double [D], [D], [1]
  int dim_ = 0;
  double clip_ = 10.0;
};

}  // namespace msol::models
