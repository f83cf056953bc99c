// The experiment statistics against hand-computed values: curves on a grid with runs of unequal length, the
// interquartile mean, its stratified-bootstrap interval, threshold crossing and area.
#include "exp/stats.h"

#include <gtest/gtest.h>

#include <cmath>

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
