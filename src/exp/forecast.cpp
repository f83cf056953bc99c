// Speeds measured and cached per speed key, the seconds they predict, and the --plan table.
#include "exp/forecast.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "exp/launcher.h"
#include "io/config.h"
#include "io/fs.h"
#include "train/run.h"
#include "train/run_config.h"

namespace msol::exp {
namespace fs = std::filesystem;

SpeedProbe measure_on_this_machine() {
  return [](const PlannedRun& run, const std::string& phase, int side_by_side) {
    io::Config config(train::run_config_schema());
    config.merge_string(run.config_toml, run.config_file.string());
    std::fprintf(stderr, "measuring %s (%s phase%s) on this machine...\n", run.id.c_str(), phase.c_str(),
                 side_by_side > 1 ? fmt::format(", {} side by side", side_by_side).c_str() : "");
    const train::PhaseSpeed s = train::measure_phase_speed(config, phase, 1.0, side_by_side);
    return MeasuredSpeed{s.fps, s.eval_seconds};
  };
}

SpeedBook::SpeedBook(fs::path file, SpeedProbe probe) : file_(std::move(file)), probe_(std::move(probe)) {
  std::ifstream f(file_);
  if (!f) return;
  try {
    cache_ = nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception&) {
    cache_ = nlohmann::json::object();
  }
}

MeasuredSpeed SpeedBook::of(const PlannedRun& run, const std::string& phase, int side_by_side) {
  const std::string tag = side_by_side > 1 ? fmt::format("\nside by side {}", side_by_side) : "";
  const std::string key = fmt::format("{:016x}", std::hash<std::string>{}(phase + "\n" + run.speed_key + tag));
  if (cache_.contains(key)) return {cache_[key].at("fps").get<double>(), cache_[key].at("eval_seconds").get<double>()};
  const MeasuredSpeed s = probe_(run, phase, side_by_side);
  cache_[key] = {{"fps", s.fps}, {"eval_seconds", s.eval_seconds}, {"run", run.id}, {"phase", phase},
                 {"side_by_side", side_by_side}};
  fs::create_directories(file_.parent_path());
  io::write_file_atomic(file_.string(), cache_.dump(2) + "\n");
  return s;
}

double predicted_seconds(SpeedBook& speeds, const PlannedRun& run, int side_by_side) {
  if (run.state == RunState::Finished) return 0.0;
  double s = 0.0;
  for (const auto& [phase, budget] : {std::pair{"train", run.train}, std::pair{"transfer", run.transfer}}) {
    if (!budget) continue;
    const MeasuredSpeed v = speeds.of(run, phase, side_by_side);
    s += double(budget->frames()) / v.fps + double(budget->evaluations) * v.eval_seconds;
  }
  return s;
}

Forecast forecast_plan(const Plan& plan, int jobs, SpeedBook& speeds, int cores) {
  Forecast f;
  // Alone for one process; with --jobs N, as N runs side by side slow each other down (caches, memory bus), each
  // run's speed is measured with N copies at once (at most one per core).
  f.side_by_side = std::clamp(jobs, 1, std::max(1, cores));
  for (const auto& r : plan.runs) {
    f.alone.push_back(predicted_seconds(speeds, r, 1));
    f.shared.push_back(f.side_by_side > 1 ? predicted_seconds(speeds, r, f.side_by_side) : f.alone.back());
    if (r.state != RunState::Finished) f.frames += double(r.frames()), f.serial_seconds += f.alone.back();
  }
  f.wall_seconds = predict_wall_seconds(plan, f.shared, jobs);
  return f;
}

std::string plan_table(const Plan& plan, const Forecast& f, int jobs) {
  std::string out = fmt::format("{:<34} {:>5} {:<14} {:<17} {:>9} {:>9} {:<12} {:>9}\n", "run", "seed", "algo",
                                "family", "train", "transfer", "state", "predicted");
  for (size_t i = 0; i < plan.runs.size(); ++i) {
    const auto& r = plan.runs[i];
    out += fmt::format("{:<34} {:>5} {:<14} {:<17} {:>9} {:>9} {:<12} {:>9}\n", r.id, r.seed, r.algo, r.family,
                       r.train ? frames_text(double(r.train->frames())) : "-",
                       r.transfer ? frames_text(double(r.transfer->frames())) : "-", run_state_name(r.state),
                       duration_text(f.shared[i]));
  }
  return out + fmt::format("\n{} runs, {} frames to run; one process: {}; with --jobs {}: {} (predicted on this machine "
                           "from frames/s and evaluation time measured alone and {} side by side, one thread per run)\n",
                           plan.runs.size(), frames_text(f.frames), duration_text(f.serial_seconds), jobs,
                           duration_text(f.wall_seconds), f.side_by_side);
}

std::string duration_text(double s) {
  if (!std::isfinite(s)) return "?";
  if (s < 90) return fmt::format("{:.0f} s", s);
  if (s < 5400) return fmt::format("{:.0f} min", s / 60);
  return fmt::format("{:.1f} h", s / 3600);
}

std::string frames_text(double f) {
  if (f >= 1e6) return fmt::format("{:.1f}M", f / 1e6);
  return fmt::format("{:.0f}k", f / 1e3);
}

}  // namespace msol::exp
