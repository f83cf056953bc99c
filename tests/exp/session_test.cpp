// The library side of `msol experiment`: the launch record read back as written, the arguments that re-plan a
// launch, the --seeds list, and the --plan forecast and table from cached or probed speeds.
#include <gtest/gtest.h>

#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "exp/forecast.h"
#include "exp/launch_record.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using testing::Planned;

TEST(LaunchRecord, ReadsBackWhatALaunchSavedAndNothingWhereNoLaunchWas) {
  io::testing::TempDir tmp;
  EXPECT_FALSE(read_launch(tmp.path() / "out").has_value());
  const LaunchRecord saved{{"fig2a", "fig3"}, "1,2", 0.25, tmp.path() / "experiments"};
  save_launch(saved, tmp.path() / "out");
  const std::optional<LaunchRecord> back = read_launch(tmp.path() / "out");
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->names, saved.names);
  EXPECT_EQ(back->seeds, "1,2");
  EXPECT_EQ(back->budget_scale, 0.25);
  EXPECT_EQ(back->experiments, fs::absolute(saved.experiments));
}

TEST(LaunchRecord, AnUnreadableRecordNamesItsFileAndWhatToPass) {
  io::testing::TempDir tmp;
  testing::write(tmp.path() / "out/launch.json", "{ not json");
  try {
    read_launch(tmp.path() / "out");
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("launch.json: unreadable"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("pass --seeds and --budget-scale"), std::string::npos) << e.what();
  }
}

TEST(LaunchRecord, ReplanArgumentsAggregateTheSameRunsWithoutRunningThem) {
  const LaunchRecord r{{"fig2a"}, "3", 0.5, "/x/experiments"};
  const std::vector<std::string> want = {"experiment", "fig2a", "--out", "/o", "--experiments", "/x/experiments",
                                         "--budget-scale", "0.5", "--aggregate-only", "--seeds", "3"};
  EXPECT_EQ(replan_args(r, "/o"), want);
  const LaunchRecord own_seeds{{"fig3"}, "", 1.0, "/x/experiments"};
  EXPECT_EQ(replan_args(own_seeds, "/o").back(), "--aggregate-only");
}

TEST(LaunchRecord, SeedsAreNonNegativeIntegersSeparatedByCommas) {
  EXPECT_EQ(parse_seeds("1,2,10"), (std::vector<int>{1, 2, 10}));
  EXPECT_TRUE(parse_seeds("").empty());
  for (const char* bad : {"1,,2", "a", "-1", "1.5"}) EXPECT_THROW(parse_seeds(bad), std::runtime_error) << bad;
}

TEST(LaunchRecord, TheExperimentsFolderGivenWinsOverTheSourceTree) {
  EXPECT_EQ(find_experiments_dir("/given", "/src"), fs::path("/given"));
}

TEST(Forecast, EachSpeedIsMeasuredOnceThenReadFromTheCacheFile) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  int probes = 0;
  const SpeedProbe probe = [&](const PlannedRun&, const std::string& phase, int) {
    ++probes;
    return MeasuredSpeed{phase == "train" ? 1200.0 : 600.0, 2.0};
  };
  const fs::path file = p.tmp.path() / "out/speeds.json";
  SpeedBook speeds(file, probe);
  const Forecast f = forecast_plan(plan, 1, speeds, 4);
  const int first = probes;
  EXPECT_GT(first, 0);
  EXPECT_LT(first, int(plan.runs.size()) * 2);  // runs of equal speed keys share one measurement
  SpeedBook again(file, probe);
  const Forecast g = forecast_plan(plan, 1, again, 4);
  EXPECT_EQ(probes, first);
  EXPECT_EQ(f.serial_seconds, g.serial_seconds);
  // The option-learning run: 600 frames x 12 tasks at 1200/s, plus 2 s per evaluation.
  const PlannedRun& train = plan.runs[size_t(plan.index_of("train", 1))];
  EXPECT_DOUBLE_EQ(f.alone[size_t(plan.index_of("train", 1))],
                   double(train.train->frames()) / 1200.0 + 2.0 * double(train.train->evaluations));
}

TEST(Forecast, SideBySideSpeedsAreMeasuredWithAsManyCopiesAsJobsUpToTheCores) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  std::vector<int> copies;
  SpeedBook speeds(p.tmp.path() / "out/speeds.json", [&](const PlannedRun&, const std::string&, int n) {
    copies.push_back(n);
    return MeasuredSpeed{1000.0 / n, 1.0};
  });
  const Forecast f = forecast_plan(plan, 8, speeds, 2);
  EXPECT_EQ(f.side_by_side, 2);
  for (int n : copies) EXPECT_TRUE(n == 1 || n == 2) << n;
  for (size_t i = 0; i < plan.runs.size(); ++i) EXPECT_GT(f.shared[i], f.alone[i]);
  EXPECT_LE(f.wall_seconds, f.serial_seconds * 2);
}

TEST(Forecast, ThePlanTableListsEveryRunAndTheTotals) {
  Planned p;
  const Plan plan = p.plan({"tiny"});
  SpeedBook speeds(p.tmp.path() / "out/speeds.json",
                   [](const PlannedRun&, const std::string&, int) { return MeasuredSpeed{1000.0, 1.0}; });
  const std::string table = plan_table(plan, forecast_plan(plan, 2, speeds, 2), 2);
  EXPECT_NE(table.find("run                                 seed algo"), std::string::npos) << table;
  for (const auto& r : plan.runs) EXPECT_NE(table.find(r.id), std::string::npos) << r.id;
  EXPECT_NE(table.find("8 runs, "), std::string::npos) << table;
  EXPECT_NE(table.find("with --jobs 2"), std::string::npos) << table;
  EXPECT_NE(table.find("measured alone and 2 side by side"), std::string::npos) << table;
}

TEST(Forecast, DurationsAndFramesReadAsPeopleSayThem) {
  EXPECT_EQ(duration_text(42), "42 s");
  EXPECT_EQ(duration_text(600), "10 min");
  EXPECT_EQ(duration_text(5400), "1.5 h");
  EXPECT_EQ(duration_text(std::numeric_limits<double>::infinity()), "?");
  EXPECT_EQ(frames_text(14400), "14k");
  EXPECT_EQ(frames_text(1.2e6), "1.2M");
}

}  // namespace
}  // namespace msol::exp
