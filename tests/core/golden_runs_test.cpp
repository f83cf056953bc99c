// Golden runs: for every method a short fixed-seed run of the `msol` binary (one thread) whose metrics.csv (all
// columns but fps and elapsed_s) and final parameters must stay bitwise equal to the files recorded in
// tests/data/golden/ by the build before the run-loop redesign. A change that alters numbers on purpose
// re-records them with MSOL_GOLDEN_RECORD=1 and says why in its commit. The recorded runs have no evaluation
// before their first update (eval.at_start = false); a second test runs each with it and finds every other row
// and the parameters unchanged.
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <zlib.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

struct GoldenRun {
  std::string name;
  std::string config;                // under configs/
  std::vector<std::string> sets;     // method-specific overrides, after the shared small ones
  std::string from;                  // name of an earlier golden run to start from (--from), or empty
  std::string final_checkpoint;      // the checkpoint whose parameters are compared
};

// Small networks and budgets: every method's loop runs its logging, evaluation, checkpoint and (where it has
// them) task-reset and schedule code within a few seconds.
const std::vector<std::string> kSmallTaxi = {
    "model.hidden=32", "model.hidden2=16", "model.option_embed=8", "model.features=32",
    "train.frames_per_task=600", "transfer.frames_per_task=300", "log.interval_frames=60",
    "eval.interval_frames=300", "eval.episodes_per_task=2", "log.checkpoint_interval_frames=150", "threads=1",
    "eval.at_start=false"};

const std::vector<GoldenRun>& golden_runs() {
  static const std::vector<GoldenRun> runs = {
      {"msol-a2c", "taxi-msol.toml", {"train.task_reset_interval=10", "train.tasks_per_reset=2"}, "",
       "transfer-final.ckpt"},
      {"msol-ppo", "taxi-msol-ppo.toml", {"train.frames_per_task=1200"}, "", "transfer-final.ckpt"},
      {"distral-action", "taxi-distral-action.toml", {}, "", "transfer-final.ckpt"},
      {"msol-moving-bandits", "moving-bandits-msol.toml", {"env.bandit_tasks=3"}, "", "transfer-final.ckpt"},
      {"hard-options", "taxi-msol-frozen.toml", {}, "", "transfer-final.ckpt"},
      {"hard-primitives", "taxi-msol-frozen-primitives.toml", {}, "", "transfer-final.ckpt"},
      {"flat", "taxi-flat.toml", {}, "", "transfer-final.ckpt"},
      {"flat-encoder", "taxi-flat-encoder.toml", {}, "msol-a2c", "transfer-final.ckpt"},
      // Recorded before the staggered schedule existed: the lockstep one, unchanged.
      {"mlsh", "moving-bandits-mlsh.toml",
       {"env.bandit_tasks=3", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1", "mlsh.epochs=2",
        "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=3", "mlsh.goal_episodes=4",
        "train.frames_per_task=600", "transfer.frames_per_task=120", "log.interval_frames=60",
        "mlsh.schedule=lockstep"},
       "", "transfer-final.ckpt"},
      {"mlsh-staggered", "moving-bandits-mlsh.toml",
       {"env.bandit_tasks=3", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1", "mlsh.epochs=2",
        "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=3", "mlsh.goal_episodes=4",
        "train.frames_per_task=600", "transfer.frames_per_task=120", "log.interval_frames=60"},
       "", "transfer-final.ckpt"},
      {"option-critic", "taxi-option-critic.toml", {}, "", "transfer-final.ckpt"},
  };
  return runs;
}

void PrintTo(const GoldenRun& run, std::ostream* os) { *os << run.name; }

fs::path golden_dir() { return fs::path(MSOL_SOURCE_DIR) / "tests" / "data" / "golden"; }
bool recording() { return std::getenv("MSOL_GOLDEN_RECORD") != nullptr; }
// MSOL_GOLDEN_BINARY runs another build's binary (e.g. the one the golden files were recorded with).
std::string binary() {
  const char* other = std::getenv("MSOL_GOLDEN_BINARY");
  return other ? other : MSOL_BINARY;
}

// metrics.csv without the columns that measure time.
std::string metrics_without_timing(const fs::path& csv) {
  std::ifstream f(csv);
  std::string line, out;
  std::vector<bool> keep;
  while (std::getline(f, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string cell; std::getline(ls, cell, ',');) cells.push_back(cell);
    if (keep.empty())
      for (const auto& c : cells) keep.push_back(c != "fps" && c != "elapsed_s");
    std::string row;
    for (size_t i = 0; i < cells.size(); ++i)
      if (i >= keep.size() || keep[i]) row += (row.empty() ? "" : ",") + cells[i];
    out += row + "\n";
  }
  return out;
}

// Every tensor of the checkpoint's networks as "path dtype shape crc32-of-bytes", sorted by path.
std::string parameter_digest(const fs::path& checkpoint) {
  std::vector<std::string> lines;
  for (const auto& [name, t] : testing::network_tensors(checkpoint)) {
    const torch::Tensor c = t.contiguous();
    const uLong crc = crc32(0L, static_cast<const Bytef*>(c.data_ptr()), uInt(c.numel() * c.element_size()));
    lines.push_back(name + " " + c10::toString(c.scalar_type()) + " " + c10::str(c.sizes()) + " " + std::to_string(crc));
  }
  std::sort(lines.begin(), lines.end());
  std::string out;
  for (const auto& l : lines) out += l + "\n";
  return out;
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

class GoldenRunTest : public ::testing::TestWithParam<GoldenRun> {};

// Runs `run` (and first the run it starts from, in the same scratch root) with `extra` sets after its own.
void run_chain(const GoldenRun& run, const fs::path& root, const std::vector<std::string>& extra) {
  std::vector<const GoldenRun*> chain = {&run};
  while (!chain.back()->from.empty())
    for (const auto& r : golden_runs())
      if (r.name == chain.back()->from) chain.push_back(&r);
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
    const GoldenRun& r = **it;
    std::string cmd = binary() + " train " + MSOL_SOURCE_DIR + "/configs/" + r.config + " --quiet --out " +
                      (root / r.name).string();
    for (const auto& s : kSmallTaxi) cmd += " --set " + s;
    for (const auto& s : r.sets) cmd += " --set " + s;
    for (const auto& s : extra) cmd += " --set " + s;
    if (!r.from.empty()) cmd += " --from " + (root / r.from).string();
    cmd += " > " + (root / (r.name + ".log")).string() + " 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd << "\n" << read_text(root / (r.name + ".log"));
  }
}

// The rows of a metrics text (header first) whose `column` holds `value`, and the text without them.
struct SplitRows {
  std::vector<std::string> matching;
  std::string rest;
};
SplitRows split_rows(const std::string& text, const std::string& column, const std::string& value) {
  std::stringstream in(text);
  std::string line;
  std::getline(in, line);
  SplitRows out{{}, line + "\n"};
  size_t index = 0;
  for (std::stringstream hs(line); std::getline(hs, line, ',') && line != column;) ++index;
  for (std::string row; std::getline(in, row);) {
    std::vector<std::string> cells;
    std::stringstream rs(row);
    for (std::string cell; std::getline(rs, cell, ',');) cells.push_back(cell);
    if (index < cells.size() && cells[index] == value)
      out.matching.push_back(row);
    else
      out.rest += row + "\n";
  }
  return out;
}

TEST_P(GoldenRunTest, MetricsAndFinalParametersEqualTheRecordedRun) {
  const GoldenRun& run = GetParam();
  const fs::path root = testing::fresh_dir("golden");
  fs::create_directories(root);
  run_chain(run, root, {});
  if (HasFatalFailure()) return;
  const fs::path dir = root / run.name;
  const std::string metrics = metrics_without_timing(dir / "metrics.csv");
  const std::string params = parameter_digest(dir / "checkpoints" / run.final_checkpoint);
  ASSERT_FALSE(params.empty()) << "no network found in " << run.final_checkpoint;
  const fs::path golden = golden_dir() / run.name;
  if (recording()) {
    fs::create_directories(golden);
    std::ofstream(golden / "metrics.csv") << metrics;
    std::ofstream(golden / "params.txt") << params;
    GTEST_SKIP() << "recorded " << golden.string();
  }
  ASSERT_TRUE(fs::exists(golden / "metrics.csv")) << "no golden files for " << run.name;
  EXPECT_EQ(metrics, read_text(golden / "metrics.csv")) << run.name << ": metrics differ from the recorded run";
  EXPECT_EQ(params, read_text(golden / "params.txt")) << run.name << ": final parameters differ from the recorded run";
  fs::remove_all(root);
}

// An evaluation before each phase's first update (the curves' frame 0, eval.at_start) adds one row per phase
// with frames 0 and changes nothing after it: the other rows and the final parameters equal the recorded run.
TEST_P(GoldenRunTest, AnEvaluationBeforeTheFirstUpdateChangesNoOtherRowNorTheParameters) {
  const GoldenRun& run = GetParam();
  if (recording()) GTEST_SKIP() << "recording";
  const fs::path root = testing::fresh_dir("golden-at-start");
  fs::create_directories(root);
  run_chain(run, root, {"eval.at_start=true"});
  if (HasFatalFailure()) return;
  const fs::path dir = root / run.name;
  const SplitRows rows = split_rows(metrics_without_timing(dir / "metrics.csv"), "update", "0");
  EXPECT_EQ(rows.rest, read_text(golden_dir() / run.name / "metrics.csv")) << run.name;
  EXPECT_EQ(parameter_digest(dir / "checkpoints" / run.final_checkpoint),
            read_text(golden_dir() / run.name / "params.txt")) << run.name;
  const std::string phases = run.config.find("flat") != std::string::npos || !run.from.empty() ? "transfer" : "both";
  ASSERT_EQ(rows.matching.size(), phases == "both" ? 2u : 1u) << run.name;
  for (const std::string& row : rows.matching) {
    EXPECT_NE(row.find(",0,0,nan,"), std::string::npos) << row;  // update 0, frames 0, no training return
  }
  fs::remove_all(root);
}

INSTANTIATE_TEST_SUITE_P(EveryMethod, GoldenRunTest, ::testing::ValuesIn(golden_runs()),
                         [](const auto& param_info) {
                           std::string n = param_info.param.name;
                           for (char& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

}  // namespace
}  // namespace msol
