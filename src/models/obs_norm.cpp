// The observation normaliser's buffers and its two row operations (obs_norm.h).
#include "models/obs_norm.h"

#include <torch/torch.h>

#include "algos/running_norm.h"

namespace msol::models {
namespace {
constexpr double kObsEpsilon = 1e-8;
}  // namespace

ObsNormalizer::ObsNormalizer(torch::nn::Module& owner, int dim, double clip) : dim_(dim), clip_(clip) {
  const auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  mean_ = owner.register_buffer("obs_mean", torch::zeros({dim}, f64));
  var_ = owner.register_buffer("obs_var", torch::ones({dim}, f64));
  count_ = owner.register_buffer("obs_count", torch::full({1}, 1e-4, f64));
}

at::Tensor ObsNormalizer::normalize(const at::Tensor& raw) const {
  if (!enabled()) return raw;
  const at::Tensor in = raw.contiguous();
  at::Tensor out = torch::empty_like(in);
  algos::standardize(mean_.data_ptr<double>(), var_.data_ptr<double>(), dim_, kObsEpsilon, clip_, in.data_ptr<float>(),
                     in.size(0), out.data_ptr<float>());
  return out;
}

void ObsNormalizer::observe(const at::Tensor& raw) {
  if (!enabled()) return;
  const at::Tensor in = raw.contiguous();
  algos::merge_moments(mean_.data_ptr<double>(), var_.data_ptr<double>(), count_.data_ptr<double>(), dim_,
                       in.data_ptr<float>(), in.size(0));
}

}  // namespace msol::models
