// `msol bench`: the analytic FLOP count of the training loop against hand counts, the counted (executed) FLOPs
// against the analytic count where no tabulation applies and below it where it does, the stage clock, and the
// command's JSON.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/wait.h>

#include "algos/stage_clock.h"
#include "models/gemm.h"
#include "perf/bench.h"
#include "perf/blas_core.h"
#include "perf/flop_counter.h"
#include "test_support.h"
#include "train/run_loop.h"

namespace {

using msol::train::TrainingShape;

// One-hot MSOL: 2 tasks x 1 env, 2 steps; obs 10 (1 active), 3 actions, 2 options, hidden 4, hidden2 3,
// option_embed 2, features 5.
TrainingShape tiny_msol() {
  TrainingShape s;
  s.policy = msol::models::PolicyConfig{10, 1, 3, 2, 2, 4, 3, 2, 5};
  s.hierarchical = true;
  s.envs = 2;
  s.n_steps = 2;
  return s;
}

TEST(BenchFlops, OneHotMsolFrameCountsRolloutBootstrapAndUpdateProductsByHand) {
  // Multiply-adds. State layers on X rows: look-up (0) + second X*4*3 + last_state X*3*5; the option part
  // (2+1)*2*5 once per parameter version without autograd (once for the rollout and its bootstrap) and once in
  // the update.
  auto states = [](int x) { return x * 4 * 3 + x * 3 * 5; };
  const int option_part = 3 * 2 * 5;
  // Rollout, per step on 2 rows: state layers, termination 2, master 2, intra-option 3, prior action 3 outputs.
  const int rollout = 2 * (states(2) + 2 * 5 * (2 + 2 + 3 + 3)) + option_part;
  // Bootstrap once: state layers and value (1 output) on 2 rows, the rollout's option part.
  const int bootstrap = states(2) + 2 * 5 * 1;
  // Update on 4 rows: encoder; value 1, intra-option 3, prior action 3, master 2, termination 2, prior
  // termination 2; backward twice the forward (every input needs its gradient after a look-up).
  const int update_forward = states(4) + option_part + 4 * 5 * (1 + 3 + 3 + 2 + 2 + 2);
  const int update = 3 * update_forward;
  const double expected = 2.0 * (rollout + bootstrap + update) / (2 * 2);
  EXPECT_DOUBLE_EQ(expected, 798.0);
  EXPECT_DOUBLE_EQ(msol::train::flops_per_frame(tiny_msol()), expected);
}

TEST(BenchFlops, DenseDistralSkipsMasterAndTerminationAndTheObservationGradient) {
  // Dense obs 3, 2 actions, 1 option, 1 task x 1 env, 1 step, hidden 2, no second layer, option_embed 1,
  // features 2. Encoder on 1 row: first 3*2, last_state 2*2, option part (1+1)*1*2 = 14 multiply-adds.
  TrainingShape s;
  s.policy = msol::models::PolicyConfig{3, 0, 2, 1, 1, 2, 0, 1, 2};
  s.hierarchical = false;
  s.envs = 1;
  s.n_steps = 1;
  const int rollout = 14 + 2 * 2 + 2 * 2;  // intra-option and prior action heads
  const int bootstrap = 14 - 4 + 2;        // value head; the rollout's option part
  const int forward = 14 + 2 + 2 * 2 + 2 * 2;
  const int backward = 2 * forward - 3 * 2;  // no gradient for the observations: first layer once, not twice
  EXPECT_DOUBLE_EQ(msol::train::flops_per_frame(s), 2.0 * (rollout + bootstrap + forward + backward));
}

TEST(BenchFlops, EveryProductOfTheListHasPositiveShapeAndTheCountIsTheirSum) {
  const auto gemms = msol::train::training_gemms(tiny_msol());
  double total = 0.0;
  for (const auto& g : gemms) {
    EXPECT_GT(g.batch * g.m * g.k * g.n * g.per_update, 0) << g.what;
    total += g.flops() * double(g.per_update);
  }
  EXPECT_DOUBLE_EQ(total / 4.0, msol::train::flops_per_frame(tiny_msol()));
}

TEST(BenchGemm, MeasuresAPositiveRateOverTheMix) {
  const auto rate = msol::train::measure_gemm_rate(msol::train::training_gemms(tiny_msol()), 0.001);
  EXPECT_GT(rate.flops, 0.0);
  EXPECT_GT(rate.gflops(), 0.0);
}

TEST(FlopCounter, CountsALinearLayersForwardAndBothBackwardProductsAndBatchedHeadsOnce) {
  torch::manual_seed(0);
  torch::nn::Linear layer(3, 4);
  const torch::Tensor x = torch::randn({5, 3}, torch::requires_grad());
  const torch::Tensor w = torch::randn({2, 4, 6}, torch::requires_grad());
  msol::train::FlopCounter counter;
  const torch::Tensor y = layer->forward(x);                            // addmm 5x3x4
  const torch::Tensor z = torch::baddbmm(torch::zeros({2, 5, 6}), y.unsqueeze(0).expand({2, 5, 4}), w);  // 2x5x4x6
  z.sum().backward();
  // Forward products once each; backward: both operands' gradients of each product (x needs one too).
  const double forward = 2.0 * (5 * 3 * 4 + 2 * 5 * 4 * 6);
  EXPECT_DOUBLE_EQ(counter.flops(), 3.0 * forward);
  int64_t products = 0;
  for (const auto& [shape, count] : counter.shapes()) products += count;
  EXPECT_EQ(products, 6);
}

TEST(FlopCounter, CountsNothingOnceDestroyed) {
  double flops = 0.0;
  {
    msol::train::FlopCounter counter;
    torch::mm(torch::ones({2, 3}), torch::ones({3, 4}));
    flops = counter.flops();
  }
  EXPECT_DOUBLE_EQ(flops, 2.0 * 2 * 3 * 4);
  msol::train::FlopCounter later;
  EXPECT_DOUBLE_EQ(later.flops(), 0.0);
}

// Counted FLOPs of `updates` updates of a phase from its first.
double counted_flops_per_frame(const msol::io::Config& config, int64_t updates) {
  msol::train::MeasuredPhase m(config, "train");
  msol::train::FlopCounter counter;
  for (int64_t u = 0; u < updates; ++u) m.learner->update(u);
  return counter.flops() / double(updates * m.frames_per_update());
}

TEST(BenchFlops, DenseMsolExecutesExactlyTheAnalyticCountOfItsProducts) {
  // Moving Bandits: dense observations, so nothing is tabulated or de-duplicated; 3 updates of 5 steps stay
  // before the first time limit (50), so no truncation pass runs either.
  const auto config = msol::testing::config_from(
      "moving-bandits-msol.toml", {"env.bandit_tasks=2", "model.hidden=8", "model.features=6", "model.option_embed=4",
                                   "threads=1"});
  const auto shape = msol::train::training_shape(msol::train::resolve_run_config(config));
  EXPECT_DOUBLE_EQ(counted_flops_per_frame(config, 3), msol::train::flops_per_frame(shape));
}

TEST(BenchFlops, OneHotMsolExecutesLessThanThePaperCountAndEncodesEveryStateOncePerRollout) {
  const auto config = msol::testing::config_from(
      "taxi-msol.toml", {"model.hidden=64", "model.hidden2=32", "model.features=4", "model.option_embed=3", "threads=1"});
  const auto rc = msol::train::resolve_run_config(config);
  msol::train::MeasuredPhase m(config, "train");
  msol::train::FlopCounter counter;
  constexpr int64_t kUpdates = 4;
  for (int64_t u = 0; u < kUpdates; ++u) m.learner->update(u);
  const double executed = counter.flops() / double(kUpdates * m.frames_per_update());
  EXPECT_LT(executed, 0.5 * msol::train::flops_per_frame(msol::train::training_shape(rc)));
  // The rollout's table: the second layer on all 72 states, once per update; the update's second layer runs
  // on at most 72 distinct rows, never on the 180 rows of the rollout.
  int64_t tabulated = 0;
  for (const auto& [shape, count] : counter.shapes()) {
    if (shape.k == 64 && shape.n == 32 && shape.batch == 1) {
      EXPECT_LE(shape.m, 72) << "second layer on more rows than there are states";
      if (shape.m == 72) tabulated += count;
    }
  }
  EXPECT_GE(tabulated, kUpdates);
}

TEST(StageClock, ChargesNestedStagesToTheInnerOneAndNothingWithoutAClock) {
  using msol::algos::Stage;
  auto busy = [] {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(20)) {
    }
  };
  { const msol::algos::StageScope no_clock(Stage::Env); }  // no clock installed: a no-op
  msol::algos::StageClock clock;
  {
    const msol::algos::StageScope rollout(Stage::Rollout);
    busy();
    {
      const msol::algos::StageScope env(Stage::Env);
      busy();
    }
  }
  const auto s = clock.seconds();
  EXPECT_NEAR(s[size_t(Stage::Rollout)], 0.02, 0.015);
  EXPECT_NEAR(s[size_t(Stage::Env)], 0.02, 0.015);
  EXPECT_LT(s[size_t(Stage::Other)], 0.01);
}

std::string run_stdout(const std::string& args, int* status, const std::string& env = "") {
  const std::string cmd = (env.empty() ? "" : env + " ") + std::string(MSOL_BINARY) + " " + args;
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int st = pclose(p);
  *status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

TEST(BenchCli, QuickJsonPrintsEveryPhaseWithItsBreakdownCountsAndEfficiency) {
  int status = -1;
  const std::string out = run_stdout(
      "bench --quick --json --only taxi-msol --configs-dir " + std::string(MSOL_SOURCE_DIR) + "/configs", &status);
  ASSERT_EQ(status, 0) << out;
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j.at("threads"), 1);
  // The kernels the command's OpenBLAS runs: those this process runs too (the same machine and environment).
  EXPECT_EQ(j.at("blas_core").get<std::string>(), msol::train::blas_core());
  EXPECT_EQ(j.at("gemm").get<std::string>(), msol::models::gemm::backend());
  EXPECT_GT(j.at("env_steps_per_s").at("taxi").get<double>(), 0.0);
  EXPECT_GT(j.at("train_fps").at("taxi-msol").get<double>(), 0.0);
  EXPECT_GT(j.at("transfer_fps").at("taxi-msol").get<double>(), 0.0);
  ASSERT_EQ(j.at("phases").size(), 2u);
  for (const auto& p : j.at("phases")) {
    const auto& fps = p.at("fps");
    EXPECT_LE(fps.at("min").get<double>(), fps.at("median").get<double>());
    EXPECT_LE(fps.at("median").get<double>(), fps.at("max").get<double>());
    EXPECT_GT(fps.at("min").get<double>(), 0.0);
    for (const char* stage : {"env", "rollout", "forward", "backward", "optimizer", "other"})
      EXPECT_GE(p.at("ms_per_update").at(stage).get<double>(), 0.0) << stage;
    for (const char* stage : {"env", "rollout", "forward", "backward", "optimizer"})
      EXPECT_GT(p.at("ms_per_update").at(stage).get<double>(), 0.0) << stage;
    for (const char* key : {"executed_flops_per_frame", "gemm_gflops", "flop_efficiency"})
      EXPECT_GT(p.at(key).get<double>(), 0.0) << key;
  }
  // The paper-architecture count covers the A2C training phase only, and exceeds what runs (tabulation).
  const auto& train = j.at("phases").at(0);
  EXPECT_EQ(train.at("phase"), "train");
  EXPECT_GT(train.at("paper_flops_per_frame").get<double>(), train.at("executed_flops_per_frame").get<double>());
  EXPECT_TRUE(j.at("phases").at(1).at("paper_flops_per_frame").is_null());
}

TEST(BenchCli, EveryMethodHasABenchConfiguration) {
  const auto names = msol::train::bench_config_names();
  for (const char* n : {"taxi-msol", "taxi-msol-ppo", "taxi-distral", "taxi-flat", "moving-bandits-mlsh",
                        "taxi-option-critic"})
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
}

TEST(BenchCli, MsolGemmTorchRunsTheStateLayersProductsOnTorch) {
  int status = -1;
  const std::string torch_out =
      run_stdout("bench --quick --json --only taxi-msol --phase train --configs-dir " +
                     std::string(MSOL_SOURCE_DIR) + "/configs",
                 &status, "MSOL_GEMM=torch");
  ASSERT_EQ(status, 0) << torch_out;
  const auto j = nlohmann::json::parse(torch_out);
  EXPECT_EQ(j.at("gemm").get<std::string>(), "torch");
  EXPECT_GT(j.at("train_fps").at("taxi-msol").get<double>(), 0.0);
}

TEST(BenchCli, AnUnknownMsolGemmIsRefusedWithTheFixBeforeAnythingRuns) {
  int status = -1;
  const std::string out = run_stdout("envs 2>&1", &status, "MSOL_GEMM=blas");
  EXPECT_EQ(status, 2) << out;
  EXPECT_NE(out.find("MSOL_GEMM=blas is not a backend: set it to onednn (the default) or torch"), std::string::npos) << out;
}

TEST(BenchCli, UnknownOnlyNameExitsTwo) {
  int status = -1;
  run_stdout("bench --quick --only taxi-nonsense 2>/dev/null", &status);
  EXPECT_EQ(status, 2);
}

}  // namespace

namespace {

// A small MLSH run: 3 updates per cycle (2 masters-only warm-up rollouts, 1 joint rollout that also trains
// the sub-policies, the expensive one).
msol::io::Config small_mlsh() {
  return msol::testing::config_from("moving-bandits-mlsh.toml",
                                    {"env.bandit_tasks=2", "mlsh.rollout_steps=20", "mlsh.warmup=2", "mlsh.joint=1",
                                     "mlsh.epochs=1", "mlsh.master_minibatch=8", "mlsh.subpolicy_minibatches=2",
                                     "threads=1"});
}

}  // namespace

TEST(BenchMlsh, EveryRepetitionCoversWholeWarmupAndJointCycles) {
  // One update takes well under the repetition's time; rounded up to whole cycles of 3.
  const msol::train::PhaseBench b = msol::train::bench_phase(small_mlsh(), "mlsh", "train", 2, 0.05, 0.01);
  EXPECT_GE(b.updates_per_repeat, 3);
  EXPECT_EQ(b.updates_per_repeat % 3, 0) << b.updates_per_repeat;
  // Transfer trains the masters only: every update is alike, no rounding needed.
  const msol::train::PhaseBench t = msol::train::bench_phase(small_mlsh(), "mlsh", "transfer", 2, 1e-6, 0.01);
  EXPECT_EQ(t.updates_per_repeat, 1);
}
