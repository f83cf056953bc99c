// The phase loop: rollout (sample b, z, a; step the engine; regularised reward), n-step returns, the MSOL
// loss and an RMSprop step, with task resets, metrics, deterministic evaluation and checkpoints around it.
#include "train/trainer.h"

#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "algos/msol.h"
#include "envs/vec_env.h"
#include "io/checkpoint_file.h"
#include "io/metrics.h"
#include "io/progress.h"
#include "train/act.h"
#include "train/baseline_run.h"
#include "train/baselines.h"
#include "train/checkpoint.h"
#include "train/evaluate.h"
#include "train/obs.h"
#include "train/msol_ppo.h"
#include "train/option_goals.h"
#include "train/run_config.h"
#include "train/schedule.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
std::atomic<int> g_stop_signal{0};

extern "C" void on_stop_signal(int sig) { g_stop_signal.store(sig); }

// What differs between option learning and transfer.
struct PhaseSpec {
  std::string name;  // "train" | "transfer"
  envs::Phase env_phase;
  PhaseSettings settings;
  bool learn_priors;
  bool fixed_termination_prior;
  uint64_t engine_stream, eval_stream;
};

// MSOL's own metrics columns, between eval_return and fps (baseline_run.h lays out the rest).
const std::vector<std::string>& msol_metric_columns() {
  static const std::vector<std::string> columns = {"value_loss", "policy_loss", "prior_loss", "entropy", "kl_option",
                                                   "kl_termination", "termination_rate", "beta", "entropy_coef"};
  return columns;
}

// Sums over the updates since the last metrics row, kept as one tensor to avoid per-update reads.
enum WindowSlot : int64_t {
  kValue, kPolicy, kPrior, kEntropy, kKlOption, kKlTermination, kTerminations, kDecisions, kGradNorm, kSlots
};
constexpr const char* kSlotNames[kSlots] = {"value_loss", "policy_loss", "prior_loss", "entropy", "kl_option",
                                           "kl_termination", "terminations", "decisions", "gradient norm"};

// Zeroes the optimiser statistics (RMSprop's or Adam's) of task `task` in per-task head parameters (a reset
// task starts afresh).
void reset_optimizer_rows(torch::optim::Optimizer& opt, const std::vector<torch::Tensor>& params, int task) {
  auto& states = opt.state();
  torch::NoGradGuard g;
  auto zero_row = [task](const torch::Tensor& t) {
    if (t.defined()) t[task].zero_();
  };
  for (const auto& p : params) {
    auto it = states.find(c10::guts::to_string(p.unsafeGetTensorImpl()));
    if (it == states.end()) continue;
    if (auto* rms = dynamic_cast<torch::optim::RMSpropParamState*>(it->second.get())) {
      for (const auto& t : {rms->square_avg(), rms->momentum_buffer(), rms->grad_avg()}) zero_row(t);
    } else if (auto* adam = dynamic_cast<torch::optim::AdamParamState*>(it->second.get())) {
      for (const auto& t : {adam->exp_avg(), adam->exp_avg_sq(), adam->max_exp_avg_sq()}) zero_row(t);
    }
  }
}


// Where a phase stands between updates: everything besides the model, optimiser, RNG and engine that the
// loop needs to continue exactly (saved in checkpoints' "extra").
struct LoopState {
  int64_t next_log = 0, next_eval = 0, next_ckpt = 0;
  int64_t reset_round = 0;
  int64_t window_updates = 0;
  std::vector<double> window = std::vector<double>(size_t(kSlots), 0.0);
  double last_eval = kNaN;
  double elapsed_before = 0.0;  // seconds spent in this phase by earlier invocations
  nlohmann::json to_json() const {
    return {{"next_log", next_log}, {"next_eval", next_eval}, {"next_ckpt", next_ckpt}, {"reset_round", reset_round},
            {"window_updates", window_updates}, {"window", window},
            {"last_eval", std::isnan(last_eval) ? nlohmann::json(nullptr) : nlohmann::json(last_eval)},
            {"elapsed_before", elapsed_before}};
  }
  static LoopState from_json(const nlohmann::json& j) {
    LoopState s;
    s.next_log = j.at("next_log");
    s.next_eval = j.at("next_eval");
    s.next_ckpt = j.at("next_ckpt");
    s.reset_round = j.at("reset_round");
    s.window_updates = j.at("window_updates");
    s.window = j.at("window").get<std::vector<double>>();
    if (s.window.size() != size_t(kSlots)) throw std::runtime_error("checkpoint: loop state has a wrong window size");
    s.last_eval = j.at("last_eval").is_null() ? kNaN : j.at("last_eval").get<double>();
    s.elapsed_before = j.at("elapsed_before");
    return s;
  }
};

class PhaseRunner {
 public:
  PhaseRunner(const RunConfig& rc, const nlohmann::json& config_json, const envs::TaskFamily& family,
              models::HierarchicalPolicy policy, PolicyStructure structure, PhaseSpec spec, const fs::path& run_dir,
              io::CsvWriter* csv, int max_tasks, int64_t step_offset, bool quiet)
      : rc_(rc), config_json_(config_json), family_(family), policy_(std::move(policy)), structure_(std::move(structure)),
        spec_(std::move(spec)), run_dir_(run_dir), csv_(csv), max_tasks_(max_tasks), step_offset_(step_offset),
        quiet_(quiet), env_(family, spec_.env_phase, rc.env.envs_per_task, rc.seed, spec_.engine_stream),
        gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 7919 + spec_.engine_stream))) {}

  // Runs the phase to its end, from the start or from `resume` (a checkpoint of this phase). Stops early with
  // Interrupted when a stop signal arrives (or after stop_after updates, for tests), after a checkpoint.
  PhaseSummary run(const CheckpointContents* resume, int64_t stop_after, nlohmann::json summary_so_far);
  // Throughput of the bare loop (rollout and update, no logging, evaluation or checkpoints), env frames/s.
  double measure_fps(int64_t warmup_updates, int64_t updates);
  int64_t total_updates() const { return total_updates_; }

 private:
  void setup();
  void update(int64_t u);
  torch::Tensor rollout();  // returns the bootstrap value V(s_{t+k}, z_{t+k-1})
  void log_row(int64_t update, double eval_return, double fps, double elapsed);
  void ensure_finite(int64_t update) const;
  void checkpoint(const std::string& file, int64_t update, double elapsed);
  void reset_tasks();

  const RunConfig& rc_;
  const nlohmann::json& config_json_;
  const envs::TaskFamily& family_;
  models::HierarchicalPolicy policy_;
  PolicyStructure structure_;
  PhaseSpec spec_;
  fs::path run_dir_;
  io::CsvWriter* csv_;
  int max_tasks_;
  int64_t step_offset_;  // updates of the run's earlier phases: metrics rows are keyed by the run's step
  bool quiet_;
  envs::VecEnv env_;
  at::Generator gen_;
  std::unique_ptr<torch::optim::Optimizer> opt_;  // RMSprop (A2C) or Adam (PPO)
  MsolPpoOptions ppo_;
  std::vector<torch::Tensor> params_;
  int64_t total_updates_ = 0;
  LinearSchedule beta_schedule_, entropy_schedule_;
  algos::MsolCoefficients coef_;
  ActOptions act_;
  double beta_ = 0.0, entropy_coef_ = 0.0;
  LoopState loop_;
  nlohmann::json summary_so_far_;  // earlier phases' summaries, carried in checkpoints for resumed runs

  // Rollout storage, [S, N, ...].
  torch::Tensor obs_, z_prev_, z_, a_, b_tilde_, b_, mask_, reward_, done_, kl_option_, kl_termination_;
  torch::Tensor env_reward_;             // the environment's reward (+ truncation bootstrap), for PPO's re-computation
  torch::Tensor last_obs_, last_z_prev_;  // the state after the rollout
  torch::Tensor z_cur_;  // option of the last step per env
  torch::Tensor window_;  // sums since the last metrics row, [kSlots] float64
};

void PhaseRunner::reset_tasks() {
  const int tasks = env_.num_tasks();
  const int count = std::min(rc_.train.tasks_per_reset, tasks);
  std::vector<torch::Tensor> head_params;
  for (auto* heads : {&policy_->master_, &policy_->value_, &policy_->option_policy_, &policy_->termination_})
    for (auto& p : (*heads)->parameters()) head_params.push_back(p);
  // Fresh heads come from a seed of their own per reset round, so that a resumed run draws the same ones.
  torch::manual_seed(envs::derive_seed(rc_.seed, 100000 + uint64_t(loop_.reset_round)));
  for (int i = 0; i < count; ++i) {
    const int task = int((loop_.reset_round + int64_t(i) * tasks / count) % tasks);
    policy_->reset_task(task);
    reset_optimizer_rows(*opt_, head_params, task);
  }
  ++loop_.reset_round;
}

torch::Tensor PhaseRunner::rollout() {
  torch::NoGradGuard no_grad;
  const int n = env_.num_envs();
  const int m = policy_->config().num_options;
  const int steps = rc_.optim.n_steps;
  // The parameters are fixed for the whole rollout: with few distinct states, encode each once.
  std::optional<models::StateTables> tables;
  if (models::tabulation_pays(policy_->config(), int64_t(n) * steps)) tables = models::tabulate_states(*policy_);
  const models::StateTables* table = tables ? &*tables : nullptr;
  for (int t = 0; t < steps; ++t) {
    obs_[t].copy_(obs_view(env_));
    const torch::Tensor start = flags_view(env_.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
    models::PolicyPass pass(*policy_, obs_[t], table);
    const Decision d = decide(pass, z_prev, start, act_, gen_);
    const torch::Tensor a = d.a.contiguous();
    env_.step(a.data_ptr<int64_t>());

    torch::Tensor r = torch::from_blob(const_cast<float*>(env_.rewards()), {n}, torch::kFloat);
    const torch::Tensor truncated = flags_view(env_.truncated(), n);
    const torch::Tensor done = torch::maximum(flags_view(env_.terminated(), n), truncated);
    bool any_truncated = false;
    for (int i = 0; i < n; ++i) any_truncated |= env_.truncated()[i] != 0;
    if (rc_.optim.truncation_bootstrap && any_truncated) {
      // A truncated state is not terminal: fold gamma V(s_T, z_{T-1}) into the last reward.
      models::PolicyPass final_pass(*policy_, final_obs_view(env_), table);
      r = algos::bootstrap_truncated(r, final_pass.value(d.z), truncated, rc_.optim.gamma);
    }
    if (rc_.ppo.enabled) env_reward_[t].copy_(r);
    const torch::Tensor reward = algos::regularised_reward(r, d.action_log_ratio, d.termination_log_ratio, d.mask, beta_);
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
  const torch::Tensor start = flags_view(env_.episode_start(), n);
  last_z_prev_ = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
  last_obs_ = obs_view(env_).clone();
  models::PolicyPass pass(*policy_, last_obs_, table);
  return pass.value(last_z_prev_);
}

void PhaseRunner::checkpoint(const std::string& file, int64_t update, double elapsed) {
  // Never replace a good checkpoint with a diverged one: the losses only show a step's damage one update later.
  for (const auto& p : policy_->parameters())
    if (!torch::isfinite(p).all().item<bool>())
      throw std::runtime_error(fmt::format("{} phase: non-finite parameters at update {}; the last good checkpoint "
                                           "is kept in {}; lower the learning rate or check the config",
                                           spec_.name, update, (run_dir_ / "checkpoints").string()));
  TrainingState st;
  st.phase = spec_.name;
  st.update = update;
  LoopState loop = loop_;
  loop.window_updates = loop_.window_updates;
  const auto* w = window_.data_ptr<double>();
  loop.window.assign(w, w + kSlots);
  loop.elapsed_before = elapsed;
  st.extra = {{"loop", loop.to_json()}, {"summary_so_far", summary_so_far_}};
  save_checkpoint((run_dir_ / "checkpoints" / file).string(), structure_, *policy_, st, config_json_, opt_.get(), &gen_,
                  &env_, &z_cur_);
}

void PhaseRunner::ensure_finite(int64_t update) const {
  const auto* v = window_.data_ptr<double>();
  for (int64_t s = 0; s < kSlots; ++s)
    if (!std::isfinite(v[s]))
      throw std::runtime_error(fmt::format("{} phase: non-finite {} at update {}; the last good checkpoint is kept in "
                                           "{}; lower the learning rate or check the config",
                                           spec_.name, kSlotNames[s], update, (run_dir_ / "checkpoints").string()));
}

void PhaseRunner::log_row(int64_t update, double eval_return, double fps, double elapsed) {
  ensure_finite(update);
  baseline::MetricRow m;
  m.step = step_offset_ + update;
  m.phase = spec_.name;
  m.update = update;
  m.frames_per_task = update * rc_.env.envs_per_task * rc_.optim.n_steps;
  m.eval_return = eval_return;
  const auto* v = window_.data_ptr<double>();
  const double updates = double(std::max<int64_t>(loop_.window_updates, 1));
  for (int64_t s : {kValue, kPolicy, kPrior, kEntropy, kKlOption, kKlTermination}) m.extra.push_back(v[s] / updates);
  m.extra.push_back(v[kDecisions] > 0 ? v[kTerminations] / v[kDecisions] : kNaN);
  m.extra.push_back(beta_);
  m.extra.push_back(entropy_coef_);
  m.fps = fps;
  m.elapsed = elapsed;
  csv_->write_row(baseline::metric_row(m, env_.take_stats(), max_tasks_));
  window_.zero_();
  loop_.window_updates = 0;
}

void PhaseRunner::setup() {
  const int n = env_.num_envs();
  const int steps = rc_.optim.n_steps;
  const int64_t frames_per_update = int64_t(rc_.env.envs_per_task) * steps;
  total_updates_ = spec_.settings.frames_per_task / frames_per_update;
  const bool hierarchical = rc_.algo == Algo::Msol;

  params_ = policy_->trainable_parameters();
  if (rc_.ppo.enabled)
    opt_ = std::make_unique<torch::optim::Adam>(params_, torch::optim::AdamOptions(spec_.settings.lr).eps(rc_.ppo.adam_eps));
  else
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
  ppo_.ppo.clip = rc_.ppo.clip;
  ppo_.ppo.epochs = rc_.ppo.epochs;
  ppo_.ppo.minibatches = rc_.ppo.minibatches;
  ppo_.ppo.value_coef = rc_.optim.value_coef;
  ppo_.ppo.normalize_advantages = rc_.ppo.normalize_advantages;
  ppo_.ppo.max_grad_norm = rc_.optim.max_grad_norm;
  ppo_.gamma = rc_.optim.gamma;
  ppo_.gae_lambda = rc_.ppo.gae_lambda;

  const envs::EnvSpec& es = env_.spec();
  obs_ = env_.one_hot() ? torch::zeros({steps, n, es.obs_active}, torch::kInt64) : torch::zeros({steps, n, es.obs_dim});
  for (torch::Tensor* t : {&z_prev_, &z_, &a_, &b_tilde_}) *t = torch::zeros({steps, n}, torch::kInt64);
  for (torch::Tensor* t : {&b_, &mask_, &reward_, &done_, &kl_option_, &kl_termination_, &env_reward_})
    *t = torch::zeros({steps, n});
  z_cur_ = torch::full({n}, policy_->config().num_options, torch::kInt64);
  window_ = torch::zeros({kSlots}, torch::kFloat64);
  loop_ = LoopState{};
  loop_.next_log = rc_.log_interval_frames;
  loop_.next_eval = rc_.eval_interval_frames;
  loop_.next_ckpt = rc_.checkpoint_interval_frames;
  env_.reset();
}

// One update: a rollout of n_steps, then either A2C (k-step returns bootstrapped with V(s_{t+k}, z_{t+k-1}),
// the MSOL loss, a clipped RMSprop step) or PPO epochs (train/msol_ppo.h).
void PhaseRunner::update(int64_t u) {
  beta_ = beta_schedule_.at(u);
  entropy_coef_ = entropy_schedule_.at(u);
  coef_.entropy = entropy_coef_;
  if (spec_.name == "train" && spec_.settings.task_reset_interval > 0 && u > 0 &&
      u % spec_.settings.task_reset_interval == 0)
    reset_tasks();

  const torch::Tensor bootstrap = rollout();
  const MsolRollout rollout{env_.num_tasks(), obs_, z_prev_, z_, a_, b_tilde_, b_, mask_,
                            rc_.ppo.enabled ? env_reward_ : reward_, done_, last_obs_, last_z_prev_};
  torch::Tensor value, policy, prior, entropy, grad_norm;
  if (rc_.ppo.enabled) {
    ppo_.beta = beta_;
    ppo_.entropy_coef = entropy_coef_;
    ppo_.coef = coef_;
    ppo_.act = act_;
    const MsolPpoStats st = msol_ppo_update(*policy_, rollout, ppo_, *opt_, params_, gen_);
    value = st.value, policy = st.policy, prior = st.prior, entropy = st.entropy, grad_norm = st.grad_norm;
  } else {
    algos::MsolBatch batch = task_major_rows(rollout);  // per-task heads need each task's rows contiguous
    batch.returns = to_task_major(algos::n_step_returns(reward_, done_, bootstrap, rc_.optim.gamma), rollout.tasks);
    models::PolicyPass pass(*policy_, batch.obs);
    const algos::MsolLoss loss = algos::msol_loss(pass, batch, coef_);
    opt_->zero_grad();
    loss.total.backward();
    grad_norm = torch::nn::utils::clip_grad_norm_(params_, rc_.optim.max_grad_norm) * torch::ones({});
    opt_->step();
    value = loss.value.detach(), policy = loss.policy.detach(), prior = loss.prior.detach();
    entropy = loss.entropy.detach();
  }
  torch::NoGradGuard no_grad;
  window_ += torch::stack({value, policy, prior, entropy, kl_option_.mean(),
                           (kl_termination_ * mask_).sum() / mask_.sum().clamp_min(1.0), (b_ * mask_).sum(),
                           mask_.sum(), grad_norm})
                 .to(torch::kFloat64);
  ++loop_.window_updates;
}

double PhaseRunner::measure_fps(int64_t warmup_updates, int64_t updates) {
  setup();
  for (int64_t u = 0; u < warmup_updates; ++u) update(u);
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t u = 0; u < updates; ++u) update(warmup_updates + u);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return double(updates) * rc_.optim.n_steps * env_.num_envs() / std::max(seconds, 1e-9);
}

PhaseSummary PhaseRunner::run(const CheckpointContents* resume, int64_t stop_after, nlohmann::json summary_so_far) {
  setup();
  summary_so_far_ = std::move(summary_so_far);
  int64_t first_update = 0;
  if (resume) {
    load_optimizer(*opt_, resume->optimizer);
    if (!resume->rng_state || !resume->engine || !resume->z_prev)
      throw std::runtime_error("checkpoint lacks the RNG, engine or option state needed to resume");
    gen_.set_state(*resume->rng_state);
    env_.load_state(*resume->engine);
    z_cur_ = resume->z_prev->clone();
    loop_ = LoopState::from_json(resume->state.extra.at("loop"));
    window_ = torch::tensor(loop_.window, torch::kFloat64);
    first_update = resume->state.update;
  }
  const int tasks = env_.num_tasks();
  const int64_t frames_per_update = int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps;
  fs::create_directories(run_dir_ / "checkpoints");
  std::unique_ptr<io::Progress> progress;
  if (!quiet_) progress = std::make_unique<io::Progress>(spec_.name, double(spec_.settings.frames_per_task));
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return loop_.elapsed_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  EvalResult final_eval;
  int64_t updates_here = 0;

  for (int64_t u = first_update; u < total_updates_; ++u) {
    update(u);
    ++updates_here;
    const int64_t frames = (u + 1) * frames_per_update;
    const bool last = u + 1 == total_updates_;
    const double fps = double(frames) * tasks / std::max(elapsed(), 1e-9);
    double eval_return = kNaN;
    if (frames >= loop_.next_eval || last) {
      final_eval = evaluate(*policy_, family_, spec_.env_phase, rc_.eval_episodes_per_task, rc_.seed, spec_.eval_stream, act_);
      eval_return = loop_.last_eval = final_eval.mean_return;
      while (loop_.next_eval <= frames) loop_.next_eval += rc_.eval_interval_frames;
    }
    if (frames >= loop_.next_log || last || !std::isnan(eval_return)) {
      log_row(u + 1, eval_return, fps, elapsed());
      while (loop_.next_log <= frames) loop_.next_log += rc_.log_interval_frames;
    }
    const int stop_signal = g_stop_signal.load() ? g_stop_signal.load() : (updates_here == stop_after ? SIGTERM : 0);
    if ((frames >= loop_.next_ckpt || stop_signal) && !last) {
      while (loop_.next_ckpt <= frames) loop_.next_ckpt += rc_.checkpoint_interval_frames;
      ensure_finite(u + 1);
      checkpoint(io::checkpoint_file_name(spec_.name, u + 1), u + 1, elapsed());
      io::prune_checkpoints((run_dir_ / "checkpoints").string(), spec_.name, size_t(rc_.keep_checkpoints));
    }
    if (stop_signal && !last) {
      if (progress) progress->finish();
      throw Interrupted(stop_signal, fmt::format("{} phase stopped by signal {} after update {}; checkpoint written; "
                                                 "continue with: msol train --resume {}",
                                                 spec_.name, stop_signal, u + 1, run_dir_.string()));
    }
    if (progress) {
      progress->update(double(frames), baseline::progress_fields(env_, loop_.last_eval, fps));
    }
  }
  if (progress) progress->finish();

  PhaseSummary s;
  s.final_eval_return = final_eval.mean_return;
  s.final_eval_task_returns = final_eval.task_returns;
  s.eval_optimal_return = final_eval.optimal_return;
  s.updates = total_updates_;
  s.frames_per_task = total_updates_ * frames_per_update;
  s.seconds = elapsed();
  s.fps = double(s.frames_per_task) * tasks / std::max(s.seconds, 1e-9);
  summary_so_far_[spec_.name] = baseline::phase_summary_json(s);
  ensure_finite(total_updates_);
  checkpoint(spec_.name + "-final.ckpt", total_updates_, s.seconds);
  return s;
}

PhaseSummary phase_from_json(const nlohmann::json& j) {
  PhaseSummary s;
  s.final_eval_return = j.at("eval_return");
  s.final_eval_task_returns = j.at("eval_task_returns").get<std::vector<double>>();
  s.eval_optimal_return = j.value("eval_optimal_return", nlohmann::json(nullptr)).is_null()
                              ? kNaN : j.at("eval_optimal_return").get<double>();
  s.frames_per_task = j.at("frames_per_task");
  s.updates = j.at("updates");
  s.fps = j.at("fps");
  s.seconds = j.at("seconds");
  return s;
}

// Where a resumed run picks up: a phase checkpoint to continue, or the start of a phase.
struct ResumePoint {
  bool train_done = false;
  std::optional<CheckpointContents> checkpoint;  // of the phase to continue (train or transfer)
  std::optional<CheckpointContents> trained;     // train-final, to start the transfer from
};

ResumePoint find_resume_point(const fs::path& dir, const RunConfig& rc) {
  const fs::path ck = dir / "checkpoints";
  if (fs::exists(ck / "transfer-final.ckpt") || (!rc.run_transfer && fs::exists(ck / "train-final.ckpt")))
    throw std::runtime_error(fmt::format("run '{}' has already finished; nothing to resume", dir.string()));
  ResumePoint r;
  const auto transfer = io::list_checkpoints(ck.string(), "transfer");
  const auto train = io::list_checkpoints(ck.string(), "train");
  if (!transfer.empty()) {
    r.train_done = true;
    r.checkpoint = load_checkpoint(transfer.back());
  } else if (rc.run_train && fs::exists(ck / "train-final.ckpt")) {
    r.train_done = true;
    r.trained = load_checkpoint((ck / "train-final.ckpt").string());
  } else if (rc.run_train && !train.empty()) {
    r.checkpoint = load_checkpoint(train.back());
  }
  return r;
}

// A new policy for `tasks` tasks with the config's layer widths.
PolicyStructure fresh_structure(const RunConfig& rc, const envs::EnvSpec& es, int tasks) {
  PolicyStructure s;
  s.config = models::PolicyConfig{es.obs_dim,       es.obs_active,       es.num_actions,    rc.model.options, tasks,
                                  rc.model.hidden,  rc.model.hidden2,    rc.model.option_embed, rc.model.features};
  return s;
}

void check_fits(const std::string& what, const PolicyStructure& st, const envs::EnvSpec& es, const RunConfig& rc) {
  const auto& pc = st.config;
  if (pc.obs_dim != es.obs_dim || pc.obs_active != es.obs_active || pc.num_actions != es.num_actions ||
      pc.num_options != rc.model.options)
    throw std::runtime_error(fmt::format(
        "{}: the checkpoint's policy (obs_dim {}, actions {}, options {}) does not fit this config's environment "
        "'{}' (obs_dim {}, actions {}) with model.options = {}",
        what, pc.obs_dim, pc.num_actions, pc.num_options, rc.env.family, es.obs_dim, es.num_actions, rc.model.options));
}

}  // namespace

void install_stop_handlers() {
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
}

RunSummary run(const io::Config& config, const RunOptions& options) {
  const RunConfig rc = resolve_run_config(config);
  if (rc.algo == Algo::Mlsh) return run_mlsh(config, options);
  if (rc.algo == Algo::OptionCritic) return run_option_critic(config, options);
  const fs::path dir(options.out_dir);
  std::string from = options.from_checkpoint;
  if (options.resume) {
    std::ifstream f(dir / "run.json");
    if (f) from = nlohmann::json::parse(f).value("from", std::string());
  }
  const bool flat = rc.algo == Algo::Flat;
  if (flat && rc.flat.pretrained_encoder && from.empty())
    throw io::ConfigError("flat.encoder = \"pretrained\" starts from a trained run's encoder: pass --from RUN_DIR_OR_CHECKPOINT");
  if (flat && !rc.flat.pretrained_encoder && !from.empty())
    throw io::ConfigError("--from gives algo = \"flat\" a trained encoder: set flat.encoder = \"pretrained\" "
                          "(--set flat.encoder=pretrained), or drop --from to learn from scratch");
  if (!flat && !rc.run_train && from.empty())
    throw io::ConfigError("phases = \"transfer\" needs a trained checkpoint: pass --from RUN_DIR_OR_CHECKPOINT");
  if (rc.run_train && !from.empty())
    throw io::ConfigError("--from starts the transfer from a trained checkpoint: set phases = \"transfer\" (--set phases=transfer)");
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);

  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const envs::EnvSpec& es = family->spec();
  const int train_tasks = int(family->tasks(envs::Phase::Train).size());
  const int test_tasks = int(family->tasks(envs::Phase::Test).size());
  const int max_tasks = std::max(train_tasks, test_tasks);
  const int64_t train_updates = rc.train.frames_per_task / (int64_t(rc.env.envs_per_task) * rc.optim.n_steps);

  // Everything is loaded and checked before the run directory is touched: bad input must not leave a half run.
  PolicyStructure structure;
  models::HierarchicalPolicy policy{nullptr};
  ResumePoint resume;
  if (options.resume) {
    if (!fs::exists(dir / "config.toml"))
      throw std::runtime_error(fmt::format("--resume {}: not a run directory (no config.toml)", dir.string()));
    resume = find_resume_point(dir, rc);
  }
  const CheckpointContents* start = resume.checkpoint ? &*resume.checkpoint : resume.trained ? &*resume.trained : nullptr;
  if (start) {
    check_fits("--resume " + dir.string(), start->structure, es, rc);
    structure = start->structure;
    policy = start->policy;
  } else if (flat) {
    structure = fresh_structure(rc, es, test_tasks);
    structure.transfer_prepared = true;  // one encoder, task heads for the transfer tasks, unused priors frozen
    structure.transfer = {test_tasks, false, false, false, false};
    policy = build_policy(structure);
    if (rc.flat.pretrained_encoder) {
      CheckpointContents c = load_checkpoint(baseline::resolve_from(from));
      if (c.structure.transfer_prepared || c.state.phase != "train")
        throw std::runtime_error(fmt::format("--from {}: this checkpoint is from a {} phase; the flat policy starts "
                                             "from a training checkpoint's encoder", from, c.state.phase));
      const auto& pc = c.structure.config;
      const auto& fc = structure.config;
      if (pc.obs_dim != fc.obs_dim || pc.obs_active != fc.obs_active || pc.hidden != fc.hidden ||
          pc.hidden2 != fc.hidden2 || pc.option_embed != fc.option_embed || pc.features != fc.features)
        throw std::runtime_error(fmt::format(
            "--from {}: the trained encoder (obs_dim {}, layers {}-{}-{}, option embedding {}) does not fit this "
            "config (obs_dim {}, layers {}-{}-{}, option embedding {}); set model.* as in the trained run",
            from, pc.obs_dim, pc.hidden, pc.hidden2, pc.features, pc.option_embed, fc.obs_dim, fc.hidden, fc.hidden2,
            fc.features, fc.option_embed));
      policy->encoder(0)->copy_master_view(*c.policy->encoder(0));
    }
  } else if (!from.empty()) {
    CheckpointContents c = load_checkpoint(baseline::resolve_from(from));
    if (c.structure.transfer_prepared || c.state.phase != "train")
      throw std::runtime_error(fmt::format("--from {}: this checkpoint is from a {} phase; transfer starts from a "
                                           "training checkpoint", from, c.state.phase));
    check_fits("--from " + from, c.structure, es, rc);
    structure = c.structure;
    policy = c.policy;
  } else {
    structure = fresh_structure(rc, es, train_tasks);
    policy = build_policy(structure);
  }

  if (!options.resume) {
    if (fs::exists(dir) && !fs::is_empty(dir))
      throw std::runtime_error(fmt::format("run directory '{}' already exists and is not empty; choose another --out "
                                           "or continue it with --resume", options.out_dir));
    fs::create_directories(dir);
    std::ofstream(dir / "config.toml") << config.to_toml();
    if (!from.empty()) io::write_json_atomic((dir / "run.json").string(), {{"from", fs::absolute(from).string()}});
  }
  const nlohmann::json config_json = config.to_json();
  // Metrics rows are keyed by the run's step (updates over all phases); a resumed run drops rows written after
  // its checkpoint so that none is duplicated or missing.
  const int64_t transfer_offset = rc.run_train ? train_updates : 0;
  int64_t resumed_step = 0;
  if (resume.checkpoint)
    resumed_step = (resume.checkpoint->state.phase == "transfer" ? transfer_offset : 0) + resume.checkpoint->state.update;
  else if (resume.trained)
    resumed_step = train_updates;
  io::CsvWriter csv = options.resume ? io::CsvWriter::open_for_resume((dir / "metrics.csv").string(),
                                                                      baseline::metric_columns(max_tasks, msol_metric_columns()), "step", double(resumed_step))
                                     : io::CsvWriter((dir / "metrics.csv").string(), baseline::metric_columns(max_tasks, msol_metric_columns()));

  nlohmann::json phases = nlohmann::json::object();
  if (start) phases = start->state.extra.value("summary_so_far", nlohmann::json::object());
  const bool resuming_transfer = resume.checkpoint && resume.checkpoint->state.phase == "transfer";
  int64_t stop_after = options.stop_after_updates;
  RunSummary summary;
  if (rc.run_train && !resume.train_done) {
    PhaseSpec spec{"train", envs::Phase::Train, rc.train, true, true, 0, 100};
    PhaseRunner runner(rc, config_json, *family, policy, structure, spec, dir, &csv, max_tasks, 0, options.quiet);
    const int64_t first = resume.checkpoint ? resume.checkpoint->state.update : 0;
    summary.train = runner.run(resume.checkpoint ? &*resume.checkpoint : nullptr, stop_after, phases);
    if (stop_after >= 0) stop_after = std::max<int64_t>(stop_after - (summary.train->updates - first), 0);
    phases["train"] = baseline::phase_summary_json(*summary.train);
  } else if (phases.contains("train")) {
    summary.train = phase_from_json(phases.at("train"));
  }
  if (rc.run_transfer) {
    if (!resuming_transfer && !structure.transfer_prepared) {
      const TransferMode mode = rc.transfer_setup.mode;
      structure.transfer_prepared = true;
      structure.transfer = {test_tasks, rc.transfer_setup.split_encoders, rc.transfer_setup.reinit_master_encoder,
                            mode != TransferMode::Soft, mode == TransferMode::FrozenPrimitives};
      // Fresh heads are drawn from a seed of their own, so a resumed run draws the same ones.
      torch::manual_seed(envs::derive_seed(rc.seed, 4242));
      policy->prepare_transfer(structure.transfer);
    }
    PhaseSpec spec{"transfer", envs::Phase::Test, rc.transfer, false, false, 1, 101};
    PhaseRunner runner(rc, config_json, *family, policy, structure, spec, dir, &csv, max_tasks, transfer_offset,
                       options.quiet);
    summary.transfer = runner.run(resuming_transfer ? &*resume.checkpoint : nullptr, stop_after == 0 ? -1 : stop_after, phases);
    phases["transfer"] = baseline::phase_summary_json(*summary.transfer);
  }

  nlohmann::json extra = nlohmann::json::object();
  if (rc.env.family == "moving-bandits" && summary.train) {
    // Which goal each option's prior reaches alone: the same episodes as MLSH's diagnostic (stream 200).
    extra["option_goals"] = option_goals_json(moving_bandits_option_goals(
        msol_prior_actor(*policy), rc.model.options, 100, rc.env.family_settings.time_limit,
        rc.env.family_settings.plus_action, rc.seed, 200));
  }
  baseline::write_summary(dir, config, rc, summary, extra);
  return summary;
}

double measure_training_fps(const io::Config& config, int64_t warmup_updates, int64_t updates) {
  const RunConfig rc = resolve_run_config(config);
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);
  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const PolicyStructure structure = fresh_structure(rc, family->spec(), int(family->tasks(envs::Phase::Train).size()));
  const nlohmann::json config_json = config.to_json();
  PhaseSpec spec{"train", envs::Phase::Train, rc.train, true, true, 0, 100};
  PhaseRunner runner(rc, config_json, *family, build_policy(structure), structure, spec, fs::path(), nullptr, 0, 0, true);
  return runner.measure_fps(warmup_updates, updates);
}

}  // namespace msol::train
