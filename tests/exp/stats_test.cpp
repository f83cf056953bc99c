// The experiment statistics against hand-computed values: curves on a grid with runs of unequal length, the
// interquartile mean and rliable's other aggregates with their whole-seed bootstrap intervals (enumerated by hand
// for 2 and 3 seeds; the random draw above 5 seeds against the index draw), the probability of improvement, the
// performance profile, normalised scores, the first evaluation at a threshold counted over every seed, and the
// area over a common span.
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
  // The 4 draws of seeds {0, 1}: {0,0} -> 0, {0,1} and {1,0} -> 0.5, {1,1} -> 1; the 2.5% quantile is 0 (a share
  // of 1/4 at or below it), the 97.5% quantile 1, the point estimate 0.5. The 4000 resamples are not used: 2^2
  // draws are enumerated.
  const IntervalEstimate e = iqm_with_interval({{0.0}, {1.0}}, 0.95, 4000, 7);
  EXPECT_DOUBLE_EQ(e.point, 0.5);
  EXPECT_DOUBLE_EQ(e.low, 0.0);
  EXPECT_DOUBLE_EQ(e.high, 1.0);
}

TEST(ExperimentStats, BootstrapOfTwoTasksDrawsWholeSeeds) {
  // Seeds (0, 10) and (1, 11) on two tasks: the draws are seed 0 twice (0, 10, 0, 10: IQM of the middle two 5),
  // one of each twice (5.5) and seed 1 twice (1, 11, 1, 11: 6), so the interval is [5, 6].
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
  // A single replicate is its own interval (6 seeds: random draws; up to 5 every draw is enumerated, whatever
  // the number of resamples asked).
  const IntervalEstimate one_resample = iqm_with_interval({{0.0}, {1.0}, {2.0}, {3.0}, {4.0}, {5.0}}, 0.95, 1, 7);
  EXPECT_EQ(one_resample.low, one_resample.high);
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

TEST(ExperimentStats, UpToFiveSeedsEveryDrawIsEnumeratedAndAboveThatTheyAreTheOwnIndexDraw) {
  EXPECT_EQ(seed_draw_count(2), 4u);
  EXPECT_EQ(seed_draw_count(3), 27u);
  EXPECT_EQ(seed_draw_count(5), 3125u);
  EXPECT_EQ(seed_draw_count(6), 46656u);
  EXPECT_EQ(seed_draw_count(40), std::numeric_limits<uint64_t>::max());  // saturates
  EXPECT_TRUE(seed_draws_exact(5));
  EXPECT_FALSE(seed_draws_exact(6));
  EXPECT_EQ(seed_draws(2, 999, 5), (std::vector<std::vector<size_t>>{{0, 0}, {0, 1}, {1, 0}, {1, 1}}));
  EXPECT_EQ(seed_draws(5).size(), 3125u);
  EXPECT_EQ(seed_draws(5)[3124], (std::vector<size_t>(5, 4)));
  // 6 seeds: 3 random draws, each of 6 indices in turn from mt19937_64(9).
  std::mt19937_64 rng(9);
  const auto draws = seed_draws(6, 3, 9);
  ASSERT_EQ(draws.size(), 3u);
  for (const auto& d : draws)
    for (size_t i : d) EXPECT_EQ(i, uniform_index(rng, 6));
  // One replicate of 6 seeds (one task, scores 0..5) by hand with the same engine: the one-replicate interval is
  // that draw's IQM.
  const std::vector<std::vector<double>> scores = {{0.0}, {1.0}, {2.0}, {3.0}, {4.0}, {5.0}};
  std::mt19937_64 hand(21);
  std::vector<double> drawn;
  for (int i = 0; i < 6; ++i) drawn.push_back(scores[uniform_index(hand, 6)][0]);
  const IntervalEstimate e = iqm_with_interval(scores, 0.95, 1, 21);
  EXPECT_DOUBLE_EQ(e.point, 2.5);  // the middle four of 0..5
  EXPECT_DOUBLE_EQ(e.low, interquartile_mean(drawn));
  EXPECT_DOUBLE_EQ(e.high, interquartile_mean(drawn));
}

TEST(ExperimentStats, AWholeSeedDrawKeepsASeedsTasksTogether) {
  // Seeds (0, 0) and (1, 1): a whole-seed draw's mean is 0, 0.5, 0.5 or 1, never 0.25 (that would need task 0 of
  // one seed with task 1 of the other). The 80% interval's 10% quantile is 0 (a share 1/4 at or below it); a
  // draw per task would have given 0.25 (1/16 at 0, 4/16 at 0.25).
  const auto e = seed_bootstrap({{0.0, 0.0}, {1.0, 1.0}}, [](const std::vector<double>& v) {
    return std::vector<double>{mean(v)};
  }, 0.8)[0];
  EXPECT_DOUBLE_EQ(e.point, 0.5);
  EXPECT_DOUBLE_EQ(e.low, 0.0);
  EXPECT_DOUBLE_EQ(e.high, 1.0);
  const auto half = seed_bootstrap({{0.0, 0.0}, {1.0, 1.0}}, [](const std::vector<double>& v) {
    return std::vector<double>{mean(v)};
  }, 0.5)[0];  // sorted 0, 0.5, 0.5, 1: the 25% quantile is 0, the 75% quantile 0.5
  EXPECT_DOUBLE_EQ(half.low, 0.0);
  EXPECT_DOUBLE_EQ(half.high, 0.5);
}

TEST(ExperimentStats, TheExactIntervalOfThreeSeedsIsTheQuantileOfAll27Draws) {
  // Seeds scoring 0, 1, 2 (one task): the sum of a draw of 3 is 0..6 in 1, 3, 6, 7, 6, 3, 1 of the 27 draws. The
  // 80% interval: the 10% quantile is the 3rd smallest mean (2.7 draws), 1/3; the 90% quantile the 25th (24.3),
  // in the block of sum 5 (the 24th to 26th), 5/3.
  const auto e = seed_bootstrap({{0.0}, {1.0}, {2.0}}, [](const std::vector<double>& v) {
    return std::vector<double>{mean(v)};
  }, 0.8)[0];
  EXPECT_DOUBLE_EQ(e.point, 1.0);
  EXPECT_DOUBLE_EQ(e.low, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(e.high, 5.0 / 3.0);
}

TEST(ExperimentStats, MedianIqmMeanAndOptimalityGapWithTheirWholeSeedIntervals) {
  // Seeds (0.2, 1.0) and (0.6, 0.4). All four: median 0.5, IQM (0.4 and 0.6) 0.5, mean 0.55, gap (0.8 + 0 + 0.4
  // + 0.6) / 4 = 0.45. Draws: seed 0 twice (0.2, 1, 0.2, 1: median 0.6, IQM 0.6, mean 0.6, gap 0.4), both (as
  // above, twice), seed 1 twice (0.6, 0.4, 0.6, 0.4: 0.5, 0.5, 0.5, 0.5).
  const ScoreAggregates a = score_aggregates({{0.2, 1.0}, {0.6, 0.4}});
  EXPECT_DOUBLE_EQ(a.median.point, 0.5);
  EXPECT_DOUBLE_EQ(a.median.low, 0.5);
  EXPECT_DOUBLE_EQ(a.median.high, 0.6);
  EXPECT_DOUBLE_EQ(a.iqm.point, 0.5);
  EXPECT_DOUBLE_EQ(a.iqm.low, 0.5);
  EXPECT_DOUBLE_EQ(a.iqm.high, 0.6);
  EXPECT_DOUBLE_EQ(a.mean.point, 0.55);
  EXPECT_DOUBLE_EQ(a.mean.low, 0.5);
  EXPECT_DOUBLE_EQ(a.mean.high, 0.6);
  EXPECT_DOUBLE_EQ(a.optimality_gap.point, 0.45);
  EXPECT_DOUBLE_EQ(a.optimality_gap.low, 0.4);
  EXPECT_DOUBLE_EQ(a.optimality_gap.high, 0.5);
  EXPECT_DOUBLE_EQ(optimality_gap({1.2, 0.5}), 0.25);  // a score above 1 falls short by nothing
  EXPECT_TRUE(std::isnan(score_aggregates({{0.3, 0.4}}).iqm.low));  // one seed: no interval
}

TEST(ExperimentStats, ProbabilityOfImprovementCountsTiesAsHalfAndResamplesBothMethodsSeeds) {
  // X seeds 1 and 0.5, Y seeds 0.5 and 0 (one task): pairs 1>0.5, 1>0, 0.5=0.5 (1/2), 0.5>0: 3.5 / 4.
  const std::vector<std::vector<double>> x = {{1.0}, {0.5}}, y = {{0.5}, {0.0}};
  const IntervalEstimate p = probability_of_improvement(x, y, 0.5);
  EXPECT_DOUBLE_EQ(p.point, 0.875);
  // The 4 x 4 joint draws by hand: X's seed 0 twice beats every Y (4 draws at 1); X's both (2 draws) against Y's
  // seed 0 twice 0.75, both 0.875, seed 1 twice 1; X's seed 1 twice against them 0.5, 0.75, 1. Sorted: 0.5,
  // 0.75 x4, 0.875 x4, 1 x7: the 25% quantile (the 4th) is 0.75, the 75% quantile (the 12th) 1.
  EXPECT_DOUBLE_EQ(p.low, 0.75);
  EXPECT_DOUBLE_EQ(p.high, 1.0);
  const IntervalEstimate p95 = probability_of_improvement(x, y);
  EXPECT_DOUBLE_EQ(p95.low, 0.5);
  EXPECT_DOUBLE_EQ(p95.high, 1.0);
  // Two tasks, averaged: a tie on task 0 (1/2) and a loss on task 1 (0): 0.25. One seed each: no interval.
  const IntervalEstimate tie = probability_of_improvement({{1.0, 0.0}}, {{1.0, 1.0}});
  EXPECT_DOUBLE_EQ(tie.point, 0.25);
  EXPECT_TRUE(std::isnan(tie.low));
  EXPECT_DOUBLE_EQ(probability_of_improvement({{0.3}, {0.3}}, {{0.3}, {0.3}}).point, 0.5);  // all ties
  EXPECT_THROW(probability_of_improvement({{1.0, 0.0}}, {{1.0}}), std::invalid_argument);
  // 5 seeds each: 3125^2 joint draws, so 50,000 random ones, the same for a seed, inside [0, 1].
  const std::vector<std::vector<double>> a = {{0.9}, {0.1}, {1.0}, {0.95}, {0.8}}, b = {{0.5}, {0.5}, {0.4}, {0.6}, {0.1}};
  const IntervalEstimate r1 = probability_of_improvement(a, b, 0.95, 2000, 4), r2 = probability_of_improvement(a, b, 0.95, 2000, 4);
  EXPECT_DOUBLE_EQ(r1.point, 20.5 / 25.0);  // 0.9, 1, 0.95 and 0.8 beat all five; 0.1 ties with 0.1 (1/2)
  EXPECT_EQ(r1.low, r2.low);
  EXPECT_EQ(r1.high, r2.high);
  EXPECT_LE(r1.low, r1.point);
  EXPECT_GE(r1.high, r1.point);
}

TEST(ExperimentStats, APerformanceProfileIsTheShareOfScoresAboveTauWithAWholeSeedBand) {
  // Seeds (0.2, 1.0) and (0.6, 0.4): above 0.3 are 3 of 4; draws: seed 0 twice (2 of 4), both (3 of 4), seed 1
  // twice (4 of 4): [0.5, 1]. Above 0.5: 2 of 4 in every draw.
  const auto p = performance_profile({{0.2, 1.0}, {0.6, 0.4}}, {0.0, 0.3, 0.5, 1.0});
  ASSERT_EQ(p.size(), 4u);
  EXPECT_DOUBLE_EQ(p[0].point, 1.0);
  EXPECT_DOUBLE_EQ(p[1].point, 0.75);
  EXPECT_DOUBLE_EQ(p[1].low, 0.5);
  EXPECT_DOUBLE_EQ(p[1].high, 1.0);
  EXPECT_DOUBLE_EQ(p[2].point, 0.5);
  EXPECT_DOUBLE_EQ(p[2].low, 0.5);
  EXPECT_DOUBLE_EQ(p[2].high, 0.5);
  EXPECT_DOUBLE_EQ(p[3].point, 0.0);  // above, not at: a score of exactly 1 is not above tau = 1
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
  EXPECT_NEAR(g.std[0], std::sqrt(4.0 / 3.0), 1e-12);        // sample std (ddof 1) of 0, 2, 0: (8/3) / 2
  EXPECT_DOUBLE_EQ(g.median[1], 2.0);                         // 1, 3, 2
  EXPECT_NEAR(g.std[1], 1.0, 1e-12);                          // (1 + 1 + 0) / 2
  EXPECT_DOUBLE_EQ(g.median[2], 3.0);                         // 2 and 4 (b has ended)
  EXPECT_NEAR(g.std[2], std::sqrt(2.0), 1e-12);
  // The median's band at 20 (seeds 2 and 4): the draws' medians 2, 3, 3, 4: [2, 4].
  EXPECT_DOUBLE_EQ(g.low[2], 2.0);
  EXPECT_DOUBLE_EQ(g.high[2], 4.0);
  // At 0 (seeds 0, 2, 0): a draw's median is 2 only when two or three of its seeds are seed b (7 of 27 draws), so
  // the 2.5% quantile is 0 and the 97.5% quantile 2.
  EXPECT_DOUBLE_EQ(g.low[0], 0.0);
  EXPECT_DOUBLE_EQ(g.high[0], 2.0);
  // The IQM of 2 or 3 values trims nothing: their mean. At 0, a draw's mean is 2k/3 with k of its 3 seeds seed b
  // (8, 12, 6 and 1 of 27 draws for k = 0..3): quantiles 0 and 2. At 20 the draws' means are 2, 3, 3, 4.
  EXPECT_NEAR(g.iqm[0], 2.0 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(g.iqm_low[0], 0.0);
  EXPECT_DOUBLE_EQ(g.iqm_high[0], 2.0);
  EXPECT_DOUBLE_EQ(g.iqm[2], 3.0);
  EXPECT_DOUBLE_EQ(g.iqm_low[2], 2.0);
  EXPECT_DOUBLE_EQ(g.iqm_high[2], 4.0);
}

TEST(ExperimentStats, GridIqmTrimsAQuarterOfTheSeedsFromEachEnd) {
  std::vector<Curve> five;
  for (double v : {0.0, 1.0, 2.0, 6.0, 10.0}) five.push_back(Curve{{0}, {v}});
  const AggregateCurve g = aggregate(five, {0});
  EXPECT_DOUBLE_EQ(g.median[0], 2.0);
  EXPECT_DOUBLE_EQ(g.iqm[0], 3.0);  // 0 and 10 trimmed: (1 + 2 + 6) / 3
  EXPECT_LE(g.iqm_low[0], g.iqm[0]);
  EXPECT_GE(g.iqm_high[0], g.iqm[0]);
  EXPECT_GE(g.iqm_low[0], 0.0);
  EXPECT_LE(g.iqm_high[0], 10.0);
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

TEST(ExperimentStats, FramesToReachAreThoseOfTheFirstEvaluationAtOrAboveTheThreshold) {
  // Formerly the crossing was interpolated (15 for 0.75); now the evaluation at 20 is the first at or above it.
  const Curve c{{0, 10, 20}, {0.0, 0.5, 1.0}};
  EXPECT_DOUBLE_EQ(*frames_to_reach(c, 0.75), 20.0);
  EXPECT_DOUBLE_EQ(*frames_to_reach(c, 0.5), 10.0);  // at counts
  EXPECT_DOUBLE_EQ(*frames_to_reach(c, -1.0), 0.0);
  EXPECT_FALSE(frames_to_reach(c, 1.5).has_value());
  EXPECT_DOUBLE_EQ(evaluation_interval(Curve{{0, 20, 40, 100}, {0, 0, 0, 0}}), 20.0);  // median step of 20, 20, 60
  EXPECT_TRUE(std::isnan(evaluation_interval(Curve{{5}, {0}})));
}

TEST(ExperimentStats, SampleStdIsDdofOne) {
  EXPECT_NEAR(sample_std({-5.0, 0.59}), 5.59 / std::sqrt(2.0), 1e-12);
  EXPECT_TRUE(std::isnan(sample_std({1.0})));
  EXPECT_DOUBLE_EQ(mean({1.0, 2.0, 6.0}), 3.0);
}

TEST(ExperimentStats, NormalisedAreaIsTheCurvesMeanValue) {
  EXPECT_DOUBLE_EQ(normalised_auc(Curve{{0, 10, 20}, {0, 1, 2}}), 1.0);   // (5 + 15) / 20
  EXPECT_DOUBLE_EQ(normalised_auc(Curve{{0, 10, 30}, {2, 2, 0}}), 40.0 / 30.0);  // (20 + 20) / 30
  EXPECT_DOUBLE_EQ(normalised_auc(Curve{{5}, {0.3}}), 0.3);
}

}  // namespace
}  // namespace msol::exp
