// The predicted time of a plan on this machine (`msol experiment --plan`): each run's frames/s and evaluation
// seconds per phase, measured once per speed key and cached in OUT/speeds.json, alone and side by side as
// --jobs N runs them, and the table that prints them.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "exp/experiment.h"

namespace msol::exp {

// A phase's measured speed: env frames per second (all tasks together) and seconds of one evaluation.
struct MeasuredSpeed {
  double fps = 0.0;
  double eval_seconds = 0.0;
};
// Measures one phase ("train" | "transfer") of a run's config with `side_by_side` copies at once.
using SpeedProbe = std::function<MeasuredSpeed(const PlannedRun& run, const std::string& phase, int side_by_side)>;
// The probe of this build: the run loop's measure_phase_speed on the run's resolved config.
SpeedProbe measure_on_this_machine();

// The cache of speeds in one file (runs of equal speed keys share one measurement); an unreadable file is
// measured afresh.
class SpeedBook {
 public:
  SpeedBook(std::filesystem::path file, SpeedProbe probe);
  // side_by_side > 1: measured with that many copies running at once (what a run meets under --jobs N).
  MeasuredSpeed of(const PlannedRun& run, const std::string& phase, int side_by_side);

 private:
  std::filesystem::path file_;
  SpeedProbe probe_;
  nlohmann::json cache_ = nlohmann::json::object();
};

// Seconds a run still takes: its phases' frames at their speed plus their evaluations; 0 if finished.
double predicted_seconds(SpeedBook& speeds, const PlannedRun& run, int side_by_side);

struct Forecast {
  int side_by_side = 1;             // copies per measurement: --jobs, at most one per core
  std::vector<double> alone;        // per run: seconds in one process
  std::vector<double> shared;       // per run: seconds beside side_by_side - 1 others
  double frames = 0.0;              // frames of the runs not finished
  double serial_seconds = 0.0;      // all of them one after the other
  double wall_seconds = 0.0;        // with --jobs `jobs` (the launcher's policy simulated)
};
Forecast forecast_plan(const Plan& plan, int jobs, SpeedBook& speeds, int cores);

// The --plan table: one line per run (seed, algo, family, frames per phase, state, predicted time) and the totals.
std::string plan_table(const Plan& plan, const Forecast& forecast, int jobs);

// "42 s", "7 min", "1.5 h"; "?" if not finite.
std::string duration_text(double seconds);
// "800k", "1.2M".
std::string frames_text(double frames);

}  // namespace msol::exp
