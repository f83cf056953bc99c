// What the baselines' training loops share with MSOL's run directory: the directory itself (refusing a non-empty
// one), the metrics columns and rows, summary.json, module checkpoints, logging cadences and dense observations.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "envs/vec_env.h"
#include "io/config.h"
#include "io/metrics.h"
#include "train/run_config.h"
#include "train/trainer.h"

namespace msol::train::baseline {

// Creates out_dir with config.toml (the resolved config) and checkpoints/; throws std::runtime_error if it
// exists and is not empty (as MSOL's trainer does).
std::filesystem::path create_run_dir(const io::Config& config, const std::string& out_dir);

// step, phase, update, frames_per_task, train_return, task_return_0.., eval_return, extra..., fps, elapsed_s.
std::vector<std::string> metric_columns(int max_tasks, const std::vector<std::string>& extra);
struct MetricRow {
  int64_t step = 0;  // updates over the run's phases
  std::string phase;
  int64_t update = 0, frames_per_task = 0;
  double eval_return = 0.0;          // NaN when not evaluated
  std::vector<double> extra;         // in the order of metric_columns' extra
  double fps = 0.0, elapsed = 0.0;
};
// Training returns are the means of the episodes finished since the last row (NaN for a task with none).
std::vector<io::CsvCell> metric_row(const MetricRow& row, const std::vector<envs::TaskEpisodeStats>& stats, int max_tasks);

// One phase's entry of summary.json's "phases" (also carried in checkpoints of resumable runs).
nlohmann::json phase_summary_json(const PhaseSummary& p);

// summary.json: train_return, transfer_return (null if a phase did not run), frames_per_task, fps, phases,
// seed, algo, env, and the method's own entries from `extra`.
void write_summary(const std::filesystem::path& dir, const io::Config& config, const RunConfig& rc,
                   const RunSummary& summary, const nlohmann::json& extra);

// A checkpoint of one torch module with its RNG and JSON metadata (io/checkpoint_file.h envelope).
void save_module_checkpoint(const std::string& path, const std::string& kind, torch::nn::Module& module,
                            const nlohmann::json& meta, at::Generator* gen);
struct ModuleCheckpoint {
  nlohmann::json meta;
  std::string archive;  // the torch archive holding "module" (and "rng")
  std::optional<torch::Tensor> rng;
};
// Throws std::runtime_error naming the file when it is not a checkpoint of this kind.
ModuleCheckpoint read_module_checkpoint(const std::string& path, const std::string& kind);
void load_module(torch::nn::Module& module, const ModuleCheckpoint& checkpoint);
// --from: a checkpoint file, or a run directory holding checkpoints/train-final.ckpt.
std::string resolve_from(const std::string& from);

// While alive, SIGINT and SIGTERM ask the baseline's loop to stop after its current update (the previous
// handlers are restored on destruction). The loops write a checkpoint and throw train::Interrupted.
class StopSignals {
 public:
  StopSignals();
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  int pending() const;  // the signal number, or 0

 private:
  void (*previous_int_)(int) = nullptr;
  void (*previous_term_)(int) = nullptr;
};

// Fires once each time the frames counter passes another multiple of the interval.
struct Cadence {
  int64_t interval = 1, next = 1;
  explicit Cadence(int64_t every) : interval(every), next(every) {}
  bool due(int64_t frames) {
    if (frames < next) return false;
    while (next <= frames) next += interval;
    return true;
  }
};

// Plain Taxi: the mean optimal return from the engine's current (start) states (envs/taxi_oracle.h); NaN for
// other families, as in MSOL's evaluation.
double optimal_start_return(const envs::VecEnv& env);

// The fields of a training progress line: mean return of each env's most recent episode, the last
// deterministic evaluation (NaN: none yet) and frames/s; "-" where there is nothing yet.
std::vector<std::pair<std::string, std::string>> progress_fields(const envs::VecEnv& env, double last_eval, double fps);

// Dense observations of every env ([N, obs_dim] floats), also for one-hot envs.
void write_dense_obs(const envs::VecEnv& env, float* out);
// The dense last observation of env i's episode that ended at the last step.
void write_dense_final_obs(const envs::VecEnv& env, int i, float* out);

}  // namespace msol::train::baseline
