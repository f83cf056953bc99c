// The one run loop of every method, as a method sees it: the loop (run() in train/run.h) owns the run directory
// (config.toml, run.json, metrics.csv, checkpoints/, summary.json), the phases (option learning on the training
// tasks, then transfer to the test tasks), the cadences of logging, evaluation and checkpoints, the resume point,
// stop signals, the divergence guard and failed writes, and drives a method's Learner one update at a time.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "diag/option_stats.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "io/config.h"
#include "train/checkpoint.h"
#include "train/evaluate.h"
#include "train/run.h"
#include "train/run_config.h"

namespace msol::train {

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

}  // namespace msol::train
