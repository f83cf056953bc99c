// Curves on a grid, IQM and its stratified bootstrap, threshold crossing and area: see stats.h.
#include "exp/stats.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

namespace msol::exp {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

std::vector<double> common_grid(const std::vector<Curve>& curves) {
  std::vector<double> grid;
  for (const Curve& c : curves) grid.insert(grid.end(), c.frames.begin(), c.frames.end());
  std::sort(grid.begin(), grid.end());
  grid.erase(std::unique(grid.begin(), grid.end()), grid.end());
  return grid;
}

std::optional<double> value_at(const Curve& c, double x) {
  if (c.frames.empty() || x < c.frames.front() || x > c.frames.back()) return std::nullopt;
  const auto hi = std::lower_bound(c.frames.begin(), c.frames.end(), x);
  const size_t j = size_t(hi - c.frames.begin());
  if (c.frames[j] == x || j == 0) return c.values[j];
  const double x0 = c.frames[j - 1], x1 = c.frames[j];
  const double w = (x - x0) / (x1 - x0);
  return c.values[j - 1] + w * (c.values[j] - c.values[j - 1]);
}

double median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double population_std(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double mean = 0.0;
  for (double x : v) mean += x;
  mean /= double(v.size());
  double var = 0.0;
  for (double x : v) var += (x - mean) * (x - mean);
  return std::sqrt(var / double(v.size()));
}

AggregateCurve aggregate(const std::vector<Curve>& curves, const std::vector<double>& grid) {
  AggregateCurve out;
  out.frames = grid;
  for (double x : grid) {
    std::vector<double> at;
    for (const Curve& c : curves)
      if (const auto v = value_at(c, x)) at.push_back(*v);
    out.runs.push_back(int(at.size()));
    if (at.empty()) {
      out.median.push_back(kNaN);
      out.std.push_back(kNaN);
      continue;
    }
    out.std.push_back(population_std(at));
    out.median.push_back(median(at));
  }
  return out;
}

double interquartile_mean(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const size_t cut = v.size() / 4;
  double sum = 0.0;
  for (size_t i = cut; i < v.size() - cut; ++i) sum += v[i];
  return sum / double(v.size() - 2 * cut);
}

IntervalEstimate iqm_with_interval(const std::vector<std::vector<double>>& scores, double confidence, int resamples,
                                   uint64_t seed) {
  if (scores.empty() || scores.front().empty()) return {kNaN, kNaN, kNaN};
  const size_t runs = scores.size(), tasks = scores.front().size();
  for (const auto& r : scores)
    if (r.size() != tasks) throw std::invalid_argument("iqm_with_interval: every run needs one score per task");
  std::vector<double> all;
  for (const auto& r : scores) all.insert(all.end(), r.begin(), r.end());
  IntervalEstimate e;
  e.point = interquartile_mean(all);
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, runs - 1);
  std::vector<double> estimates(static_cast<size_t>(resamples));
  std::vector<double> sample(runs * tasks);
  for (int b = 0; b < resamples; ++b) {
    size_t k = 0;
    for (size_t t = 0; t < tasks; ++t)
      for (size_t r = 0; r < runs; ++r) sample[k++] = scores[pick(rng)][t];
    estimates[size_t(b)] = interquartile_mean(sample);
  }
  std::sort(estimates.begin(), estimates.end());
  // Percentiles with numpy's default linear interpolation between order statistics.
  const auto percentile = [&estimates](double q) {
    const double pos = q * double(estimates.size() - 1);
    const size_t lo = size_t(std::floor(pos));
    const size_t hi = std::min(lo + 1, estimates.size() - 1);
    return estimates[lo] + (pos - double(lo)) * (estimates[hi] - estimates[lo]);
  };
  const double alpha = 1.0 - confidence;
  e.low = percentile(alpha / 2);
  e.high = percentile(1.0 - alpha / 2);
  return e;
}

std::optional<double> frames_to_reach(const Curve& c, double threshold) {
  for (size_t j = 0; j < c.values.size(); ++j) {
    if (c.values[j] < threshold) continue;
    if (j == 0) return c.frames[0];
    const double v0 = c.values[j - 1], v1 = c.values[j];
    return c.frames[j - 1] + (threshold - v0) / (v1 - v0) * (c.frames[j] - c.frames[j - 1]);
  }
  return std::nullopt;
}

double normalised_auc(const Curve& c) {
  if (c.values.empty()) return kNaN;
  if (c.values.size() == 1) return c.values[0];
  double area = 0.0;
  for (size_t j = 1; j < c.values.size(); ++j)
    area += 0.5 * (c.values[j] + c.values[j - 1]) * (c.frames[j] - c.frames[j - 1]);
  return area / (c.frames.back() - c.frames.front());
}

}  // namespace msol::exp
