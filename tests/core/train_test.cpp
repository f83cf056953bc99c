// Training runs end to end: the run directory's contents, checkpoint round trips, and short learning tests.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "envs/task_family.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "io/metrics.h"
#include "train/checkpoint.h"
#include "methods/msol_method.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"
#include "update_rows.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

using testing::fresh_dir;
using testing::read_csv;

io::Config config_with(const std::vector<std::string>& sets) { return testing::config_from("taxi-msol.toml", sets); }

TEST(Train, RunDirectoryHoldsResolvedConfigMetricsCheckpointsAndSummary) {
  const fs::path dir = fresh_dir("rundir");
  const io::Config c = config_with({"train.frames_per_task=600", "transfer.frames_per_task=300", "log.interval_frames=150",
                                    "eval.interval_frames=300", "eval.episodes_per_task=2", "model.hidden=32",
                                    "model.hidden2=16", "model.features=32", "model.option_embed=8"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  ASSERT_TRUE(s.train && s.transfer);
  EXPECT_EQ(s.train->frames_per_task, 600);

  io::Config reread(train::run_config_schema());
  reread.merge_file((dir / "config.toml").string());
  EXPECT_TRUE(reread == c);

  // Before each phase's first update one evaluation row (update 0, frames 0, no training numbers), then the
  // phase's rows: 1 + 4 for option learning, 1 + 2 for the transfer.
  const auto rows = read_csv(dir / "metrics.csv");
  ASSERT_EQ(rows.size(), 1u + 4u + 1u + 2u);
  for (size_t at : {size_t(0), size_t(5)}) {
    EXPECT_EQ(rows.at(at).at("phase"), at == 0 ? "train" : "transfer");
    EXPECT_EQ(rows.at(at).at("update"), "0");
    EXPECT_EQ(rows.at(at).at("frames_per_task"), "0");
    EXPECT_EQ(rows.at(at).at("train_return"), "nan");
    EXPECT_NE(rows.at(at).at("eval_return"), "nan");
  }
  EXPECT_EQ(rows.back().at("phase"), "transfer");
  EXPECT_EQ(rows.at(4).at("frames_per_task"), "600");
  EXPECT_NE(rows.at(4).at("eval_return"), "nan");
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "train-final.ckpt"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "transfer-final.ckpt"));

  std::ifstream sf(dir / "summary.json");
  const nlohmann::json j = nlohmann::json::parse(sf);
  EXPECT_NEAR(j.at("train_return").get<double>(), s.train->final_eval_return, 1e-9);
  EXPECT_NEAR(j.at("transfer_return").get<double>(), s.transfer->final_eval_return, 1e-9);
  EXPECT_EQ(j.at("frames_per_task").get<int64_t>(), 900);
  EXPECT_GT(j.at("fps").get<double>(), 0.0);
  fs::remove_all(dir);
}

TEST(Train, ExistingRunDirectoryIsNeverOverwritten) {
  const fs::path dir = fresh_dir("exists");
  fs::create_directories(dir);
  std::ofstream(dir / "keep.txt") << "precious";
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  EXPECT_THROW(train::run(config_with({"train.frames_per_task=300", "phases=train"}), o), std::runtime_error);
  std::ifstream f(dir / "keep.txt");
  std::string s;
  f >> s;
  EXPECT_EQ(s, "precious");
  EXPECT_FALSE(fs::exists(dir / "metrics.csv"));
  fs::remove_all(dir);
}

TEST(Checkpoint, RoundTripReproducesTheSameActionDistributions) {
  const fs::path dir = fresh_dir("ckpt");
  fs::create_directories(dir);
  torch::manual_seed(3);
  train::PolicyStructure st;
  st.config = models::PolicyConfig{72, 1, 6, 4, 12, 32, 16, 8, 32};
  models::HierarchicalPolicy p = train::build_policy(st);
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
  }
  const std::string path = (dir / "a.ckpt").string();
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(9);
  train::CheckpointWriter w({{"method", "msol"}, {"phase", "train"}, {"update", 17}, {"structure", train::structure_to_json(st)}});
  w.model(*p);
  w.rng(gen);
  w.write(path);
  train::MsolCheckpoint c = train::load_msol_checkpoint(path);
  EXPECT_EQ(c.update, 17);
  const torch::Tensor obs = torch::randint(0, 72, {12 * 2, 1}, torch::kInt64);
  const torch::Tensor z = torch::randint(0, 4, {24}, torch::kInt64);
  models::PolicyPass a(*p, obs), b(*c.policy, obs);
  EXPECT_TRUE(torch::equal(a.action_logp(z), b.action_logp(z)));
  EXPECT_TRUE(torch::equal(a.master_logp(), b.master_logp()));
  EXPECT_TRUE(torch::equal(a.termination_logp(z), b.termination_logp(z)));
  EXPECT_TRUE(torch::equal(a.prior_termination_logp(z), b.prior_termination_logp(z)));
  EXPECT_TRUE(torch::equal(a.value(z), b.value(z)));
  at::Generator restored = at::make_generator<at::CPUGeneratorImpl>(1);
  train::Checkpoint::read(path).load_rng(restored);
  EXPECT_TRUE(torch::equal(restored.get_state(), gen.get_state()));
  fs::remove_all(dir);
}

TEST(Transfer, FromATrainedCheckpointRunsOnTheTestTasks) {
  const fs::path trained = fresh_dir("trained"), transfer = fresh_dir("transfer");
  const std::vector<std::string> small = {"model.hidden=32", "model.hidden2=16", "model.features=32", "model.option_embed=8",
                                          "eval.episodes_per_task=1", "env.split=gen"};
  auto sets = small;
  sets.insert(sets.end(), {"phases=train", "train.frames_per_task=300"});
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = trained.string();
  train::run(config_with(sets), o);
  sets = small;
  sets.insert(sets.end(), {"phases=transfer", "transfer.frames_per_task=300", "transfer.mode=frozen"});
  o.out_dir = transfer.string();
  o.from_checkpoint = trained.string();
  const train::RunSummary s = train::run(config_with(sets), o);
  ASSERT_TRUE(s.transfer && !s.train);
  EXPECT_EQ(s.transfer->final_eval_task_returns.size(), 4u);  // the 4 held-out tasks
  // A checkpoint whose architecture does not fit the config is refused with a message.
  sets.push_back("model.options=3");
  o.out_dir = (transfer / "other").string();
  EXPECT_THROW(train::run(config_with(sets), o), std::runtime_error);
  fs::remove_all(trained);
  fs::remove_all(transfer);
}

TEST(Train, NonFiniteLossesStopTheRunWithAMessageAndKeepTheLastGoodCheckpoint) {
  const fs::path dir = fresh_dir("nonfinite");
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = dir.string();
  // A learning rate of 10 with no effective clipping blows the parameters up within a few hundred updates.
  const io::Config c = config_with({"phases=train", "train.frames_per_task=15000", "train.lr=10",
                                    "optim.max_grad_norm=1e9", "log.interval_frames=15",
                                    "log.checkpoint_interval_frames=15", "eval.interval_frames=100000",
                                    "log.keep_checkpoints=2"});
  try {
    train::run(c, o);
    FAIL() << "the run finished although its parameters should have diverged";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("non-finite"), std::string::npos) << e.what();
  }
  const auto ckpts = io::list_checkpoints((dir / "checkpoints").string(), "train");
  ASSERT_FALSE(ckpts.empty());
  const train::MsolCheckpoint last = train::load_msol_checkpoint(ckpts.back());
  for (const auto& p : last.policy->parameters()) EXPECT_TRUE(torch::isfinite(p).all().item<bool>());
  fs::remove_all(dir);
}

// CI-sized learning test (fixed seed, about 20 s): MSOL on the 12 Taxi tasks goes from the random policy's
// return (about -4.7) to clearly positive progress within 24k frames per task.
TEST(Learning, MsolOnTaxiImprovesTheTrainingReturnClearlyWithinASmallBudget) {
  const fs::path dir = fresh_dir("learn_msol");
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = dir.string();
  const train::RunSummary s = train::run(config_with({"phases=train", "train.frames_per_task=24000",
                                                      "eval.interval_frames=6000", "log.interval_frames=3000"}), o);
  const auto rows = testing::update_rows(read_csv(dir / "metrics.csv"));
  const double first = std::stod(rows.front().at("train_return"));
  const double last = std::stod(rows.back().at("train_return"));
  EXPECT_LT(first, -4.0);
  EXPECT_GT(last, first + 2.5) << "training return " << first << " -> " << last;
  EXPECT_GT(s.train->final_eval_return, -2.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
