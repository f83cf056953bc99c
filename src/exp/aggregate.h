// One results folder per experiment (OUT/results/<name>/): the curves of every panel on a common frames-per-task
// grid (median over seeds with its interval, and every seed's own curve), a table per method (every seed's final
// score and the seeds at 90% first; then on normalised scores rliable's median, IQM, mean and optimality gap,
// each with a 95% interval that resamples whole seeds, the probability that the panel's MSOL beats the method,
// frames to the first evaluation at 90% over every seed, the mean over seeds of the mean score over the panel's
// common span; the raw final return), as CSV and Markdown, performance profiles, the machine it ran on, and the
// figures (PNG and SVG, drawn by scripts/plot_experiment.py with Debian's matplotlib). docs/EXPERIMENTS.md,
// "Statistics", says what each number is.
#pragma once

#include <filesystem>
#include <limits>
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
  AggregateCurve score_curve;           // normalised scores, each run on its own scale (empty unless all are scored)
  std::vector<int> seeds;               // the finished seeds, in the experiment's order
  std::vector<Curve> seed_curves;       // each finished seed's raw curve
  std::vector<Curve> seed_score_curves; // each finished seed's normalised curve (empty unless all are scored)
  std::vector<double> final_returns;    // each finished seed's raw final evaluation return
  std::vector<double> seed_scores;      // each finished seed's final score, the mean over its tasks
  std::vector<std::vector<double>> task_scores;  // seeds x tasks: the final per-task scores
  double final_median = 0.0, final_mean = 0.0, final_std = 0.0;  // raw final return over seeds (std: ddof 1)
  double optimum = 0.0;                 // median over seeds of the runs' evaluation optimum (NaN: no oracle)
  double floor = 0.0;                   // the family's floor return (NaN: not recorded)
  // rliable's aggregates of the final per-task scores over seeds x tasks, each with its whole-seed interval.
  IntervalEstimate iqm, median_score, mean_score, optimality_gap;
  // P(MSOL > this method): `poi_of` is the panel's MSOL curve (its first label starting with "MSOL"); empty for
  // that curve itself, for a panel without one, or when the tasks differ.
  std::string poi_of;
  IntervalEstimate poi{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
                       std::numeric_limits<double>::quiet_NaN()};
  std::vector<IntervalEstimate> profile;  // at kProfileTaus: the share of final scores above tau
  ReachSummary to_90;                   // frames to a score of 0.9 (first evaluation at or above), every seed
  std::vector<std::optional<double>> reach_per_seed;
  std::vector<std::string> to_90_ties;  // the panel's other methods with the same frames to 0.9
  Proportion final_90;                  // seeds whose final score is at least 0.9, with its Wilson interval
  double auc = 0.0;                     // mean over seeds of each seed's mean score over the panel's span
  double auc_span = 0.0;                // that span: [0, auc_span] frames per task
  bool scored() const;                  // the scale is known (an optimum above the floor)
};

// The taus of a performance profile: 0, 0.02, ..., 1.
std::vector<double> profile_taus();

struct ExperimentResult {
  const ExperimentDef* def = nullptr;
  std::vector<MethodResult> methods;
  std::filesystem::path dir;  // OUT/results/<name>
  // The vector width and GEMM backend the runs recorded, with how many runs each: per-seed numbers differ
  // between processors (another float order), so a reader must know where they came from.
  std::map<std::string, int> machines;
};

// A run directory's evaluation curve of `phase` (metrics.csv rows with an eval_return; metrics.csv.gz, a
// record's compressed form, where there is no metrics.csv).
Curve read_eval_curve(const std::filesystem::path& run_dir, const std::string& phase);

// Reads the finished runs of `e` and computes every method's result (runs that have not finished are left out
// and counted in seeds_finished).
ExperimentResult aggregate_experiment(const Plan& plan, const ExperimentDef& e);
// Writes curves.csv, table.csv, table.md and results.json into result.dir. Returns the Markdown table.
std::string write_results(const ExperimentResult& result);
// Draws the figure with `python` running `script`; returns "" or the reason it could not (one line).
std::string plot_results(const ExperimentResult& result, const std::string& python, const std::filesystem::path& script);

}  // namespace msol::exp
