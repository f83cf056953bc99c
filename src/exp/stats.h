// The statistics of an experiment over seeds: learning curves put on a common frames grid (median and standard
// deviation at each point, from the runs that reach it), and per-method scores: final return, frames to reach a
// threshold, area under the curve, and the interquartile mean with a stratified-bootstrap confidence interval
// (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice", the rliable practice).
#pragma once

#include <cstdint>
#include <optional>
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

double median(std::vector<double> v);
// Population standard deviation (ddof 0); NaN for no values.
double population_std(const std::vector<double>& v);
// The mean of the middle half: sort, drop floor(n/4) values from each end (scipy.stats.trim_mean(x, 0.25)).
double interquartile_mean(std::vector<double> v);

// scores[r][t]: the score of run r on task t (runs x tasks). The IQM over every score, and its percentile
// interval from `resamples` stratified bootstrap samples: each sample draws, for every task independently, as
// many runs as there are, with replacement (rliable's StratifiedBootstrap). Deterministic for a seed.
struct IntervalEstimate {
  double point = 0.0, low = 0.0, high = 0.0;
};
IntervalEstimate iqm_with_interval(const std::vector<std::vector<double>>& scores, double confidence = 0.95,
                                   int resamples = 2000, uint64_t seed = 0);

// The first frame at which the curve reaches `threshold` (the crossing interpolated linearly between two
// evaluations; the first point if it already does); nullopt if it never does.
std::optional<double> frames_to_reach(const Curve& c, double threshold);
// The curve's mean value over its frames: the trapezoid area divided by the frames spanned (the value itself
// for a single point). Comparable between runs of different budgets.
double normalised_auc(const Curve& c);

}  // namespace msol::exp
