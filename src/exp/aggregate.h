// One results folder per experiment (OUT/results/<name>/): the curves of every panel on a common frames-per-task
// grid (median and standard deviation over seeds), a table per method (raw final return; on normalised scores:
// the interquartile mean with its 95% stratified-bootstrap interval, frames to reach 90% over every seed, the
// mean score over the panel's common span), as CSV and Markdown, the machine it ran on, and the figure (PNG and
// SVG, drawn by scripts/plot_experiment.py with Debian's matplotlib).
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "exp/experiment.h"
#include "exp/stats.h"

namespace msol::exp {

// One method of a panel over its seeds' finished runs. Returns are raw; scores are normalised per run, 0 at the
// family's floor and 1 at the optimum of that run's own evaluation starts (stats.h, ScoreScale).
struct MethodResult {
  std::string panel, label, run, phase;
  bool limit = false;                   // drawn as its final return (a line across the panel), not a curve
  int seeds_planned = 0, seeds_finished = 0;
  int64_t frames_per_task = 0;          // the planned budget of the drawn phase
  double frames_done = 0.0;             // median over seeds of the frames per task the runs did
  AggregateCurve curve;                 // raw returns
  double final_median = 0.0, final_std = 0.0;  // raw final evaluation return over seeds
  double optimum = 0.0;                 // median over seeds of the runs' evaluation optimum (NaN: no oracle)
  double floor = 0.0;                   // the family's floor return (NaN: not recorded)
  IntervalEstimate iqm;                 // of the final per-task scores over seeds x tasks
  ReachSummary to_90;                   // frames to a score of 0.9, over every finished seed
  Proportion final_90;                  // seeds whose final score is at least 0.9, with its Wilson interval
  double auc = 0.0;                     // median over seeds of the mean score over the panel's span
  double auc_span = 0.0;                // that span: [0, auc_span] frames per task
  bool scored() const;                  // the scale is known (an optimum above the floor)
};

struct ExperimentResult {
  const ExperimentDef* def = nullptr;
  std::vector<MethodResult> methods;
  std::filesystem::path dir;  // OUT/results/<name>
  // The vector width and GEMM backend the runs recorded, with how many runs each: per-seed numbers differ
  // between processors (another float order), so a reader must know where they came from.
  std::map<std::string, int> machines;
};

// A run directory's evaluation curve of `phase` (metrics.csv rows with an eval_return).
Curve read_eval_curve(const std::filesystem::path& run_dir, const std::string& phase);

// Reads the finished runs of `e` and computes every method's result (runs that have not finished are left out
// and counted in seeds_finished).
ExperimentResult aggregate_experiment(const Plan& plan, const ExperimentDef& e);
// Writes curves.csv, table.csv, table.md and results.json into result.dir. Returns the Markdown table.
std::string write_results(const ExperimentResult& result);
// Draws the figure with `python` running `script`; returns "" or the reason it could not (one line).
std::string plot_results(const ExperimentResult& result, const std::string& python, const std::filesystem::path& script);

}  // namespace msol::exp
