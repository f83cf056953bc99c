// The experiment statistics against hand-computed values: curves on a grid with runs of unequal length, the
// interquartile mean, its stratified-bootstrap interval and its index draw, normalised scores, threshold crossing
// counted over every seed, and the area over a common span.
#include "exp/stats.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace msol::exp {
namespace {

TEST(ExperimentStats, InterquartileMeanDropsAQuarterFromEachEnd) {
  EXPECT_DOUBLE_EQ(interquartile_mean({1, 2, 3, 4, 5, 6, 7, 8}), 4.5);           // mean of 3,4,5,6
  EXPECT_DOUBLE_EQ(interquartile_mean({10, 1, 2, 100, 3, 4, 5, -50}), 3.5);      // mean of 2,3,4,5
  EXPECT_DOUBLE_EQ(interquartile_mean({1, 2, 3, 4, 100}), 3.0);                 // floor(5/4) = 1 cut each end
  EXPECT_DOUBLE_EQ(interquartile_mean({7, 9}), 8.0);                            // nothing to cut
  EXPECT_TRUE(std::isnan(interquartile_mean({})));
}

TEST(ExperimentStats, MedianOfEvenAndOddCounts) {
  EXPECT_DOUBLE_EQ(median({3, 1, 2}), 2.0);
  EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}), 2.5);
}

TEST(ExperimentStats, BootstrapIntervalOfTwoRunsOnOneTaskSpansBothValues) {
  // Resamples of {0, 1}: {0,0} (1/4) -> 0, mixed (1/2) -> 0.5, {1,1} (1/4) -> 1; the 2.5% and 97.5%
  // percentiles are 0 and 1, the point estimate 0.5.
  const IntervalEstimate e = iqm_with_interval({{0.0}, {1.0}}, 0.95, 4000, 7);
  EXPECT_DOUBLE_EQ(e.point, 0.5);
  EXPECT_DOUBLE_EQ(e.low, 0.0);
  EXPECT_DOUBLE_EQ(e.high, 1.0);
}

TEST(ExperimentStats, BootstrapOfTwoTasksKeepsEachTasksScoresApart) {
  // Runs (0, 10) and (1, 11) on two tasks: every stratified resample holds two scores of each task, so the IQM
  // (the middle two of four) is (max of task 0's + min of task 1's) / 2: 5, 5.5 or 6, never outside.
  const IntervalEstimate e = iqm_with_interval({{0.0, 10.0}, {1.0, 11.0}}, 0.95, 4000, 3);
  EXPECT_DOUBLE_EQ(e.point, 5.5);  // the middle two of 0, 1, 10, 11
  EXPECT_DOUBLE_EQ(e.low, 5.0);
  EXPECT_DOUBLE_EQ(e.high, 6.0);
}

TEST(ExperimentStats, BootstrapOfIdenticalRunsHasNoSpreadAndIsDeterministic) {
  const std::vector<std::vector<double>> same = {{0.2, 0.4, 0.6}, {0.2, 0.4, 0.6}, {0.2, 0.4, 0.6}};
  const IntervalEstimate e = iqm_with_interval(same);
  EXPECT_DOUBLE_EQ(e.low, e.point);
  EXPECT_DOUBLE_EQ(e.high, e.point);
  const std::vector<std::vector<double>> spread = {{0.1, 2.0}, {0.5, -1.0}, {0.9, 3.0}};
  const IntervalEstimate a = iqm_with_interval(spread, 0.95, 500, 11), b = iqm_with_interval(spread, 0.95, 500, 11);
  EXPECT_EQ(a.low, b.low);
  EXPECT_EQ(a.high, b.high);
  EXPECT_LE(a.low, a.point);
  EXPECT_GE(a.high, a.point);
}

TEST(ExperimentStats, BootstrapRefusesRunsWithDifferentTaskCounts) {
  EXPECT_THROW(iqm_with_interval({{1.0, 2.0}, {1.0}}), std::invalid_argument);
}

TEST(ExperimentStats, BootstrapRefusesFewerThanOneResampleAndGivesNoIntervalForOneRun) {
  EXPECT_THROW(iqm_with_interval({{1.0}, {2.0}}, 0.95, 0), std::invalid_argument);
  EXPECT_THROW(iqm_with_interval({{1.0}, {2.0}}, 1.0, 10), std::invalid_argument);
  const IntervalEstimate one = iqm_with_interval({{0.2, 0.4, 0.9}}, 0.95, 100);
  EXPECT_DOUBLE_EQ(one.point, 0.5);  // IQM of 0.2, 0.4, 0.9: nothing cut, the mean
  EXPECT_TRUE(std::isnan(one.low));
  EXPECT_TRUE(std::isnan(one.high));
  const IntervalEstimate one_resample = iqm_with_interval({{0.0}, {1.0}}, 0.95, 1, 7);
  EXPECT_EQ(one_resample.low, one_resample.high);  // a single replicate is its own interval
  EXPECT_EQ(kBootstrapResamples, 50000);           // rliable's default
}

TEST(ExperimentStats, TheIndexDrawIsTheEnginesOwnOutputModuloTheRangeWithoutBias) {
  // Below the rejection limit (all but n / 2^64 of the draws) the index is the raw 64-bit output modulo n, the
  // same on every standard library.
  std::mt19937_64 a(42), b(42);
  for (int i = 0; i < 1000; ++i) {
    const size_t n = size_t(1 + i % 13);
    EXPECT_EQ(uniform_index(a, n), size_t(b() % n));
  }
  EXPECT_THROW(uniform_index(a, 0), std::invalid_argument);
}

TEST(ExperimentStats, BootstrapResamplesEachTaskWithTheOwnIndexDraw) {
  // One replicate of runs {0, 10} x one task, drawn by hand with the same engine and draw: the replicate's IQM of
  // two values is their mean, so the one-replicate interval is that mean.
  const std::vector<std::vector<double>> scores = {{0.0}, {10.0}};
  std::mt19937_64 rng(9);
  const double first = scores[uniform_index(rng, 2)][0], second = scores[uniform_index(rng, 2)][0];
  const IntervalEstimate e = iqm_with_interval(scores, 0.95, 1, 9);
  EXPECT_DOUBLE_EQ(e.low, 0.5 * (first + second));
}

TEST(ExperimentStats, ScoresRunFromTheFloorToTheOptimum) {
  // Taxi's test tasks: floor -5 (50 steps at -0.1, never delivering), optimum 0.59. A score of 0.9 is a return of
  // -5 + 0.9 * 5.59 = 0.031, not 0.9 * 0.59 = 0.531.
  const ScoreScale taxi{-5.0, 0.59};
  EXPECT_TRUE(taxi.valid());
  EXPECT_DOUBLE_EQ(taxi.score(-5.0), 0.0);
  EXPECT_DOUBLE_EQ(taxi.score(0.59), 1.0);
  EXPECT_NEAR(taxi.score(0.031), 0.9, 1e-12);
  const ScoreScale bandits{0.0, 43.7};
  EXPECT_NEAR(bandits.score(21.85), 0.5, 1e-12);
  const Curve c = normalised(Curve{{0, 10}, {-5.0, 0.59}}, taxi);
  EXPECT_EQ(c.frames, (std::vector<double>{0, 10}));
  EXPECT_DOUBLE_EQ(c.values[0], 0.0);
  EXPECT_DOUBLE_EQ(c.values[1], 1.0);
  EXPECT_FALSE((ScoreScale{0.0, std::numeric_limits<double>::quiet_NaN()}.valid()));  // no oracle
  EXPECT_FALSE((ScoreScale{1.0, 1.0}.valid()));
  EXPECT_TRUE(std::isnan((ScoreScale{1.0, 0.5}.score(0.7))));
}

TEST(ExperimentStats, FramesToReachCountSeedsThatNeverReachAsNever) {
  // 10, 30 and never: sorted 10, 30, inf -> 30, 2 of 3 seeds.
  ReachSummary r = summarise_reach({10.0, std::nullopt, 30.0});
  ASSERT_TRUE(r.median.has_value());
  EXPECT_DOUBLE_EQ(*r.median, 30.0);
  EXPECT_EQ(r.reached, 2);
  EXPECT_EQ(r.seeds, 3);
  // One of five reaching is "never", not that one seed's frames.
  r = summarise_reach({5.0, std::nullopt, std::nullopt, std::nullopt, std::nullopt});
  EXPECT_FALSE(r.median.has_value());
  EXPECT_EQ(r.reached, 1);
  // Half not reaching: the middle two are 20 and inf -> never.
  EXPECT_FALSE(summarise_reach({10.0, 20.0, std::nullopt, std::nullopt}).median.has_value());
  // One of four not reaching: the middle two are 20 and 30 -> 25.
  EXPECT_DOUBLE_EQ(*summarise_reach({10.0, 20.0, 30.0, std::nullopt}).median, 25.0);
  EXPECT_FALSE(summarise_reach({}).median.has_value());
}

TEST(ExperimentStats, MeanOverASpanIntegratesTheInterpolatedCurveAndNeedsItCovered) {
  const Curve c{{0, 10, 30}, {0, 1, 1}};
  EXPECT_DOUBLE_EQ(mean_over_span(c, 0, 20), 0.75);  // (5 + 10) / 20: 1 at 10 and at 20 (interpolated)
  EXPECT_DOUBLE_EQ(mean_over_span(c, 0, 30), 25.0 / 30.0);
  EXPECT_DOUBLE_EQ(mean_over_span(c, 5, 10), 0.75);  // from 0.5 to 1
  EXPECT_TRUE(std::isnan(mean_over_span(c, 0, 40)));  // past the run's last evaluation
  EXPECT_TRUE(std::isnan(mean_over_span(Curve{{5, 10}, {0, 1}}, 0, 10)));  // no evaluation at frame 0
  // A coarse and a fine curve of the same line have the same mean over one span.
  EXPECT_DOUBLE_EQ(mean_over_span(Curve{{0, 30}, {0, 3}}, 0, 20), mean_over_span(Curve{{0, 10, 20, 30}, {0, 1, 2, 3}}, 0, 20));
}

TEST(ExperimentStats, WilsonIntervalOfAFractionOfSeeds) {
  // 18 of 20: p = 0.9, z = 1.96: centre (0.9 + 0.09604) / 1.19208 = 0.83556, half 0.13697 (by hand).
  const Proportion p = wilson_interval(18, 20);
  EXPECT_NEAR(p.low, 0.6990, 5e-4);
  EXPECT_NEAR(p.high, 0.9721, 5e-4);
  const Proportion all = wilson_interval(5, 5);
  EXPECT_DOUBLE_EQ(all.high, 1.0);
  EXPECT_NEAR(all.low, 0.5655, 5e-4);  // 5 of 5 seeds still allows a true rate near 57%
  EXPECT_DOUBLE_EQ(wilson_interval(0, 4).low, 0.0);
  EXPECT_TRUE(std::isnan(wilson_interval(0, 0).low));
}

TEST(ExperimentStats, MedianSortsInfinityLast) {
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_DOUBLE_EQ(median({inf, 1.0, 2.0}), 2.0);
  EXPECT_EQ(median({inf, 1.0}), inf);
}

TEST(ExperimentStats, GridMedianAndStdUseOnlyTheRunsThatReachAPoint) {
  const Curve a{{0, 10, 20}, {0, 1, 2}};
  const Curve b{{0, 10}, {2, 3}};        // shorter: ends at 10
  const Curve c{{0, 20}, {0, 4}};        // coarser: 2 at 10 by interpolation
  const auto grid = common_grid({a, b, c});
  ASSERT_EQ(grid, (std::vector<double>{0, 10, 20}));
  const AggregateCurve g = aggregate({a, b, c}, grid);
  EXPECT_EQ(g.runs, (std::vector<int>{3, 3, 2}));
  EXPECT_DOUBLE_EQ(g.median[0], 0.0);                         // 0, 2, 0
  EXPECT_NEAR(g.std[0], std::sqrt(8.0 / 9.0), 1e-12);        // population std of 0, 2, 0
  EXPECT_DOUBLE_EQ(g.median[1], 2.0);                         // 1, 3, 2
  EXPECT_NEAR(g.std[1], std::sqrt(2.0 / 3.0), 1e-12);
  EXPECT_DOUBLE_EQ(g.median[2], 3.0);                         // 2 and 4 (b has ended)
  EXPECT_DOUBLE_EQ(g.std[2], 1.0);
}

TEST(ExperimentStats, ValuesAreInterpolatedButNeverExtrapolated) {
  const Curve c{{10, 20}, {1, 3}};
  EXPECT_DOUBLE_EQ(*value_at(c, 15), 2.0);
  EXPECT_DOUBLE_EQ(*value_at(c, 20), 3.0);
  EXPECT_FALSE(value_at(c, 5).has_value());
  EXPECT_FALSE(value_at(c, 21).has_value());
  const AggregateCurve g = aggregate({c}, {0});
  EXPECT_EQ(g.runs[0], 0);
  EXPECT_TRUE(std::isnan(g.median[0]));
}

TEST(ExperimentStats, FramesToReachInterpolateTheCrossing) {
  const Curve c{{0, 10, 20}, {0.0, 0.5, 1.0}};
  EXPECT_DOUBLE_EQ(*frames_to_reach(c, 0.75), 15.0);
  EXPECT_DOUBLE_EQ(*frames_to_reach(c, -1.0), 0.0);
  EXPECT_FALSE(frames_to_reach(c, 1.5).has_value());
}

TEST(ExperimentStats, NormalisedAreaIsTheCurvesMeanValue) {
  EXPECT_DOUBLE_EQ(normalised_auc(Curve{{0, 10, 20}, {0, 1, 2}}), 1.0);   // (5 + 15) / 20
  EXPECT_DOUBLE_EQ(normalised_auc(Curve{{0, 10, 30}, {2, 2, 0}}), 40.0 / 30.0);  // (20 + 20) / 30
  EXPECT_DOUBLE_EQ(normalised_auc(Curve{{5}, {0.3}}), 0.3);
}

}  // namespace
}  // namespace msol::exp
