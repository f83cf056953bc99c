// What a caller of the run loop sees, without torch: the run's options, its summaries and errors, run() and the
// speed measurement of a phase for planning. The method's side of the loop (Learner, Method) is run_loop.h.
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "io/config.h"
#include "io/signals.h"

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

// While alive (run() holds one), SIGINT and SIGTERM ask the running phase to stop after its current update, and a
// second signal stops the process at once; the previous actions are restored whole on destruction (io/signals.h).
using StopSignals = io::StopSignals;

struct PhaseSummary {
  double final_eval_return = 0.0;
  std::vector<double> final_eval_task_returns;
  double eval_optimal_return = 0.0;  // the optimum of the evaluation's start states (NaN: no oracle)
  std::vector<double> eval_task_optimal_returns;  // the same per task
  double eval_floor_return = 0.0;    // the family's return of never succeeding (a normalised score's 0)
  int64_t frames_per_task = 0;
  int64_t updates = 0;
  double fps = 0.0;      // env frames per second, all tasks together
  double seconds = 0.0;
  nlohmann::json options;  // the option diagnostics of the phase's last metrics window and its alarm (null: none)
};

struct RunSummary {
  std::optional<PhaseSummary> train, transfer;
};

// Runs the phases the config names with the method registered under `algo`; writes the run directory.
// Throws io::ConfigError (inconsistent options), Interrupted, RunStopped, or std::runtime_error (a bad run
// directory or checkpoint) with one line naming the problem.
RunSummary run(const io::Config& config, const RunOptions& options);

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
