// What the baselines' training loops share with MSOL's run directory: the directory itself (refusing a non-empty
// one), the metrics columns and rows, summary.json, module checkpoints, logging cadences and dense observations;
// and the baselines' one phase loop with its checkpoints, stop signals and --resume (BaselineRun).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "envs/vec_env.h"
#include "io/config.h"
#include "io/metrics.h"
#include "train/evaluate.h"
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

// A finished phase: its last evaluation, budget and env frames per second over all tasks.
PhaseSummary phase_summary(const EvalResult& final_eval, int64_t updates, int64_t frames_per_task, int tasks,
                           double seconds);
// One phase's entry of summary.json's "phases" (also carried in checkpoints of resumable runs), and back.
nlohmann::json phase_summary_json(const PhaseSummary& p);
PhaseSummary phase_summary_from_json(const nlohmann::json& j);

// summary.json: train_return, transfer_return (null if a phase did not run), frames_per_task, fps, phases,
// seed, algo, env, and the method's own entries from `extra`.
void write_summary(const std::filesystem::path& dir, const io::Config& config, const RunConfig& rc,
                   const RunSummary& summary, const nlohmann::json& extra);

// What a baseline's learner holds besides its module and RNG that a resumed phase needs: its optimisers, its
// engine and named tensors (per-env option state, metrics windows). Pointers into the learner: read when a
// checkpoint is saved, overwritten when one is loaded. Names are plain identifiers (no '.').
struct LearnerState {
  std::vector<std::pair<std::string, torch::optim::Optimizer*>> optimizers;
  envs::VecEnv* engine = nullptr;
  std::vector<std::pair<std::string, torch::Tensor*>> tensors;
};

// A checkpoint of one torch module with its RNG, JSON metadata and, for resumable runs, the learner's state
// (io/checkpoint_file.h envelope; the torch archive holds "module", "rng" and "learner").
void save_module_checkpoint(const std::string& path, const std::string& kind, torch::nn::Module& module,
                            const nlohmann::json& meta, at::Generator* gen, const LearnerState* learner = nullptr);
struct ModuleCheckpoint {
  std::string path;
  nlohmann::json meta;
  std::string archive;  // the torch archive holding "module" (and "rng", "learner")
  std::optional<torch::Tensor> rng;
  bool has_learner = false;  // written with a LearnerState (older checkpoints: module and RNG only)
};
// Throws std::runtime_error naming the file when it is not a checkpoint of this kind.
ModuleCheckpoint read_module_checkpoint(const std::string& path, const std::string& kind);
void load_module(torch::nn::Module& module, const ModuleCheckpoint& checkpoint);
// Restores optimisers, engine and tensors (same names, shapes and dtypes); throws std::runtime_error naming the
// file when the checkpoint holds no learner state or it does not fit.
void load_learner_state(const ModuleCheckpoint& checkpoint, const LearnerState& learner);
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

// One phase of a baseline run: its name, tasks, engine and evaluation streams and the run step of its update 0.
struct PhasePlan {
  std::string name;  // "train" | "transfer"
  envs::Phase env_phase;
  int64_t frames_per_task;
  bool transfer;
  uint64_t engine_stream, eval_stream;
  int64_t step_offset;
};

// Where a baseline phase stands between updates besides networks, optimisers, RNG, engine and the method's own
// metrics window: the cadences, the updates in the window, the last evaluation and the seconds spent by earlier
// invocations. Saved as the checkpoints' "loop".
struct LoopState {
  Cadence log, eval, checkpoint;
  int64_t window_updates = 0;  // updates since the last metrics row
  double last_eval = std::numeric_limits<double>::quiet_NaN();  // none yet
  double elapsed_before = 0.0;
  explicit LoopState(const RunConfig& rc);
  nlohmann::json to_json() const;
  static LoopState from_json(const nlohmann::json& j, const RunConfig& rc);
};

// The method's side of a phase, called by BaselineRun::run_phase.
struct PhaseHooks {
  std::function<void(int64_t update)> update;  // update number `update` (from 0) of the phase, into its window
  // The extra metrics columns of the window (window_updates updates), which then starts afresh; throws
  // std::runtime_error on a non-finite loss.
  std::function<std::vector<double>(int64_t update, int64_t window_updates)> take_window;
  std::function<EvalResult()> evaluate;
  // Writes a checkpoint to path with this meta (phase, update, config, loop, summary_so_far), adding the
  // structure, module, RNG and LearnerState.
  std::function<void(const std::string& path, nlohmann::json meta)> save;
};

// One baseline run from its options: checks of phases and --from, where a run starts (fresh, --from, or for
// --resume the newest periodic checkpoint of the right phase or train-final), the run directory and metrics
// file, the shared phase loop (logging, evaluation, checkpoints, SIGINT/SIGTERM and --stop-after-updates,
// resume), and summary.json with the summaries of earlier phases carried in checkpoints.
class BaselineRun {
 public:
  // Reads and checks everything needed to start, touching nothing on disk. Throws io::ConfigError for
  // inconsistent phases / --from and std::runtime_error for a directory that is not a run, a finished run or an
  // unusable checkpoint.
  BaselineRun(const io::Config& config, const RunConfig& rc, const RunOptions& options, std::string kind);

  // The checkpoint the networks start from (the resume point or --from), or null for fresh networks.
  const ModuleCheckpoint* start() const;
  // "--resume DIR" or "--from PATH", for messages about the start checkpoint.
  std::string start_label() const;
  // Continues the run's own RNG from the resume point; --from and fresh runs keep gen as it is.
  void restore_rng(at::Generator& gen) const;
  // Creates the run directory (with run.json naming --from), or reopens it for --resume dropping metrics rows
  // logged after the resume point; train_updates: the training phase's updates (run step of transfer update 0).
  void open(const std::vector<std::string>& extra_columns, int max_tasks, int64_t train_updates);

  bool runs(const std::string& phase) const;  // the phase is configured and not done yet
  // The periodic checkpoint this phase resumes from, or null.
  const ModuleCheckpoint* resume_of(const std::string& phase) const;
  // Runs the phase's remaining updates; a stop signal ends it with a checkpoint and train::Interrupted.
  PhaseSummary run_phase(const PhasePlan& plan, envs::VecEnv& engine, int64_t updates, int64_t frames_per_update,
                         const std::string& unit, const PhaseHooks& hooks);
  // The phases run so far, with those carried over from earlier invocations.
  const RunSummary& summary() const { return summary_; }
  // summary.json with every phase run or carried over; returns the run's summary.
  RunSummary finish(const nlohmann::json& extra);

 private:
  const io::Config& config_;
  const RunConfig& rc_;
  RunOptions options_;
  std::string kind_;
  std::filesystem::path dir_;
  std::string from_;
  std::optional<ModuleCheckpoint> resume_;   // periodic checkpoint of the phase to continue
  std::optional<ModuleCheckpoint> trained_;  // this run's train-final, to start the transfer from
  std::optional<ModuleCheckpoint> from_checkpoint_;
  nlohmann::json config_json_;
  nlohmann::json phases_ = nlohmann::json::object();  // summaries of the phases done
  RunSummary summary_;
  std::optional<io::CsvWriter> csv_;
  int max_tasks_ = 0;
  int64_t stop_after_ = -1;
  StopSignals stop_;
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
