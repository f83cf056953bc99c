// Where a phase of the run loop stands: the two phases' plans (tasks, streams), the cadences of logging,
// evaluation and checkpoints, the loop's own state saved in each checkpoint, and where a resumed run picks up.
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "diag/option_stats.h"
#include "train/checkpoint.h"
#include "train/run_config.h"
#include "train/run_loop.h"

namespace msol::train::loop {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// NaN as JSON null and back.
inline nlohmann::json nullable(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }
inline double from_nullable(const nlohmann::json& j) { return j.is_null() ? kNaN : j.get<double>(); }

// The option-learning phase: training tasks, engine stream 0, evaluation stream 100, run steps from 0.
PhasePlan train_plan(const RunConfig& rc);

// The transfer phase: test tasks, engine stream 1, evaluation stream 101 (its step offset is the run's).
PhasePlan transfer_plan(const RunConfig& rc);

// Fires once each time the frames counter passes another multiple of the interval.
struct Cadence {
  int64_t interval = 1, next = 1;
  explicit Cadence(int64_t every) : interval(every), next(every) {}
  bool due(int64_t frames) {
    if (frames < next) return false;
    while (next <= frames) next += interval;
    return true;
  }
};

// Where a phase stands between updates besides what the learner saves: the cadences, the updates in the
// metrics window, the last evaluation and the seconds spent by earlier invocations.
struct LoopState {
  Cadence log, eval, checkpoint;
  int64_t window_updates = 0;
  double last_eval = kNaN;
  double elapsed_before = 0.0;
  CollapseAlarm alarm;  // the phase's collapse alarm over its metrics rows
  explicit LoopState(const RunConfig& rc)
      : log(rc.log_interval_frames), eval(rc.eval_interval_frames), checkpoint(rc.checkpoint_interval_frames) {}
  nlohmann::json to_json() const {
    return {{"next_log", log.next},           {"next_eval", eval.next},
            {"next_checkpoint", checkpoint.next}, {"window_updates", window_updates},
            {"last_eval", nullable(last_eval)}, {"elapsed_before", elapsed_before},
            {"rows_collapsed", alarm.rows_fired}, {"rows_measured", alarm.rows_measured},
            {"collapse_armed", alarm.armed},  {"collapse_on", alarm.on},
            {"collapse_last", {alarm.last.a, alarm.last.b, nullable(alarm.last.distance)}}};
  }
  static LoopState from_json(const nlohmann::json& j, const RunConfig& rc) {
    LoopState s(rc);
    j.at("next_log").get_to(s.log.next);
    j.at("next_eval").get_to(s.eval.next);
    j.at("next_checkpoint").get_to(s.checkpoint.next);
    j.at("window_updates").get_to(s.window_updates);
    s.last_eval = from_nullable(j.at("last_eval"));
    j.at("elapsed_before").get_to(s.elapsed_before);
    s.alarm.rows_fired = j.value("rows_collapsed", int64_t(0));
    s.alarm.rows_measured = j.value("rows_measured", int64_t(0));
    s.alarm.armed = j.value("collapse_armed", false);
    s.alarm.on = j.value("collapse_on", false);
    if (const auto last = j.find("collapse_last"); last != j.end() && last->is_array() && last->size() == 3)
      s.alarm.last = {last->at(0).get<int>(), last->at(1).get<int>(), from_nullable(last->at(2))};
    return s;
  }
};

// Where a resumed run picks up: the newest periodic checkpoint of the phase to continue, or train-final to start
// the transfer from (`trained`), or nothing (killed before its first checkpoint: the run starts afresh).
struct ResumePoint {
  std::optional<Checkpoint> checkpoint;
  bool trained = false;
  bool finished = false;  // the checkpoint is the last phase's final one: only summary.json is missing
  const Checkpoint* of(const std::string& phase) const {
    return checkpoint && !trained && checkpoint->phase() == phase ? &*checkpoint : nullptr;
  }
};

// Refuses (std::runtime_error, one line) a directory that is not a run or has finished (its last phase's final
// checkpoint and summary.json); with the final checkpoint alone, the point is that checkpoint (`finished`).
ResumePoint find_resume_point(const std::filesystem::path& dir, const RunConfig& rc);

}  // namespace msol::train::loop
