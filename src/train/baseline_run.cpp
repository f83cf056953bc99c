// Run directory, metrics, summary, checkpoints and observations shared by the baselines' loops, and their one
// phase loop with stop signals and --resume.
#include "train/baseline_run.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "envs/taxi.h"
#include "envs/taxi_oracle.h"
#include "io/checkpoint_file.h"
#include "io/progress.h"

namespace msol::train::baseline {
namespace fs = std::filesystem;
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
std::atomic<int> g_stop_signal{0};
extern "C" void on_baseline_stop(int sig) { g_stop_signal.store(sig); }
nlohmann::json nullable(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }
double from_nullable(const nlohmann::json& j) { return j.is_null() ? kNaN : j.get<double>(); }
}  // namespace

StopSignals::StopSignals() {
  g_stop_signal.store(0);
  previous_int_ = std::signal(SIGINT, on_baseline_stop);
  previous_term_ = std::signal(SIGTERM, on_baseline_stop);
}

StopSignals::~StopSignals() {
  std::signal(SIGINT, previous_int_ == SIG_ERR ? SIG_DFL : previous_int_);
  std::signal(SIGTERM, previous_term_ == SIG_ERR ? SIG_DFL : previous_term_);
}

int StopSignals::pending() const { return g_stop_signal.load(); }

fs::path create_run_dir(const io::Config& config, const std::string& out_dir) {
  const fs::path dir(out_dir);
  if (fs::exists(dir) && !fs::is_empty(dir))
    throw std::runtime_error(fmt::format("run directory '{}' already exists and is not empty; choose another --out "
                                         "or continue it with --resume", out_dir));
  fs::create_directories(dir / "checkpoints");
  std::ofstream f(dir / "config.toml");
  f << config.to_toml();
  if (!f) throw io::IoError(fmt::format("cannot write '{}'", (dir / "config.toml").string()));
  return dir;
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

std::vector<io::CsvCell> metric_row(const MetricRow& m, const std::vector<envs::TaskEpisodeStats>& stats, int max_tasks) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  std::vector<io::CsvCell> row;
  row.emplace_back(m.step);
  row.emplace_back(m.phase);
  row.emplace_back(m.update);
  row.emplace_back(m.frames_per_task);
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

nlohmann::json phase_summary_json(const PhaseSummary& p) {
  return {{"eval_return", p.final_eval_return}, {"eval_task_returns", p.final_eval_task_returns},
          {"eval_optimal_return", nullable(p.eval_optimal_return)},
          {"frames_per_task", p.frames_per_task}, {"updates", p.updates}, {"fps", p.fps}, {"seconds", p.seconds}};
}

PhaseSummary phase_summary(const EvalResult& final_eval, int64_t updates, int64_t frames_per_task, int tasks,
                           double seconds) {
  const double fps = double(frames_per_task) * tasks / std::max(seconds, 1e-9);
  return PhaseSummary{final_eval.mean_return, final_eval.task_returns, final_eval.optimal_return, frames_per_task,
                      updates, fps, seconds};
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
  return p;
}

namespace {
nlohmann::json phase_json(const std::optional<PhaseSummary>& p) { return p ? phase_summary_json(*p) : nullptr; }
}  // namespace

void write_summary(const fs::path& dir, const io::Config& config, const RunConfig& rc, const RunSummary& summary,
                   const nlohmann::json& extra) {
  nlohmann::json j;
  j["train_return"] = summary.train ? nlohmann::json(summary.train->final_eval_return) : nlohmann::json(nullptr);
  j["transfer_return"] = summary.transfer ? nlohmann::json(summary.transfer->final_eval_return) : nlohmann::json(nullptr);
  int64_t frames = 0;
  double env_frames = 0.0, seconds = 0.0;
  for (const auto* p : {&summary.train, &summary.transfer})
    if (*p) {
      frames += (*p)->frames_per_task;
      env_frames += (*p)->fps * (*p)->seconds;
      seconds += (*p)->seconds;
    }
  j["frames_per_task"] = frames;
  j["fps"] = seconds > 0 ? env_frames / seconds : 0.0;
  j["phases"] = {{"train", phase_json(summary.train)}, {"transfer", phase_json(summary.transfer)}};
  j["seed"] = rc.seed;
  j["algo"] = config.get_string("algo");
  j["env"] = rc.env.family;
  for (const auto& [key, value] : extra.items()) j[key] = value;
  io::write_json_atomic((dir / "summary.json").string(), j);
}

namespace {

torch::Tensor doubles_tensor(const std::vector<double>& v) {
  torch::Tensor t = torch::empty({int64_t(v.size())}, torch::kFloat64);
  if (!v.empty()) std::memcpy(t.data_ptr<double>(), v.data(), v.size() * sizeof(double));
  return t;
}

std::vector<double> tensor_doubles(const torch::Tensor& t) {
  const torch::Tensor c = t.to(torch::kFloat64).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

std::vector<int64_t> tensor_ints(const torch::Tensor& t) {
  const torch::Tensor c = t.to(torch::kInt64).contiguous();
  return std::vector<int64_t>(c.data_ptr<int64_t>(), c.data_ptr<int64_t>() + c.numel());
}

// The engine's state as exact tensors (NaN-safe: running returns are NaN before a first episode), its RNG
// streams as text.
void write_engine(torch::serialize::OutputArchive& ar, const envs::VecEnv::State& s) {
  std::vector<double> values, return_sums, length_sums;
  std::vector<int64_t> sizes, episodes;
  for (const auto& e : s.env_states) {
    values.insert(values.end(), e.begin(), e.end());
    sizes.push_back(int64_t(e.size()));
  }
  for (const envs::TaskEpisodeStats& t : s.stats) {
    episodes.push_back(t.episodes);
    return_sums.push_back(t.return_sum);
    length_sums.push_back(t.length_sum);
  }
  ar.write("env_values", doubles_tensor(values));
  ar.write("env_sizes", torch::tensor(sizes, torch::kInt64));
  ar.write("rngs", c10::IValue(c10::List<std::string>(s.rngs)));
  ar.write("running_return", doubles_tensor(s.running_return));
  ar.write("last_return", doubles_tensor(s.last_return));
  ar.write("episodes", torch::tensor(episodes, torch::kInt64));
  ar.write("return_sums", doubles_tensor(return_sums));
  ar.write("length_sums", doubles_tensor(length_sums));
  ar.write("episode_start", torch::tensor(std::vector<int64_t>(s.episode_start.begin(), s.episode_start.end()), torch::kInt64));
}

envs::VecEnv::State read_engine(torch::serialize::InputArchive& ar) {
  auto read = [&ar](const char* key) {
    torch::Tensor t;
    ar.read(key, t);
    return t;
  };
  envs::VecEnv::State s;
  const std::vector<double> values = tensor_doubles(read("env_values"));
  size_t at = 0;
  for (int64_t size : tensor_ints(read("env_sizes"))) {
    if (size < 0 || at + size_t(size) > values.size()) throw std::runtime_error("engine state: env sizes exceed the values");
    s.env_states.emplace_back(values.begin() + int64_t(at), values.begin() + int64_t(at + size_t(size)));
    at += size_t(size);
  }
  c10::IValue rngs;
  ar.read("rngs", rngs);
  for (const c10::IValue& r : rngs.toListRef()) s.rngs.push_back(r.toStringRef());
  s.running_return = tensor_doubles(read("running_return"));
  s.last_return = tensor_doubles(read("last_return"));
  const std::vector<int64_t> episodes = tensor_ints(read("episodes"));
  const std::vector<double> return_sums = tensor_doubles(read("return_sums")), length_sums = tensor_doubles(read("length_sums"));
  if (return_sums.size() != episodes.size() || length_sums.size() != episodes.size())
    throw std::runtime_error("engine state: episode statistics of different lengths");
  for (size_t k = 0; k < episodes.size(); ++k) s.stats.push_back({episodes[k], return_sums[k], length_sums[k]});
  for (int64_t v : tensor_ints(read("episode_start"))) s.episode_start.push_back(uint8_t(v));
  return s;
}

void write_learner(torch::serialize::OutputArchive& ar, const LearnerState& learner) {
  torch::serialize::OutputArchive optimizers, tensors;
  for (const auto& [name, optimizer] : learner.optimizers) {
    torch::serialize::OutputArchive one;
    optimizer->save(one);
    optimizers.write(name, one);
  }
  for (const auto& [name, tensor] : learner.tensors) tensors.write(name, *tensor);
  ar.write("optimizers", optimizers);
  ar.write("tensors", tensors);
  if (learner.engine) {
    torch::serialize::OutputArchive engine;
    write_engine(engine, learner.engine->save_state());
    ar.write("engine", engine);
  }
}

}  // namespace

void save_module_checkpoint(const std::string& path, const std::string& kind, torch::nn::Module& module,
                            const nlohmann::json& meta, at::Generator* gen, const LearnerState* learner) {
  torch::serialize::OutputArchive ar, module_ar;
  module.save(module_ar);
  ar.write("module", module_ar);
  if (gen) ar.write("rng", gen->get_state());
  if (learner) {
    torch::serialize::OutputArchive learner_ar;
    write_learner(learner_ar, *learner);
    ar.write("learner", learner_ar);
  }
  std::ostringstream os;
  ar.save_to(os);
  io::CheckpointBlob blob;
  blob.kind = kind;
  blob.meta = meta;
  blob.meta["has_rng"] = gen != nullptr;
  blob.meta["has_learner"] = learner != nullptr;
  blob.payload = os.str();
  io::write_checkpoint_atomic(path, blob);
}

ModuleCheckpoint read_module_checkpoint(const std::string& path, const std::string& kind) {
  io::CheckpointBlob blob = io::read_checkpoint(path);
  if (blob.kind != kind)
    throw std::runtime_error(fmt::format("checkpoint '{}' holds '{}', not a '{}' checkpoint", path, blob.kind, kind));
  ModuleCheckpoint c;
  c.path = path;
  c.meta = std::move(blob.meta);
  c.archive = std::move(blob.payload);
  c.has_learner = c.meta.value("has_learner", false);
  try {
    if (c.meta.value("has_rng", false)) {
      torch::serialize::InputArchive ar;
      std::istringstream is(c.archive);
      ar.load_from(is);
      torch::Tensor t;
      ar.read("rng", t);
      c.rng = t;
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' is unreadable: {}", path, e.what()));
  }
  return c;
}

void load_module(torch::nn::Module& module, const ModuleCheckpoint& c) {
  torch::serialize::InputArchive ar, module_ar;
  std::istringstream is(c.archive);
  ar.load_from(is);
  ar.read("module", module_ar);
  module.load(module_ar);
}

void load_learner_state(const ModuleCheckpoint& c, const LearnerState& learner) {
  if (!c.has_learner)
    throw std::runtime_error(fmt::format("checkpoint '{}' holds no optimiser or engine state (an older build wrote "
                                         "it); it can start a transfer with --from but cannot resume a run", c.path));
  try {
    torch::serialize::InputArchive ar, learner_ar, optimizers, tensors;
    std::istringstream is(c.archive);
    ar.load_from(is);
    ar.read("learner", learner_ar);
    learner_ar.read("optimizers", optimizers);
    for (const auto& [name, optimizer] : learner.optimizers) {
      torch::serialize::InputArchive one;
      optimizers.read(name, one);
      optimizer->load(one);
    }
    learner_ar.read("tensors", tensors);
    for (const auto& [name, tensor] : learner.tensors) {
      torch::Tensor saved;
      tensors.read(name, saved);
      if (saved.sizes() != tensor->sizes() || saved.scalar_type() != tensor->scalar_type())
        throw std::runtime_error(fmt::format("'{}' is {} {} where this run has {} {}", name,
                                             c10::toString(saved.scalar_type()), c10::str(saved.sizes()),
                                             c10::toString(tensor->scalar_type()), c10::str(tensor->sizes())));
      torch::NoGradGuard no_grad;
      tensor->copy_(saved);
    }
    if (learner.engine) {
      torch::serialize::InputArchive engine;
      learner_ar.read("engine", engine);
      learner.engine->load_state(read_engine(engine));
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' does not fit this run: {}", c.path, e.what()));
  }
}

std::string resolve_from(const std::string& from) {
  const fs::path p(from);
  if (fs::is_directory(p)) {
    const fs::path f = p / "checkpoints" / "train-final.ckpt";
    if (!fs::exists(f))
      throw std::runtime_error(fmt::format("--from {}: no checkpoints/train-final.ckpt in this run directory; "
                                           "pass a checkpoint file or a finished training run", from));
    return f.string();
  }
  return from;
}

std::vector<std::pair<std::string, std::string>> progress_fields(const envs::VecEnv& env, double last_eval, double fps) {
  double recent = 0.0;
  int count = 0;
  for (double ret : env.last_returns())
    if (!std::isnan(ret)) {
      recent += ret;
      ++count;
    }
  return {{"return", count ? fmt::format("{:.2f}", recent / count) : "-"},
          {"eval", std::isnan(last_eval) ? "-" : fmt::format("{:.2f}", last_eval)},
          {"fps", fmt::format("{:.0f}", fps)}};
}

double optimal_start_return(const envs::VecEnv& env) {
  double optimum = 0.0;
  const int n = env.num_envs();
  for (int i = 0; i < n; ++i) {
    const auto* taxi = dynamic_cast<const envs::TaxiEnv*>(&env.env(i));
    if (!taxi || taxi->config().directional) return std::numeric_limits<double>::quiet_NaN();
    optimum += envs::taxi_optimal_return(*taxi) / n;
  }
  return optimum;
}

void write_dense_obs(const envs::VecEnv& env, float* out) {
  const envs::EnvSpec& s = env.spec();
  const size_t n = size_t(env.num_envs());
  if (!env.one_hot()) {
    std::memcpy(out, env.obs(), n * size_t(s.obs_dim) * sizeof(float));
    return;
  }
  std::memset(out, 0, n * size_t(s.obs_dim) * sizeof(float));
  const int64_t* idx = env.obs_index();
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < s.obs_active; ++k) out[i * size_t(s.obs_dim) + size_t(idx[i * size_t(s.obs_active) + size_t(k)])] = 1.0f;
}

void write_dense_final_obs(const envs::VecEnv& env, int i, float* out) {
  const envs::EnvSpec& s = env.spec();
  if (!env.one_hot()) {
    std::memcpy(out, env.final_obs() + size_t(i) * size_t(s.obs_dim), size_t(s.obs_dim) * sizeof(float));
    return;
  }
  std::memset(out, 0, size_t(s.obs_dim) * sizeof(float));
  const int64_t* idx = env.final_obs_index() + size_t(i) * size_t(s.obs_active);
  for (int k = 0; k < s.obs_active; ++k) out[idx[k]] = 1.0f;
}

LoopState::LoopState(const RunConfig& rc)
    : log(rc.log_interval_frames), eval(rc.eval_interval_frames), checkpoint(rc.checkpoint_interval_frames) {}

nlohmann::json LoopState::to_json() const {
  return {{"next_log", log.next}, {"next_eval", eval.next}, {"next_checkpoint", checkpoint.next},
          {"window_updates", window_updates}, {"last_eval", nullable(last_eval)}, {"elapsed_before", elapsed_before}};
}

LoopState LoopState::from_json(const nlohmann::json& j, const RunConfig& rc) {
  LoopState s(rc);
  j.at("next_log").get_to(s.log.next);
  j.at("next_eval").get_to(s.eval.next);
  j.at("next_checkpoint").get_to(s.checkpoint.next);
  j.at("window_updates").get_to(s.window_updates);
  s.last_eval = from_nullable(j.at("last_eval"));
  j.at("elapsed_before").get_to(s.elapsed_before);
  return s;
}

BaselineRun::BaselineRun(const io::Config& config, const RunConfig& rc, const RunOptions& options, std::string kind)
    : config_(config), rc_(rc), options_(options), kind_(std::move(kind)), dir_(options.out_dir),
      from_(options.from_checkpoint), config_json_(config.to_json()), stop_after_(options.stop_after_updates) {
  if (options_.resume) {
    // The newest periodic checkpoint of the phase to continue, else train-final to start the transfer from, else
    // nothing (killed before its first checkpoint): the run starts afresh in its directory.
    const fs::path ck = dir_ / "checkpoints";
    if (!fs::exists(dir_ / "config.toml"))
      throw std::runtime_error(fmt::format("--resume {}: not a run directory (no config.toml)", dir_.string()));
    if (fs::exists(ck / "transfer-final.ckpt") || (!rc_.run_transfer && fs::exists(ck / "train-final.ckpt")))
      throw std::runtime_error(fmt::format("run '{}' has already finished; nothing to resume", dir_.string()));
    auto newest = [&](const std::string& phase) -> std::optional<ModuleCheckpoint> {
      const std::vector<std::string> files = io::list_checkpoints(ck.string(), phase);
      if (files.empty()) return std::nullopt;
      return read_module_checkpoint(files.back(), kind_);
    };
    resume_ = newest("transfer");
    if (!resume_ && rc_.run_train && fs::exists(ck / "train-final.ckpt"))
      trained_ = read_module_checkpoint((ck / "train-final.ckpt").string(), kind_);
    else if (!resume_ && rc_.run_train)
      resume_ = newest("train");
    for (const auto* own : {&resume_, &trained_}) {
      if (!*own) continue;
      if (!(*own)->has_learner || !(*own)->rng)
        throw std::runtime_error(fmt::format("--resume {}: checkpoint '{}' holds no optimiser, engine or RNG state "
                                             "(an older build wrote it); start a new run directory",
                                             dir_.string(), (*own)->path));
      phases_ = (*own)->meta.at("summary_so_far");
    }
    std::ifstream f(dir_ / "run.json");
    if (f) from_ = nlohmann::json::parse(f).value("from", std::string());
  }
  if (!rc_.run_train && from_.empty())
    throw io::ConfigError("phases = \"transfer\" needs a trained checkpoint: pass --from RUN_DIR_OR_CHECKPOINT");
  if (rc_.run_train && !from_.empty())
    throw io::ConfigError("--from starts the transfer from a trained checkpoint: set phases = \"transfer\" (--set phases=transfer)");
  if (!resume_ && !trained_ && !from_.empty()) {
    from_checkpoint_ = read_module_checkpoint(resolve_from(from_), kind_);
    if (from_checkpoint_->meta.value("phase", std::string()) != "train")
      throw std::runtime_error(fmt::format("--from {}: transfer starts from a training checkpoint", from_));
  }
  if (phases_.contains("train")) summary_.train = phase_summary_from_json(phases_.at("train"));
}

const ModuleCheckpoint* BaselineRun::start() const {
  if (resume_) return &*resume_;
  if (trained_) return &*trained_;
  return from_checkpoint_ ? &*from_checkpoint_ : nullptr;
}

std::string BaselineRun::start_label() const {
  return resume_ || trained_ ? "--resume " + dir_.string() : "--from " + from_;
}

void BaselineRun::restore_rng(at::Generator& gen) const {
  if (resume_ || trained_) gen.set_state(*start()->rng);
}

void BaselineRun::open(const std::vector<std::string>& extra_columns, int max_tasks, int64_t train_updates) {
  max_tasks_ = max_tasks;
  const std::vector<std::string> columns = metric_columns(max_tasks, extra_columns);
  const std::string metrics = (dir_ / "metrics.csv").string();
  if (!options_.resume) {
    create_run_dir(config_, dir_.string());
    if (!from_.empty()) io::write_json_atomic((dir_ / "run.json").string(), {{"from", fs::absolute(from_).string()}});
    csv_.emplace(metrics, columns);
    return;
  }
  // Metrics rows are keyed by the run's step: the rows logged after the resume point are dropped.
  int64_t step = trained_ ? train_updates : 0;
  if (resume_)
    step = (resume_of("transfer") && rc_.run_train ? train_updates : 0) + resume_->meta.at("update").get<int64_t>();
  fs::create_directories(dir_ / "checkpoints");
  csv_.emplace(io::CsvWriter::open_for_resume(metrics, columns, "step", double(step)));
}

bool BaselineRun::runs(const std::string& phase) const {
  if (phase == "transfer") return rc_.run_transfer;
  return rc_.run_train && !trained_ && !resume_of("transfer");
}

const ModuleCheckpoint* BaselineRun::resume_of(const std::string& phase) const {
  return resume_ && resume_->meta.at("phase") == phase ? &*resume_ : nullptr;
}

PhaseSummary BaselineRun::run_phase(const PhasePlan& plan, envs::VecEnv& engine, int64_t updates,
                                    int64_t frames_per_update, const std::string& unit, const PhaseHooks& hooks) {
  const ModuleCheckpoint* resumed = resume_of(plan.name);
  LoopState loop = resumed ? LoopState::from_json(resumed->meta.at("loop"), rc_) : LoopState(rc_);
  const int64_t first = resumed ? resumed->meta.at("update").get<int64_t>() : 0;
  std::unique_ptr<io::Progress> progress;
  if (!options_.quiet) progress = std::make_unique<io::Progress>(plan.name, double(updates * frames_per_update));
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return loop.elapsed_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  auto save = [&](const std::string& file, int64_t update, double seconds) {
    LoopState saved = loop;
    saved.elapsed_before = seconds;
    hooks.save((dir_ / "checkpoints" / file).string(), {{"phase", plan.name}, {"update", update}, {"config", config_json_},
                                                        {"loop", saved.to_json()}, {"summary_so_far", phases_}});
  };
  EvalResult final_eval;
  int64_t updates_here = 0;
  for (int64_t u = first; u < updates; ++u) {
    hooks.update(u);
    ++updates_here;
    ++loop.window_updates;
    const int64_t frames = (u + 1) * frames_per_update;
    const bool last = u + 1 == updates;
    const double fps = double(frames) * engine.num_tasks() / std::max(elapsed(), 1e-9);
    double eval_return = kNaN;
    if (loop.eval.due(frames) || last) {
      final_eval = hooks.evaluate();
      eval_return = loop.last_eval = final_eval.mean_return;
    }
    if (loop.log.due(frames) || last || !std::isnan(eval_return)) {
      MetricRow row{plan.step_offset + u + 1, plan.name, u + 1, frames, eval_return,
                    hooks.take_window(u + 1, loop.window_updates), fps, elapsed()};
      csv_->write_row(metric_row(row, engine.take_stats(), max_tasks_));
      loop.window_updates = 0;
    }
    const int signal = stop_.pending() ? stop_.pending() : (updates_here == stop_after_ ? SIGTERM : 0);
    if ((loop.checkpoint.due(frames) || signal) && !last) {
      save(io::checkpoint_file_name(plan.name, u + 1), u + 1, elapsed());
      io::prune_checkpoints((dir_ / "checkpoints").string(), plan.name, size_t(rc_.keep_checkpoints));
    }
    if (signal && !last) {
      if (progress) progress->finish();
      throw Interrupted(signal, fmt::format("{} phase stopped by signal {} after {} {}; checkpoint written; continue "
                                            "with: msol train --resume {}", plan.name, signal, unit, u + 1, dir_.string()));
    }
    if (progress) progress->update(double(frames), progress_fields(engine, loop.last_eval, fps));
  }
  if (progress) progress->finish();
  if (stop_after_ >= 0) stop_after_ = stop_after_ > updates_here ? stop_after_ - updates_here : -1;

  const PhaseSummary s = phase_summary(final_eval, updates, updates * frames_per_update, engine.num_tasks(), elapsed());
  (plan.transfer ? summary_.transfer : summary_.train) = s;
  phases_[plan.name] = phase_summary_json(s);
  save(plan.name + "-final.ckpt", updates, s.seconds);
  return s;
}

RunSummary BaselineRun::finish(const nlohmann::json& extra) {
  write_summary(dir_, config_, rc_, summary_, extra);
  return summary_;
}

}  // namespace msol::train::baseline
