// Run directory, metrics, summary, checkpoints and observations shared by the baselines' loops.
#include "train/baseline_run.h"

#include <fmt/format.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "envs/taxi.h"
#include "envs/taxi_oracle.h"
#include "io/checkpoint_file.h"

namespace msol::train::baseline {
namespace fs = std::filesystem;
namespace {
std::atomic<int> g_stop_signal{0};
extern "C" void on_baseline_stop(int sig) { g_stop_signal.store(sig); }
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
    throw std::runtime_error(fmt::format("run directory '{}' already exists and is not empty; choose another --out",
                                         out_dir));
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
          {"eval_optimal_return",
           std::isnan(p.eval_optimal_return) ? nlohmann::json(nullptr) : nlohmann::json(p.eval_optimal_return)},
          {"frames_per_task", p.frames_per_task}, {"updates", p.updates}, {"fps", p.fps}, {"seconds", p.seconds}};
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

void save_module_checkpoint(const std::string& path, const std::string& kind, torch::nn::Module& module,
                            const nlohmann::json& meta, at::Generator* gen) {
  torch::serialize::OutputArchive ar, module_ar;
  module.save(module_ar);
  ar.write("module", module_ar);
  if (gen) ar.write("rng", gen->get_state());
  std::ostringstream os;
  ar.save_to(os);
  io::CheckpointBlob blob;
  blob.kind = kind;
  blob.meta = meta;
  blob.meta["has_rng"] = gen != nullptr;
  blob.payload = os.str();
  io::write_checkpoint_atomic(path, blob);
}

ModuleCheckpoint read_module_checkpoint(const std::string& path, const std::string& kind) {
  io::CheckpointBlob blob = io::read_checkpoint(path);
  if (blob.kind != kind)
    throw std::runtime_error(fmt::format("checkpoint '{}' holds '{}', not a '{}' checkpoint", path, blob.kind, kind));
  ModuleCheckpoint c;
  c.meta = std::move(blob.meta);
  c.archive = std::move(blob.payload);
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

}  // namespace msol::train::baseline
