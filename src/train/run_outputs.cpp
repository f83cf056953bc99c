// The run loop's outputs: summary JSON, metrics rows, progress fields, TensorBoard tags, the run directory.
#include "train/run_outputs.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "dist/distributed.h"
#include "io/fs.h"
#include "train/run_phases.h"

namespace msol::train::loop {
namespace fs = std::filesystem;

namespace {
nlohmann::json nullables(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(nullable(x));
  return a;
}
}  // namespace

nlohmann::json phase_summary_json(const PhaseSummary& p) {
  return {{"eval_return", p.final_eval_return},
          {"eval_task_returns", p.final_eval_task_returns},
          {"eval_optimal_return", nullable(p.eval_optimal_return)},
          {"eval_task_optimal_returns", nullables(p.eval_task_optimal_returns)},
          {"eval_floor_return", p.eval_floor_return},
          {"frames_per_task", p.frames_per_task},
          {"updates", p.updates},
          {"fps", p.fps},
          {"seconds", p.seconds},
          {"options", p.options}};
}

PhaseSummary phase_summary_from_json(const nlohmann::json& j) {
  PhaseSummary p;
  j.at("eval_return").get_to(p.final_eval_return);
  j.at("eval_task_returns").get_to(p.final_eval_task_returns);
  p.eval_optimal_return = from_nullable(j.value("eval_optimal_return", nlohmann::json(nullptr)));
  for (const auto& v : j.value("eval_task_optimal_returns", nlohmann::json::array()))
    p.eval_task_optimal_returns.push_back(from_nullable(v));
  p.eval_floor_return = from_nullable(j.value("eval_floor_return", nlohmann::json(nullptr)));
  j.at("frames_per_task").get_to(p.frames_per_task);
  j.at("updates").get_to(p.updates);
  j.at("fps").get_to(p.fps);
  j.at("seconds").get_to(p.seconds);
  p.options = j.value("options", nlohmann::json(nullptr));
  return p;
}

std::vector<std::string> metric_columns(int max_tasks, const std::vector<std::string>& extra) {
  std::vector<std::string> c = {"step", "phase", "update", "frames_per_task", "train_return"};
  for (int k = 0; k < max_tasks; ++k) c.push_back(fmt::format("task_return_{}", k));
  c.push_back("eval_return");
  c.insert(c.end(), extra.begin(), extra.end());
  c.push_back("fps");
  c.push_back("elapsed_s");
  return c;
}

std::vector<io::CsvCell> csv_row(const MetricRow& m, const std::vector<envs::TaskEpisodeStats>& stats, int max_tasks) {
  std::vector<io::CsvCell> row = {m.step, m.phase, m.update, m.frames_per_task};
  double sum = 0.0;
  int with_episodes = 0;
  for (const auto& s : stats)
    if (s.episodes > 0) {
      sum += s.mean_return();
      ++with_episodes;
    }
  row.emplace_back(with_episodes ? sum / with_episodes : kNaN);
  for (int k = 0; k < max_tasks; ++k)
    row.emplace_back(k < int(stats.size()) && stats[size_t(k)].episodes > 0 ? stats[size_t(k)].mean_return() : kNaN);
  row.emplace_back(m.eval_return);
  for (double v : m.extra) row.emplace_back(v);
  row.emplace_back(m.fps);
  row.emplace_back(m.elapsed);
  return row;
}

double recent_return(const envs::VecEnv& env) {
  double recent = 0.0;
  int count = 0;
  for (double ret : env.last_returns())
    if (!std::isnan(ret)) {
      recent += ret;
      ++count;
    }
  return count ? recent / count : kNaN;
}

std::vector<std::pair<std::string, std::string>> progress_fields(const envs::VecEnv& env, double last_eval, double fps,
                                                                 const CollapseAlarm* alarm) {
  const double recent = recent_return(env);
  std::vector<std::pair<std::string, std::string>> fields = {
      {"return", std::isnan(recent) ? "-" : fmt::format("{:.2f}", recent)},
      {"eval", std::isnan(last_eval) ? "-" : fmt::format("{:.2f}", last_eval)},
      {"fps", fmt::format("{:.0f}", fps)}};
  if (alarm) fields.emplace_back("options", option_progress_text(alarm->last, alarm->on));
  return fields;
}

[[noreturn]] void stop_on_write_failure(const std::string& phase, int64_t update, const std::exception& e,
                                        const fs::path& dir) {
  throw RunStopped(fmt::format("{} phase stopped at update {}: {}; the checkpoints and metrics written before are "
                               "kept; fix the disk or directory, then continue with: msol train --resume {}",
                               phase, update, e.what(), dir.string()));
}

std::string scalar_tag(const std::string& column) {
  const auto has = [&column](const char* part) { return column.find(part) != std::string::npos; };
  if (column.rfind("option_", 0) == 0) return "options/" + column;  // the diagnostics, option_master_entropy too
  if (has("loss") || (has("entropy") && !has("entropy_coef")) || has("clip_fraction") || has("approx_kl"))
    return "losses/" + column;
  if (column.rfind("usage_", 0) == 0 || column.rfind("kl_", 0) == 0 || has("termination_rate") ||
      has("masters_reset"))
    return "options/" + column;
  return "charts/" + column;
}

RunDirectory::RunDirectory(const io::Config& config, const RunOptions& options, const std::string& from)
    : config_(config), dir_(options.out_dir), resume_(options.resume), from_(from),
      writes_(!options.group || options.group->writes()) {}

void RunDirectory::open(const std::vector<std::string>& columns, int64_t resumed_step,
                        const std::string& restarted_phase, bool tensorboard) {
  if (!writes_) return;
  const std::string metrics = (dir_ / "metrics.csv").string();
  columns_ = columns;
  if (resume_) {
    fs::create_directories(checkpoints());
    const io::CsvWriter::ResumeCut cut{"step", double(resumed_step), restarted_phase.empty() ? "" : "phase",
                                       restarted_phase};
    csv_.emplace(io::CsvWriter::open_for_resume(metrics, columns, cut));
    if (tensorboard) events_.emplace(io::EventWriter::open(dir_.string(), resumed_step, true));
    return;
  }
  if (fs::exists(dir_) && !fs::is_empty(dir_))
    throw std::runtime_error(fmt::format("run directory '{}' already exists and is not empty; choose another --out "
                                         "or continue it with --resume", dir_.string()));
  fs::create_directories(checkpoints());
  io::write_file_atomic((dir_ / "config.toml").string(), config_.to_toml());
  if (!from_.empty()) io::write_json_atomic((dir_ / "run.json").string(), {{"from", fs::absolute(from_).string()}});
  csv_.emplace(metrics, columns);
  if (tensorboard) events_.emplace(io::EventWriter::open(dir_.string(), 0, false));
}

void RunDirectory::write_row(int64_t step, const std::vector<io::CsvCell>& row) {
  if (!writes_) return;
  csv_->write_row(row);
  if (!events_) return;
  std::vector<std::pair<std::string, float>> scalars;
  for (size_t i = 0; i < row.size(); ++i) {
    const std::string& c = columns_[i];
    if (c == "step" || c == "phase" || c == "update") continue;
    double v = 0.0;
    if (const auto* x = std::get_if<double>(&row[i])) v = *x;
    else if (const auto* f = std::get_if<float>(&row[i])) v = *f;
    else if (const auto* n = std::get_if<int64_t>(&row[i])) v = double(*n);
    else continue;
    if (!std::isnan(v)) scalars.emplace_back(scalar_tag(c), float(v));
  }
  const double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  events_->add_scalars(step, now, scalars);
}

}  // namespace msol::train::loop
