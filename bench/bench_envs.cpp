// Raw VecEnv throughput with random actions, per family: items_per_second = environment steps per second
// (12 tasks x 3 envs for Taxi, 10 x 3 for Moving Bandits). Actions come from a pre-generated buffer so the
// timed loop measures the engine only.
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

BENCHMARK_MAIN();
