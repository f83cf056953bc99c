// `msol bench`: the analytic FLOP count of the training loop against hand counts, and the command's JSON.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/wait.h>

#include "train/bench.h"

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
  // Multiply-adds. Encoder on X rows: look-up (0) + second X*4*3 + last_state X*3*5 + option part (2+1)*2*5.
  auto encoder = [](int x) { return x * 4 * 3 + x * 3 * 5 + 3 * 2 * 5; };
  // Rollout, per step on 2 rows: encoder, termination 2, master 2, intra-option 3, prior action 3 outputs.
  const int rollout = 2 * (encoder(2) + 2 * 5 * (2 + 2 + 3 + 3));
  // Bootstrap once: encoder and value (1 output) on 2 rows.
  const int bootstrap = encoder(2) + 2 * 5 * 1;
  // Update on 4 rows: encoder; value 1, intra-option 3, prior action 3, master 2, termination 2, prior
  // termination 2; backward twice the forward (every input needs its gradient after a look-up).
  const int update_forward = encoder(4) + 4 * 5 * (1 + 3 + 3 + 2 + 2 + 2);
  const int update = 3 * update_forward;
  const double expected = 2.0 * (rollout + bootstrap + update) / (2 * 2);
  EXPECT_DOUBLE_EQ(expected, 828.0);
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
  const int bootstrap = 14 + 2;            // value head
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

std::string run_stdout(const std::string& args, int* status) {
  const std::string cmd = std::string(MSOL_BINARY) + " " + args;
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int st = pclose(p);
  *status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

TEST(BenchCli, QuickJsonPrintsOneObjectWithEveryKeyAndPositiveNumbers) {
  int status = -1;
  const std::string out =
      run_stdout("bench --quick --json --configs-dir " + std::string(MSOL_SOURCE_DIR) + "/configs", &status);
  ASSERT_EQ(status, 0) << out;
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j.at("threads"), 1);
  for (const char* family : {"taxi", "taxi-directional", "taxi-large", "moving-bandits"})
    EXPECT_GT(j.at("env_steps_per_s").at(family).get<double>(), 0.0) << family;
  for (const char* key : {"train_fps", "gemm_gflops_by_config", "flops_per_frame", "flop_efficiency"})
    for (const char* config : {"taxi-msol", "taxi-directional-msol", "moving-bandits-msol", "taxi-distral"})
      EXPECT_GT(j.at(key).at(config).get<double>(), 0.0) << key << " " << config;
  EXPECT_GT(j.at("gemm_gflops").get<double>(), 0.0);
  EXPECT_GT(j.at("peak_rss_mb").get<double>(), 0.0);
  // Distral has no master or termination heads: fewer FLOPs per frame than MSOL on the same network.
  const auto& flops = j.at("flops_per_frame");
  EXPECT_LT(flops.at("taxi-distral").get<double>(), flops.at("taxi-msol").get<double>());
}

TEST(BenchCli, UnknownOnlyNameExitsTwo) {
  int status = -1;
  run_stdout("bench --quick --only taxi-nonsense 2>/dev/null", &status);
  EXPECT_EQ(status, 2);
}

}  // namespace
