// Option-Critic's training run: A2C-style option learning on the training tasks with the task id as input, then
// training on the test tasks (new task-id slots for unseen tasks); the same run directory, metrics, evaluation,
// checkpoints and --resume as MSOL (the loop around the learner is baseline::BaselineRun's).
#include "train/option_critic_trainer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "algos/msol.h"
#include "train/act.h"
#include "train/baseline_run.h"
#include "train/baselines.h"
#include "train/obs.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr const char* kCheckpointKind = "msol-option-critic";

nlohmann::json structure_json(const models::OptionCriticNetConfig& c, const TaskSlots& slots) {
  return {{"obs_dim", c.obs_dim}, {"task_slots", c.task_slots}, {"num_options", c.num_options},
          {"num_actions", c.num_actions}, {"hidden", c.hidden}, {"hidden2", c.hidden2}, {"slot_names", slots.names}};
}

}  // namespace

TaskSlots task_slots(const envs::TaskFamily& family) {
  TaskSlots s;
  for (const std::string& name : family.tasks(envs::Phase::Train)) {
    s.train.push_back(int64_t(s.names.size()));
    s.names.push_back(name);
  }
  for (const std::string& name : family.tasks(envs::Phase::Test)) {
    const auto it = std::find(s.names.begin(), s.names.begin() + int64_t(s.train.size()), name);
    if (it != s.names.begin() + int64_t(s.train.size())) {
      s.test.push_back(int64_t(it - s.names.begin()));
    } else {
      s.test.push_back(int64_t(s.names.size()));
      s.names.push_back(name);
    }
  }
  return s;
}

OptionCriticLearnerSettings option_critic_settings(const io::Config& c, const RunConfig& rc, bool transfer) {
  OptionCriticLearnerSettings s;
  s.oc.epsilon = c.get_float("oc.epsilon");
  s.oc.xi = c.get_float("oc.xi");
  s.oc.entropy = c.get_float("oc.entropy");
  s.oc.value_coef = rc.optim.value_coef;
  s.n_steps = rc.optim.n_steps;
  s.gamma = rc.optim.gamma;
  s.lr = transfer ? rc.transfer.lr : rc.train.lr;
  s.rms_alpha = rc.optim.rms_alpha;
  s.rms_eps = rc.optim.rms_eps;
  s.max_grad_norm = rc.optim.max_grad_norm;
  s.truncation_bootstrap = rc.optim.truncation_bootstrap;
  return s;
}

OptionCriticLearner::OptionCriticLearner(models::OptionCriticNet net, const envs::TaskFamily& family, envs::Phase phase,
                                         int envs_per_task, std::vector<int64_t> slots,
                                         const OptionCriticLearnerSettings& settings, uint64_t seed, uint64_t stream,
                                         at::Generator& gen)
    : net_(std::move(net)), settings_(settings), env_(family, phase, envs_per_task, seed, stream), gen_(gen) {
  if (int(slots.size()) != env_.num_tasks()) throw std::logic_error("option-critic learner: one slot per task");
  const int64_t n = env_.num_envs(), steps = settings_.n_steps, dim = env_.spec().obs_dim;
  std::vector<int64_t> per_env;
  for (int64_t i = 0; i < n; ++i) per_env.push_back(slots[size_t(env_.task_of(int(i)))]);
  slots_ = torch::tensor(per_env, torch::kInt64);
  row_slots_ = slots_.repeat({steps});  // rows are time-major: row t*N + i
  obs_ = torch::zeros({steps, n, dim});
  final_obs_buf_ = torch::zeros({n, dim});
  next_obs_ = torch::zeros({n, dim});
  for (torch::Tensor* t : {&z_prev_, &z_, &a_}) *t = torch::zeros({steps, n}, torch::kInt64);
  for (torch::Tensor* t : {&b_, &mask_, &reward_, &done_}) *t = torch::zeros({steps, n});
  z_cur_ = torch::full({n}, net_->config().num_options, torch::kInt64);
  opt_ = std::make_unique<torch::optim::RMSprop>(
      net_->parameters(),
      torch::optim::RMSpropOptions(settings_.lr).alpha(settings_.rms_alpha).eps(settings_.rms_eps));
  env_.reset();
}

baseline::LearnerState OptionCriticLearner::state() {
  return {{{"rmsprop", opt_.get()}}, &env_, {{"option", &z_cur_}, {"final_obs", &final_obs_buf_}}};
}

void OptionCriticLearner::rollout() {
  torch::NoGradGuard no_grad;
  const int64_t n = env_.num_envs(), dim = env_.spec().obs_dim;
  const int m = net_->config().num_options;
  const double eps = settings_.oc.epsilon;
  for (int64_t t = 0; t < settings_.n_steps; ++t) {
    baseline::write_dense_obs(env_, obs_[t].data_ptr<float>());
    const torch::Tensor start = flags_view(env_.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
    const models::OptionCriticOutput out = net_->forward(obs_[t], slots_);
    const algos::OptionCriticDecision d = algos::option_critic_decide(out, z_prev, start, eps, false, gen_);
    const torch::Tensor a = d.a.contiguous();
    env_.step(a.data_ptr<int64_t>());
    torch::Tensor reward = torch::from_blob(const_cast<float*>(env_.rewards()), {n}, torch::kFloat).clone();
    const torch::Tensor truncated = flags_view(env_.truncated(), n);
    bool any_truncated = false;
    for (int64_t i = 0; i < n; ++i)
      if (env_.truncated()[i]) {
        any_truncated = true;
        baseline::write_dense_final_obs(env_, int(i), final_obs_buf_.data_ptr<float>() + i * dim);
      }
    if (settings_.truncation_bootstrap && any_truncated) {
      // A time limit is not terminal: fold gamma U(s_T, o_T) of the truncated state into the last reward.
      const models::OptionCriticOutput last = net_->forward(final_obs_buf_, slots_);
      reward = algos::bootstrap_truncated(reward, algos::arrival_value(last, d.z, eps), truncated, settings_.gamma);
    }
    z_prev_[t].copy_(z_prev);
    z_[t].copy_(d.z);
    a_[t].copy_(a);
    b_[t].copy_(d.b);
    mask_[t].copy_(1.0 - start);
    reward_[t].copy_(reward);
    done_[t].copy_(torch::maximum(flags_view(env_.terminated(), n), truncated));
    z_cur_ = d.z;
  }
  baseline::write_dense_obs(env_, next_obs_.data_ptr<float>());
}

torch::Tensor OptionCriticLearner::update() {
  rollout();
  const int64_t n = env_.num_envs(), steps = settings_.n_steps, dim = env_.spec().obs_dim;
  const int m = net_->config().num_options;
  torch::Tensor bootstrap;
  {
    torch::NoGradGuard no_grad;
    // U(s_{t+n}, o_{t+n-1}); where s_{t+n} starts a new episode the last step is done and ignores it.
    bootstrap = algos::arrival_value(net_->forward(next_obs_, slots_), z_cur_.clamp_max(m - 1), settings_.oc.epsilon);
  }
  const torch::Tensor returns = algos::n_step_returns(reward_, done_, bootstrap, settings_.gamma);
  const models::OptionCriticOutput out = net_->forward(obs_.view({steps * n, dim}), row_slots_);
  algos::OptionCriticBatch batch{z_prev_.view({-1}), z_.view({-1}), a_.view({-1}), mask_.view({-1}), returns.view({-1})};
  const algos::OptionCriticLoss loss = algos::option_critic_loss(out, batch, settings_.oc);
  opt_->zero_grad();
  loss.total.backward();
  torch::nn::utils::clip_grad_norm_(net_->parameters(), settings_.max_grad_norm);
  opt_->step();
  torch::NoGradGuard no_grad;
  const torch::Tensor head = torch::stack({loss.critic.detach(), loss.policy.detach(), loss.termination.detach(),
                                           loss.entropy.detach(), (b_ * mask_).sum(), mask_.sum()});
  return torch::cat({head.to(torch::kFloat64), torch::one_hot(z_.view({-1}), m).sum(0).to(torch::kFloat64)});
}

EvalResult evaluate_option_critic(models::OptionCriticNetImpl& net, const envs::TaskFamily& family, envs::Phase phase,
                                  const std::vector<int64_t>& slots, int episodes_per_task, uint64_t seed,
                                  uint64_t stream) {
  torch::NoGradGuard no_grad;
  envs::VecEnv env(family, phase, episodes_per_task, seed, stream);
  env.reset();
  const double optimum = baseline::optimal_start_return(env);
  const int n = env.num_envs(), dim = env.spec().obs_dim, m = net.config().num_options;
  std::vector<int64_t> per_env;
  for (int i = 0; i < n; ++i) per_env.push_back(slots[size_t(env.task_of(i))]);
  const torch::Tensor slot = torch::tensor(per_env, torch::kInt64);
  torch::Tensor obs = torch::zeros({n, dim});
  torch::Tensor z_cur = torch::full({n}, m, torch::kInt64);
  std::vector<double> returns(size_t(n), 0.0);
  std::vector<char> finished(size_t(n), 0);
  at::Generator unused = at::make_generator<at::CPUGeneratorImpl>(seed);
  double terminations = 0.0, decisions = 0.0;
  int remaining = n;
  while (remaining > 0) {
    baseline::write_dense_obs(env, obs.data_ptr<float>());
    const torch::Tensor start = flags_view(env.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_cur, m), z_cur);
    const algos::OptionCriticDecision d =
        algos::option_critic_decide(net.forward(obs, slot), z_prev, start, 0.0, true, unused);
    const torch::Tensor a = d.a.contiguous();
    const torch::Tensor b = d.b.contiguous();
    for (int i = 0; i < n; ++i)
      if (!finished[size_t(i)] && !env.episode_start()[i]) {
        terminations += b.data_ptr<float>()[i];
        decisions += 1.0;
      }
    env.step(a.data_ptr<int64_t>());
    for (int i = 0; i < n; ++i) {
      if (finished[size_t(i)]) continue;
      returns[size_t(i)] += env.rewards()[i];
      if (env.terminated()[i] || env.truncated()[i]) {
        finished[size_t(i)] = 1;
        --remaining;
      }
    }
    z_cur = d.z;
  }
  EvalResult r;
  r.task_returns.assign(size_t(env.num_tasks()), 0.0);
  for (int i = 0; i < n; ++i) r.task_returns[size_t(env.task_of(i))] += returns[size_t(i)] / episodes_per_task;
  for (double t : r.task_returns) r.mean_return += t / double(r.task_returns.size());
  r.optimal_return = optimum;
  r.termination_rate = decisions > 0 ? terminations / decisions : 0.0;
  return r;
}

namespace {

std::vector<std::string> extra_columns(int m) {
  std::vector<std::string> c = {"value_loss", "policy_loss", "termination_loss", "entropy", "termination_rate"};
  for (int k = 0; k < m; ++k) c.push_back(fmt::format("usage_{}", k));
  return c;
}

// Window sums (float64 [kStatSlots + m]) -> the extra columns.
std::vector<double> window_row(const torch::Tensor& window, int64_t updates, int m) {
  using L = OptionCriticLearner;
  const double* v = window.data_ptr<double>();
  const double u = double(std::max<int64_t>(updates, 1));
  std::vector<double> row = {v[L::kCritic] / u, v[L::kPolicy] / u, v[L::kTermination] / u, v[L::kEntropy] / u,
                             v[L::kDecisions] > 0 ? v[L::kTerminations] / v[L::kDecisions] : kNaN};
  double steps = 0.0;
  for (int k = 0; k < m; ++k) steps += v[L::kStatSlots + k];
  for (int k = 0; k < m; ++k) row.push_back(steps > 0 ? v[L::kStatSlots + k] / steps : kNaN);
  return row;
}

}  // namespace

RunSummary run_option_critic(const io::Config& config, const RunOptions& options) {
  const RunConfig rc = resolve_run_config(config);
  baseline::BaselineRun run(config, rc, options, kCheckpointKind);
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 7919));

  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const envs::EnvSpec& es = family->spec();
  const TaskSlots slots = task_slots(*family);
  const int train_tasks = int(slots.train.size()), test_tasks = int(slots.test.size());
  const models::OptionCriticNetConfig net_config{es.obs_dim, slots.count(), rc.model.options, es.num_actions,
                                                 rc.model.hidden, rc.model.hidden2};
  models::OptionCriticNet net(net_config, gen);
  if (const baseline::ModuleCheckpoint* c = run.start()) {
    if (c->meta.at("structure") != structure_json(net_config, slots))
      throw std::runtime_error(fmt::format("{}: the checkpoint's network or task slots {} do not fit this config",
                                           run.start_label(), c->meta.at("structure").dump()));
    baseline::load_module(*net, *c);
  }
  run.restore_rng(gen);
  const int m = rc.model.options;
  const int64_t per_update = int64_t(rc.env.envs_per_task) * rc.optim.n_steps;
  const int64_t train_updates = rc.train.frames_per_task / per_update;
  run.open(extra_columns(m), std::max(train_tasks, test_tasks), train_updates);

  auto run_phase = [&](const baseline::PhasePlan& plan) {
    const std::vector<int64_t>& phase_slots = plan.transfer ? slots.test : slots.train;
    OptionCriticLearner learner(net, *family, plan.env_phase, rc.env.envs_per_task, phase_slots,
                                option_critic_settings(config, rc, plan.transfer), rc.seed, plan.engine_stream, gen);
    torch::Tensor window = torch::zeros({OptionCriticLearner::kStatSlots + m}, torch::kFloat64);
    baseline::LearnerState state = learner.state();
    state.tensors.push_back({"window", &window});
    if (const baseline::ModuleCheckpoint* c = run.resume_of(plan.name)) baseline::load_learner_state(*c, state);
    baseline::PhaseHooks hooks;
    hooks.update = [&](int64_t) { window += learner.update(); };
    hooks.take_window = [&](int64_t update, int64_t window_updates) {
      std::vector<double> row = window_row(window, window_updates, m);
      for (size_t k = 0; k < 4; ++k)
        if (!std::isfinite(row[k]))
          throw std::runtime_error(fmt::format("{} phase: non-finite {} at update {}; lower the learning rate or "
                                               "check the config", plan.name, extra_columns(m)[k], update));
      window.zero_();
      return row;
    };
    hooks.evaluate = [&] {
      return evaluate_option_critic(*net, *family, plan.env_phase, phase_slots, rc.eval_episodes_per_task, rc.seed,
                                    plan.eval_stream);
    };
    hooks.save = [&](const std::string& path, nlohmann::json meta) {
      meta["structure"] = structure_json(net_config, slots);
      baseline::save_module_checkpoint(path, kCheckpointKind, *net, meta, &gen, &state);
    };
    run.run_phase(plan, learner.engine(), plan.frames_per_task / per_update, per_update, "update", hooks);
  };

  if (run.runs("train")) run_phase({"train", envs::Phase::Train, rc.train.frames_per_task, false, 0, 100, 0});
  if (run.runs("transfer"))
    run_phase({"transfer", envs::Phase::Test, rc.transfer.frames_per_task, true, 1, 101, rc.run_train ? train_updates : 0});
  nlohmann::json extra;
  extra["task_slots"] = {{"names", slots.names}, {"train", slots.train}, {"transfer", slots.test}};
  return run.finish(extra);
}

}  // namespace msol::train
