// The run loop: where a run starts (fresh, --from, or the resume point), the run directory, the phases and
// their cadences, stop signals, the divergence guard and failed writes, metrics rows and summary.json.
#include "train/run_loop.h"

#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>
#include <vector>

#include "dist/distributed.h"
#include "io/checkpoint_file.h"
#include "io/metrics.h"
#include "io/progress.h"
#include "io/tensorboard.h"
#include "models/gemm.h"
#include "train/registry.h"
#include "train/threads.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
std::atomic<int> g_stop_signal{0};
extern "C" void on_stop_signal(int sig) { g_stop_signal.store(sig); }

nlohmann::json nullable(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }
double from_nullable(const nlohmann::json& j) { return j.is_null() ? kNaN : j.get<double>(); }

nlohmann::json phase_summary_json(const PhaseSummary& p) {
  return {{"eval_return", p.final_eval_return}, {"eval_task_returns", p.final_eval_task_returns},
          {"eval_optimal_return", nullable(p.eval_optimal_return)}, {"frames_per_task", p.frames_per_task},
          {"updates", p.updates}, {"fps", p.fps}, {"seconds", p.seconds}, {"options", p.options}};
}

PhaseSummary phase_summary_from_json(const nlohmann::json& j) {
  PhaseSummary p;
  j.at("eval_return").get_to(p.final_eval_return);
  j.at("eval_task_returns").get_to(p.final_eval_task_returns);
  p.eval_optimal_return = from_nullable(j.value("eval_optimal_return", nlohmann::json(nullptr)));
  j.at("frames_per_task").get_to(p.frames_per_task);
  j.at("updates").get_to(p.updates);
  j.at("fps").get_to(p.fps);
  j.at("seconds").get_to(p.seconds);
  p.options = j.value("options", nlohmann::json(nullptr));
  return p;
}

// step, phase, update, frames_per_task, train_return, task_return_0.., eval_return, the method's, fps, elapsed_s.
std::vector<std::string> metric_columns(int max_tasks, const std::vector<std::string>& extra) {
  std::vector<std::string> c = {"step", "phase", "update", "frames_per_task", "train_return"};
  for (int k = 0; k < max_tasks; ++k) c.push_back(fmt::format("task_return_{}", k));
  c.push_back("eval_return");
  c.insert(c.end(), extra.begin(), extra.end());
  c.push_back("fps");
  c.push_back("elapsed_s");
  return c;
}

// Training returns are the means of the episodes finished since the last row (NaN for a task with none).
struct MetricRow {
  int64_t step = 0;  // updates over the run's phases
  std::string phase;
  int64_t update = 0, frames_per_task = 0;
  double eval_return = 0.0;   // NaN when not evaluated
  std::vector<double> extra;  // the method's columns
  double fps = 0.0, elapsed = 0.0;
};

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

// The mean return of each env's most recent episode (NaN before the first episode ends).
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

// The fields of a training progress line: the recent return, the last deterministic evaluation (NaN: none yet)
// and frames/s; "-" where there is nothing yet. With options, the closest pair of options and its distance,
// flagged COLLAPSE when the alarm is on.
std::vector<std::pair<std::string, std::string>> progress_fields(const envs::VecEnv& env, double last_eval, double fps,
                                                                 const OptionReport* options, double threshold) {
  const double recent = recent_return(env);
  std::vector<std::pair<std::string, std::string>> fields = {
      {"return", std::isnan(recent) ? "-" : fmt::format("{:.2f}", recent)},
      {"eval", std::isnan(last_eval) ? "-" : fmt::format("{:.2f}", last_eval)},
      {"fps", fmt::format("{:.0f}", fps)}};
  if (options) fields.emplace_back("options", option_progress_text(options->closest, threshold));
  return fields;
}

// The option-learning phase: training tasks, engine stream 0, evaluation stream 100, run steps from 0.
PhasePlan train_plan(const RunConfig& rc) {
  return {"train", envs::Phase::Train, false, rc.train.frames_per_task, 0, 100, 0};
}

// The transfer phase: test tasks, engine stream 1, evaluation stream 101 (its step offset is the run's).
PhasePlan transfer_plan(const RunConfig& rc) {
  return {"transfer", envs::Phase::Test, true, rc.transfer.frames_per_task, 1, 101, 0};
}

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
  int64_t rows_collapsed = 0, rows_measured = 0;  // metrics rows of the phase with the collapse alarm on / measured
  explicit LoopState(const RunConfig& rc)
      : log(rc.log_interval_frames), eval(rc.eval_interval_frames), checkpoint(rc.checkpoint_interval_frames) {}
  nlohmann::json to_json() const {
    return {{"next_log", log.next},           {"next_eval", eval.next},
            {"next_checkpoint", checkpoint.next}, {"window_updates", window_updates},
            {"last_eval", nullable(last_eval)}, {"elapsed_before", elapsed_before},
            {"rows_collapsed", rows_collapsed}, {"rows_measured", rows_measured}};
  }
  static LoopState from_json(const nlohmann::json& j, const RunConfig& rc) {
    LoopState s(rc);
    j.at("next_log").get_to(s.log.next);
    j.at("next_eval").get_to(s.eval.next);
    j.at("next_checkpoint").get_to(s.checkpoint.next);
    j.at("window_updates").get_to(s.window_updates);
    s.last_eval = from_nullable(j.at("last_eval"));
    j.at("elapsed_before").get_to(s.elapsed_before);
    s.rows_collapsed = j.value("rows_collapsed", int64_t(0));
    s.rows_measured = j.value("rows_measured", int64_t(0));
    return s;
  }
};

// Where a resumed run picks up: the newest periodic checkpoint of the phase to continue, or train-final to start
// the transfer from (`trained`), or nothing (killed before its first checkpoint: the run starts afresh).
struct ResumePoint {
  std::optional<Checkpoint> checkpoint;
  bool trained = false;
  const Checkpoint* of(const std::string& phase) const {
    return checkpoint && !trained && checkpoint->phase() == phase ? &*checkpoint : nullptr;
  }
};

ResumePoint find_resume_point(const fs::path& dir, const RunConfig& rc) {
  const fs::path ck = dir / "checkpoints";
  if (!fs::exists(dir / "config.toml"))
    throw std::runtime_error(fmt::format("--resume {}: not a run directory (no config.toml)", dir.string()));
  if (fs::exists(ck / "transfer-final.ckpt") || (!rc.run_transfer && fs::exists(ck / "train-final.ckpt")))
    throw std::runtime_error(fmt::format("run '{}' has already finished; nothing to resume", dir.string()));
  ResumePoint r;
  const auto transfer = io::list_checkpoints(ck.string(), "transfer");
  const auto train = io::list_checkpoints(ck.string(), "train");
  if (!transfer.empty()) {
    r.checkpoint = Checkpoint::read(transfer.back());
  } else if (rc.run_train && fs::exists(ck / "train-final.ckpt")) {
    r.checkpoint = Checkpoint::read((ck / "train-final.ckpt").string());
    r.trained = true;
  } else if (rc.run_train && !train.empty()) {
    r.checkpoint = Checkpoint::read(train.back());
  }
  if (r.checkpoint && (!r.checkpoint->has_rng() || !r.checkpoint->meta().value("has_engine", false)))
    throw std::runtime_error(fmt::format("--resume {}: checkpoint '{}' holds no RNG or engine state; start a new run "
                                         "directory", dir.string(), r.checkpoint->path()));
  return r;
}

// A write that failed: one line naming the path and what is kept.
[[noreturn]] void stop_on_write_failure(const std::string& phase, int64_t update, const std::exception& e,
                                        const fs::path& dir) {
  throw RunStopped(fmt::format("{} phase stopped at update {}: {}; the checkpoints and metrics written before are "
                               "kept; fix the disk or directory, then continue with: msol train --resume {}",
                               phase, update, e.what(), dir.string()));
}

// The TensorBoard group of a metrics column: losses/, options/ or charts/.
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

// The run directory and what the loop writes into it.
class RunDirectory {
 public:
  RunDirectory(const io::Config& config, const RunOptions& options, const std::string& from)
      : config_(config), dir_(options.out_dir), resume_(options.resume), from_(from),
        writes_(!options.group || options.group->writes()) {}

  bool writes() const { return writes_; }  // false on the ranks of a run across processes but rank 0

  const fs::path& path() const { return dir_; }
  fs::path checkpoints() const { return dir_ / "checkpoints"; }

  // Creates the directory (config.toml, run.json naming --from) or reopens it, dropping metrics rows written
  // after the resume point (run step `resumed_step`).
  void open(const std::vector<std::string>& columns, int64_t resumed_step, bool tensorboard) {
    if (!writes_) return;
    const std::string metrics = (dir_ / "metrics.csv").string();
    columns_ = columns;
    if (resume_) {
      fs::create_directories(checkpoints());
      csv_.emplace(io::CsvWriter::open_for_resume(metrics, columns, "step", double(resumed_step)));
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

  // A metrics row, and the same numbers (but NaN) as TensorBoard scalars at the row's step.
  void write_row(int64_t step, const std::vector<io::CsvCell>& row) {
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

 private:
  const io::Config& config_;
  fs::path dir_;
  bool resume_;
  std::string from_;
  bool writes_;
  std::vector<std::string> columns_;
  std::optional<io::CsvWriter> csv_;
  std::optional<io::EventWriter> events_;
};

// One run: the method, its start, the directory and the phases.
class Run {
 public:
  Run(const io::Config& config, const RunOptions& options)
      : config_(config), rc_(resolve_run_config(config)), options_(options), from_(from_of(options)),
        dir_(config, options, from_), stop_after_(options.stop_after_updates),
        poison_after_(options.poison_after_updates) {}

  RunSummary execute();

 private:
  static std::string from_of(const RunOptions& options);
  void start_networks();
  // The phase being run: its learner, loop state, sizes, clock, progress line and last evaluation.
  struct ActivePhase {
    ActivePhase(std::unique_ptr<Learner> l, const RunConfig& rc) : learner(std::move(l)), loop(rc) {}
    std::unique_ptr<Learner> learner;
    LoopState loop;
    int64_t per_update = 1, updates = 0;
    int tasks = 1;
    std::chrono::steady_clock::time_point t0;
    std::unique_ptr<io::Progress> progress;
    EvalResult final_eval;
    double elapsed() const {
      return loop.elapsed_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
  };
  PhaseSummary run_phase(const PhasePlan& plan, const Checkpoint* resumed);
  void after_update(const PhasePlan& plan, ActivePhase& p, int64_t done);
  void save(const PhasePlan& plan, Learner& learner, const LoopState& loop, const std::string& file, int64_t update,
            double seconds);
  void guard(const PhasePlan& plan, Learner& learner, int64_t update, bool parameters) const;
  void poison_model();
  PhasePlan plan_of(const std::string& phase) const;
  void write_summary(const nlohmann::json& extra) const;

  const io::Config& config_;
  RunConfig rc_;
  RunOptions options_;
  std::string from_;
  RunDirectory dir_;
  std::unique_ptr<envs::TaskFamily> family_;
  std::unique_ptr<Method> method_;
  ResumePoint resume_;
  nlohmann::json phases_ = nlohmann::json::object();  // summaries of the phases done (carried in checkpoints)
  RunSummary summary_;
  int max_tasks_ = 0;
  int64_t stop_after_, poison_after_;
  int64_t updates_here_ = 0;  // updates of this invocation, over its phases
};

std::string Run::from_of(const RunOptions& options) {
  if (!options.resume) return options.from_checkpoint;
  std::ifstream f(fs::path(options.out_dir) / "run.json");
  return f ? nlohmann::json::parse(f).value("from", std::string()) : std::string();
}

PhasePlan Run::plan_of(const std::string& phase) const {
  if (phase == "train") return train_plan(rc_);
  PhasePlan p = transfer_plan(rc_);
  if (rc_.run_train) {
    const PhasePlan train = plan_of("train");
    p.step_offset = train.frames_per_task / method_->frames_per_update(train);
  }
  return p;
}

// Everything is read and checked before the run directory is touched: bad input must not leave a half run.
void Run::start_networks() {
  if (resume_.checkpoint) {
    method_->init(Start::Resume, &*resume_.checkpoint, "--resume " + dir_.path().string());
    phases_ = resume_.checkpoint->meta().value("summary_so_far", nlohmann::json::object());
    return;
  }
  if (from_.empty()) {
    method_->init(Start::Fresh, nullptr, "");
    return;
  }
  const Checkpoint trained = Checkpoint::read(resolve_from(from_));
  if (trained.phase() != "train")
    throw std::runtime_error(fmt::format("--from {}: this checkpoint is from a {} phase; transfer starts from a "
                                         "training checkpoint", from_, trained.phase()));
  method_->init(Start::From, &trained, "--from " + from_);
}

RunSummary Run::execute() {
  const MethodInfo& info = method_info(config_.get_string("algo"));
  if (rc_.run_train && !from_.empty())
    throw io::ConfigError("--from starts the transfer from a trained checkpoint: set phases = \"transfer\" (--set phases=transfer)");
  pin_threads(rc_.threads);
  torch::manual_seed(rc_.seed);
  family_ = envs::make_family(rc_.env.family, rc_.env.family_settings);
  max_tasks_ = int(std::max(family_->tasks(envs::Phase::Train).size(), family_->tasks(envs::Phase::Test).size()));
  method_ = info.make(MethodContext{config_, rc_, *family_, options_.group});
  method_->check_from(!from_.empty());
  if (options_.resume) resume_ = find_resume_point(dir_.path(), rc_);
  start_networks();

  int64_t resumed_step = 0;
  if (resume_.checkpoint) {
    const PhasePlan p = plan_of(resume_.trained ? "transfer" : resume_.checkpoint->phase());
    resumed_step = p.step_offset + (resume_.trained ? 0 : resume_.checkpoint->update());
  }
  try {
    dir_.open(metric_columns(max_tasks_, method_->metric_columns()), resumed_step, rc_.tensorboard);
  } catch (const io::IoError& e) {
    throw RunStopped(fmt::format("cannot open the run directory: {}", e.what()));
  }
  if (phases_.contains("train")) summary_.train = phase_summary_from_json(phases_.at("train"));

  const bool resuming_transfer = resume_.of("transfer") != nullptr;
  if (rc_.run_train && !resume_.trained && !resuming_transfer) summary_.train = run_phase(plan_of("train"), resume_.of("train"));
  if (rc_.run_transfer) {
    if (!resuming_transfer) method_->before_transfer();
    summary_.transfer = run_phase(plan_of("transfer"), resume_.of("transfer"));
  }
  write_summary(method_->summary_extra(summary_));
  return summary_;
}

void Run::write_summary(const nlohmann::json& extra) const {
  if (!dir_.writes()) return;
  nlohmann::json j;
  j["train_return"] = summary_.train ? nlohmann::json(summary_.train->final_eval_return) : nlohmann::json(nullptr);
  j["transfer_return"] = summary_.transfer ? nlohmann::json(summary_.transfer->final_eval_return) : nlohmann::json(nullptr);
  int64_t frames = 0;
  double env_frames = 0.0, seconds = 0.0;
  for (const auto* p : {&summary_.train, &summary_.transfer})
    if (*p) {
      frames += (*p)->frames_per_task;
      env_frames += (*p)->fps * (*p)->seconds;
      seconds += (*p)->seconds;
    }
  j["frames_per_task"] = frames;
  j["fps"] = seconds > 0 ? env_frames / seconds : 0.0;
  auto phase_json = [](const std::optional<PhaseSummary>& p) { return p ? phase_summary_json(*p) : nlohmann::json(nullptr); };
  j["phases"] = {{"train", phase_json(summary_.train)}, {"transfer", phase_json(summary_.transfer)}};
  j["seed"] = rc_.seed;
  j["algo"] = config_.get_string("algo");
  j["env"] = rc_.env.family;
  j["gemm"] = models::gemm::backend();  // where the state layers' products ran (models/gemm.h: MSOL_GEMM)
  for (const auto& [key, value] : extra.items()) j[key] = value;
  const fs::path path = dir_.path() / "summary.json";
  try {
    io::write_json_atomic(path.string(), j);
  } catch (const io::IoError& e) {
    throw RunStopped(fmt::format("the run finished but its summary could not be written: {}; its checkpoints and "
                                 "metrics.csv are complete", e.what()));
  }
}

// The divergence guard: a non-finite loss in the window (or, before a checkpoint, a non-finite parameter) stops
// the run before anything diverged is written, so that a good checkpoint is never rotated out.
void Run::guard(const PhasePlan& plan, Learner& learner, int64_t update, bool parameters) const {
  std::string what = learner.non_finite();
  if (what.empty() && parameters) {
    torch::NoGradGuard no_grad;
    std::vector<torch::Tensor> finite;
    for (const auto& p : method_->model().parameters()) finite.push_back(torch::isfinite(p).all());
    if (!finite.empty() && !torch::stack(finite).all().item<bool>()) what = "parameters";
  }
  if (what.empty()) return;
  throw RunStopped(fmt::format("{} phase diverged: non-finite {} at update {}; nothing after the last good checkpoint "
                               "was saved ({}); lower the learning rate or check the config, then start again or "
                               "continue from it with: msol train --resume {}",
                               plan.name, what, update, dir_.checkpoints().string(), dir_.path().string()));
}

void Run::poison_model() {
  torch::NoGradGuard no_grad;
  for (torch::Tensor& p : method_->model().parameters()) p.fill_(std::numeric_limits<float>::quiet_NaN());
}

void Run::save(const PhasePlan& plan, Learner& learner, const LoopState& loop, const std::string& file, int64_t update,
               double seconds) {
  LoopState saved = loop;
  saved.elapsed_before = seconds;
  CheckpointWriter w({{"method", config_.get_string("algo")}, {"phase", plan.name}, {"update", update},
                      {"structure", method_->structure()}, {"config", config_.to_json()}, {"loop", saved.to_json()},
                      {"summary_so_far", phases_}});
  w.model(method_->model());
  learner.save(w);  // a collective across processes: every rank's engine goes into rank 0's checkpoint
  if (!dir_.writes()) return;
  try {
    w.write((dir_.checkpoints() / file).string());
  } catch (const io::IoError& e) {
    stop_on_write_failure(plan.name, update, e, dir_.path());
  }
}

PhaseSummary Run::run_phase(const PhasePlan& plan, const Checkpoint* resumed) {
  ActivePhase p(method_->learner(plan), rc_);
  int64_t first = 0;
  if (resumed) {
    p.learner->load(*resumed);
    p.loop = LoopState::from_json(resumed->meta().at("loop"), rc_);
    first = resumed->update();
  }
  p.per_update = method_->frames_per_update(plan);
  p.updates = plan.frames_per_task / p.per_update;
  p.tasks = p.learner->num_tasks();
  if (!options_.quiet) p.progress = std::make_unique<io::Progress>(plan.name, double(p.updates * p.per_update));
  p.t0 = std::chrono::steady_clock::now();
  for (int64_t u = first; u < p.updates; ++u) {
    p.learner->update(u);
    ++updates_here_;
    ++p.loop.window_updates;
    if (updates_here_ == poison_after_) poison_model();
    after_update(plan, p, u + 1);
  }
  if (p.progress) p.progress->finish();

  PhaseSummary s;
  s.final_eval_return = p.final_eval.mean_return;
  s.final_eval_task_returns = p.final_eval.task_returns;
  s.eval_optimal_return = p.final_eval.optimal_return;
  s.updates = p.updates;
  s.frames_per_task = p.updates * p.per_update;
  s.seconds = p.elapsed();
  s.fps = double(s.frames_per_task) * p.tasks / std::max(s.seconds, 1e-9);
  if (const OptionReport* r = p.learner->option_report())
    s.options = option_report_json(*r, rc_.collapse_threshold, p.loop.rows_collapsed, p.loop.rows_measured);
  phases_[plan.name] = phase_summary_json(s);
  guard(plan, *p.learner, p.updates, true);
  save(plan, *p.learner, p.loop, plan.name + "-final.ckpt", p.updates, s.seconds);
  return s;
}

// After update number `done` (from 1): evaluation, metrics row, checkpoint and stop signal when due.
void Run::after_update(const PhasePlan& plan, ActivePhase& p, int64_t done) {
  const int64_t frames = done * p.per_update;
  const bool last = done == p.updates;
  const double fps = double(frames) * p.tasks / std::max(p.elapsed(), 1e-9);
  double eval_return = kNaN;
  if (p.loop.eval.due(frames) || last) {
    p.final_eval = p.learner->evaluate();
    eval_return = p.loop.last_eval = p.final_eval.mean_return;
  }
  if (p.loop.log.due(frames) || last || !std::isnan(eval_return)) {
    guard(plan, *p.learner, done, false);
    const MetricRow row{plan.step_offset + done, plan.name, done, frames, eval_return,
                        p.learner->take_window(p.loop.window_updates), fps, p.elapsed()};
    try {
      dir_.write_row(row.step, csv_row(row, p.learner->take_stats(), max_tasks_));
    } catch (const io::IoError& e) {
      stop_on_write_failure(plan.name, done, e, dir_.path());
    }
    p.loop.window_updates = 0;
    if (const OptionReport* r = p.learner->option_report(); r && r->closest.a >= 0) {
      ++p.loop.rows_measured;
      if (collapsed(r->closest, rc_.collapse_threshold)) ++p.loop.rows_collapsed;
    }
  }
  const bool caller_stops =
      options_.on_progress && !options_.on_progress({plan.name, done, p.updates, frames, p.updates * p.per_update,
                                                     recent_return(p.learner->engine()), p.loop.last_eval, fps});
  int signal =
      g_stop_signal.load() ? g_stop_signal.load() : (updates_here_ == stop_after_ || caller_stops ? SIGTERM : 0);
  if (options_.group) {
    // Every rank stops after the same update, whichever of them the signal reached.
    torch::Tensor any = torch::full({1}, signal ? 1.0 : 0.0, torch::kFloat64);
    options_.group->all_reduce(any, "the stop signal");
    if (!signal && any.item<double>() > 0) signal = SIGTERM;
  }
  if ((p.loop.checkpoint.due(frames) || signal) && !last) {
    guard(plan, *p.learner, done, true);
    save(plan, *p.learner, p.loop, io::checkpoint_file_name(plan.name, done), done, p.elapsed());
    if (dir_.writes()) io::prune_checkpoints(dir_.checkpoints().string(), plan.name, size_t(rc_.keep_checkpoints));
  }
  if (signal && !last) {
    if (p.progress) p.progress->finish();
    throw Interrupted(signal, fmt::format("{} phase stopped by signal {} after update {}; checkpoint written; "
                                          "continue with: msol train --resume {}",
                                          plan.name, signal, done, dir_.path().string()));
  }
  if (p.progress)
    p.progress->update(double(frames), progress_fields(p.learner->engine(), p.loop.last_eval, fps,
                                                       p.learner->option_report(), rc_.collapse_threshold));
}

}  // namespace

StopSignals::StopSignals() {
  g_stop_signal.store(0);
  previous_int_ = std::signal(SIGINT, on_stop_signal);
  previous_term_ = std::signal(SIGTERM, on_stop_signal);
}

StopSignals::~StopSignals() {
  std::signal(SIGINT, previous_int_ == SIG_ERR ? SIG_DFL : previous_int_);
  std::signal(SIGTERM, previous_term_ == SIG_ERR ? SIG_DFL : previous_term_);
}

int StopSignals::pending() const { return g_stop_signal.load(); }

RunSummary run(const io::Config& config, const RunOptions& options) {
  const StopSignals stop;
  Run r(config, options);
  return r.execute();
}

MeasuredPhase::MeasuredPhase(const io::Config& config, const std::string& phase)
    : rc(resolve_run_config(config)), family(envs::make_family(rc.env.family, rc.env.family_settings)) {
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);
  method = method_info(config.get_string("algo")).make(MethodContext{config, rc, *family});
  method->init(Start::Fresh, nullptr, "");
  plan = train_plan(rc);
  if (phase == "transfer") {
    plan = transfer_plan(rc);
    method->before_transfer();
  }
  learner = method->learner(plan);
}

int64_t MeasuredPhase::frames_per_update() const {
  return method->frames_per_update(plan) * learner->engine().num_tasks();
}

double MeasuredPhase::fps(int64_t updates, double seconds) const {
  return double(updates) * double(frames_per_update()) / std::max(seconds, 1e-9);
}

PhaseSpeed measure_phase_speed(const io::Config& config, const std::string& phase, double min_seconds, int copies) {
  copies = std::max(1, copies);
  std::vector<std::unique_ptr<MeasuredPhase>> runs;
  for (int i = 0; i < copies; ++i) runs.push_back(std::make_unique<MeasuredPhase>(config, phase));
  std::vector<PhaseSpeed> speeds(static_cast<size_t>(copies));
  std::vector<std::exception_ptr> errors(static_cast<size_t>(copies));
  std::atomic<int> warm{0};
  using Clock = std::chrono::steady_clock;
  const auto seconds_since = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };
  auto measure = [&](size_t i) {
    try {
      MeasuredPhase& m = *runs[i];
      m.learner->update(0);
      // The timed updates of every copy start together.
      for (++warm; warm.load() < copies;) std::this_thread::yield();
      int64_t updates = 0;
      const int64_t cycle = std::max<int64_t>(1, m.learner->speed_cycle());
      const auto t0 = Clock::now();
      do m.learner->update(1 + updates++);
      while (seconds_since(t0) < min_seconds || updates % cycle != 0);
      speeds[i].fps = m.fps(updates, seconds_since(t0));
      const auto t1 = Clock::now();
      m.learner->evaluate();
      speeds[i].eval_seconds = seconds_since(t1);
    } catch (...) {
      errors[i] = std::current_exception();
      ++warm;  // never leave the others waiting
    }
  };
  if (copies == 1) {
    measure(0);
  } else {
    std::vector<std::thread> threads;
    for (size_t i = 0; i < size_t(copies); ++i) threads.emplace_back(measure, i);
    for (std::thread& t : threads) t.join();
  }
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
  PhaseSpeed out;
  for (const PhaseSpeed& s : speeds) {
    out.fps += s.fps / double(copies);
    out.eval_seconds = std::max(out.eval_seconds, s.eval_seconds);
  }
  return out;
}

}  // namespace msol::train
