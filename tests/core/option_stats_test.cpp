// Option diagnostics on hand-built rollouts: known option sequences give known shares, durations and
// termination rates; the collapse measure of known distributions; the metrics columns and their row; the alarm
// armed only after separation or warm-up and blind to unused options; the alarm lines of a summary.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

#include "diag/option_stats.h"

namespace msol::train {
namespace {

// A rollout of one env from option letters ('A' = 0, 'B' = 1, '*' = a primitive action), '|' before a step where
// the master chose (the first step is chosen too), and '.' after a step that ended the episode.
struct HandRollout {
  std::vector<int64_t> option;
  std::vector<float> chosen, ended, kl, entropy;
  OptionRollout view(bool with_kl = false) {
    return {int64_t(option.size()), option.data(), chosen.data(), ended.data(), with_kl ? kl.data() : nullptr,
            with_kl ? entropy.data() : nullptr};
  }
};

HandRollout parse(const std::string& text, bool first_chosen = true) {
  HandRollout r;
  bool chose = first_chosen;
  for (char c : text) {
    if (c == '|') {
      chose = true;
    } else if (c == '.') {
      r.ended.back() = 1.0f;
      chose = true;  // an episode start: the master chooses
    } else {
      r.option.push_back(c == '*' ? 2 : c - 'A');
      r.chosen.push_back(chose ? 1.0f : 0.0f);
      r.ended.push_back(0.0f);
      r.kl.push_back(0.0f);
      r.entropy.push_back(0.0f);
      chose = false;
    }
  }
  return r;
}

TEST(OptionStats, KnownSequenceGivesSharesDurationsOfCompletedActivationsAndTerminationRates) {
  OptionStats stats(2, 1);
  HandRollout r = parse("AAA|BB|AAAAA");
  stats.add(r.view());
  const OptionWindow w = stats.take();
  EXPECT_DOUBLE_EQ(w.share[0], 0.8);
  EXPECT_DOUBLE_EQ(w.share[1], 0.2);
  // A's second activation is still open: only the first (3 steps) has ended.
  EXPECT_DOUBLE_EQ(w.duration[0], 3.0);
  EXPECT_DOUBLE_EQ(w.duration[1], 2.0);
  // A could continue at 7 steps (2 of its first activation, the step B took over, 4 of its second) and ended once.
  EXPECT_DOUBLE_EQ(w.termination_rate[0], 1.0 / 7.0);
  EXPECT_DOUBLE_EQ(w.termination_rate[1], 1.0 / 2.0);
  EXPECT_TRUE(std::isnan(w.master_entropy));
}

TEST(OptionStats, AnActivationOpenAtTheEndOfAWindowCountsWhenItEndsWithItsFullLength) {
  OptionStats stats(2, 1);
  HandRollout first = parse("B|AAAA");
  stats.add(first.view());
  EXPECT_TRUE(std::isnan(stats.take().duration[0]));
  HandRollout second = parse("AA|B", false);
  stats.add(second.view());
  const OptionWindow w = stats.take();
  EXPECT_DOUBLE_EQ(w.duration[0], 6.0);
  EXPECT_DOUBLE_EQ(w.share[0], 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(w.termination_rate[0], 1.0 / 3.0);  // this window: A continued twice, then ended
}

TEST(OptionStats, TheEpisodeEndEndsTheActivationAndItsNextStartIsNoTermination) {
  OptionStats stats(2, 1);
  HandRollout r = parse("AA.AA.BBB");
  stats.add(r.view());
  const OptionWindow w = stats.take();
  EXPECT_DOUBLE_EQ(w.duration[0], 2.0);
  EXPECT_TRUE(std::isnan(w.duration[1]));
  EXPECT_DOUBLE_EQ(w.termination_rate[0], 0.0);  // A never ended by itself
  EXPECT_DOUBLE_EQ(w.termination_rate[1], 0.0);
}

TEST(OptionStats, ReChoosingTheSameOptionCountsAsATerminationAndANewActivation) {
  OptionStats stats(1, 1);
  HandRollout r = parse("AA|AA|A");
  stats.add(r.view());
  const OptionWindow w = stats.take();
  EXPECT_DOUBLE_EQ(w.duration[0], 2.0);
  EXPECT_DOUBLE_EQ(w.termination_rate[0], 2.0 / 4.0);  // it could continue at every step but the first
}

TEST(OptionStats, EnvsAreTrackedApartInTimeMajorRows) {
  // Env 0 runs A for 4 steps; env 1 runs B, B then A, A.
  std::vector<int64_t> option = {0, 1, 0, 1, 0, 0, 0, 0};
  std::vector<float> chosen = {1, 1, 0, 0, 0, 1, 0, 0};
  std::vector<float> ended(8, 0.0f);
  OptionStats stats(2, 2);
  stats.add({4, option.data(), chosen.data(), ended.data(), nullptr, nullptr});
  const OptionWindow w = stats.take();
  EXPECT_DOUBLE_EQ(w.share[0], 6.0 / 8.0);
  EXPECT_DOUBLE_EQ(w.duration[1], 2.0);
  EXPECT_TRUE(std::isnan(w.duration[0]));
  EXPECT_DOUBLE_EQ(w.termination_rate[0], 0.0 / 4.0);
  EXPECT_DOUBLE_EQ(w.termination_rate[1], 1.0 / 2.0);
}

TEST(OptionStats, KlIsMeanPerOptionAndMasterEntropyIsMeanWhereTheMasterChose) {
  OptionStats stats(2, 1);
  HandRollout r = parse("AA|B");
  r.kl = {0.1f, 0.3f, 2.0f};
  r.entropy = {0.5f, 9.0f, 0.25f};  // 9 is at a step where the master did not choose
  stats.add(r.view(true));
  const OptionWindow w = stats.take();
  EXPECT_NEAR(w.kl[0], 0.2, 1e-7);
  EXPECT_NEAR(w.kl[1], 2.0, 1e-7);
  EXPECT_NEAR(w.master_entropy, 0.375, 1e-7);
}

TEST(OptionStats, PrimitiveActionsAreNoOptionButCountInAllSteps) {
  OptionStats stats(2, 1);
  HandRollout r = parse("A|*|*|BB");
  stats.add(r.view());
  const OptionWindow w = stats.take();
  EXPECT_DOUBLE_EQ(w.share[0], 0.2);
  EXPECT_DOUBLE_EQ(w.share[1], 0.4);
  EXPECT_DOUBLE_EQ(w.duration[0], 1.0);
  EXPECT_DOUBLE_EQ(w.termination_rate[0], 1.0);
}

TEST(OptionStats, StateRoundTripContinuesExactly) {
  HandRollout a = parse("AAA|BB"), b = parse("B|AA", false);
  OptionStats whole(2, 1), first(2, 1), resumed(2, 1);
  whole.add(a.view());
  whole.add(b.view());
  first.add(a.view());
  resumed.set_state(first.state());
  resumed.add(b.view());
  const OptionWindow x = whole.take(), y = resumed.take();
  EXPECT_EQ(x.share, y.share);
  EXPECT_EQ(x.termination_rate, y.termination_rate);
  EXPECT_DOUBLE_EQ(x.duration[1], 3.0);
  EXPECT_DOUBLE_EQ(y.duration[1], 3.0);
  EXPECT_THROW(resumed.set_state({1.0, 2.0}), std::invalid_argument);
}

TEST(OptionDistances, IdenticalDistributionsAreAtZeroAndFireTheAlarm) {
  // Two rows, three options over two actions; options 0 and 2 identical.
  const std::vector<float> probs = {0.5f, 0.5f, 1.0f, 0.0f, 0.5f, 0.5f,   // row 0
                                    0.2f, 0.8f, 0.0f, 1.0f, 0.2f, 0.8f};  // row 1
  const OptionDistances d = option_distances(probs.data(), 2, 3, 2);
  EXPECT_EQ(d.closest.a, 0);
  EXPECT_EQ(d.closest.b, 2);
  EXPECT_DOUBLE_EQ(d.closest.distance, 0.0);
  EXPECT_TRUE(collapsed(d.closest, kDefaultCollapseThreshold));
  // Options 0 and 1: TV 0.5 on row 0, 0.2 on row 1.
  EXPECT_NEAR(d.mean_tv[1], 0.35, 1e-7);
  EXPECT_NEAR(d.mean_tv[3], 0.35, 1e-7);
}

TEST(OptionDistances, OptionsThatNeverShareAnActionAreAtOneAndDoNotFire) {
  const std::vector<float> probs = {1.0f, 0.0f, 0.0f, 1.0f};
  const OptionDistances d = option_distances(probs.data(), 1, 2, 2);
  EXPECT_DOUBLE_EQ(d.closest.distance, 1.0);
  EXPECT_FALSE(collapsed(d.closest, kDefaultCollapseThreshold));
}

// Gaussian options: the distance is sqrt(1 - BC^2), BC the Bhattacharyya coefficient, an upper bound on the total
// variation (which has no closed form), so that the alarm never fires for options more than the threshold apart.
TEST(OptionDistances, GaussianOptionsAreAtTheBhattacharyyaBoundOfTheirTotalVariation) {
  // One row, three one-dimensional options: N(0, 1), N(0.1, 1) and N(4, 1).
  const std::vector<float> mean = {0.0f, 0.1f, 4.0f}, log_std = {0.0f, 0.0f, 0.0f};
  const OptionDistances d = gaussian_option_distances(mean.data(), log_std.data(), 1, 3, 1);
  // Equal variances: BC = exp(-delta^2 / 8).
  EXPECT_NEAR(d.mean_tv[0 * 3 + 1], std::sqrt(1.0 - std::exp(-0.01 / 4.0)), 1e-6);
  EXPECT_NEAR(d.mean_tv[0 * 3 + 2], std::sqrt(1.0 - std::exp(-16.0 / 4.0)), 1e-6);
  EXPECT_EQ(d.closest.a, 0);
  EXPECT_EQ(d.closest.b, 1);
  // Above the true total variations, 2 Phi(delta / 2) - 1 = erf(delta / (2 sqrt 2)).
  EXPECT_GT(d.mean_tv[1], std::erf(0.1 / (2.0 * std::sqrt(2.0))));
  EXPECT_GT(d.mean_tv[2], std::erf(4.0 / (2.0 * std::sqrt(2.0))));
  EXPECT_TRUE(collapsed(d.closest, kDefaultCollapseThreshold));  // 0.05 apart at most
  // Identical options are at 0; components are independent (BC multiplies); the spread counts:
  // N(0, 1) against N(0, e^2) has BC = sqrt(2 e / (1 + e^2)) per component.
  const std::vector<float> m2 = {0.0f, 0.0f, 0.0f, 0.0f, 1.0f, 1.0f}, ls2 = {0.0f, 0.0f, 0.0f, 0.0f, 1.0f, 1.0f};
  const OptionDistances e = gaussian_option_distances(m2.data(), ls2.data(), 1, 3, 2);
  EXPECT_DOUBLE_EQ(e.mean_tv[0 * 3 + 1], 0.0);
  const double bc_mean = std::exp(-1.0 / (4.0 * (1.0 + std::exp(2.0))));
  const double bc = std::pow(std::sqrt(2.0 * std::exp(1.0) / (1.0 + std::exp(2.0))) * bc_mean, 2);
  EXPECT_NEAR(e.mean_tv[0 * 3 + 2], std::sqrt(1.0 - bc * bc), 1e-6);
  // Means over rows.
  const std::vector<float> m3 = {0.0f, 0.0f, 0.0f, 4.0f}, ls3 = {0.0f, 0.0f, 0.0f, 0.0f};
  const OptionDistances f = gaussian_option_distances(m3.data(), ls3.data(), 2, 2, 1);
  EXPECT_NEAR(f.closest.distance, 0.5 * std::sqrt(1.0 - std::exp(-4.0)), 1e-6);
}

TEST(OptionDistances, OneOptionHasNoPair) {
  const std::vector<float> probs = {1.0f, 0.0f};
  const OptionDistances d = option_distances(probs.data(), 1, 1, 2);
  EXPECT_EQ(d.closest.a, -1);
  EXPECT_FALSE(collapsed(d.closest, 1.0));
  EXPECT_EQ(option_progress_text(d.closest, false), "-");
}

TEST(OptionColumns, RowMatchesTheColumnsAndFlagsTheAlarm) {
  const OptionColumnSet set{2, true, true};
  const std::vector<std::string> columns = option_columns(set);
  OptionReport report;
  report.window = {{0.5, 0.5}, {3.0, 4.0}, {0.2, 0.1}, {0.01, 0.02}, 0.6};
  report.closest = {0, 1, 0.05};
  const std::vector<double> row = option_row(set, report, 0.1);
  ASSERT_EQ(row.size(), columns.size());
  EXPECT_EQ(columns.front(), "option_share_0");
  EXPECT_EQ(columns.back(), "option_collapse");
  EXPECT_EQ(row.back(), 1.0);
  EXPECT_EQ(option_row(set, report, 0.01).back(), 0.0);
  EXPECT_EQ(option_progress_text(report.closest, true), "0-1 0.05 COLLAPSE");
  EXPECT_EQ(option_progress_text(report.closest, false), "0-1 0.05");
  EXPECT_EQ(option_columns({2, false, false}).size(), columns.size() - 3);
}

// A report of three options with the given window shares and pairwise distances (0-1, 0-2, 1-2).
OptionReport three_options(std::vector<double> share, double d01, double d02, double d12) {
  OptionReport r;
  r.window.share = std::move(share);
  r.mean_tv = {0, d01, d02, d01, 0, d12, d02, d12, 0};
  r.closest = {0, 1, d01};
  return r;
}

TEST(CollapseAlarm, TheClosestPairCountsOnlyOptionsTheMastersUse) {
  // Options 0 and 1 identical, but option 1 runs 1% of the steps: the used pair is 0-2.
  const OptionReport r = three_options({0.59, 0.01, 0.4}, 0.0, 0.6, 0.5);
  const OptionPair used = closest_used_pair(r);
  EXPECT_EQ(used.a, 0);
  EXPECT_EQ(used.b, 2);
  EXPECT_DOUBLE_EQ(used.distance, 0.6);
  EXPECT_EQ(closest_used_pair(three_options({0.98, 0.01, 0.01}, 0.0, 0.0, 0.0)).a, -1);  // one used option
  EXPECT_EQ(closest_used_pair(OptionReport{}).a, -1);                                     // not measured
}

TEST(CollapseAlarm, UntrainedLookalikeOptionsDoNotFireBeforeTheWarmUp) {
  // Alike (0.02 < 0.1) from the first row: armed only at the warm-up's 100 frames, then on.
  CollapseAlarm alarm;
  const OptionReport alike = three_options({0.3, 0.3, 0.4}, 0.02, 0.5, 0.5);
  alarm.observe(alike, 0.1, 50, 100);
  EXPECT_FALSE(alarm.armed);
  EXPECT_FALSE(alarm.on);
  alarm.observe(alike, 0.1, 100, 100);
  EXPECT_TRUE(alarm.armed);
  EXPECT_TRUE(alarm.on);
  EXPECT_EQ(alarm.rows_fired, 1);
  EXPECT_EQ(alarm.rows_measured, 2);
  EXPECT_EQ(alarm.last.a, 0);
  EXPECT_EQ(alarm.last.b, 1);
}

TEST(CollapseAlarm, OptionsThatSeparatedArmItAndFireIfTheyMergeAgain) {
  CollapseAlarm alarm;
  alarm.observe(three_options({0.3, 0.3, 0.4}, 0.3, 0.5, 0.5), 0.1, 10, 1000);  // separated: armed, off
  EXPECT_TRUE(alarm.armed);
  EXPECT_FALSE(alarm.on);
  alarm.observe(three_options({0.3, 0.3, 0.4}, 0.05, 0.5, 0.5), 0.1, 20, 1000);  // merged long before the warm-up
  EXPECT_TRUE(alarm.on);
  // A pair drops out of use: the alarm looks at the used ones, which are apart.
  alarm.observe(three_options({0.5, 0.0, 0.5}, 0.05, 0.5, 0.5), 0.1, 30, 1000);
  EXPECT_FALSE(alarm.on);
  EXPECT_EQ(alarm.rows_fired, 1);
  // Fewer than two used options: nothing measured, the last verdict stands.
  alarm.observe(three_options({1.0, 0.0, 0.0}, 0.0, 0.0, 0.0), 0.1, 40, 1000);
  EXPECT_EQ(alarm.rows_measured, 3);
}

TEST(OptionAlarmLines, ASummaryNamesTheCollapsedPairAndTheGoalVerdict) {
  const nlohmann::json quiet = {
      {"phases", {{"train", {{"options", {{"collapse", {{"fired", false}, {"closest_used", nullptr}}}}}}},
                  {"transfer", nullptr}}}};
  EXPECT_TRUE(option_alarm_lines(quiet).empty());
  const nlohmann::json loud = {
      {"phases",
       {{"train",
         {{"options",
           {{"dead_features", {{"share", 1.0}, {"fired", true}}},
            {"collapse",
             {{"fired", true}, {"threshold", 0.1}, {"closest_used", {{"options", {0, 1}}, {"distance", 0.031}}}}}}}}}}},
      {"option_goal_verdict", {{"alarm", true}, {"text", "option 1 reaches no goal"}}}};
  const std::vector<std::string> lines = option_alarm_lines(loud);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0], "train: the last hidden layer is dead (100% of its units are zero on every state and option of "
                      "the last rollout): every head sees only its bias");
  EXPECT_EQ(lines[1], "train: options 0 and 1 act alike (distance 0.031 < 0.1)");
  EXPECT_EQ(lines[2], "options: option 1 reaches no goal");
}

TEST(OptionAlarmLines, TransferMastersThatNeverChooseAGoodOptionAreNamed) {
  // Each option reaches its own goal, but the transfer masters put 0.01% of the steps on option 0.
  nlohmann::json summary = {
      {"phases", {{"train", nullptr}, {"transfer", {{"options", {{"share", {0.0001, 0.9999}}}}}}}},
      {"option_goal_verdict", {{"alarm", false}, {"text", "each option reaches its own goal"}}}};
  const std::vector<std::string> lines = option_alarm_lines(summary);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0], "transfer: the masters choose option 0 in 0.01% of the steps although it reaches a goal of its "
                      "own: the tasks that need it are left to another option");
  summary["phases"]["transfer"]["options"]["share"] = {0.4, 0.6};
  EXPECT_TRUE(option_alarm_lines(summary).empty());
}

}  // namespace
}  // namespace msol::train
