// What `msol bench` measures, per phase of each paper configuration: frames/s (median and range of repeated
// timings), where an update's time goes (algos/stage_clock.h), the FLOPs the implementation executes per frame
// (counted: perf/flop_counter.h), the float32 GEMM rate of exactly those shapes and the efficiency against it;
// beside them the analytic per-row count of the paper's architecture, engine throughput and peak memory.
//
// FLOP convention: 2 x multiply-adds of every matrix product, nothing else (softmax, sampling, RMSprop and other
// element-wise work are not counted). The analytic paper-architecture count (training_gemms) follows the
// training phase's A2C loop as if every row went through the encoder:
//   - rollout, once per step: the encoder, then the heads decide() reads: termination, master, intra-option
//     and prior action (Distral: intra-option and prior action only). The fixed termination prior of option
//     learning is a constant, not a head. The truncation bootstrap's extra value pass runs only on steps where
//     an episode hits the time limit, so it is not counted;
//   - the bootstrap value pass, once per update: encoder and value head;
//   - the update's forward pass over all n_steps x envs rows: encoder, value, intra-option, prior action, and
//     for MSOL master, termination and prior termination; its backward pass computes, for each of those
//     products, the input gradient and the weight gradient (each as costly as the forward product), except
//     the input gradient of a dense first layer (the observations need none);
//   - a one-hot first layer is an embedding-row look-up and sum: 0 matmul FLOPs;
//   - the option's contribution to the last layer is one [m+1, option_embed] x [option_embed, features]
//     product per encoder pass, whatever the batch.
// The implementation executes less on one-hot families: the rollout encodes each of the family's states once
// (tabulation) and the update encodes each distinct observation once; the counted figure is what runs.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "algos/stage_clock.h"
#include "io/config.h"
#include "models/policy_config.h"
#include "train/run_config.h"

namespace msol::train {

// One matrix product of the training loop, [m, k] x [k, n] (batch of them for per-task heads), with the
// operand layouts the loop uses (trans_a: the left operand is a transposed view, as in a weight gradient).
struct Gemm {
  std::string what;  // "rollout encoder.second", "update backward value.weight", ...
  int64_t batch = 1, m = 0, k = 0, n = 0;
  bool trans_a = false, trans_b = false;
  int64_t per_update = 1;  // how many times one A2C update does it
  bool onednn = false;     // timed on models/gemm.h's oneDNN products (as the implementation ran it)
  double flops() const { return 2.0 * double(batch) * double(m) * double(k) * double(n); }
};

// Everything the FLOP count depends on.
struct TrainingShape {
  models::PolicyConfig policy;
  bool hierarchical = true;  // MSOL: master and termination heads; Distral: neither
  int envs = 1;              // all tasks together (tasks x envs_per_task)
  int n_steps = 5;
};

// The training phase's shape for a resolved config (the policy as the trainer builds it for the family).
// Throws std::invalid_argument for algorithms the count does not model (mlsh, option-critic).
TrainingShape training_shape(const RunConfig& config);
// Every matrix product of one A2C update of the training phase, following the convention above.
std::vector<Gemm> training_gemms(const TrainingShape& shape);
// Analytic FLOPs per env frame: the products of one update over its envs x n_steps frames.
double flops_per_frame(const TrainingShape& shape);

struct GemmRate {
  double flops = 0.0, seconds = 0.0;
  double gflops() const { return seconds > 0.0 ? flops / seconds / 1e9 : 0.0; }
};
// Times the products of `gemms` (each per_update times, with preallocated float32 operands and outputs, on
// the current intra-op threads) as one mix, repeated until min_seconds have passed: total FLOPs / total time.
GemmRate measure_gemm_rate(const std::vector<Gemm>& gemms, double min_seconds);

// Environment steps per second of the batched engine with pre-generated random actions (training tasks).
double measure_env_steps_per_s(const std::string& family, int envs_per_task, int64_t warmup_steps, int64_t steps);

// Peak resident memory of this process so far (getrusage ru_maxrss), in MiB.
double peak_rss_mb();

// The configurations `msol bench` measures, by name (the config file is configs/<name>.toml).
std::vector<std::string> bench_config_names();
// The environment families whose engine throughput it measures.
std::vector<std::string> bench_family_names();

struct BenchOptions {
  std::string configs_dir;  // the directory holding the paper configs
  int threads = 1;
  bool quick = false;        // a few updates and steps only (tests)
  std::string only;          // measure one configuration (and its family's engine) only; empty: all
  std::string phase;         // "train" or "transfer" only; empty: every phase the config runs
  int repeats = 0;           // timed repetitions per phase; 0: the default (5, quick 2)
  double repeat_seconds = 0; // wall time of one repetition; 0: the default (0.6 s, quick 0.02 s)
  std::function<void(const std::string&)> on_progress;  // called before each measurement, may be empty
};

struct EnvBench {
  std::string family;
  int envs = 0;
  int64_t steps = 0;  // batch steps timed
  double steps_per_s = 0.0;
};

// A median over repeated measurements and their range.
struct Spread {
  double median = 0.0, min = 0.0, max = 0.0;
};
Spread spread_of(std::vector<double> values);

// One phase of one configuration.
struct PhaseBench {
  std::string config, phase;
  int64_t frames_per_update = 0;  // all tasks together
  int64_t warmup_updates = 0, updates_per_repeat = 0, repeats = 0, counted_updates = 0;
  Spread fps;  // env frames/s, all tasks, rollout and update, over the repeats
  // Milliseconds per update in each stage (algos::kStageNames), medians over the repeats.
  std::array<double, algos::kStageCount> stage_ms{};
  // FLOPs per frame of the matrix products the implementation executed (counted by FlopCounter over
  // counted_updates updates after the timed ones: tabulated states, de-duplicated rows, every method).
  double executed_flops_per_frame = 0.0;
  // The analytic per-row count of the paper's architecture (training_gemms; MSOL and Distral A2C training
  // only, NaN otherwise): every row through the encoder, no tabulation or de-duplication.
  double paper_flops_per_frame = 0.0;
  GemmRate gemm;                 // the rate of exactly the executed shapes, as one mix
  double flop_efficiency = 0.0;  // executed_flops_per_frame x median fps / gemm rate (<= 1 up to noise)
};

struct BenchReport {
  int threads = 1;
  std::string blas_core;  // the OpenBLAS kernels (perf/blas_core.h)
  std::string gemm;       // the state layers' products: "onednn <isa>" or "torch" (models/gemm.h)
  bool quick = false;
  std::vector<EnvBench> envs;
  std::vector<PhaseBench> phases;
  double peak_rss_mb = 0.0;
};

// Measures one phase of a resolved config: warm-up, then `repeats` timed repetitions with the stage clock,
// then a counted run, then the GEMM rate of the counted shapes.
PhaseBench bench_phase(const io::Config& config, const std::string& name, const std::string& phase, int repeats,
                       double repeat_seconds, double gemm_seconds);

// Pins the threads, then measures the engines and every phase of each configuration.
// Throws io::ConfigError for a missing or invalid config file and std::invalid_argument for an unknown name.
BenchReport run_bench(const BenchOptions& options);

}  // namespace msol::train
