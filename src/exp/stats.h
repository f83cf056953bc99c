// The statistics of an experiment over seeds: learning curves put on a common frames grid (median and standard
// deviation at each point, from the runs that reach it), normalised scores (0 at the family's floor, 1 at the
// optimum of the run's own evaluation starts), frames to reach a score counted over every seed (a seed that never
// reaches it counts as never), the area under a curve over a common span, and the interquartile mean with a
// stratified-bootstrap confidence interval (Agarwal et al. 2021, "Deep RL at the edge of the statistical
// precipice", the rliable practice).
#pragma once

#include <cstdint>
#include <optional>
#include <random>
#include <vector>

namespace msol::exp {

// One run's learning curve: evaluation returns at increasing frames per task.
struct Curve {
  std::vector<double> frames, values;
};

// A curve of several runs on a grid. At each grid point only the runs whose curve covers it (first <= x <=
// last frame) count; between two evaluations a run's value is interpolated linearly, never extrapolated.
struct AggregateCurve {
  std::vector<double> frames;
  std::vector<double> median, std;  // NaN where no run covers the point
  std::vector<int> runs;            // how many runs cover each point
};

// The sorted union of every run's frames: for runs of one config, exactly their evaluation points.
std::vector<double> common_grid(const std::vector<Curve>& curves);
// The value of `c` at `x`, linearly interpolated; nullopt outside [first, last] frame.
std::optional<double> value_at(const Curve& c, double x);
// Median (mean of the two middle values for an even count) and population standard deviation (as numpy's
// default, ddof 0, which the paper's plotting used) over the runs covering each grid point.
AggregateCurve aggregate(const std::vector<Curve>& curves, const std::vector<double>& grid);

// Median of the values; +infinity sorts last, so a median of values half or more of which are infinite is infinite.
double median(std::vector<double> v);
// Population standard deviation (ddof 0); NaN for no values.
double population_std(const std::vector<double>& v);
// The mean of the middle half: sort, drop floor(n/4) values from each end (scipy.stats.trim_mean(x, 0.25)).
double interquartile_mean(std::vector<double> v);

// Where a return lies between a floor (the family's return of never succeeding: Taxi's -0.1 per step over the
// time limit, Moving Bandits' 0) and the optimum of the same evaluation starts: 0 at the floor, 1 at the optimum.
// The scale needs optimum > floor; otherwise (no oracle, say) every score is NaN.
struct ScoreScale {
  double floor = 0.0, optimum = 0.0;
  bool valid() const;
  double score(double ret) const;  // (ret - floor) / (optimum - floor)
};
Curve normalised(const Curve& c, const ScoreScale& scale);

// An index uniform in [0, n) from a 64-bit engine, by rejection (no modulo bias), so that a bootstrap gives the
// same draws with every standard library (std::uniform_int_distribution's algorithm is not specified).
size_t uniform_index(std::mt19937_64& rng, size_t n);

// scores[r][t]: the score of run r on task t (runs x tasks). The IQM over every score, and its percentile
// interval from `resamples` (>= 1) stratified bootstrap samples: each sample draws, for every task
// independently, as many runs as there are, with replacement (rliable's StratifiedBootstrap, whose default is
// 50,000). Deterministic for a seed. With fewer than 2 runs the interval is NaN (a resample of one run is that
// run: no interval can be read from it); with none, the point too.
struct IntervalEstimate {
  double point = 0.0, low = 0.0, high = 0.0;
};
constexpr int kBootstrapResamples = 50000;
IntervalEstimate iqm_with_interval(const std::vector<std::vector<double>>& scores, double confidence = 0.95,
                                   int resamples = kBootstrapResamples, uint64_t seed = 0);

// The first frame at which the curve reaches `threshold` (the crossing interpolated linearly between two
// evaluations; the first point if it already does); nullopt if it never does.
std::optional<double> frames_to_reach(const Curve& c, double threshold);

// Frames to a threshold over every finished seed: a seed that never reaches it counts as never (infinite), so
// the median is "never" (nullopt) when half or more of the seeds do not reach it.
struct ReachSummary {
  std::optional<double> median;  // nullopt: never (or no seeds)
  int reached = 0, seeds = 0;
};
ReachSummary summarise_reach(const std::vector<std::optional<double>>& per_seed);

// A binomial proportion k/n with its Wilson score interval (95% by default, z = 1.96): how sure a fraction of
// seeds is. NaN for n = 0.
struct Proportion {
  int k = 0, n = 0;
  double low = 0.0, high = 0.0;
};
Proportion wilson_interval(int k, int n, double z = 1.959963984540054);

// The curve's mean value over its frames: the trapezoid area divided by the frames spanned (the value itself
// for a single point).
double normalised_auc(const Curve& c);
// The curve's mean value over [from, to] (linear interpolation between evaluations), so that runs with other
// evaluation intervals and budgets compare over one span; NaN unless the curve covers the whole span.
double mean_over_span(const Curve& c, double from, double to);

}  // namespace msol::exp
