// MSOL's method (networks across phases) and learner (one phase: rollout, update strategy, task resets,
// metrics window, evaluation, checkpoint state).
#include "methods/msol_method.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>

#include "algos/fused_optim.h"
#include "algos/msol.h"
#include "algos/msol_act.h"
#include "algos/msol_update.h"
#include "algos/stage_clock.h"
#include "diag/option_goals.h"
#include "diag/policy_probes.h"
#include "diag/option_stats.h"
#include "dist/distributed.h"
#include "envs/vec_env.h"
#include "models/state_table_cache.h"
#include "train/checkpoint.h"
#include "train/obs.h"
#include "train/run_loop.h"
#include "train/schedule.h"

namespace msol::train {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Sums over the updates since the last metrics row, kept as one tensor to avoid per-update reads.
enum WindowSlot : int64_t {
  kValue, kPolicy, kPrior, kEntropy, kKlOption, kKlTermination, kTerminations, kDecisions, kGradNorm, kSlots
};
constexpr const char* kSlotNames[kSlots] = {"value_loss", "policy_loss", "prior_loss", "entropy", "kl_option",
                                           "kl_termination", "terminations", "decisions", "gradient norm"};

// The greedy hierarchical policy for evaluation (argmax for b, z and a).
class MsolEvalActor : public EvalActor {
 public:
  MsolEvalActor(models::HierarchicalPolicyImpl& policy, algos::ActOptions options)
      : policy_(policy), options_(options), gen_(at::make_generator<at::CPUGeneratorImpl>(0)) {
    options_.greedy = true;
    options_.rows = {};  // the evaluation's own engine: its rows are all there are (a rank's training rows are not)
  }
  void act(const envs::VecEnv& env, int64_t* actions, float* decision, float* ended) override {
    torch::NoGradGuard no_grad;
    const int n = env.num_envs();
    const int m = policy_.config().num_options;
    if (!z_prev_.defined()) z_prev_ = torch::full({n}, m, torch::kInt64);
    const torch::Tensor start = flags_view(env.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_prev_, m), z_prev_);
    models::PolicyPass pass(policy_, obs_view(env));
    const algos::Decision d = algos::decide(pass, z_prev, start, options_, gen_);
    std::memcpy(actions, d.a.contiguous().data_ptr<int64_t>(), size_t(n) * sizeof(int64_t));
    std::memcpy(decision, d.mask.contiguous().data_ptr<float>(), size_t(n) * sizeof(float));
    std::memcpy(ended, d.b.contiguous().data_ptr<float>(), size_t(n) * sizeof(float));
    z_prev_ = d.z;
  }

 private:
  models::HierarchicalPolicyImpl& policy_;
  algos::ActOptions options_;
  at::Generator gen_;  // unused when greedy
  torch::Tensor z_prev_;
};

// One phase of MSOL, Distral or flat A2C.
class MsolLearner : public Learner {
 public:
  MsolLearner(const RunConfig& rc, const envs::TaskFamily& family, models::HierarchicalPolicy policy,
              const PhasePlan& plan, bool hierarchical, const ProcessGroup* group)
      : rc_(rc), family_(family), policy_(std::move(policy)), plan_(plan),
        settings_(plan.transfer ? rc.transfer : rc.train), group_(group),
        tasks_(split_tasks(int(family.tasks(plan.env_phase).size()), group ? group->rank() : 0, group ? group->world() : 1)),
        env_(family, plan.env_phase, rc.env.envs_per_task, rc.seed, plan.engine_stream, tasks_.first, tasks_.count),
        gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 7919 + plan.engine_stream))) {
    setup(hierarchical);
  }

  // The option diagnostics' columns (MSOL only: Distral and flat A2C have one option that ends every step).
  static OptionColumnSet option_column_set(int options) { return {options, true, true}; }

  envs::VecEnv& engine() override { return env_; }
  int num_tasks() override { return tasks_.total; }
  std::vector<envs::TaskEpisodeStats> take_stats() override {
    return group_ ? reduce_task_stats(*group_, env_.take_stats(), tasks_) : env_.take_stats();
  }
  void update(int64_t u) override;
  std::vector<double> take_window(int64_t updates) override;
  std::string non_finite() const override;
  EvalResult evaluate() override {
    MsolEvalActor actor(*policy_, step_.act);
    if (!group_)
      return train::evaluate(actor, family_, plan_.env_phase, rc_.eval_episodes_per_task, rc_.seed, plan_.eval_stream);
    return reduce_evaluation(*group_, train::evaluate(actor, family_, plan_.env_phase, rc_.eval_episodes_per_task, rc_.seed,
                                                      plan_.eval_stream, tasks_.first, tasks_.count), tasks_);
  }
  const OptionReport* option_report() const override { return option_stats_ ? &option_report_ : nullptr; }
  void save(CheckpointWriter& out) override {
    out.rng(gen_);
    out.optimizer("optimizer", updater_->optimizer());
    if (group_) {
      // Every rank's engine and options, so that the checkpoint is the whole run's, as one process writes it.
      const torch::Tensor z = z_cur_.contiguous();
      GatheredEngine all = gather_engine(*group_, env_.save_state(),
                                         std::vector<int64_t>(z.data_ptr<int64_t>(), z.data_ptr<int64_t>() + z.numel()));
      if (group_->writes()) {
        out.engine_state(all.state);
        out.tensor("option", torch::tensor(all.per_env, torch::kInt64));
      }
    } else {
      out.engine(env_);
      out.tensor("option", z_cur_);
    }
    out.tensor("window", window_);
    out.tensor("reset_round", torch::tensor({reset_round_}, torch::kInt64));
    if (option_stats_) out.tensor("option_stats", torch::tensor(option_stats_->state(), torch::kFloat64));
  }
  void load(const Checkpoint& in) override {
    in.load_optimizer("optimizer", updater_->optimizer());
    in.load_rng(gen_);
    if (group_) {
      try {
        env_.load_state(slice_engine(in.engine_state(), tasks_, rc_.env.envs_per_task));
      } catch (const std::invalid_argument& e) {
        throw std::runtime_error(fmt::format("checkpoint '{}': its engine state does not fit this run: {}", in.path(), e.what()));
      }
      torch::Tensor all = torch::zeros({int64_t(tasks_.total) * rc_.env.envs_per_task}, torch::kInt64);
      in.load_tensor("option", all);
      z_cur_ = all.narrow(0, first_env(), env_.num_envs()).clone();
    } else {
      in.load_engine(env_);
      in.load_tensor("option", z_cur_);
    }
    in.load_tensor("window", window_);
    torch::Tensor round = torch::zeros({1}, torch::kInt64);
    in.load_tensor("reset_round", round);
    reset_round_ = round.item<int64_t>();
    if (option_stats_) {
      const std::vector<double> state = option_stats_->state();
      torch::Tensor saved = torch::zeros({int64_t(state.size())}, torch::kFloat64);
      in.load_tensor("option_stats", saved);
      option_stats_->set_state({saved.data_ptr<double>(), saved.data_ptr<double>() + saved.numel()});
    }
  }

 private:
  void setup(bool hierarchical);
  int64_t frames_per_update() const { return int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps; }
  int64_t first_env() const { return int64_t(tasks_.first) * rc_.env.envs_per_task; }
  int64_t all_envs() const { return int64_t(tasks_.total) * rc_.env.envs_per_task; }
  void window_across_ranks(const algos::MsolUpdateStats& st);
  torch::Tensor obs_across_ranks() const;
  torch::Tensor rollout();  // returns the bootstrap value V(s_{t+k}, z_{t+k-1})
  void reset_tasks();
  OptionDistances option_distances_now();  // the collapse measure of the priors on the last rollout's states
  double dead_features_now();              // the dead share of the last hidden layer on those states

  const RunConfig& rc_;
  const envs::TaskFamily& family_;
  models::HierarchicalPolicy policy_;
  PhasePlan plan_;
  PhaseSettings settings_;
  const ProcessGroup* group_;  // null: this process runs every task
  TaskRange tasks_;            // this rank's tasks of the phase (all of them in one process)
  envs::VecEnv env_;
  at::Generator gen_;
  std::unique_ptr<algos::MsolUpdater> updater_;
  LinearSchedule beta_schedule_, entropy_schedule_;
  algos::MsolStep step_;
  int64_t reset_round_ = 0;

  // Rollout storage, [S, N, ...].
  torch::Tensor obs_, z_prev_, z_, a_, b_tilde_, b_, mask_, reward_, env_reward_, done_, kl_option_, kl_termination_;
  torch::Tensor last_obs_, last_z_prev_;  // the state after the rollout
  torch::Tensor z_cur_;                   // option of the last step per env
  torch::Tensor start_;                   // [N] float: 1 where this step's observation begins an episode
  torch::Tensor window_;                  // sums since the last metrics row, [kSlots] float64
  torch::Tensor master_entropy_;          // [S, N]: H(q^H(.|s_t)), for the diagnostics
  std::optional<OptionStats> option_stats_;  // MSOL only
  models::StateTableCache table_cache_;
  OptionReport option_report_;
};

void MsolLearner::setup(bool hierarchical) {
  const int n = env_.num_envs();
  const int steps = rc_.optim.n_steps;
  const int64_t total_updates = settings_.frames_per_task / frames_per_update();
  std::vector<torch::Tensor> params = policy_->trainable_parameters();
  if (rc_.ppo.enabled) {
    algos::MsolPpoOptions o;
    o.ppo.clip = rc_.ppo.clip;
    o.ppo.epochs = rc_.ppo.epochs;
    o.ppo.minibatches = rc_.ppo.minibatches;
    o.ppo.value_coef = rc_.optim.value_coef;
    o.ppo.normalize_advantages = rc_.ppo.normalize_advantages;
    o.ppo.max_grad_norm = rc_.optim.max_grad_norm;
    o.gamma = rc_.optim.gamma;
    o.gae_lambda = rc_.ppo.gae_lambda;
    updater_ = algos::make_ppo_updater(std::move(params), settings_.lr, rc_.ppo.adam_eps, o);
  } else {
    algos::A2cSettings a2c{settings_.lr, rc_.optim.rms_alpha, rc_.optim.rms_eps, rc_.optim.max_grad_norm,
                           rc_.optim.gamma, nullptr};
    if (group_) {
      // This rank's loss is the mean over its rows: weighted by its share, the ranks' gradients sum to the
      // gradient of the mean over all rows, and every rank takes the same optimiser step on every parameter.
      const double share = double(tasks_.count) / double(tasks_.total);
      a2c.reduce_gradients = [group = group_, share](const std::vector<torch::Tensor>& p) {
        all_reduce_gradients(*group, p, share);
      };
    }
    updater_ = algos::make_a2c_updater(std::move(params), a2c);
  }
  if (group_) {
    policy_->set_task_window(tasks_.first, tasks_.count);
    step_.act.rows = {first_env(), all_envs()};  // every rank draws every row's numbers, as one process does
  }
  step_.act.hierarchical = hierarchical;
  step_.act.fixed_termination_prior = !plan_.transfer;
  step_.act.termination_alpha = rc_.optim.termination_alpha;
  step_.coef.value = rc_.optim.value_coef;
  step_.coef.prior = rc_.optim.prior_coef;
  step_.coef.hierarchical = hierarchical;
  step_.coef.learn_priors = !plan_.transfer;
  beta_schedule_ = LinearSchedule{settings_.beta_start, settings_.beta_end, total_updates};
  entropy_schedule_ = LinearSchedule{settings_.entropy_start, settings_.entropy_end, total_updates};

  const envs::EnvSpec& es = env_.spec();
  obs_ = env_.one_hot() ? torch::zeros({steps, n, es.obs_active}, torch::kInt64) : torch::zeros({steps, n, es.obs_dim});
  for (torch::Tensor* t : {&z_prev_, &z_, &a_, &b_tilde_}) *t = torch::zeros({steps, n}, torch::kInt64);
  for (torch::Tensor* t : {&b_, &mask_, &reward_, &done_, &kl_option_, &kl_termination_, &env_reward_})
    *t = torch::zeros({steps, n});
  z_cur_ = torch::full({n}, policy_->config().num_options, torch::kInt64);
  start_ = torch::zeros({n});
  window_ = torch::zeros({kSlots}, torch::kFloat64);
  master_entropy_ = torch::zeros({steps, n});
  if (hierarchical) option_stats_.emplace(policy_->config().num_options, int(all_envs()));
  env_.reset();
}

void MsolLearner::reset_tasks() {
  const int tasks = tasks_.total;  // every rank resets every task's heads: all ranks hold every parameter
  const int count = std::min(settings_.tasks_per_reset, tasks);
  std::vector<torch::Tensor> head_params;
  for (auto* heads : {&policy_->master_, &policy_->value_, &policy_->option_policy_, &policy_->termination_})
    for (auto& p : (*heads)->parameters()) head_params.push_back(p);
  // Fresh heads come from a seed of their own per reset round, so that a resumed run draws the same ones.
  torch::manual_seed(envs::derive_seed(rc_.seed, 100000 + uint64_t(reset_round_)));
  for (int i = 0; i < count; ++i) {
    const int task = int((reset_round_ + int64_t(i) * tasks / count) % tasks);
    policy_->reset_task(task);
    algos::reset_optimizer_rows(updater_->optimizer(), head_params, task);
  }
  ++reset_round_;
}

torch::Tensor MsolLearner::rollout() {
  torch::NoGradGuard no_grad;
  const algos::StageScope stage(algos::Stage::Rollout);
  const int n = env_.num_envs();
  const int m = policy_->config().num_options;
  const int steps = rc_.optim.n_steps;
  // The parameters are fixed for the whole rollout: with one-hot states, encode each distinct one once (all of
  // them up front when there are fewer states than rows, else as they are reached; a frozen encoder once per
  // phase; (state, last action) observations as they are reached). The update reads these tables too.
  const models::PolicyConfig& pc = policy_->config();
  const bool whole = models::tabulation_pays(pc, int64_t(n) * steps), lazy = !whole && pc.obs_active > 0;
  const models::StateTables* whole_tables = whole ? &table_cache_.tabulate(*policy_) : nullptr;
  if (lazy) table_cache_.start_lazy(*policy_);
  auto tables_for = [&](const torch::Tensor& obs) { return lazy ? &table_cache_.cover(obs) : whole_tables; };
  // The bookkeeping around each decision is plain loops over the [S, N] buffers (about 30 tensor operations
  // per step otherwise); the regularised reward follows once for the whole rollout.
  float* start_flags = start_.data_ptr<float>();
  for (int t = 0; t < steps; ++t) {
    const int64_t row = int64_t(t) * n;
    obs_[t].copy_(obs_view(env_));
    int64_t* z_prev = z_prev_.data_ptr<int64_t>() + row;
    const int64_t* z_cur = z_cur_.data_ptr<int64_t>();
    const uint8_t* starts = env_.episode_start();
    for (int i = 0; i < n; ++i) {
      start_flags[i] = starts[i] ? 1.0f : 0.0f;
      z_prev[i] = starts[i] ? m : z_cur[i];  // "no option" at an episode start
    }
    models::PolicyPass pass(*policy_, obs_[t], tables_for(obs_[t]));
    const algos::Decision d = algos::decide(pass, z_prev_[t], start_, step_.act, gen_);
    const torch::Tensor a = d.a.contiguous();
    {
      const algos::StageScope env_stage(algos::Stage::Env);
      env_.step(a.data_ptr<int64_t>());
    }

    const float* r = env_.rewards();
    const uint8_t *truncated = env_.truncated(), *terminated = env_.terminated();
    bool any_truncated = false;
    for (int i = 0; i < n; ++i) any_truncated |= truncated[i] != 0;
    std::copy(r, r + n, env_reward_.data_ptr<float>() + row);
    if (rc_.optim.truncation_bootstrap && any_truncated) {
      // A truncated state is not terminal: fold gamma V(s_T, z_{T-1}) into the last reward.
      const torch::Tensor final_obs = final_obs_view(env_);
      models::PolicyPass final_pass(*policy_, final_obs, tables_for(final_obs));
      env_reward_[t].copy_(algos::bootstrap_truncated(torch::from_blob(const_cast<float*>(r), {n}, torch::kFloat),
                                                      final_pass.value(d.z), flags_view(truncated, n), rc_.optim.gamma));
    }
    const torch::Tensor alr_t = d.action_log_ratio.contiguous(), tlr_t = d.termination_log_ratio.contiguous(),
                        mask_t = d.mask.contiguous(), z_t = d.z.contiguous(), b_t = d.b.contiguous(),
                        tilde_t = d.b_tilde.contiguous(), entropy_t = d.master_entropy.contiguous();
    const float *alr = alr_t.data_ptr<float>(), *tlr = tlr_t.data_ptr<float>(), *mask = mask_t.data_ptr<float>(),
                *b = b_t.data_ptr<float>(), *entropy = entropy_t.data_ptr<float>();
    const int64_t *z = z_t.data_ptr<int64_t>(), *tilde = tilde_t.data_ptr<int64_t>(), *act = a.data_ptr<int64_t>();
    float *done = done_.data_ptr<float>() + row,
          *b_out = b_.data_ptr<float>() + row, *mask_out = mask_.data_ptr<float>() + row,
          *kl_option = kl_option_.data_ptr<float>() + row, *kl_termination = kl_termination_.data_ptr<float>() + row,
          *entropy_out = master_entropy_.data_ptr<float>() + row;
    int64_t *z_out = z_.data_ptr<int64_t>() + row, *a_out = a_.data_ptr<int64_t>() + row,
            *tilde_out = b_tilde_.data_ptr<int64_t>() + row;
    for (int i = 0; i < n; ++i) {
      done[i] = std::max(terminated[i] ? 1.0f : 0.0f, truncated[i] ? 1.0f : 0.0f);
      z_out[i] = z[i];
      a_out[i] = act[i];
      tilde_out[i] = tilde[i];
      b_out[i] = b[i];
      mask_out[i] = mask[i];
      kl_option[i] = -alr[i];
      kl_termination[i] = -tlr[i];
      entropy_out[i] = entropy[i];
    }
    z_cur_ = z_t;
  }
  // ln(p/q) = -KL sample, negated exactly.
  reward_.copy_(algos::regularised_reward(env_reward_, -kl_option_, -kl_termination_, mask_, step_.beta));
  const torch::Tensor start = flags_view(env_.episode_start(), n);
  last_z_prev_ = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
  last_obs_ = obs_view(env_).clone();
  models::PolicyPass pass(*policy_, last_obs_, tables_for(last_obs_));
  return pass.value(last_z_prev_);
}

// One update: task resets when due (option learning only), a rollout of n_steps, the update strategy.
void MsolLearner::update(int64_t u) {
  step_.beta = beta_schedule_.at(u);
  step_.coef.entropy = entropy_schedule_.at(u);
  if (!plan_.transfer && settings_.task_reset_interval > 0 && u > 0 && u % settings_.task_reset_interval == 0)
    reset_tasks();
  step_.bootstrap = rollout();
  if (option_stats_ && !group_)  // integer counters over the [S, N] buffers: no tensor reads per step
    option_stats_->add({rc_.optim.n_steps, z_.data_ptr<int64_t>(), b_.data_ptr<float>(), done_.data_ptr<float>(),
                        kl_option_.data_ptr<float>(), master_entropy_.data_ptr<float>()});
  step_.regularised_reward = reward_;
  const algos::MsolRollout rollout{env_.num_tasks(), obs_,        z_prev_,     z_,         a_,
                                   b_tilde_,         b_,          mask_,       env_reward_, done_,
                                   last_obs_,        last_z_prev_, table_cache_.current(*policy_)};
  const algos::MsolUpdateStats st = updater_->update(*policy_, rollout, step_, gen_);
  torch::NoGradGuard no_grad;
  if (group_) return window_across_ranks(st);
  window_ += torch::stack({st.value, st.policy, st.prior, st.entropy, kl_option_.mean(),
                           (kl_termination_ * mask_).sum() / mask_.sum().clamp_min(1.0), (b_ * mask_).sum(),
                           mask_.sum(), st.grad_norm})
                 .to(torch::kFloat64);
}

// The window's sums as one process has them: this rank's loss terms weighted by its share of the rows, the
// counts summed, and the option diagnostics fed with every rank's [S, N] buffers, all in one sum over ranks.
void MsolLearner::window_across_ranks(const algos::MsolUpdateStats& st) {
  const double share = double(tasks_.count) / double(tasks_.total);
  const int64_t steps = rc_.optim.n_steps, all = all_envs(), n = env_.num_envs();
  constexpr int64_t kSums = 8;
  const int64_t per_step = option_stats_ ? 5 : 0;
  torch::Tensor buf = torch::zeros({kSums + per_step * steps * all}, torch::kFloat64);
  buf.narrow(0, 0, kSums).copy_(torch::stack({st.value * share, st.policy * share, st.prior * share, st.entropy * share,
                                              kl_option_.sum() / double(steps * all), (kl_termination_ * mask_).sum(),
                                              mask_.sum(), (b_ * mask_).sum()}));
  torch::Tensor buffers = buf.narrow(0, kSums, per_step * steps * all).view({per_step, steps, all});
  if (option_stats_) {
    int k = 0;
    for (const torch::Tensor* t : {&z_, &b_, &done_, &kl_option_, &master_entropy_}) buffers[k++].narrow(1, first_env(), n).copy_(*t);
  }
  group_->all_reduce(buf, "the metrics");
  const double* v = buf.data_ptr<double>();
  window_ += torch::tensor({v[0], v[1], v[2], v[3], v[4], v[5] / std::max(v[6], 1.0), v[7], v[6], st.grad_norm.item<double>()},
                           torch::kFloat64);
  if (option_stats_) {
    const torch::Tensor z = buffers[0].to(torch::kInt64).contiguous();
    const torch::Tensor f = buffers.narrow(0, 1, 4).to(torch::kFloat).contiguous();
    option_stats_->add({rc_.optim.n_steps, z.data_ptr<int64_t>(), f[0].data_ptr<float>(), f[1].data_ptr<float>(),
                        f[2].data_ptr<float>(), f[3].data_ptr<float>()});
  }
}

// The last rollout's observations of every rank's envs, [S, N, ...] (the priors' collapse measure reads them).
torch::Tensor MsolLearner::obs_across_ranks() const {
  std::vector<int64_t> shape = obs_.sizes().vec();
  shape[1] = all_envs();
  torch::Tensor all = torch::zeros(shape, torch::kFloat64);
  all.narrow(1, first_env(), env_.num_envs()).copy_(obs_);
  group_->all_reduce(all, "the observations");
  return all.to(obs_.scalar_type());
}

std::vector<double> MsolLearner::take_window(int64_t window_updates) {
  const auto* v = window_.data_ptr<double>();
  const double updates = double(std::max<int64_t>(window_updates, 1));
  std::vector<double> row;
  for (int64_t s : {kValue, kPolicy, kPrior, kEntropy, kKlOption, kKlTermination}) row.push_back(v[s] / updates);
  row.push_back(v[kDecisions] > 0 ? v[kTerminations] / v[kDecisions] : kNaN);
  row.push_back(step_.beta);
  row.push_back(step_.coef.entropy);
  window_.zero_();
  if (option_stats_) {
    const OptionDistances d = option_distances_now();
    option_report_ = {option_stats_->take(), d.closest, d.mean_tv, dead_features_now()};
    const std::vector<double> options =
        option_row(option_column_set(option_stats_->options()), option_report_, rc_.collapse_threshold);
    row.insert(row.end(), options.begin(), options.end());
  }
  return row;
}

double MsolLearner::dead_features_now() {
  const torch::Tensor obs = group_ ? obs_across_ranks() : obs_;
  return dead_feature_share(*policy_, obs.view({obs.size(0) * obs.size(1), obs.size(2)}));
}

OptionDistances MsolLearner::option_distances_now() {
  const torch::Tensor obs = group_ ? obs_across_ranks() : obs_;
  const int64_t rows = obs.size(0) * obs.size(1);
  return prior_option_distances(*policy_, obs.view({rows, obs.size(2)}));
}

std::string MsolLearner::non_finite() const {
  const auto* v = window_.data_ptr<double>();
  for (int64_t s = 0; s < kSlots; ++s)
    if (!std::isfinite(v[s])) return kSlotNames[s];
  return "";
}

// A new policy for `tasks` tasks with the config's layer widths.
PolicyStructure fresh_structure(const RunConfig& rc, const envs::EnvSpec& es, int tasks) {
  PolicyStructure s;
  s.config = models::PolicyConfig{es.obs_dim,      es.obs_active,      es.num_actions,        rc.model.options, tasks,
                                  rc.model.hidden, rc.model.hidden2,   rc.model.option_embed, rc.model.features};
  s.config.option_embed_gain = rc.model.option_embed_gain;
  s.config.posteriors_from_priors = rc.model.posteriors_from_priors;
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

// A structure and its policy read from a checkpoint.
std::pair<PolicyStructure, models::HierarchicalPolicy> read_policy(const Checkpoint& c) {
  if (c.structure().contains("action_dim"))
    throw std::runtime_error(fmt::format("checkpoint '{}' holds a {} policy with continuous actions; this reads the "
                                         "discrete-action policies (msol render-options draws continuous ones)",
                                         c.path(), c.structure().value("method", "")));
  PolicyStructure s;
  try {
    s = structure_from_json(c.structure());
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' is not an MSOL, Distral or flat policy: {}", c.path(), e.what()));
  }
  models::HierarchicalPolicy p = build_policy(s);
  c.load_model(*p);
  return {s, p};
}

class MsolMethod : public Method {
 public:
  MsolMethod(const MethodContext& ctx, MsolVariant variant)
      : rc_(ctx.rc), family_(ctx.family), variant_(variant), group_(ctx.group) {}

  std::vector<std::string> metric_columns() const override {
    std::vector<std::string> c = {"value_loss", "policy_loss", "prior_loss", "entropy", "kl_option",
                                  "kl_termination", "termination_rate", "beta", "entropy_coef"};
    if (variant_ == MsolVariant::Msol) {
      const std::vector<std::string> options = option_columns(MsolLearner::option_column_set(rc_.model.options));
      c.insert(c.end(), options.begin(), options.end());
    }
    return c;
  }

  void check_from(bool has_from) const override {
    if (variant_ != MsolVariant::Flat) return require_trained_for_transfer(rc_, has_from);
    if (rc_.flat.pretrained_encoder && !has_from)
      throw io::ConfigError(
          "flat.encoder = \"pretrained\" starts from a trained run's encoder: pass --from RUN_DIR_OR_CHECKPOINT");
    if (!rc_.flat.pretrained_encoder && has_from)
      throw io::ConfigError("--from gives algo = \"flat\" a trained encoder: set flat.encoder = \"pretrained\" "
                            "(--set flat.encoder=pretrained), or drop --from to learn from scratch");
  }

  void init(Start how, const Checkpoint* c, const std::string& label) override {
    const envs::EnvSpec& es = family_.spec();
    if (how == Start::Resume) {
      auto [s, p] = read_policy(*c);
      check_fits(label, s, es, rc_);
      structure_ = s;
      policy_ = p;
    } else if (variant_ == MsolVariant::Flat) {
      init_flat(how == Start::From ? c : nullptr, label);
    } else if (how == Start::From) {
      auto [s, p] = read_policy(*c);
      if (s.transfer_prepared)
        throw std::runtime_error(fmt::format("{}: this checkpoint is from a transfer phase; transfer starts from a "
                                             "training checkpoint", label));
      check_fits(label, s, es, rc_);
      structure_ = s;
      policy_ = p;
    } else {
      structure_ = fresh_structure(rc_, es, int(family_.tasks(envs::Phase::Train).size()));
      policy_ = build_policy(structure_);
    }
  }

  torch::nn::Module& model() override { return *policy_; }
  nlohmann::json structure() const override { return structure_to_json(structure_); }

  void before_transfer() override {
    if (structure_.transfer_prepared) return;
    const TransferMode mode = rc_.transfer_setup.mode;
    structure_.transfer_prepared = true;
    structure_.transfer = {int(family_.tasks(envs::Phase::Test).size()), rc_.transfer_setup.split_encoders,
                           rc_.transfer_setup.reinit_master_encoder, mode != TransferMode::Soft,
                           mode == TransferMode::FrozenPrimitives, rc_.transfer_setup.posteriors_from_priors};
    // Fresh heads are drawn from a seed of their own, so a resumed run draws the same ones.
    torch::manual_seed(envs::derive_seed(rc_.seed, 4242));
    policy_->prepare_transfer(structure_.transfer);
  }

  std::unique_ptr<Learner> learner(const PhasePlan& plan) override {
    return std::make_unique<MsolLearner>(rc_, family_, policy_, plan, variant_ == MsolVariant::Msol, group_);
  }
  int64_t frames_per_update(const PhasePlan&) const override {
    return int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps;
  }

  nlohmann::json summary_extra(const RunSummary& summary) override {
    nlohmann::json extra = nlohmann::json::object();
    if (rc_.env.family == "moving-bandits" && summary.train) {
      // Which goal each option's prior reaches alone: the same episodes as MLSH's diagnostic (stream 200).
      const std::vector<OptionGoal> goals = moving_bandits_option_goals(
          msol_prior_actor(*policy_), rc_.model.options, 100, rc_.env.family_settings.time_limit,
          rc_.env.family_settings.plus_action, rc_.seed, 200);
      extra["option_goals"] = option_goals_json(goals);
      if (rc_.model.options >= 2) extra["option_goal_verdict"] = option_goal_verdict_json(option_goal_verdict(goals));
    }
    return extra;
  }

 private:
  // One encoder and task heads for the transfer tasks, unused priors frozen; with --from, the trained encoder
  // as its master sees states.
  void init_flat(const Checkpoint* trained, const std::string& label) {
    const int test_tasks = int(family_.tasks(envs::Phase::Test).size());
    structure_ = fresh_structure(rc_, family_.spec(), test_tasks);
    structure_.transfer_prepared = true;
    structure_.transfer = {test_tasks, false, false, false, false};
    policy_ = build_policy(structure_);
    if (!trained) return;
    auto [s, p] = read_policy(*trained);
    if (s.transfer_prepared)
      throw std::runtime_error(fmt::format("{}: this checkpoint is from a transfer phase; the flat policy starts "
                                           "from a training checkpoint's encoder", label));
    const auto& pc = s.config;
    const auto& fc = structure_.config;
    if (pc.obs_dim != fc.obs_dim || pc.obs_active != fc.obs_active || pc.hidden != fc.hidden ||
        pc.hidden2 != fc.hidden2 || pc.option_embed != fc.option_embed || pc.features != fc.features)
      throw std::runtime_error(fmt::format(
          "{}: the trained encoder (obs_dim {}, layers {}-{}-{}, option embedding {}) does not fit this config "
          "(obs_dim {}, layers {}-{}-{}, option embedding {}); set model.* as in the trained run",
          label, pc.obs_dim, pc.hidden, pc.hidden2, pc.features, pc.option_embed, fc.obs_dim, fc.hidden, fc.hidden2,
          fc.features, fc.option_embed));
    policy_->encoder(0)->copy_master_view(*p->encoder(0));
  }

  const RunConfig& rc_;
  const envs::TaskFamily& family_;
  MsolVariant variant_;
  const ProcessGroup* group_;
  PolicyStructure structure_;
  models::HierarchicalPolicy policy_{nullptr};
};

}  // namespace

nlohmann::json structure_to_json(const PolicyStructure& s) {
  const auto& c = s.config;
  return {{"obs_dim", c.obs_dim}, {"obs_active", c.obs_active}, {"num_actions", c.num_actions},
          {"num_options", c.num_options}, {"num_tasks", c.num_tasks}, {"hidden", c.hidden}, {"hidden2", c.hidden2},
          {"option_embed", c.option_embed}, {"features", c.features}, {"transfer_prepared", s.transfer_prepared},
          {"transfer", {{"num_tasks", s.transfer.num_tasks}, {"split_encoders", s.transfer.split_encoders},
                        {"reinit_master_encoder", s.transfer.reinit_master_encoder},
                        {"tie_posteriors", s.transfer.tie_posteriors}, {"primitives", s.transfer.primitives}}}};
}

PolicyStructure structure_from_json(const nlohmann::json& j) {
  PolicyStructure s;
  auto& c = s.config;
  c.obs_dim = j.at("obs_dim");
  c.obs_active = j.at("obs_active");
  c.num_actions = j.at("num_actions");
  c.num_options = j.at("num_options");
  c.num_tasks = j.at("num_tasks");
  c.hidden = j.at("hidden");
  c.hidden2 = j.at("hidden2");
  c.option_embed = j.at("option_embed");
  c.features = j.at("features");
  s.transfer_prepared = j.at("transfer_prepared");
  const auto& t = j.at("transfer");
  s.transfer.num_tasks = t.at("num_tasks");
  s.transfer.split_encoders = t.at("split_encoders");
  s.transfer.reinit_master_encoder = t.at("reinit_master_encoder");
  s.transfer.tie_posteriors = t.at("tie_posteriors");
  s.transfer.primitives = t.at("primitives");
  return s;
}

models::HierarchicalPolicy build_policy(const PolicyStructure& s) {
  models::HierarchicalPolicy p(s.config);
  if (s.transfer_prepared) p->prepare_transfer(s.transfer);
  return p;
}

MsolCheckpoint load_msol_checkpoint(const std::string& path) {
  const Checkpoint c = Checkpoint::read(path);
  auto [s, p] = read_policy(c);
  return {s, p, c.phase(), c.update()};
}

void add_msol_keys(io::ConfigSchema&) {}

void check_msol(const io::Config& config, const RunConfig& rc) {
  const std::string& algo = config.get_string("algo");
  if (algo != "msol" && rc.model.options != 1)
    throw io::ConfigError(fmt::format("model.options = {}: algo = \"{}\" uses exactly one option; set model.options = 1",
                                      rc.model.options, algo));
  if (rc.transfer_setup.mode == TransferMode::FrozenPrimitives && algo != "msol")
    throw io::ConfigError(fmt::format("transfer.mode = \"frozen-primitives\" gives the master of hard options primitive "
                                      "actions too; it needs algo = \"msol\", not \"{}\"", algo));
  if (algo == "flat") {
    if (rc.run_train)
      throw io::ConfigError("algo = \"flat\" learns the transfer tasks alone, without a training phase; set "
                            "phases = \"transfer\"");
    if (rc.transfer.beta_start != 0.0)
      throw io::ConfigError(fmt::format("transfer.beta = {}: algo = \"flat\" has no prior to regularise towards; set "
                                        "transfer.beta = 0", rc.transfer.beta_start));
    if (rc.transfer_setup.mode != TransferMode::Soft)
      throw io::ConfigError(fmt::format("transfer.mode = \"{}\" transfers options; algo = \"flat\" has none: remove it",
                                        config.get_string("transfer.mode")));
  } else if (rc.flat.pretrained_encoder) {
    throw io::ConfigError(fmt::format("flat.encoder = \"pretrained\" applies to algo = \"flat\", not \"{}\"", algo));
  }
}

std::function<std::unique_ptr<Method>(const MethodContext&)> make_msol_method(MsolVariant variant) {
  return [variant](const MethodContext& ctx) { return std::make_unique<MsolMethod>(ctx, variant); };
}

}  // namespace msol::train
