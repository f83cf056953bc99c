// Planning an experiment: shared option learning, seeds, budget scaling, the state of run directories on disk
// (finished runs skipped, interrupted ones resumed, a different config refused), bad experiment files, and the
// predicted wall time of parallel runs.
#include <gtest/gtest.h>

#include "exp/experiment.h"
#include "exp/launcher.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using io::testing::TempDir;
using testing::Planned;
using testing::write;
using testing::write_tiny_experiments;

TEST(ExperimentPlan, OptionLearningRunsOncePerSeedBeforeTheTransfersThatShareIt) {
  Planned p;
  const Plan plan = p.plan({"tiny", "tiny-train"});
  ASSERT_EQ(plan.runs.size(), 8u);  // (train, soft, hard, flat) x seeds 1, 2; tiny-train adds nothing
  for (int seed : {1, 2}) {
    const int train = plan.index_of("train", seed);
    ASSERT_GE(train, 0);
    EXPECT_EQ(plan.runs[size_t(train)].depends_on, -1);
    for (const char* id : {"soft", "hard"}) {
      const int i = plan.index_of(id, seed);
      ASSERT_GE(i, 0);
      EXPECT_EQ(plan.runs[size_t(i)].depends_on, train) << id;
      EXPECT_GT(i, train) << id;
      EXPECT_FALSE(plan.runs[size_t(i)].train.has_value());
      EXPECT_EQ(plan.runs[size_t(i)].transfer->tasks, 12);
    }
    EXPECT_EQ(plan.runs[size_t(plan.index_of("flat", seed))].depends_on, -1);
  }
  EXPECT_EQ(plan.runs[0].dir, p.tmp.path() / "out" / "runs" / "train" / "seed1");
  EXPECT_NE(plan.runs[0].config_toml.find("seed = 1"), std::string::npos);
}

TEST(ExperimentPlan, SeedsComeFromTheExperimentUnlessGiven) {
  Planned p;
  EXPECT_EQ(p.plan({"tiny"}).runs.size(), 8u);
  PlanOptions o;
  o.seeds = {7};
  const Plan plan = p.plan({"tiny"}, o);
  ASSERT_EQ(plan.runs.size(), 4u);
  for (const auto& r : plan.runs) EXPECT_EQ(r.seed, 7);
}

TEST(ExperimentPlan, BudgetScaleMultipliesBudgetsIntervalsAndTaskResets) {
  Planned p;
  PlanOptions o;
  o.budget_scale = 0.5;
  const Plan plan = p.plan({"tiny-train"}, o);
  const PlannedRun& r = plan.runs[0];
  ASSERT_TRUE(r.train.has_value());
  EXPECT_EQ(r.train->frames_per_task, 300);
  EXPECT_EQ(r.train->frames(), 300 * 12);
  EXPECT_EQ(r.train->evaluations, 1 + 300 / 75 + 1);  // before the first update, every 75 frames, the last
  for (const char* line : {"interval_frames = 75", "interval_frames = 30", "checkpoint_interval_frames = 75",
                           "task_reset_interval = 5"})
    EXPECT_NE(r.config_toml.find(line), std::string::npos) << line;
  o.budget_scale = 0.0;
  EXPECT_THROW(p.plan({"tiny"}, o), std::runtime_error);
}

TEST(ExperimentPlan, FinishedRunsAreSkippedInterruptedOnesResumedAndADifferentConfigRefused) {
  Planned p;
  const Plan before = p.plan({"tiny-train"});
  const PlannedRun& r = before.runs[0];
  EXPECT_EQ(r.state, RunState::NotStarted);
  write(r.dir / "config.toml", r.config_toml);
  EXPECT_EQ(p.plan({"tiny-train"}).runs[0].state, RunState::Interrupted);
  write(r.dir / "summary.json", "{}");
  EXPECT_EQ(p.plan({"tiny-train"}).runs[0].state, RunState::Finished);

  std::string other = r.config_toml;
  other.replace(other.find("frames_per_task = 600"), 21, "frames_per_task = 900");
  write(r.dir / "config.toml", other);
  try {
    p.plan({"tiny-train"});
    FAIL() << "a run directory with another config was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("train.frames_per_task = 900"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--out"), std::string::npos) << e.what();
  }
}

TEST(ExperimentPlan, BadExperimentFilesNameTheKeyOrRun) {
  auto error_of = [](const std::string& file, const std::string& text) {
    TempDir tmp;
    const fs::path dir = write_tiny_experiments(tmp.path());
    write(dir / file, text);
    try {
      Catalogue::load(dir);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  const std::string head = "name = \"bad\"\ntitle = \"t\"\nclaim = \"c\"\nseeds = [1]\n";
  EXPECT_NE(error_of("bad.toml", head + "colour = 1\n[[panel]]\ntitle=\"p\"\ncurve=[{label=\"a\", run=\"soft\"}]\n")
                .find("unknown key 'colour'"), std::string::npos);
  EXPECT_NE(error_of("bad.toml", head + "[[panel]]\ntitle=\"p\"\ncurve=[{label=\"a\", run=\"nope\"}]\n")
                .find("run 'nope' is not defined"), std::string::npos);
  EXPECT_NE(error_of("bad.toml", head + "[[panel]]\ntitle=\"p\"\ncurve=[{label=\"a\", run=\"soft\", phase=\"test\"}]\n")
                .find("use train or transfer"), std::string::npos);
  EXPECT_NE(error_of("runs.toml", "[runs.a]\nconfig = \"configs/tiny.toml\"\nfrom = \"b\"\n")
                .find("starts from 'b', which is not a run"), std::string::npos);
  EXPECT_NE(error_of("runs.toml", "[runs.a]\nconfig = \"configs/missing.toml\"\n").find("does not exist"),
            std::string::npos);

  Planned p;
  try {
    p.plan({"fig9"});
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("known: tiny, tiny-train"), std::string::npos) << e.what();
  }
}

TEST(ExperimentPlan, AConfigErrorNamesTheRunAndTheKey) {
  TempDir tmp;
  const fs::path dir = write_tiny_experiments(tmp.path());
  write(dir / "runs.toml", "[runs.flat]\nconfig = \"configs/tiny-flat.toml\"\nset = [\"train.lr_rate=1\"]\n");
  write(dir / "tiny.toml", "name = \"tiny\"\ntitle = \"t\"\nclaim = \"c\"\nseeds = [1]\n[[panel]]\ntitle = \"p\"\n"
                           "curve = [{label = \"flat\", run = \"flat\"}]\n");
  fs::remove(dir / "tiny-train.toml");
  const Catalogue c = Catalogue::load(dir);
  try {
    make_plan(c, {"tiny"}, PlanOptions{{}, 1.0, tmp.path() / "out"});
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("run 'flat'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("lr_rate"), std::string::npos) << e.what();
  }
}

TEST(ExperimentPlan, PredictedWallTimeFollowsTheLaunchersPolicy) {
  Planned p;
  PlanOptions o;
  o.seeds = {1};
  const Plan plan = p.plan({"tiny"}, o);  // train, soft (after train), hard (after train), flat
  ASSERT_EQ(plan.runs.size(), 4u);
  ASSERT_EQ(plan.runs[3].id, "flat");
  const std::vector<double> seconds = {10, 5, 4, 7};
  EXPECT_DOUBLE_EQ(predict_wall_seconds(plan, seconds, 1), 26.0);
  // Two slots: train 0-10 and flat 0-7; hard waits for train... soft 10-15, hard 10-14.
  EXPECT_DOUBLE_EQ(predict_wall_seconds(plan, seconds, 2), 15.0);
  EXPECT_DOUBLE_EQ(predict_wall_seconds(plan, seconds, 8), 15.0);
}

}  // namespace
}  // namespace msol::exp
