// Raw VecEnv throughput with random actions, per family: items_per_second = environment steps per second
// (12 tasks x 3 envs for Taxi, 10 x 3 for Moving Bandits; the MuJoCo families with uniform float actions).
// Actions come from a pre-generated buffer so the timed loop measures the engine only.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <string>
#include <vector>

#include "envs/task_family.h"
#include "envs/vec_env.h"

namespace {

using msol::envs::FamilySettings;
using msol::envs::Phase;

// Enough batches that the action pattern does not repeat with any episode period.
constexpr size_t kActionBatches = 4099;

std::vector<int64_t> random_actions(size_t n, int num_actions) {
  std::vector<int64_t> out(n);
  uint64_t s = 0x2545f4914f6cdd1dULL;
  for (auto& a : out) {
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    a = int64_t(s % uint64_t(num_actions));
  }
  return out;
}

void run_engine(benchmark::State& state, const std::string& family_name, const FamilySettings& settings, Phase phase) {
  const auto family = msol::envs::make_family(family_name, settings);
  msol::envs::VecEnv engine(*family, phase, 3, 1);
  engine.reset();
  const size_t n = size_t(engine.num_envs());
  const std::vector<int64_t> actions = random_actions(n * kActionBatches, engine.spec().num_actions);
  size_t batch = 0;
  for (auto _ : state) {
    engine.step(actions.data() + batch * n);
    benchmark::DoNotOptimize(engine.rewards());
    benchmark::ClobberMemory();
    if (++batch == kActionBatches) batch = 0;
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(n));
  state.counters["envs"] = double(n);
}

// The MuJoCo families: uniform actions within the bounds, 3 envs per task (point-bandits and ant-bandits 10
// tasks, ant-movement 4); items_per_second = environment steps (each 5 physics steps) per second.
void run_continuous_engine(benchmark::State& state, const std::string& family_name) {
  const auto family = msol::envs::make_family(family_name);
  msol::envs::VecEnv engine(*family, Phase::Train, 3, 1);
  engine.reset();
  const size_t n = size_t(engine.num_envs()), d = size_t(engine.spec().action_dim);
  constexpr size_t kBatches = 257;
  std::vector<float> actions(n * d * kBatches);
  const std::vector<int64_t> bits = random_actions(actions.size(), 2001);
  for (size_t i = 0; i < actions.size(); ++i) actions[i] = float(bits[i]) / 1000.0f - 1.0f;  // [-1, 1]
  size_t batch = 0;
  for (auto _ : state) {
    engine.step(actions.data() + batch * n * d);
    benchmark::DoNotOptimize(engine.rewards());
    benchmark::ClobberMemory();
    if (++batch == kBatches) batch = 0;
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(n));
  state.counters["envs"] = double(n);
}

void BM_PointBandits(benchmark::State& s) { run_continuous_engine(s, "point-bandits"); }
void BM_AntMovement(benchmark::State& s) { run_continuous_engine(s, "ant-movement"); }
void BM_AntBandits(benchmark::State& s) { run_continuous_engine(s, "ant-bandits"); }

void BM_Taxi(benchmark::State& s) { run_engine(s, "taxi", {}, Phase::Train); }
void BM_TaxiTest(benchmark::State& s) { run_engine(s, "taxi", {}, Phase::Test); }
void BM_TaxiDirectional(benchmark::State& s) { run_engine(s, "taxi-directional", {}, Phase::Train); }
void BM_TaxiLarge(benchmark::State& s) { run_engine(s, "taxi-large", {}, Phase::Train); }
void BM_MovingBandits(benchmark::State& s) { run_engine(s, "moving-bandits", {}, Phase::Train); }
void BM_TaxiPlusAction(benchmark::State& s) {
  FamilySettings settings;
  settings.plus_action = true;
  run_engine(s, "taxi", settings, Phase::Train);
}

// Dense observations of the whole batch, as a model without embedding lookup would consume them.
void BM_TaxiDenseObs(benchmark::State& state) {
  const auto family = msol::envs::make_family("taxi");
  msol::envs::VecEnv engine(*family, Phase::Train, 3, 1);
  engine.reset();
  std::vector<float> dense(size_t(engine.num_envs() * engine.spec().obs_dim));
  for (auto _ : state) {
    engine.write_dense_obs(dense.data());
    benchmark::DoNotOptimize(dense.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * engine.num_envs());
}

}  // namespace

BENCHMARK(BM_Taxi);
BENCHMARK(BM_TaxiTest);
BENCHMARK(BM_TaxiDirectional);
BENCHMARK(BM_TaxiLarge);
BENCHMARK(BM_MovingBandits);
BENCHMARK(BM_TaxiPlusAction);
BENCHMARK(BM_TaxiDenseObs);
BENCHMARK(BM_PointBandits);
BENCHMARK(BM_AntMovement);
BENCHMARK(BM_AntBandits);

BENCHMARK_MAIN();
