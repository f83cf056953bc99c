// `msol experiment --records DIR` as a user splits an experiment over machines: a launch writes its finished runs'
// records, another output folder takes them (the same tables, nothing run again), a training checkpoint is kept
// while a run that starts from it has no record and pruned once all have one (a transfer whose record is then
// missing runs after its training runs again), and a record of another budget, or one with a file missing, is
// refused in one line with nothing written.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "../common/shell.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using io::testing::TempDir;
using testing::slurp;

bool says(const msol::testing::ShellResult& r, const std::string& text) { return r.out.find(text) != std::string::npos; }

struct Records {
  TempDir tmp;
  fs::path experiments = testing::write_tiny_experiments(tmp.path());
  fs::path records = tmp.path() / "records";
  std::string launch(const std::string& out, const std::string& flags = "") const {
    return "experiment tiny --experiments " + experiments.string() + " --out " + (tmp.path() / out).string() +
           " --records " + records.string() + " --jobs 2 --quiet " + flags;
  }
};

TEST(ExperimentRecords, AnotherOutputTakesTheRecordsAndAMissingTransferRecordRunsAfterItsPrunedTrainingRunsAgain) {
  const Records r;
  const auto first = msol::testing::run_msol(r.launch("a"));
  ASSERT_EQ(first.status, 0) << first.out;
  // Every run that starts from a training run has its record: the training checkpoints (2 seeds) are pruned.
  EXPECT_TRUE(says(first, "records: 8 written, 0 unchanged")) << first.out;
  EXPECT_TRUE(says(first, "2 training checkpoint(s) pruned")) << first.out;
  EXPECT_FALSE(fs::exists(r.records / "train/seed1/checkpoints"));
  EXPECT_TRUE(fs::exists(r.records / "train/seed1/summary.json"));
  EXPECT_TRUE(fs::exists(r.records / "soft/seed1/metrics.csv.gz"));  // compressed in the record
  EXPECT_FALSE(fs::exists(r.records / "soft/seed1/metrics.csv"));
  EXPECT_FALSE(fs::exists(r.records / "soft/seed1/checkpoints"));
  EXPECT_FALSE(fs::exists(r.records / "soft/seed1/run.json"));  // where `from` was on that machine: not kept

  // Another machine: the aggregation alone draws the same table from the records.
  const auto taken = msol::testing::run_msol(r.launch("b", "--aggregate-only"));
  ASSERT_EQ(taken.status, 0) << taken.out;
  EXPECT_TRUE(says(taken, "records: 8 finished run(s) taken")) << taken.out;
  EXPECT_TRUE(says(taken, "8 of 8 runs finished")) << taken.out;
  EXPECT_EQ(slurp(r.tmp.path() / "b/results/tiny/table.csv"), slurp(r.tmp.path() / "a/results/tiny/table.csv"));
  // The run directories made from the records hold metrics.csv as msol train writes it, byte for byte.
  EXPECT_EQ(slurp(r.tmp.path() / "b/runs/soft/seed1/metrics.csv"), slurp(r.tmp.path() / "a/runs/soft/seed1/metrics.csv"));
  // Records written before metrics were compressed (a plain metrics.csv) are read as they are: the same table.
  const fs::path old_records = r.tmp.path() / "old-records";
  fs::copy(r.records, old_records, fs::copy_options::recursive);
  for (const auto& f : fs::recursive_directory_iterator(old_records))
    if (f.path().filename() == "metrics.csv.gz") {
      const fs::path plain = f.path().parent_path() / "metrics.csv";
      fs::copy_file(r.tmp.path() / "a/runs" / f.path().parent_path().parent_path().filename() /
                        f.path().parent_path().filename() / "metrics.csv", plain);
    }
  for (const auto& d : fs::recursive_directory_iterator(old_records))
    if (d.path().filename() == "metrics.csv.gz") fs::remove(d.path());
  const auto old = msol::testing::run_msol("experiment tiny --experiments " + r.experiments.string() + " --out " +
                                           (r.tmp.path() / "d").string() + " --records " + old_records.string() +
                                           " --jobs 2 --quiet --aggregate-only");
  ASSERT_EQ(old.status, 0) << old.out;
  EXPECT_TRUE(says(old, "records: 8 finished run(s) taken")) << old.out;
  EXPECT_EQ(slurp(r.tmp.path() / "d/results/tiny/table.csv"), slurp(r.tmp.path() / "a/results/tiny/table.csv"));
  EXPECT_TRUE(fs::exists(old_records / "soft/seed1/metrics.csv"));  // an unchanged record is left as it was
  EXPECT_FALSE(fs::exists(old_records / "soft/seed1/metrics.csv.gz"));
  const auto again = msol::testing::run_msol(r.launch("b"));
  ASSERT_EQ(again.status, 0) << again.out;
  EXPECT_TRUE(says(again, "0 runs finished now, 8 already finished")) << again.out;
  EXPECT_TRUE(says(again, "records: 0 written, 8 unchanged")) << again.out;

  // A transfer whose record is missing: its training run's checkpoint was pruned, so the training runs again here
  // (and ends as its record says: same seed, same numbers), then the transfer from it, and the other transfer of
  // that seed too, whose record was made from the first machine's training.
  const std::string train_summary = slurp(r.records / "train/seed1/summary.json");
  fs::remove_all(r.records / "soft/seed1");
  const auto plan = msol::testing::run_msol(r.launch("c", "--plan"));
  ASSERT_EQ(plan.status, 0) << plan.out;
  EXPECT_TRUE(says(plan, "records: 5 finished run(s) would be taken")) << plan.out;
  EXPECT_TRUE(says(plan, "records: 1 training run(s) would run again here")) << plan.out;
  EXPECT_TRUE(says(plan, "records: 1 recorded run(s) would run again from them here")) << plan.out;
  EXPECT_FALSE(fs::exists(r.tmp.path() / "c/runs")) << "--plan wrote run directories";
  const auto rest = msol::testing::run_msol(r.launch("c"));
  ASSERT_EQ(rest.status, 0) << rest.out;
  EXPECT_TRUE(says(rest, "3 runs finished now, 5 already finished")) << rest.out;
  EXPECT_TRUE(says(rest, "1 training checkpoint(s) pruned")) << rest.out;
  for (const char* transfer : {"soft", "hard"})  // both start from the training that ran here
    EXPECT_NE(slurp(r.tmp.path() / "c/runs" / transfer / "seed1/run.json").find((r.tmp.path() / "c/runs/train/seed1").string()),
              std::string::npos) << transfer;
  // The other seed's training and transfers were all taken from the records: nothing of seed 2 ran here.
  EXPECT_FALSE(fs::exists(r.tmp.path() / "c/runs/train/seed2/checkpoints")) << "seed 2's training ran again";
  EXPECT_TRUE(fs::exists(r.records / "soft/seed1/summary.json"));
  EXPECT_FALSE(fs::exists(r.records / "train/seed1/checkpoints"));
  // The training run here ended where its record had: the summary differs only by its timing.
  const auto without_timing = [](std::string s) {
    auto j = nlohmann::json::parse(s);
    j.erase("fps");
    for (auto& [k, v] : j["phases"].items())
      if (v.is_object()) v.erase("fps"), v.erase("seconds");
    return j;
  };
  EXPECT_EQ(without_timing(slurp(r.tmp.path() / "c/runs/train/seed1/summary.json")), without_timing(train_summary));
}

TEST(ExperimentRecords, ARecordOfAnotherBudgetOrWithAFileMissingIsRefusedInOneLine) {
  const Records r;
  const auto first = msol::testing::run_msol(r.launch("a"));
  ASSERT_EQ(first.status, 0) << first.out;

  const auto other_budget = msol::testing::run_msol(r.launch("b", "--budget-scale 2"));
  EXPECT_NE(other_budget.status, 0) << other_budget.out;
  EXPECT_TRUE(says(other_budget, (r.records / "train/seed1").string() + " was run with train.frames_per_task = 600, "
                                 "the plan has 1200; use records of the same configs")) << other_budget.out;
  EXPECT_EQ(std::count(other_budget.out.begin(), other_budget.out.end(), '\n'), 1) << other_budget.out;
  EXPECT_FALSE(fs::exists(r.tmp.path() / "b/runs")) << "a refused import wrote run directories";

  fs::remove(r.records / "flat/seed2/metrics.csv.gz");
  const auto missing = msol::testing::run_msol(r.launch("c"));
  EXPECT_NE(missing.status, 0) << missing.out;
  EXPECT_TRUE(says(missing, "record " + (r.records / "flat/seed2").string() + " has no metrics.csv.gz (nor "
                            "metrics.csv); remove the record or export it again")) << missing.out;
  EXPECT_EQ(std::count(missing.out.begin(), missing.out.end(), '\n'), 1) << missing.out;
}

}  // namespace
}  // namespace msol::exp
