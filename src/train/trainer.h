// Runs the phases a config names (option learning on the training tasks, then transfer to the test tasks),
// writing the run directory: config.toml (resolved), metrics.csv, checkpoints/, summary.json.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "io/config.h"

namespace msol::train {

struct RunOptions {
  std::string out_dir;          // the run directory (must not exist yet, unless resuming it)
  std::string from_checkpoint;  // start the transfer from this trained checkpoint
  bool quiet = false;           // no progress output
  bool resume = false;          // continue the run in out_dir from its last checkpoint
  // Testing hook: behave as if SIGTERM arrived after this many updates of this invocation (< 0: never).
  int64_t stop_after_updates = -1;
};

// SIGINT/SIGTERM arrived: the current update was finished, a checkpoint written and the logs flushed.
struct Interrupted : std::runtime_error {
  Interrupted(int sig, const std::string& what) : std::runtime_error(what), signal(sig) {}
  int signal;
};

// Installs SIGINT/SIGTERM handlers that ask a running phase to stop after its current update.
void install_stop_handlers();

struct PhaseSummary {
  double final_eval_return = 0.0;
  std::vector<double> final_eval_task_returns;
  double eval_optimal_return = 0.0;  // plain Taxi: optimal return from the evaluation's start states
  int64_t frames_per_task = 0;
  int64_t updates = 0;
  double fps = 0.0;      // env frames per second, all tasks together
  double seconds = 0.0;
};

struct RunSummary {
  std::optional<PhaseSummary> train, transfer;
};

RunSummary run(const io::Config& config, const RunOptions& options);

// Env frames per second (all tasks together) of the training phase's loop, rollout and update, after a
// warm-up, with no logging, evaluation or checkpoints: what `msol bench` reports as train_fps.
double measure_training_fps(const io::Config& config, int64_t warmup_updates, int64_t updates);

}  // namespace msol::train
