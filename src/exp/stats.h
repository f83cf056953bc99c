// The statistics of an experiment over seeds: learning curves put on a common frames grid (median and standard
// deviation at each point, from the runs that reach it), normalised scores (0 at the family's floor, 1 at the
// optimum of the run's own evaluation starts), frames to reach a score counted over every seed (a seed that never
// reaches it counts as never), the area under a curve over a common span, and the interquartile mean with a
// whole-seed bootstrap confidence interval, and rliable's other measures: median, mean, optimality gap, probability
// of improvement and performance profiles (Agarwal et al. 2021, "Deep RL at the edge of the statistical
// precipice"), each interval resampling whole seeds (docs/EXPERIMENTS.md, "Statistics").
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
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
  std::vector<double> median, std;  // NaN where no run covers the point; std: the sample std (ddof 1)
  std::vector<double> low, high;    // the median's 95% whole-seed bootstrap interval (NaN below 2 runs)
  std::vector<double> iqm, iqm_low, iqm_high;  // the interquartile mean over the runs with its interval (the same draws)
  std::vector<int> runs;            // how many runs cover each point
};

// The sorted union of every run's frames: for runs of one config, exactly their evaluation points.
std::vector<double> common_grid(const std::vector<Curve>& curves);
// The value of `c` at `x`, linearly interpolated; nullopt outside [first, last] frame.
std::optional<double> value_at(const Curve& c, double x);
// Median (mean of the two middle values for an even count), sample standard deviation (ddof 1), the IQM, and the
// median's and the IQM's bootstrap intervals over the runs (one a seed) covering each grid point.
AggregateCurve aggregate(const std::vector<Curve>& curves, const std::vector<double>& grid);

// Median of the values; +infinity sorts last, so a median of values half or more of which are infinite is infinite.
double median(std::vector<double> v);
// Population standard deviation (ddof 0); NaN for no values.
double population_std(const std::vector<double>& v);
// Sample standard deviation (ddof 1, numpy's std(ddof=1)); NaN for fewer than 2 values.
double sample_std(const std::vector<double>& v);
double mean(const std::vector<double>& v);  // NaN for no values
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

// scores[r][t]: the score of seed r's run on task t (seeds x tasks; one multitask run covers every task of a
// seed, so the seed is the unit that is resampled). Every interval below is a percentile interval of a bootstrap
// over whole seeds: a draw takes as many seeds as there are, with replacement, and every task of a drawn seed comes
// along. Where the number of distinct ordered draws, n^n for n seeds, is at most kExactDraws (n <= 5) every draw is
// enumerated once (exact: 4 draws of 2 seeds, 27 of 3, 256 of 4, 3125 of 5) and the interval is read from that
// distribution (its quantiles: the smallest estimate whose share of draws at or below it reaches the level); with
// more seeds `resamples` draws are made from mt19937_64(seed), each taking its n indices in turn with
// uniform_index, and the interval is numpy's default linearly interpolated percentile of the sorted estimates.
// With fewer than 2 seeds the interval is NaN (a draw of one seed is that seed: no interval can be read from it);
// with none, the point too.
struct IntervalEstimate {
  double point = 0.0, low = 0.0, high = 0.0;
};
constexpr int kBootstrapResamples = 50000;   // rliable's default number of bootstrap replicates
constexpr uint64_t kExactDraws = 3125;       // 5^5: up to 5 seeds every draw is enumerated

// n^n, saturating at UINT64_MAX.
uint64_t seed_draw_count(size_t n);
// The draws of n seeds: every one of the n^n (the digits of 0 .. n^n - 1 in base n, the first seed the most
// significant) when that is at most kExactDraws, otherwise `resamples` random ones as described above.
std::vector<std::vector<size_t>> seed_draws(size_t n, int resamples = kBootstrapResamples, uint64_t seed = 0);
bool seed_draws_exact(size_t n);

// A statistic of a flat list of scores (the scores of a draw's seeds, seed after seed, every task of each), as
// several numbers at once (the four aggregates, or a profile's fractions at every tau).
using Statistic = std::function<std::vector<double>(const std::vector<double>&)>;
// Each of the statistic's numbers on every score (the point) with its whole-seed bootstrap interval.
std::vector<IntervalEstimate> seed_bootstrap(const std::vector<std::vector<double>>& scores, const Statistic& statistic,
                                             double confidence = 0.95, int resamples = kBootstrapResamples,
                                             uint64_t seed = 0);
// The interval of a sorted list of bootstrap estimates: quantiles of the enumerated distribution when `exact`,
// numpy's linear percentiles of sampled ones otherwise.
IntervalEstimate percentile_interval(const std::vector<double>& sorted_estimates, double point, double confidence,
                                     bool exact);

// The IQM over every score of every seed, with its whole-seed interval.
IntervalEstimate iqm_with_interval(const std::vector<std::vector<double>>& scores, double confidence = 0.95,
                                   int resamples = kBootstrapResamples, uint64_t seed = 0);

// rliable's aggregates of normalised scores over every score of every seed (seeds x tasks), each with its
// whole-seed interval: the median, the IQM, the mean and the optimality gap (the mean shortfall below a score of
// 1: mean of max(0, 1 - score)).
struct ScoreAggregates {
  IntervalEstimate median, iqm, mean, optimality_gap;
};
double optimality_gap(const std::vector<double>& scores, double gamma = 1.0);
ScoreAggregates score_aggregates(const std::vector<std::vector<double>>& scores, double confidence = 0.95,
                                 int resamples = kBootstrapResamples, uint64_t seed = 0);

// The probability of improvement P(X > Y) (rliable): for each task the Mann-Whitney statistic over runs, the share
// of pairs (a run of X, a run of Y) in which X scores higher, ties counting 1/2, averaged over tasks. x and y are
// seeds x tasks with the same tasks. Its interval resamples whole seeds of X and of Y independently: exact over
// all nx^nx * ny^ny joint draws when that is at most kExactDraws, otherwise `resamples` draws from
// mt19937_64(seed), each drawing X's nx seeds and then Y's ny. No interval unless both have 2 seeds or more.
IntervalEstimate probability_of_improvement(const std::vector<std::vector<double>>& x,
                                            const std::vector<std::vector<double>>& y, double confidence = 0.95,
                                            int resamples = kBootstrapResamples, uint64_t seed = 0);

// A performance profile: at each tau, the fraction of scores (runs x tasks) above tau, with its whole-seed
// interval.
std::vector<IntervalEstimate> performance_profile(const std::vector<std::vector<double>>& scores,
                                                  const std::vector<double>& taus, double confidence = 0.95,
                                                  int resamples = kBootstrapResamples, uint64_t seed = 0);

// The frames of the first evaluation at or above `threshold` (an evaluation's own frames, never a value
// interpolated between two: the crossing lies somewhere in the evaluation interval before it); nullopt if none is.
std::optional<double> frames_to_reach(const Curve& c, double threshold);

// Frames to a threshold over every finished seed: a seed that never reaches it counts as never (infinite), so
// the median is "never" (nullopt) when half or more of the seeds do not reach it.
struct ReachSummary {
  std::optional<double> median;  // nullopt: never (or no seeds)
  int reached = 0, seeds = 0;
  double eval_interval = std::numeric_limits<double>::quiet_NaN();  // frames between evaluations (see below)
};
// The frames between a curve's evaluations: the median step (NaN for fewer than 2 points).
double evaluation_interval(const Curve& c);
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
