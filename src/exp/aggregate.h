// One results folder per experiment (OUT/results/<name>/): the curves of every panel on a common frames-per-task
// grid (median and standard deviation over seeds), a table per method (final return, frames to reach 90% of
// the optimum, area under the curve, interquartile mean with its 95% stratified-bootstrap interval), as CSV and
// Markdown, and the figure (PNG and SVG, drawn by scripts/plot_experiment.py with Debian's matplotlib).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "exp/experiment.h"
#include "exp/stats.h"

namespace msol::exp {

// One method of a panel over its seeds' finished runs.
struct MethodResult {
  std::string panel, label, run, phase;
  int seeds_planned = 0, seeds_finished = 0;
  int64_t frames_per_task = 0;  // the budget of the drawn phase
  AggregateCurve curve;
  double final_median = 0.0, final_std = 0.0;
  IntervalEstimate iqm;                 // over seeds x tasks of the final evaluation
  double optimum = 0.0;                 // median of the runs' evaluation optimum (NaN: no oracle)
  std::optional<double> frames_to_90;   // median over the seeds that reach 90% of the optimum
  int seeds_reaching_90 = 0;
  double auc = 0.0;                     // median over seeds of the normalised area
};

struct ExperimentResult {
  const ExperimentDef* def = nullptr;
  std::vector<MethodResult> methods;
  std::filesystem::path dir;  // OUT/results/<name>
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
