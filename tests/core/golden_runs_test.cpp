// Golden runs: for every method a short fixed-seed run of the `msol` binary (one thread) whose metrics.csv (all
// columns but fps and elapsed_s) and final parameters must stay bitwise equal to the files recorded in
// tests/data/golden/NAME/MACHINE/. The float order of the products depends on the machine (the float kernels'
// vector width and the GEMM backend, as summary.json records them), so each machine kind has its own recording;
// on a machine with none, the metrics are compared to another machine's within a relative 1e-3 (the order of
// float sums moves them by about 1e-6; any change of the method moves them by far more) and the parameters'
// bitwise digest is not compared. A change that alters numbers on purpose re-records them with
// MSOL_GOLDEN_RECORD=1 on each machine kind it can reach and says why in its commit. The recorded runs have no evaluation
// before their first update (eval.at_start = false); a second test runs each with it and finds every other row
// and the parameters unchanged.
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"
#include "train/checkpoint.h"
#include "train/registry.h"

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
      {"random", "taxi-random.toml", {}, "", "transfer-final.ckpt"},
      // Continuous actions on the MuJoCo point mass: Gaussian options (MSOL, Distral) and the flat Gaussian policy.
      // Recorded at gamma 0.99, before the configs took the paper's Moving Bandits gamma (0.95): pinned, unchanged.
      {"msol-point-bandits", "point-bandits-msol.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=2", "train.task_reset_interval=20", "optim.gamma=0.99"}, "",
       "transfer-final.ckpt"},
      {"msol-ppo-point-bandits", "point-bandits-msol-ppo.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=2", "train.task_reset_interval=3", "ppo.epochs=2", "optim.gamma=0.99"},
       "", "transfer-final.ckpt"},
      {"distral-point-bandits", "point-bandits-distral.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=2", "optim.gamma=0.99"}, "", "transfer-final.ckpt"},
      {"flat-point-bandits", "point-bandits-flat.toml", {"env.bandit_tasks=3", "env.envs_per_task=2", "optim.gamma=0.99"},
       "", "transfer-final.ckpt"},
      {"flat-ppo-point-bandits", "point-bandits-flat-ppo.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=2", "ppo.epochs=2", "optim.gamma=0.99"}, "", "transfer-final.ckpt"},
      {"mlsh-point-bandits", "point-bandits-mlsh.toml",
       {"env.bandit_tasks=3", "env.envs_per_task=2", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1",
        "mlsh.epochs=2", "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=3", "mlsh.goal_episodes=4",
        "train.frames_per_task=600", "transfer.frames_per_task=120", "log.interval_frames=60"},
       "", "transfer-final.ckpt"},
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

// The machine a run's numbers belong to, as a folder name: "avx2-onednn-avx2" (simd, then gemm, of summary.json).
std::string machine_of(const fs::path& run_dir) {
  std::ifstream f(run_dir / "summary.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  std::string m = j.value("simd", std::string("unknown")) + "-" + j.value("gemm", std::string("unknown"));
  for (char& c : m)
    if (c == ' ') c = '-';
  return m;
}

// Where the recording to compare with is: this machine's (exact), else the first other machine's (within 1e-3).
struct GoldenFiles {
  fs::path dir;
  bool exact = false;
};
GoldenFiles golden_files(const GoldenRun& run, const std::string& machine) {
  const fs::path own = golden_dir() / run.name / machine;
  if (fs::exists(own / "metrics.csv")) return {own, true};
  std::vector<fs::path> others;
  if (fs::exists(golden_dir() / run.name))
    for (const auto& e : fs::directory_iterator(golden_dir() / run.name))
      if (fs::exists(e.path() / "metrics.csv")) others.push_back(e.path());
  std::sort(others.begin(), others.end());
  return {others.empty() ? own : others.front(), false};
}

std::vector<std::vector<std::string>> csv_cells(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::stringstream in(text);
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string cell; std::getline(ls, cell, ',');) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

// Bitwise on the recording's machine; elsewhere every number within a relative 1e-3 and every other cell equal.
void expect_metrics_match(const std::string& metrics, const GoldenFiles& golden, const std::string& name) {
  const std::string recorded = read_text(golden.dir / "metrics.csv");
  if (golden.exact) {
    EXPECT_EQ(metrics, recorded) << name << ": metrics differ from the recorded run (" << golden.dir << ")";
    return;
  }
  std::cout << "[ NOTE     ] " << name << ": no recording for this machine; metrics compared within 1e-3 to "
            << golden.dir.filename() << "\n";
  const auto a = csv_cells(metrics), b = csv_cells(recorded);
  ASSERT_EQ(a.size(), b.size()) << name << ": rows";
  for (size_t r = 0; r < a.size(); ++r) {
    ASSERT_EQ(a[r].size(), b[r].size()) << name << ": row " << r;
    for (size_t c = 0; c < a[r].size(); ++c) {
      char* end_a = nullptr;
      char* end_b = nullptr;
      const double x = std::strtod(a[r][c].c_str(), &end_a), y = std::strtod(b[r][c].c_str(), &end_b);
      if (r == 0 || *end_a != '\0' || *end_b != '\0' || a[r][c].empty()) {
        EXPECT_EQ(a[r][c], b[r][c]) << name << ": row " << r << " column " << b[0][c];
      } else if (std::isnan(x) || std::isnan(y)) {
        EXPECT_EQ(std::isnan(x), std::isnan(y)) << name << ": row " << r << " column " << b[0][c];
      } else {
        EXPECT_NEAR(x, y, 1e-3 * std::max(1e-3, std::abs(y))) << name << ": row " << r << " column " << b[0][c];
      }
    }
  }
}

void expect_params_match(const std::string& params, const GoldenFiles& golden, const std::string& name) {
  if (golden.exact) {
    EXPECT_EQ(params, read_text(golden.dir / "params.txt")) << name << ": final parameters differ from the recorded run";
  }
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
  const std::string metrics = testing::metrics_without_timing(dir / "metrics.csv");
  std::string params = parameter_digest(dir / "checkpoints" / run.final_checkpoint);
  // A method whose structure says it has no parameters (random) records that; any other must have a network.
  const nlohmann::json structure = train::Checkpoint::read((dir / "checkpoints" / run.final_checkpoint).string()).structure();
  if (params.empty() && structure.contains("parameters") && structure.at("parameters").empty()) params = "no parameters\n";
  ASSERT_FALSE(params.empty()) << "no network found in " << run.final_checkpoint;
  const std::string machine = machine_of(dir);
  if (recording()) {
    const fs::path golden = golden_dir() / run.name / machine;
    fs::create_directories(golden);
    std::ofstream(golden / "metrics.csv") << metrics;
    std::ofstream(golden / "params.txt") << params;
    GTEST_SKIP() << "recorded " << golden.string();
  }
  const GoldenFiles golden = golden_files(run, machine);
  ASSERT_TRUE(fs::exists(golden.dir / "metrics.csv")) << "no golden files for " << run.name;
  expect_metrics_match(metrics, golden, run.name);
  expect_params_match(params, golden, run.name);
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
  const SplitRows rows = split_rows(testing::metrics_without_timing(dir / "metrics.csv"), "update", "0");
  const GoldenFiles golden = golden_files(run, machine_of(dir));
  ASSERT_TRUE(fs::exists(golden.dir / "metrics.csv")) << "no golden files for " << run.name;
  expect_metrics_match(rows.rest, golden, run.name);
  const std::string digest = parameter_digest(dir / "checkpoints" / run.final_checkpoint);
  expect_params_match(digest.empty() ? "no parameters\n" : digest, golden, run.name);
  const std::string phases =
      testing::config_from(run.config, run.sets).get_string("phases") == "transfer" || !run.from.empty() ? "transfer"
                                                                                                        : "both";
  ASSERT_EQ(rows.matching.size(), phases == "both" ? 2u : 1u) << run.name;
  for (const std::string& row : rows.matching) {
    EXPECT_NE(row.find(",0,0,nan,"), std::string::npos) << row;  // update 0, frames 0, no training return
  }
  fs::remove_all(root);
}

// A method added to the registry (methods/registry.cpp) without a golden run here fails this test: add its line
// above and record it (docs/ARCHITECTURE.md, the method recipe).
TEST(GoldenRunList, CoversEveryMethodOfTheRegistry) {
  std::set<std::string> covered;
  for (const GoldenRun& r : golden_runs()) covered.insert(testing::config_from(r.config, {}).get_string("algo"));
  for (const std::string& name : train::method_names())
    EXPECT_TRUE(covered.count(name)) << "algo = \"" << name << "\" has no golden run in golden_runs()";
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
