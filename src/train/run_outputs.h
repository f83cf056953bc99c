// What the run loop writes: a phase's summary as JSON, the metrics columns and rows, the fields of the progress
// line, the TensorBoard group of a column, the run directory (config.toml, run.json, metrics.csv, events) and the
// message of a write that failed.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "diag/option_stats.h"
#include "envs/vec_env.h"
#include "io/config.h"
#include "io/metrics.h"
#include "io/tensorboard.h"
#include "train/run.h"

namespace msol::train::loop {

nlohmann::json phase_summary_json(const PhaseSummary& p);
PhaseSummary phase_summary_from_json(const nlohmann::json& j);

// step, phase, update, frames_per_task, train_return, task_return_0.., eval_return, the method's, fps, elapsed_s.
std::vector<std::string> metric_columns(int max_tasks, const std::vector<std::string>& extra);

// Training returns are the means of the episodes finished since the last row (NaN for a task with none).
struct MetricRow {
  int64_t step = 0;  // updates over the run's phases
  std::string phase;
  int64_t update = 0, frames_per_task = 0;
  double eval_return = 0.0;   // NaN when not evaluated
  std::vector<double> extra;  // the method's columns
  double fps = 0.0, elapsed = 0.0;
};

std::vector<io::CsvCell> csv_row(const MetricRow& m, const std::vector<envs::TaskEpisodeStats>& stats, int max_tasks);

// The mean return of each env's most recent episode (NaN before the first episode ends).
double recent_return(const envs::VecEnv& env);

// The fields of a training progress line: the recent return, the last deterministic evaluation (NaN: none yet)
// and frames/s; "-" where there is nothing yet. With options, the closest pair of used options and its
// distance, flagged COLLAPSE when the alarm is on.
std::vector<std::pair<std::string, std::string>> progress_fields(const envs::VecEnv& env, double last_eval, double fps,
                                                                 const CollapseAlarm* alarm);

// A write that failed: one line naming the path and what is kept.
[[noreturn]] void stop_on_write_failure(const std::string& phase, int64_t update, const std::exception& e,
                                        const std::filesystem::path& dir);

// The TensorBoard group of a metrics column: losses/, options/ or charts/.
std::string scalar_tag(const std::string& column);

// The run directory and what the loop writes into it.
class RunDirectory {
 public:
  RunDirectory(const io::Config& config, const RunOptions& options, const std::string& from);

  bool writes() const { return writes_; }  // false on the ranks of a run across processes but rank 0

  const std::filesystem::path& path() const { return dir_; }
  std::filesystem::path checkpoints() const { return dir_ / "checkpoints"; }

  // Creates the directory (config.toml, run.json naming --from) or reopens it, dropping metrics rows written
  // after the resume point (run step `resumed_step`) and the rows of `restarted_phase` ("" none), the phase that
  // starts again from its first update (its evaluation before that update is written again).
  void open(const std::vector<std::string>& columns, int64_t resumed_step, const std::string& restarted_phase,
            bool tensorboard);
  // A metrics row, and the same numbers (but NaN) as TensorBoard scalars at the row's step.
  void write_row(int64_t step, const std::vector<io::CsvCell>& row);

 private:
  const io::Config& config_;
  std::filesystem::path dir_;
  bool resume_;
  std::string from_;
  bool writes_;
  std::vector<std::string> columns_;
  std::optional<io::CsvWriter> csv_;
  std::optional<io::EventWriter> events_;
};

}  // namespace msol::train::loop
