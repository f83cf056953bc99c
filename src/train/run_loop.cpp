// The run loop: where a run starts (fresh, --from, or the resume point), the phases run update by update with
// their cadences, stop signals, the divergence guard, checkpoints and summary.json. What it writes is
// run_outputs.*, where a phase stands run_phases.*, speed measurement phase_speed.cpp.
#include "train/run_loop.h"

#include <fmt/format.h>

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
#include "io/signals.h"
#include "io/tensorboard.h"
#include "models/gemm.h"
#include "models/simd.h"
#include "train/registry.h"
#include "train/run_outputs.h"
#include "train/run_phases.h"
#include "train/threads.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {
using namespace loop;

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
  void evaluate_at_start(const PhasePlan& plan, ActivePhase& p);
  void after_update(const PhasePlan& plan, ActivePhase& p, int64_t done);
  void save(const PhasePlan& plan, Learner& learner, const LoopState& loop, const std::string& file, int64_t update,
            double seconds);
  void guard(const PhasePlan& plan, Learner& learner, int64_t update, bool parameters) const;
  void poison_model();
  PhasePlan plan_of(const std::string& phase) const;
  void write_summary(const nlohmann::json& extra) const;
  RunSummary finish_from_checkpoint();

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
  if (resume_.finished) return finish_from_checkpoint();

  int64_t resumed_step = 0;
  std::string restarted_phase;  // the phase a resume starts from its first update
  if (resume_.checkpoint) {
    const PhasePlan p = plan_of(resume_.trained ? "transfer" : resume_.checkpoint->phase());
    resumed_step = p.step_offset + (resume_.trained ? 0 : resume_.checkpoint->update());
    if (resume_.trained) restarted_phase = "transfer";
  } else if (options_.resume) {
    restarted_phase = rc_.run_train ? "train" : "transfer";  // killed before its first checkpoint
  }
  try {
    dir_.open(metric_columns(max_tasks_, method_->metric_columns()), resumed_step, restarted_phase, rc_.tensorboard);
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

// A run killed between its last phase's final checkpoint and summary.json: the phases' summaries are in the
// checkpoint and the networks loaded from it are the final ones, so the summary is the one the run would have written.
RunSummary Run::finish_from_checkpoint() {
  if (phases_.contains("train")) summary_.train = phase_summary_from_json(phases_.at("train"));
  if (phases_.contains("transfer")) summary_.transfer = phase_summary_from_json(phases_.at("transfer"));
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
  j["gemm_row_block"] = models::gemm::row_block();  // the rows' block there (results depend on it too)
  j["simd"] = simd::name(simd::level());  // the float kernels' vector width: results depend on it (models/simd.h)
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
  if (first == 0 && rc_.eval_at_start) evaluate_at_start(plan, p);
  for (int64_t u = first; u < p.updates; ++u) {
    try {
      p.learner->update(u);
    } catch (const RunStopped&) {
      throw;
    } catch (const std::exception&) {
      // Non-finite parameters fail elsewhere first (a continuous engine refuses a NaN action): still a divergence.
      guard(plan, *p.learner, u, true);
      throw;
    }
    ++updates_here_;
    ++p.loop.window_updates;
    if (updates_here_ == poison_after_) poison_model();
    try {
      after_update(plan, p, u + 1);
    } catch (const RunStopped&) {
      throw;
    } catch (const std::exception&) {
      guard(plan, *p.learner, u + 1, true);
      throw;
    }
  }
  if (p.progress) p.progress->finish();

  PhaseSummary s;
  s.final_eval_return = p.final_eval.mean_return;
  s.final_eval_task_returns = p.final_eval.task_returns;
  s.eval_optimal_return = p.final_eval.optimal_return;
  s.eval_task_optimal_returns = p.final_eval.task_optimal_returns;
  s.eval_floor_return = family_->floor_return();
  s.updates = p.updates;
  s.frames_per_task = p.updates * p.per_update;
  s.seconds = p.elapsed();
  s.fps = double(s.frames_per_task) * p.tasks / std::max(s.seconds, 1e-9);
  if (const OptionReport* r = p.learner->option_report())
    s.options = option_report_json(*r, rc_.collapse_threshold, p.loop.alarm);
  phases_[plan.name] = phase_summary_json(s);
  guard(plan, *p.learner, p.updates, true);
  save(plan, *p.learner, p.loop, plan.name + "-final.ckpt", p.updates, s.seconds);
  return s;
}

// The evaluation before the first update (eval.at_start): the curve's point at frame 0, where every method of a
// figure starts, so that areas under curves compare over one span. Its row has no training numbers (NaN); it
// reads the policy without changing it (evaluations run on fresh environments with their own generators).
void Run::evaluate_at_start(const PhasePlan& plan, ActivePhase& p) {
  p.final_eval = p.learner->evaluate();
  p.loop.last_eval = p.final_eval.mean_return;
  const MetricRow row{plan.step_offset, plan.name, 0, 0, p.loop.last_eval,
                      std::vector<double>(method_->metric_columns().size(), kNaN), 0.0, p.elapsed()};
  try {
    dir_.write_row(row.step, csv_row(row, {}, max_tasks_));
  } catch (const io::IoError& e) {
    stop_on_write_failure(plan.name, 0, e, dir_.path());
  }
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
    if (const OptionReport* r = p.learner->option_report())
      p.loop.alarm.observe(*r, rc_.collapse_threshold, frames,
                           int64_t(rc_.collapse_warmup * double(p.updates * p.per_update)));
  }
  const bool caller_stops =
      options_.on_progress && !options_.on_progress({plan.name, done, p.updates, frames, p.updates * p.per_update,
                                                     recent_return(p.learner->engine()), p.loop.last_eval, fps});
  int signal = io::pending_stop_signal() ? io::pending_stop_signal()
                                        : (updates_here_ == stop_after_ || caller_stops ? SIGTERM : 0);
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
                                                       p.learner->option_report() ? &p.loop.alarm : nullptr));
}

}  // namespace

RunSummary run(const io::Config& config, const RunOptions& options) {
  const StopSignals stop;
  Run r(config, options);
  return r.execute();
}

}  // namespace msol::train
