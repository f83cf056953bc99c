// Running observation and reward normalisation (running_norm.h).
#include "algos/running_norm.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace msol::algos {

void merge_moments(double* mean, double* var, double* count, int dim, const float* rows, int64_t n) {
  if (n <= 0) return;
  const size_t d = size_t(dim);
  const double nb = double(n), total = *count + nb;
  for (size_t j = 0; j < d; ++j) {
    double m = 0.0;
    for (int64_t i = 0; i < n; ++i) m += double(rows[size_t(i) * d + j]);
    m /= nb;
    double v = 0.0;
    for (int64_t i = 0; i < n; ++i) {
      const double e = double(rows[size_t(i) * d + j]) - m;
      v += e * e;
    }
    v /= nb;
    const double delta = m - mean[j];
    const double m2 = var[j] * *count + v * nb + delta * delta * *count * nb / total;
    mean[j] += delta * nb / total;
    var[j] = m2 / total;
  }
  *count = total;
}

void standardize(const double* mean, const double* var, int dim, double eps, double clip, const float* rows, int64_t n,
                 float* out) {
  const size_t d = size_t(dim), total = size_t(n) * d;
  for (size_t j = 0; j < d; ++j) {
    const double mu = mean[j], inv = 1.0 / std::sqrt(var[j] + eps);
    for (size_t i = j; i < total; i += d) out[i] = float(std::clamp((double(rows[i]) - mu) * inv, -clip, clip));
  }
}

RewardScaler::RewardScaler(int envs, double gamma, double clip, double epsilon)
    : gamma_(gamma), clip_(clip), epsilon_(epsilon), returns_(size_t(envs), 0.0), scratch_(size_t(envs)) {}

void RewardScaler::scale(float* rewards, const float* done) {
  const size_t n = returns_.size();
  for (size_t e = 0; e < n; ++e) {
    returns_[e] = returns_[e] * gamma_ + double(rewards[e]);
    scratch_[e] = float(returns_[e]);
  }
  merge_moments(&mean_, &var_, &count_, 1, scratch_.data(), int64_t(n));
  const double inv = 1.0 / std::sqrt(var_ + epsilon_);
  for (size_t e = 0; e < n; ++e) {
    rewards[e] = float(std::clamp(double(rewards[e]) * inv, -clip_, clip_));
    if (done[e] != 0.0f) returns_[e] = 0.0;
  }
}

double RewardScaler::return_std() const { return std::sqrt(var_ + epsilon_); }

std::vector<double> RewardScaler::state() const {
  std::vector<double> s = {mean_, var_, count_};
  s.insert(s.end(), returns_.begin(), returns_.end());
  return s;
}

void RewardScaler::load_state(const std::vector<double>& s) {
  if (s.size() != 3 + returns_.size())
    throw std::invalid_argument(fmt::format("reward scaling state has {} values, expected {} ({} envs)", s.size(),
                                            3 + returns_.size(), returns_.size()));
  for (size_t i = 0; i < s.size(); ++i)
    if (!std::isfinite(s[i])) throw std::invalid_argument(fmt::format("reward scaling state value {} is not finite", i));
  if (s[1] < 0.0 || s[2] <= 0.0) throw std::invalid_argument("reward scaling state: negative variance or count");
  mean_ = s[0];
  var_ = s[1];
  count_ = s[2];
  std::copy(s.begin() + 3, s.end(), returns_.begin());
}

}  // namespace msol::algos
