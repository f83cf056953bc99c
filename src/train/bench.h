// What `msol bench` measures: engine throughput, training frames/s of the paper configurations, the analytic
// FLOPs of one training frame, the float32 GEMM rate of the same shapes, and the process's peak memory.
//
// FLOP convention: 2 x multiply-adds of every matrix product the training phase's loop does (trainer.cpp and
// algos/msol.cpp), nothing else (softmax, sampling, RMSprop and other element-wise work are not counted):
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
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "models/hierarchical_policy.h"
#include "train/run_config.h"

namespace msol::train {

// One matrix product of the training loop, [m, k] x [k, n] (batch of them for per-task heads), with the
// operand layouts the loop uses (trans_a: the left operand is a transposed view, as in a weight gradient).
struct Gemm {
  std::string what;  // "rollout encoder.second", "update backward value.weight", ...
  int64_t batch = 1, m = 0, k = 0, n = 0;
  bool trans_a = false, trans_b = false;
  int64_t per_update = 1;  // how many times one A2C update does it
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
  int64_t updates = 0;       // measured updates per configuration; 0: the default for each
  std::function<void(const std::string&)> on_progress;  // called before each measurement, may be empty
};

struct EnvBench {
  std::string family;
  int envs = 0;
  int64_t steps = 0;  // batch steps timed
  double steps_per_s = 0.0;
};

struct ConfigBench {
  std::string name;
  int64_t warmup_updates = 0, updates = 0;
  int64_t frames_per_update = 0;  // all tasks together
  double train_fps = 0.0;         // env frames/s, all tasks, rollout and update
  double flops_per_frame = 0.0;
  GemmRate gemm;                  // the rate of this configuration's own products
  double flop_efficiency = 0.0;   // flops_per_frame * train_fps / gemm rate
};

struct BenchReport {
  int threads = 1;
  bool quick = false;
  std::vector<EnvBench> envs;
  std::vector<ConfigBench> configs;
  GemmRate gemm;  // every configuration's products together
  double peak_rss_mb = 0.0;
};

// Pins the threads, then measures the engines, the products and the training loop of each configuration.
// Throws io::ConfigError for a missing or invalid config file and std::invalid_argument for an unknown name.
BenchReport run_bench(const BenchOptions& options);

}  // namespace msol::train
