// The one run loop of every method: it owns the run directory (config.toml, run.json, metrics.csv,
// checkpoints/, summary.json), the phases (option learning on the training tasks, then transfer to the test
// tasks), the cadences of logging, evaluation and checkpoints, the resume point, stop signals, the divergence
// guard and failed writes, and drives a method's Learner one update at a time.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "diag/option_stats.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "io/config.h"
#include "train/checkpoint.h"
#include "train/evaluate.h"
#include "train/run_config.h"

namespace msol::train {

class ProcessGroup;  // dist/distributed.h

// Where a phase stands after an update, for a caller's own progress display (the Python API's callback).
struct ProgressReport {
  std::string phase;                  // "train" | "transfer"
  int64_t update = 0, updates = 0;    // updates done in the phase, and its total
  int64_t frames_per_task = 0, total_frames_per_task = 0;
  double recent_return = 0.0;         // mean return of each env's most recent episode (NaN before the first)
  double eval_return = 0.0;           // the last deterministic evaluation (NaN before the first)
  double fps = 0.0;                   // env frames/s of the phase, all tasks together
};

struct RunOptions {
  std::string out_dir;          // the run directory (must not exist yet, unless resuming it)
  std::string from_checkpoint;  // start the transfer from this trained checkpoint (or run directory)
  bool quiet = false;           // no progress output
  bool resume = false;          // continue the run in out_dir from its last checkpoint
  // Testing hooks: behave as if SIGTERM arrived after this many updates of this invocation (< 0: never);
  // overwrite every parameter of the networks with NaN after this many updates of this invocation (< 0: never).
  int64_t stop_after_updates = -1;
  int64_t poison_after_updates = -1;
  // Called after every update; returning false stops the run as SIGTERM does (checkpoint written, Interrupted).
  std::function<bool(const ProgressReport&)> on_progress;
  // One rank of a run across processes (dist/distributed.h); null: the run is this process alone. Rank 0
  // writes the run directory; every rank reads it to resume.
  const ProcessGroup* group = nullptr;
};

// SIGINT/SIGTERM arrived: the current update was finished, a checkpoint written and the logs flushed.
struct Interrupted : std::runtime_error {
  Interrupted(int sig, const std::string& what) : std::runtime_error(what), signal(sig) {}
  int signal;
};

// The run stopped before its end: a non-finite loss or parameter, or a file that could not be written. The
// message names the cause, the path and what survives; the last good checkpoint is kept.
struct RunStopped : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// While alive (run() holds one), SIGINT and SIGTERM ask the running phase to stop after its current update;
// the previous handlers are restored on destruction.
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

struct PhaseSummary {
  double final_eval_return = 0.0;
  std::vector<double> final_eval_task_returns;
  double eval_optimal_return = 0.0;  // the optimum of the evaluation's start states (NaN: no oracle)
  int64_t frames_per_task = 0;
  int64_t updates = 0;
  double fps = 0.0;      // env frames per second, all tasks together
  double seconds = 0.0;
  nlohmann::json options;  // the option diagnostics of the phase's last metrics window and its alarm (null: none)
};

struct RunSummary {
  std::optional<PhaseSummary> train, transfer;
};

// One phase of a run: its name, tasks, budget, the engine and evaluation streams and the run step of its update 0.
struct PhasePlan {
  std::string name;  // "train" | "transfer"
  envs::Phase env_phase = envs::Phase::Train;
  bool transfer = false;
  int64_t frames_per_task = 0;
  uint64_t engine_stream = 0, eval_stream = 100;
  int64_t step_offset = 0;
};

// A method's side of one phase: its engine, networks' optimisers and metrics window.
class Learner {
 public:
  virtual ~Learner() = default;
  virtual envs::VecEnv& engine() = 0;
  // The phase's tasks and their episode statistics since the last call: the engine's, or across processes
  // every rank's (the engine holds this rank's tasks only).
  virtual int num_tasks() { return engine().num_tasks(); }
  virtual std::vector<envs::TaskEpisodeStats> take_stats() { return engine().take_stats(); }
  virtual void update(int64_t update) = 0;  // update number `update` (from 0) of the phase, into the window
  // Consecutive updates that hold the phase's mix of work once (MLSH: a cycle of warm-up and joint rollouts);
  // speed measurements (the experiment planner's, `msol bench`) cover whole cycles.
  virtual int64_t speed_cycle() const { return 1; }
  // The method's metrics columns for the `updates` updates since the last row; the window then starts afresh.
  virtual std::vector<double> take_window(int64_t updates) = 0;
  // The first quantity of the window that is not finite ("value_loss"), or empty: the divergence guard.
  virtual std::string non_finite() const = 0;
  virtual EvalResult evaluate() = 0;
  // A method with options: the diagnostics of the window last taken (diag/option_stats.h); null without options.
  virtual const OptionReport* option_report() const { return nullptr; }
  // Everything besides the networks and the loop's own bookkeeping that continues the phase exactly.
  virtual void save(CheckpointWriter& out) = 0;
  virtual void load(const Checkpoint& in) = 0;
};

// How a run's networks start.
enum class Start { Fresh, Resume, From };

// A method for one run: its networks across phases, and a Learner per phase (train/registry.h makes them).
class Method {
 public:
  virtual ~Method() = default;
  // Extra metrics.csv columns, between eval_return and fps.
  virtual std::vector<std::string> metric_columns() const = 0;
  // Refuses (io::ConfigError) --from where the method cannot use it, or its absence where it needs one.
  virtual void check_from(bool has_from) const = 0;
  // The networks: fresh, from a checkpoint of this run (Resume), or from a trained run (From, --from; for a
  // method without a training phase, `checkpoint` may be null). Throws naming `label` when it does not fit.
  virtual void init(Start how, const Checkpoint* checkpoint, const std::string& label) = 0;
  virtual torch::nn::Module& model() = 0;
  virtual nlohmann::json structure() const = 0;  // the networks' shapes, saved with every checkpoint
  // Before a transfer phase that starts afresh (not when resuming inside it).
  virtual void before_transfer() = 0;
  virtual std::unique_ptr<Learner> learner(const PhasePlan& plan) = 0;
  // Frames per task of one update of the phase's learner (the loop's unit).
  virtual int64_t frames_per_update(const PhasePlan& plan) const = 0;
  // The method's own summary.json entries, after the last phase.
  virtual nlohmann::json summary_extra(const RunSummary& summary) = 0;
};

// Runs the phases the config names with the method registered under `algo`; writes the run directory.
// Throws io::ConfigError (inconsistent options), Interrupted, RunStopped, or std::runtime_error (a bad run
// directory or checkpoint) with one line naming the problem.
RunSummary run(const io::Config& config, const RunOptions& options);

// A fresh method and the learner of one phase ("train" or "transfer", on fresh networks prepared as for a
// transfer), outside any run directory, with the config's threads pinned: what speed measurements run
// (`msol bench`, planning), with no logging, evaluation or checkpoints.
struct MeasuredPhase {
  MeasuredPhase(const io::Config& config, const std::string& phase);
  int64_t frames_per_update() const;  // env frames of one update, all tasks together
  // Env frames per second (all tasks) of `updates` updates that took `seconds`.
  double fps(int64_t updates, double seconds) const;
  const RunConfig rc;
  const std::unique_ptr<envs::TaskFamily> family;
  std::unique_ptr<Method> method;
  PhasePlan plan;
  std::unique_ptr<Learner> learner;
};

// The speed of one phase of a config on this machine, for planning: env frames per second (all tasks) of its
// learner after one warm-up update, over at least `min_seconds` (and at least one update), and the seconds of
// one deterministic evaluation. A transfer phase is measured on fresh networks prepared as for a transfer.
// copies > 1: that many runs of the config at once, one per thread, as `msol experiment --jobs N` runs them side
// by side (they share the caches and the memory bus): their mean frames/s and the slowest evaluation.
struct PhaseSpeed {
  double fps = 0.0;
  double eval_seconds = 0.0;
};
PhaseSpeed measure_phase_speed(const io::Config& config, const std::string& phase, double min_seconds, int copies = 1);

}  // namespace msol::train
