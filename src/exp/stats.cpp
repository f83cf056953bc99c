// Curves on a grid, normalised scores, IQM and its stratified bootstrap, threshold crossing and area: see stats.h.
#include "exp/stats.h"

#include <algorithm>
#include <cmath>
#include <limits>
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

bool ScoreScale::valid() const { return std::isfinite(floor) && std::isfinite(optimum) && optimum > floor; }

double ScoreScale::score(double ret) const { return valid() ? (ret - floor) / (optimum - floor) : kNaN; }

Curve normalised(const Curve& c, const ScoreScale& scale) {
  Curve out{c.frames, {}};
  for (double v : c.values) out.values.push_back(scale.score(v));
  return out;
}

size_t uniform_index(std::mt19937_64& rng, size_t n) {
  if (n == 0) throw std::invalid_argument("uniform_index: empty range");
  // The largest multiple of n that fits: draws at or above it would favour the small indices.
  const uint64_t range = uint64_t(n);
  const uint64_t limit = std::numeric_limits<uint64_t>::max() - std::numeric_limits<uint64_t>::max() % range;
  uint64_t x = rng();
  while (x >= limit) x = rng();
  return size_t(x % range);
}

IntervalEstimate iqm_with_interval(const std::vector<std::vector<double>>& scores, double confidence, int resamples,
                                   uint64_t seed) {
  if (resamples < 1) throw std::invalid_argument("iqm_with_interval: resamples must be at least 1");
  if (!(confidence > 0.0 && confidence < 1.0)) throw std::invalid_argument("iqm_with_interval: confidence in (0, 1)");
  if (scores.empty() || scores.front().empty()) return {kNaN, kNaN, kNaN};
  const size_t runs = scores.size(), tasks = scores.front().size();
  for (const auto& r : scores)
    if (r.size() != tasks) throw std::invalid_argument("iqm_with_interval: every run needs one score per task");
  std::vector<double> all;
  for (const auto& r : scores) all.insert(all.end(), r.begin(), r.end());
  IntervalEstimate e{interquartile_mean(all), kNaN, kNaN};
  if (runs < 2) return e;
  std::mt19937_64 rng(seed);
  std::vector<double> estimates(static_cast<size_t>(resamples));
  std::vector<double> sample(runs * tasks);
  for (int b = 0; b < resamples; ++b) {
    size_t k = 0;
    for (size_t t = 0; t < tasks; ++t)
      for (size_t r = 0; r < runs; ++r) sample[k++] = scores[uniform_index(rng, runs)][t];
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

Proportion wilson_interval(int k, int n, double z) {
  if (n <= 0 || k < 0 || k > n) return {k, n, kNaN, kNaN};
  const double p = double(k) / n, z2 = z * z;
  const double centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
  const double half = z * std::sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / (1.0 + z2 / n);
  return {k, n, std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

ReachSummary summarise_reach(const std::vector<std::optional<double>>& per_seed) {
  ReachSummary out;
  std::vector<double> frames;
  for (const auto& f : per_seed) {
    frames.push_back(f ? *f : std::numeric_limits<double>::infinity());
    if (f) ++out.reached;
  }
  out.seeds = int(per_seed.size());
  const double m = median(frames);
  if (std::isfinite(m)) out.median = m;
  return out;
}

double mean_over_span(const Curve& c, double from, double to) {
  if (!(to > from)) return to == from ? value_at(c, from).value_or(kNaN) : kNaN;
  const auto a = value_at(c, from), b = value_at(c, to);
  if (!a || !b) return kNaN;
  std::vector<double> xs = {from}, ys = {*a};
  for (size_t j = 0; j < c.frames.size(); ++j)
    if (c.frames[j] > from && c.frames[j] < to) {
      xs.push_back(c.frames[j]);
      ys.push_back(c.values[j]);
    }
  xs.push_back(to);
  ys.push_back(*b);
  double area = 0.0;
  for (size_t j = 1; j < xs.size(); ++j) area += 0.5 * (ys[j] + ys[j - 1]) * (xs[j] - xs[j - 1]);
  return area / (to - from);
}

}  // namespace msol::exp
