// Curves on a grid, normalised scores, rliable's aggregates with whole-seed bootstrap intervals, threshold crossing and area: see stats.h.
#include "exp/stats.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <tuple>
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

double sample_std(const std::vector<double>& v) {
  if (v.size() < 2) return kNaN;
  const double m = mean(v);
  double var = 0.0;
  for (double x : v) var += (x - m) * (x - m);
  return std::sqrt(var / double(v.size() - 1));
}

double mean(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double sum = 0.0;
  for (double x : v) sum += x;
  return sum / double(v.size());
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
      for (auto* col : {&out.median, &out.std, &out.low, &out.high, &out.iqm, &out.iqm_low, &out.iqm_high})
        col->push_back(kNaN);
      continue;
    }
    out.std.push_back(sample_std(at));
    std::vector<std::vector<double>> seeds;
    for (double v : at) seeds.push_back({v});
    const std::vector<IntervalEstimate> m = seed_bootstrap(seeds, [](const std::vector<double>& s) {
      return std::vector<double>{median(s), interquartile_mean(s)};
    });
    out.median.push_back(m[0].point);
    out.low.push_back(m[0].low);
    out.high.push_back(m[0].high);
    out.iqm.push_back(m[1].point);
    out.iqm_low.push_back(m[1].low);
    out.iqm_high.push_back(m[1].high);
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

uint64_t seed_draw_count(size_t n) {
  uint64_t count = 1;
  for (size_t i = 0; i < n; ++i) {
    if (count > std::numeric_limits<uint64_t>::max() / std::max<uint64_t>(1, n)) return std::numeric_limits<uint64_t>::max();
    count *= uint64_t(n);
  }
  return count;
}

bool seed_draws_exact(size_t n) { return seed_draw_count(n) <= kExactDraws; }

std::vector<std::vector<size_t>> seed_draws(size_t n, int resamples, uint64_t seed) {
  if (resamples < 1) throw std::invalid_argument("bootstrap: resamples must be at least 1");
  std::vector<std::vector<size_t>> draws;
  if (n == 0) return draws;
  if (seed_draws_exact(n)) {
    const uint64_t count = seed_draw_count(n);
    draws.reserve(size_t(count));
    for (uint64_t k = 0; k < count; ++k) {
      std::vector<size_t> d(n);
      uint64_t rest = k;
      for (size_t i = n; i-- > 0;) {  // the last seed the least significant digit
        d[i] = size_t(rest % n);
        rest /= n;
      }
      draws.push_back(std::move(d));
    }
    return draws;
  }
  std::mt19937_64 rng(seed);
  draws.resize(size_t(resamples), std::vector<size_t>(n));
  for (auto& d : draws)
    for (size_t i = 0; i < n; ++i) d[i] = uniform_index(rng, n);
  return draws;
}

IntervalEstimate percentile_interval(const std::vector<double>& sorted, double point, double confidence, bool exact) {
  if (!(confidence > 0.0 && confidence < 1.0)) throw std::invalid_argument("bootstrap: confidence in (0, 1)");
  IntervalEstimate e{point, kNaN, kNaN};
  if (sorted.empty()) return e;
  const double alpha = 1.0 - confidence;
  const size_t n = sorted.size();
  const auto quantile = [&](double q) {
    if (exact) {  // the smallest estimate with a share of at least q of the draws at or below it
      const double pos = std::ceil(q * double(n) - 1e-9);
      const size_t k = pos < 1.0 ? 0 : std::min(n - 1, size_t(pos) - 1);
      return sorted[k];
    }
    const double pos = q * double(n - 1);  // numpy's default: linear between order statistics
    const size_t lo = size_t(std::floor(pos));
    const size_t hi = std::min(lo + 1, n - 1);
    return sorted[lo] + (pos - double(lo)) * (sorted[hi] - sorted[lo]);
  };
  e.low = quantile(alpha / 2);
  e.high = quantile(1.0 - alpha / 2);
  return e;
}

namespace {

void check_rectangular(const std::vector<std::vector<double>>& scores, const char* what) {
  for (const auto& r : scores)
    if (r.size() != scores.front().size())
      throw std::invalid_argument(std::string(what) + ": every seed needs one score per task");
}

std::vector<double> flatten(const std::vector<std::vector<double>>& scores, const std::vector<size_t>& pick) {
  std::vector<double> out;
  for (size_t i : pick) out.insert(out.end(), scores[i].begin(), scores[i].end());
  return out;
}

}  // namespace

std::vector<IntervalEstimate> seed_bootstrap(const std::vector<std::vector<double>>& scores, const Statistic& statistic,
                                             double confidence, int resamples, uint64_t seed) {
  if (resamples < 1) throw std::invalid_argument("bootstrap: resamples must be at least 1");
  if (!(confidence > 0.0 && confidence < 1.0)) throw std::invalid_argument("bootstrap: confidence in (0, 1)");
  if (scores.empty() || scores.front().empty()) {
    const size_t k = statistic({}).size();
    return std::vector<IntervalEstimate>(k, IntervalEstimate{kNaN, kNaN, kNaN});
  }
  check_rectangular(scores, "bootstrap");
  std::vector<size_t> all(scores.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = i;
  const std::vector<double> points = statistic(flatten(scores, all));
  std::vector<IntervalEstimate> out;
  for (double p : points) out.push_back({p, kNaN, kNaN});
  if (scores.size() < 2) return out;
  // The draws depend on (n, resamples, seed) alone: kept for the next call (a curve asks at every grid point).
  thread_local std::map<std::tuple<size_t, int, uint64_t>, std::vector<std::vector<size_t>>> cache;
  const auto key = std::make_tuple(scores.size(), seed_draws_exact(scores.size()) ? 0 : resamples,
                                   seed_draws_exact(scores.size()) ? 0 : seed);
  auto it = cache.find(key);
  if (it == cache.end()) {
    if (cache.size() > 16) cache.clear();
    it = cache.emplace(key, seed_draws(scores.size(), resamples, seed)).first;
  }
  const auto& draws = it->second;
  std::vector<std::vector<double>> estimates(points.size(), std::vector<double>(draws.size()));
  for (size_t b = 0; b < draws.size(); ++b) {
    const std::vector<double> v = statistic(flatten(scores, draws[b]));
    for (size_t k = 0; k < points.size(); ++k) estimates[k][b] = v[k];
  }
  const bool exact = seed_draws_exact(scores.size());
  for (size_t k = 0; k < points.size(); ++k) {
    std::sort(estimates[k].begin(), estimates[k].end());
    out[k] = percentile_interval(estimates[k], points[k], confidence, exact);
  }
  return out;
}

IntervalEstimate iqm_with_interval(const std::vector<std::vector<double>>& scores, double confidence, int resamples,
                                   uint64_t seed) {
  return seed_bootstrap(scores, [](const std::vector<double>& v) { return std::vector<double>{interquartile_mean(v)}; },
                        confidence, resamples, seed)[0];
}

double optimality_gap(const std::vector<double>& scores, double gamma) {
  if (scores.empty()) return kNaN;
  double gap = 0.0;
  for (double s : scores) gap += std::max(0.0, gamma - s);
  return gap / double(scores.size());
}

ScoreAggregates score_aggregates(const std::vector<std::vector<double>>& scores, double confidence, int resamples,
                                 uint64_t seed) {
  const auto e = seed_bootstrap(
      scores,
      [](const std::vector<double>& v) {
        return std::vector<double>{median(v), interquartile_mean(v), mean(v), optimality_gap(v)};
      },
      confidence, resamples, seed);
  return {e[0], e[1], e[2], e[3]};
}

namespace {

// P(X > Y) with seed weights: wx[i] draws of X's seed i, wy[j] of Y's seed j; pair[i][j] the mean over tasks of
// the pair's Mann-Whitney term.
double weighted_improvement(const std::vector<std::vector<double>>& pair, const std::vector<double>& wx,
                            const std::vector<double>& wy) {
  double sum = 0.0, wsum = 0.0;
  for (size_t i = 0; i < wx.size(); ++i) {
    if (wx[i] == 0.0) continue;
    for (size_t j = 0; j < wy.size(); ++j) {
      sum += wx[i] * wy[j] * pair[i][j];
      wsum += wx[i] * wy[j];
    }
  }
  return sum / wsum;
}

}  // namespace

IntervalEstimate probability_of_improvement(const std::vector<std::vector<double>>& x,
                                            const std::vector<std::vector<double>>& y, double confidence, int resamples,
                                            uint64_t seed) {
  if (resamples < 1) throw std::invalid_argument("probability_of_improvement: resamples must be at least 1");
  if (!(confidence > 0.0 && confidence < 1.0))
    throw std::invalid_argument("probability_of_improvement: confidence in (0, 1)");
  if (x.empty() || y.empty() || x.front().empty()) return {kNaN, kNaN, kNaN};
  check_rectangular(x, "probability_of_improvement");
  check_rectangular(y, "probability_of_improvement");
  const size_t tasks = x.front().size();
  if (y.front().size() != tasks)
    throw std::invalid_argument("probability_of_improvement: both methods need the same tasks");
  const size_t nx = x.size(), ny = y.size();
  // The mean over tasks of 1 (X's seed i beats Y's seed j), 1/2 (a tie) or 0: averaging these over the pairs of
  // runs and then over tasks is the Mann-Whitney form averaged over tasks.
  std::vector<std::vector<double>> pair(nx, std::vector<double>(ny, 0.0));
  for (size_t i = 0; i < nx; ++i)
    for (size_t j = 0; j < ny; ++j) {
      double s = 0.0;
      for (size_t t = 0; t < tasks; ++t) s += x[i][t] > y[j][t] ? 1.0 : x[i][t] == y[j][t] ? 0.5 : 0.0;
      pair[i][j] = s / double(tasks);
    }
  IntervalEstimate e{weighted_improvement(pair, std::vector<double>(nx, 1.0), std::vector<double>(ny, 1.0)), kNaN, kNaN};
  if (nx < 2 || ny < 2) return e;
  const auto counts = [](const std::vector<size_t>& d, size_t n) {
    std::vector<double> w(n, 0.0);
    for (size_t i : d) w[i] += 1.0;
    return w;
  };
  const uint64_t cx = seed_draw_count(nx), cy = seed_draw_count(ny);
  const bool exact = cx <= kExactDraws && cy <= kExactDraws / cx;
  std::vector<double> estimates;
  if (exact) {
    const auto dx = seed_draws(nx), dy = seed_draws(ny);
    for (const auto& a : dx)
      for (const auto& b : dy) estimates.push_back(weighted_improvement(pair, counts(a, nx), counts(b, ny)));
  } else {
    std::mt19937_64 rng(seed);
    std::vector<size_t> a(nx), b(ny);
    estimates.reserve(size_t(resamples));
    for (int r = 0; r < resamples; ++r) {
      for (auto& i : a) i = uniform_index(rng, nx);
      for (auto& j : b) j = uniform_index(rng, ny);
      estimates.push_back(weighted_improvement(pair, counts(a, nx), counts(b, ny)));
    }
  }
  std::sort(estimates.begin(), estimates.end());
  return percentile_interval(estimates, e.point, confidence, exact);
}

std::vector<IntervalEstimate> performance_profile(const std::vector<std::vector<double>>& scores,
                                                  const std::vector<double>& taus, double confidence, int resamples,
                                                  uint64_t seed) {
  return seed_bootstrap(
      scores,
      [&taus](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        std::vector<double> out;
        for (double tau : taus) {
          if (v.empty()) {
            out.push_back(kNaN);
            continue;
          }
          const auto above = v.end() - std::upper_bound(v.begin(), v.end(), tau);
          out.push_back(double(above) / double(v.size()));
        }
        return out;
      },
      confidence, resamples, seed);
}

double evaluation_interval(const Curve& c) {
  std::vector<double> steps;
  for (size_t j = 1; j < c.frames.size(); ++j) steps.push_back(c.frames[j] - c.frames[j - 1]);
  return median(steps);
}

std::optional<double> frames_to_reach(const Curve& c, double threshold) {
  for (size_t j = 0; j < c.values.size(); ++j) {
    if (c.values[j] >= threshold) return c.frames[j];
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
