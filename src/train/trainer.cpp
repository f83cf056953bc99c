// The phase loop: rollout (sample b, z, a; step the engine; regularised reward), n-step returns, the MSOL
// loss and an RMSprop step, with task resets, metrics, deterministic evaluation and checkpoints around it.
#include "train/trainer.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "algos/msol.h"
#include "envs/vec_env.h"
#include "io/checkpoint_file.h"
#include "io/metrics.h"
#include "io/progress.h"
#include "train/act.h"
#include "train/baselines.h"
#include "train/checkpoint.h"
#include "train/evaluate.h"
#include "train/obs.h"
#include "train/run_config.h"
#include "train/schedule.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// What differs between option learning and transfer.
struct PhaseSpec {
  std::string name;  // "train" | "transfer"
  envs::Phase env_phase;
  PhaseSettings settings;
  bool learn_priors;
  bool fixed_termination_prior;
  uint64_t engine_stream, eval_stream;
};

std::vector<std::string> metric_columns(int max_tasks) {
  std::vector<std::string> c = {"phase", "update", "frames_per_task", "train_return"};
  for (int k = 0; k < max_tasks; ++k) c.push_back(fmt::format("task_return_{}", k));
  for (const char* s : {"eval_return", "value_loss", "policy_loss", "prior_loss", "entropy", "kl_option",
                        "kl_termination", "termination_rate", "beta", "entropy_coef", "fps", "elapsed_s"})
    c.push_back(s);
  return c;
}

// Sums over the updates since the last metrics row, kept as one tensor to avoid per-update reads.
enum WindowSlot : int64_t { kValue, kPolicy, kPrior, kEntropy, kKlOption, kKlTermination, kTerminations, kDecisions, kSlots };

// Zeroes the RMSprop statistics of task `task` in per-task head parameters (a reset task starts afresh).
void reset_optimizer_rows(torch::optim::RMSprop& opt, const std::vector<torch::Tensor>& params, int task) {
  auto& states = opt.state();
  for (const auto& p : params) {
    auto it = states.find(c10::guts::to_string(p.unsafeGetTensorImpl()));
    if (it == states.end()) continue;
    auto& st = static_cast<torch::optim::RMSpropParamState&>(*it->second);
    torch::NoGradGuard g;
    st.square_avg()[task].zero_();
    if (st.momentum_buffer().defined()) st.momentum_buffer()[task].zero_();
    if (st.grad_avg().defined()) st.grad_avg()[task].zero_();
  }
}

class PhaseRunner {
 public:
  PhaseRunner(const RunConfig& rc, const nlohmann::json& config_json, const envs::TaskFamily& family,
              models::HierarchicalPolicy policy, PolicyStructure structure, PhaseSpec spec, const fs::path& run_dir,
              io::CsvWriter* csv, int max_tasks, bool quiet)
      : rc_(rc), config_json_(config_json), family_(family), policy_(std::move(policy)), structure_(std::move(structure)),
        spec_(std::move(spec)), run_dir_(run_dir), csv_(csv), max_tasks_(max_tasks), quiet_(quiet),
        env_(family, spec_.env_phase, rc.env.envs_per_task, rc.seed, spec_.engine_stream),
        gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 7919 + spec_.engine_stream))) {}

  PhaseSummary run();
  // Throughput of the bare loop (rollout and update, no logging, evaluation or checkpoints), env frames/s.
  double measure_fps(int64_t warmup_updates, int64_t updates);

 private:
  void setup();
  void update(int64_t u);
  void rollout(int64_t update);
  void log_row(int64_t update, double eval_return, double fps, double elapsed);
  void checkpoint(const std::string& file, int64_t update);
  void reset_tasks(int64_t update);

  const RunConfig& rc_;
  const nlohmann::json& config_json_;
  const envs::TaskFamily& family_;
  models::HierarchicalPolicy policy_;
  PolicyStructure structure_;
  PhaseSpec spec_;
  fs::path run_dir_;
  io::CsvWriter* csv_;
  int64_t total_updates_ = 0;
  LinearSchedule beta_schedule_, entropy_schedule_;
  algos::MsolCoefficients coef_;
  int max_tasks_;
  bool quiet_;
  envs::VecEnv env_;
  at::Generator gen_;
  std::unique_ptr<torch::optim::RMSprop> opt_;
  std::vector<torch::Tensor> params_;
  ActOptions act_;
  double beta_ = 0.0, entropy_coef_ = 0.0;
  int64_t reset_round_ = 0;

  // Rollout storage, [S, N, ...].
  torch::Tensor obs_, z_prev_, z_, a_, b_tilde_, b_, mask_, reward_, done_, kl_option_, kl_termination_;
  torch::Tensor z_cur_;  // option of the last step per env
  torch::Tensor window_;
  int64_t window_updates_ = 0;
};

void PhaseRunner::reset_tasks(int64_t update) {
  const int tasks = env_.num_tasks();
  const int count = std::min(rc_.train.tasks_per_reset, tasks);
  std::vector<torch::Tensor> head_params;
  for (auto* heads : {&policy_->master_, &policy_->value_, &policy_->option_policy_, &policy_->termination_})
    for (auto& p : (*heads)->parameters()) head_params.push_back(p);
  for (int i = 0; i < count; ++i) {
    const int task = int((reset_round_ + int64_t(i) * tasks / count) % tasks);
    policy_->reset_task(task);
    reset_optimizer_rows(*opt_, head_params, task);
  }
  ++reset_round_;
  (void)update;
}

void PhaseRunner::rollout(int64_t /*update*/) {
  torch::NoGradGuard no_grad;
  const int n = env_.num_envs();
  const int m = policy_->config().num_options;
  const int steps = rc_.optim.n_steps;
  for (int t = 0; t < steps; ++t) {
    obs_[t].copy_(obs_view(env_));
    const torch::Tensor start = flags_view(env_.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
    models::PolicyPass pass(*policy_, obs_[t]);
    const Decision d = decide(pass, z_prev, start, act_, gen_);
    const torch::Tensor a = d.a.contiguous();
    env_.step(a.data_ptr<int64_t>());

    const torch::Tensor r = torch::from_blob(const_cast<float*>(env_.rewards()), {n}, torch::kFloat);
    torch::Tensor reward = algos::regularised_reward(r, d.action_log_ratio, d.termination_log_ratio, d.mask, beta_);
    const torch::Tensor truncated = flags_view(env_.truncated(), n);
    const torch::Tensor done = torch::maximum(flags_view(env_.terminated(), n), truncated);
    bool any_truncated = false;
    for (int i = 0; i < n; ++i) any_truncated |= env_.truncated()[i] != 0;
    if (rc_.optim.truncation_bootstrap && any_truncated) {
      // A truncated state is not terminal: fold gamma V(s_T, z_{T-1}) into the last reward.
      models::PolicyPass final_pass(*policy_, final_obs_view(env_));
      reward = algos::bootstrap_truncated(reward, final_pass.value(d.z), truncated, rc_.optim.gamma);
    }
    z_prev_[t].copy_(z_prev);
    z_[t].copy_(d.z);
    a_[t].copy_(a);
    b_tilde_[t].copy_(d.b_tilde);
    b_[t].copy_(d.b);
    mask_[t].copy_(d.mask);
    reward_[t].copy_(reward);
    done_[t].copy_(done);
    kl_option_[t].copy_(-d.action_log_ratio);
    kl_termination_[t].copy_(-d.termination_log_ratio);
    z_cur_ = d.z;
  }
}

void PhaseRunner::checkpoint(const std::string& file, int64_t update) {
  TrainingState st;
  st.phase = spec_.name;
  st.update = update;
  save_checkpoint((run_dir_ / "checkpoints" / file).string(), structure_, *policy_, st, config_json_, opt_.get(), &gen_,
                  &env_, &z_cur_);
}

void PhaseRunner::log_row(int64_t update, double eval_return, double fps, double elapsed) {
  const std::vector<envs::TaskEpisodeStats> stats = env_.take_stats();
  std::vector<io::CsvCell> row;
  row.emplace_back(spec_.name);
  row.emplace_back(double(update));
  row.emplace_back(double((update) * rc_.env.envs_per_task * rc_.optim.n_steps));
  double sum = 0.0;
  int with_episodes = 0;
  for (const auto& s : stats)
    if (s.episodes > 0) {
      sum += s.mean_return();
      ++with_episodes;
    }
  row.emplace_back(with_episodes ? sum / with_episodes : kNaN);
  for (int k = 0; k < max_tasks_; ++k)
    row.emplace_back(k < int(stats.size()) && stats[size_t(k)].episodes > 0 ? stats[size_t(k)].mean_return() : kNaN);
  row.emplace_back(eval_return);
  const torch::Tensor w = window_ / double(std::max<int64_t>(window_updates_, 1));
  const auto* v = w.data_ptr<double>();
  for (int64_t s : {kValue, kPolicy, kPrior, kEntropy, kKlOption, kKlTermination}) row.emplace_back(v[s]);
  const double decisions = window_[kDecisions].item<double>();
  row.emplace_back(decisions > 0 ? window_[kTerminations].item<double>() / decisions : kNaN);
  row.emplace_back(beta_);
  row.emplace_back(entropy_coef_);
  row.emplace_back(fps);
  row.emplace_back(elapsed);
  static constexpr const char* kSlotNames[kSlots] = {"value_loss", "policy_loss", "prior_loss", "entropy",
                                                     "kl_option", "kl_termination", "terminations", "decisions"};
  for (int64_t s = 0; s < kSlots; ++s)
    if (!std::isfinite(v[s]))
      throw std::runtime_error(fmt::format("{} phase: non-finite {} at update {}; the last good checkpoint is kept in "
                                           "{}; lower the learning rate or check the config",
                                           spec_.name, kSlotNames[s], update, (run_dir_ / "checkpoints").string()));
  csv_->write_row(row);
  window_.zero_();
  window_updates_ = 0;
}

void PhaseRunner::setup() {
  const int n = env_.num_envs();
  const int steps = rc_.optim.n_steps;
  const int64_t frames_per_update = int64_t(rc_.env.envs_per_task) * steps;
  total_updates_ = spec_.settings.frames_per_task / frames_per_update;
  const bool hierarchical = rc_.algo == Algo::Msol;

  params_ = policy_->trainable_parameters();
  opt_ = std::make_unique<torch::optim::RMSprop>(
      params_, torch::optim::RMSpropOptions(spec_.settings.lr).alpha(rc_.optim.rms_alpha).eps(rc_.optim.rms_eps));
  act_.hierarchical = hierarchical;
  act_.fixed_termination_prior = spec_.fixed_termination_prior;
  act_.termination_alpha = rc_.optim.termination_alpha;
  beta_schedule_ = LinearSchedule{spec_.settings.beta_start, spec_.settings.beta_end, total_updates_};
  entropy_schedule_ = LinearSchedule{spec_.settings.entropy_start, spec_.settings.entropy_end, total_updates_};
  coef_.value = rc_.optim.value_coef;
  coef_.prior = rc_.optim.prior_coef;
  coef_.hierarchical = hierarchical;
  coef_.learn_priors = spec_.learn_priors;

  const envs::EnvSpec& es = env_.spec();
  obs_ = env_.one_hot() ? torch::zeros({steps, n, es.obs_active}, torch::kInt64) : torch::zeros({steps, n, es.obs_dim});
  for (torch::Tensor* t : {&z_prev_, &z_, &a_, &b_tilde_}) *t = torch::zeros({steps, n}, torch::kInt64);
  for (torch::Tensor* t : {&b_, &mask_, &reward_, &done_, &kl_option_, &kl_termination_}) *t = torch::zeros({steps, n});
  z_cur_ = torch::full({n}, policy_->config().num_options, torch::kInt64);
  window_ = torch::zeros({kSlots}, torch::kFloat64);
  env_.reset();
}

// One A2C update: rollout of n_steps, k-step returns bootstrapped with V(s_{t+k}, z_{t+k-1}), the MSOL loss,
// a clipped RMSprop step.
void PhaseRunner::update(int64_t u) {
  const int n = env_.num_envs();
  const int tasks = env_.num_tasks();
  const int steps = rc_.optim.n_steps;
  const int per_task = rc_.env.envs_per_task;
  beta_ = beta_schedule_.at(u);
  entropy_coef_ = entropy_schedule_.at(u);
  coef_.entropy = entropy_coef_;
  if (spec_.name == "train" && spec_.settings.task_reset_interval > 0 && u > 0 &&
      u % spec_.settings.task_reset_interval == 0)
    reset_tasks(u);

  rollout(u);
  torch::Tensor bootstrap;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor start = flags_view(env_.episode_start(), n);
    const torch::Tensor z_prev =
        torch::where(start > 0.5, torch::full_like(z_cur_, policy_->config().num_options), z_cur_);
    models::PolicyPass pass(*policy_, obs_view(env_));
    bootstrap = pass.value(z_prev);
  }
  const torch::Tensor returns = algos::n_step_returns(reward_, done_, bootstrap, rc_.optim.gamma);
  // Task-major batch: [S, T*E, ...] -> [T*S*E, ...], so that per-task heads see contiguous rows.
  auto task_major = [&](const torch::Tensor& x) {
    std::vector<int64_t> shape = {steps, tasks, per_task};
    std::vector<int64_t> flat = {int64_t(tasks) * steps * per_task};
    for (int64_t d = 2; d < x.dim(); ++d) {
      shape.push_back(x.size(d));
      flat.push_back(x.size(d));
    }
    return x.view(shape).transpose(0, 1).reshape(flat);
  };
  algos::MsolBatch batch{task_major(obs_), task_major(z_prev_),   task_major(b_),    task_major(z_),
                         task_major(a_),   task_major(b_tilde_), task_major(mask_), task_major(returns)};
  models::PolicyPass pass(*policy_, batch.obs);
  const algos::MsolLoss loss = algos::msol_loss(pass, batch, coef_);
  opt_->zero_grad();
  loss.total.backward();
  torch::nn::utils::clip_grad_norm_(params_, rc_.optim.max_grad_norm);
  opt_->step();
  torch::NoGradGuard no_grad;
  window_ += torch::stack({loss.value.detach(), loss.policy.detach(), loss.prior.detach(), loss.entropy.detach(),
                           kl_option_.mean(), (kl_termination_ * mask_).sum() / mask_.sum().clamp_min(1.0),
                           (b_ * mask_).sum(), mask_.sum()})
                 .to(torch::kFloat64);
  ++window_updates_;
}

double PhaseRunner::measure_fps(int64_t warmup_updates, int64_t updates) {
  setup();
  for (int64_t u = 0; u < warmup_updates; ++u) update(u);
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t u = 0; u < updates; ++u) update(warmup_updates + u);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return double(updates) * rc_.optim.n_steps * env_.num_envs() / std::max(seconds, 1e-9);
}

PhaseSummary PhaseRunner::run() {
  setup();
  const int tasks = env_.num_tasks();
  const int64_t frames_per_update = int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps;
  fs::create_directories(run_dir_ / "checkpoints");
  std::unique_ptr<io::Progress> progress;
  if (!quiet_) progress = std::make_unique<io::Progress>(spec_.name, double(spec_.settings.frames_per_task));
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  int64_t next_log = rc_.log_interval_frames, next_eval = rc_.eval_interval_frames;
  int64_t next_ckpt = rc_.checkpoint_interval_frames;
  double last_eval = kNaN;
  EvalResult final_eval;

  for (int64_t u = 0; u < total_updates_; ++u) {
    update(u);
    const int64_t frames = (u + 1) * frames_per_update;
    const bool last = u + 1 == total_updates_;
    const double fps = double(frames) * tasks / std::max(elapsed(), 1e-9);
    double eval_return = kNaN;
    if (frames >= next_eval || last) {
      final_eval = evaluate(*policy_, family_, spec_.env_phase, rc_.eval_episodes_per_task, rc_.seed, spec_.eval_stream, act_);
      eval_return = last_eval = final_eval.mean_return;
      while (next_eval <= frames) next_eval += rc_.eval_interval_frames;
    }
    if (frames >= next_log || last || !std::isnan(eval_return)) {
      log_row(u + 1, eval_return, fps, elapsed());
      while (next_log <= frames) next_log += rc_.log_interval_frames;
    }
    if (frames >= next_ckpt && !last) {
      checkpoint(io::checkpoint_file_name(spec_.name, u + 1), u + 1);
      io::prune_checkpoints((run_dir_ / "checkpoints").string(), spec_.name, size_t(rc_.keep_checkpoints));
      while (next_ckpt <= frames) next_ckpt += rc_.checkpoint_interval_frames;
    }
    if (progress) {
      double recent = 0.0;
      int count = 0;
      for (double ret : env_.last_returns())
        if (!std::isnan(ret)) {
          recent += ret;
          ++count;
        }
      progress->update(double(frames), {{"return", count ? fmt::format("{:.2f}", recent / count) : "-"},
                                        {"eval", std::isnan(last_eval) ? "-" : fmt::format("{:.2f}", last_eval)},
                                        {"fps", fmt::format("{:.0f}", fps)}});
    }
  }
  if (progress) progress->finish();
  checkpoint(spec_.name + "-final.ckpt", total_updates_);

  PhaseSummary s;
  s.final_eval_return = final_eval.mean_return;
  s.final_eval_task_returns = final_eval.task_returns;
  s.updates = total_updates_;
  s.frames_per_task = total_updates_ * frames_per_update;
  s.seconds = elapsed();
  s.fps = double(s.frames_per_task) * tasks / std::max(s.seconds, 1e-9);
  return s;
}

nlohmann::json phase_json(const std::optional<PhaseSummary>& p) {
  if (!p) return nullptr;
  return {{"eval_return", p->final_eval_return}, {"eval_task_returns", p->final_eval_task_returns},
          {"frames_per_task", p->frames_per_task}, {"updates", p->updates}, {"fps", p->fps}, {"seconds", p->seconds}};
}

std::string resolve_checkpoint_path(const std::string& from) {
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

}  // namespace

RunSummary run(const io::Config& config, const RunOptions& options) {
  const RunConfig rc = resolve_run_config(config);
  if (rc.algo == Algo::Mlsh) return run_mlsh(config, options);
  if (rc.algo == Algo::OptionCritic) return run_option_critic(config, options);
  if (!rc.run_train && options.from_checkpoint.empty())
    throw io::ConfigError("phases = \"transfer\" needs a trained checkpoint: pass --from RUN_DIR_OR_CHECKPOINT");
  if (rc.run_train && !options.from_checkpoint.empty())
    throw io::ConfigError("--from starts the transfer from a trained checkpoint: set phases = \"transfer\" (--set phases=transfer)");
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);

  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const envs::EnvSpec& es = family->spec();
  const int train_tasks = int(family->tasks(envs::Phase::Train).size());
  const int test_tasks = int(family->tasks(envs::Phase::Test).size());

  // Load the trained checkpoint before touching the run directory: a bad --from must not leave a half run.
  PolicyStructure structure;
  models::HierarchicalPolicy policy{nullptr};
  if (!options.from_checkpoint.empty()) {
    CheckpointContents c = load_checkpoint(resolve_checkpoint_path(options.from_checkpoint));
    if (c.structure.transfer_prepared || c.state.phase != "train")
      throw std::runtime_error(fmt::format("--from {}: this checkpoint is from a {} phase; transfer starts from a "
                                           "training checkpoint", options.from_checkpoint, c.state.phase));
    const auto& pc = c.structure.config;
    if (pc.obs_dim != es.obs_dim || pc.obs_active != es.obs_active || pc.num_actions != es.num_actions ||
        pc.num_options != rc.model.options)
      throw std::runtime_error(fmt::format(
          "--from {}: the checkpoint's policy (obs_dim {}, actions {}, options {}) does not fit this config's "
          "environment '{}' (obs_dim {}, actions {}) with model.options = {}",
          options.from_checkpoint, pc.obs_dim, pc.num_actions, pc.num_options, rc.env.family, es.obs_dim,
          es.num_actions, rc.model.options));
    structure = c.structure;
    policy = c.policy;
  } else {
    structure.config = models::PolicyConfig{es.obs_dim,       es.obs_active,    es.num_actions,
                                            rc.model.options, train_tasks,      rc.model.hidden,
                                            rc.model.hidden2, rc.model.option_embed, rc.model.features};
    policy = build_policy(structure);
  }

  const fs::path dir(options.out_dir);
  if (fs::exists(dir) && !fs::is_empty(dir))
    throw std::runtime_error(fmt::format("run directory '{}' already exists and is not empty; choose another --out",
                                         options.out_dir));
  fs::create_directories(dir);
  {
    std::ofstream f(dir / "config.toml");
    f << config.to_toml();
  }
  const nlohmann::json config_json = config.to_json();
  const int max_tasks = std::max(train_tasks, test_tasks);
  io::CsvWriter csv((dir / "metrics.csv").string(), metric_columns(max_tasks));

  RunSummary summary;
  if (rc.run_train) {
    PhaseSpec spec{"train", envs::Phase::Train, rc.train, true, true, 0, 100};
    PhaseRunner runner(rc, config_json, *family, policy, structure, spec, dir, &csv, max_tasks, options.quiet);
    summary.train = runner.run();
  }
  if (rc.run_transfer) {
    structure.transfer_prepared = true;
    structure.transfer = {test_tasks, rc.transfer_setup.split_encoders, rc.transfer_setup.reinit_master_encoder,
                          rc.transfer_setup.mode == TransferMode::Frozen};
    policy->prepare_transfer(structure.transfer);
    PhaseSpec spec{"transfer", envs::Phase::Test, rc.transfer, false, false, 1, 101};
    PhaseRunner runner(rc, config_json, *family, policy, structure, spec, dir, &csv, max_tasks, options.quiet);
    summary.transfer = runner.run();
  }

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
  io::write_json_atomic((dir / "summary.json").string(), j);
  return summary;
}

double measure_training_fps(const io::Config& config, int64_t warmup_updates, int64_t updates) {
  const RunConfig rc = resolve_run_config(config);
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);
  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  PolicyStructure structure;
  const envs::EnvSpec& es = family->spec();
  structure.config = models::PolicyConfig{es.obs_dim,       es.obs_active,  es.num_actions,
                                          rc.model.options, int(family->tasks(envs::Phase::Train).size()),
                                          rc.model.hidden,  rc.model.hidden2, rc.model.option_embed, rc.model.features};
  const nlohmann::json config_json = config.to_json();
  PhaseSpec spec{"train", envs::Phase::Train, rc.train, true, true, 0, 100};
  PhaseRunner runner(rc, config_json, *family, build_policy(structure), structure, spec, fs::path(), nullptr, 0, true);
  return runner.measure_fps(warmup_updates, updates);
}

}  // namespace msol::train
