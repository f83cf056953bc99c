// MLSH's method: option learning on the training tasks with the masters re-initialised every task iteration
// (W warm-up rollouts, U joint rollouts), then transfer to the test tasks with frozen sub-policies and fresh
// masters; the run loop (train/run_loop.h) drives its learner.
#include "methods/mlsh_method.h"

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <nlohmann/json.hpp>

#include "algos/fused_optim.h"
#include "algos/stage_clock.h"
#include "io/bind.h"
#include "models/categorical.h"
#include "train/obs.h"
#include "diag/option_goals.h"
#include "diag/option_stats.h"
#include "train/run_config.h"
#include "train/run_loop.h"

namespace msol::train {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kAdamEps = 1e-5;  // as the baselines' MPI Adam that MLSH used

nlohmann::json structure_json(const algos::MlshNetConfig& c) {
  return {{"obs_dim", c.obs_dim}, {"num_actions", c.num_actions}, {"action_dim", c.action_dim},
          {"num_subpolicies", c.num_subpolicies},
          {"num_tasks", c.num_tasks}, {"hidden", c.hidden}, {"layers", c.layers},
          {"obs_norm", c.obs_norm}, {"clip_obs", c.clip_obs}};
}

algos::MlshNetConfig structure_from_json(const nlohmann::json& j) {
  algos::MlshNetConfig c;
  c.obs_dim = j.at("obs_dim");
  c.num_actions = j.at("num_actions");
  c.action_dim = j.value("action_dim", 0);  // checkpoints before continuous actions had none
  c.num_subpolicies = j.at("num_subpolicies");
  c.num_tasks = j.at("num_tasks");
  c.hidden = j.at("hidden");
  c.layers = j.at("layers");
  c.obs_norm = j.value("obs_norm", false);  // checkpoints before observation statistics had none
  c.clip_obs = j.value("clip_obs", 10.0);
  return c;
}

// The greedy MLSH policy: the master chooses at episode starts and every `duration` steps; the active
// sub-policy's most likely action (with continuous actions tanh of its mean, mapped onto the bounds).
class MlshEvalActor : public EvalActor {
 public:
  MlshEvalActor(algos::MlshPolicyImpl& policy, int duration)
      : policy_(policy), duration_(duration), unused_(at::make_generator<at::CPUGeneratorImpl>(0)) {}
  void act(const envs::VecEnv& env, int64_t* actions, float* decision, float* ended) override {
    torch::NoGradGuard no_grad;
    choose(env, decision, ended);
    const torch::Tensor a = policy_.subpolicy_logp(obs_, z_).argmax(-1).contiguous();
    std::memcpy(actions, a.data_ptr<int64_t>(), size_t(env.num_envs()) * sizeof(int64_t));
  }
  void act_continuous(const envs::VecEnv& env, float* actions, float* decision, float* ended) override {
    torch::NoGradGuard no_grad;
    choose(env, decision, ended);
    if (!bounds_) bounds_.emplace(env.spec().action_low, env.spec().action_high);
    const torch::Tensor a =
        bounds_->to_bounds(models::mode_squashed(policy_.subpolicy_gaussian(obs_, z_))).contiguous();
    std::memcpy(actions, a.data_ptr<float>(), size_t(a.numel()) * sizeof(float));
  }

 private:
  // The master's greedy choice where it chooses; obs_ and z_ then hold this step's observation and sub-policy.
  void choose(const envs::VecEnv& env, float* decision, float* ended) {
    const int n = env.num_envs(), dim = env.spec().obs_dim;
    if (!obs_.defined()) {
      obs_ = torch::zeros({n, dim});
      z_ = torch::zeros({n}, torch::kInt64);
      left_.assign(size_t(n), 0);
    }
    env.write_dense_obs(obs_.data_ptr<float>());
    if (policy_.obs_norm()) obs_.copy_(policy_.normalize(obs_));
    const torch::Tensor choice = algos::choose_subpolicies(policy_.master_logp(obs_), 0.0, true, unused_).contiguous();
    int64_t* zp = z_.data_ptr<int64_t>();
    for (int i = 0; i < n; ++i) {
      const bool start = env.episode_start()[i] != 0;
      const bool decide = start || left_[size_t(i)] <= 0;
      if (decide) {
        zp[i] = choice.data_ptr<int64_t>()[i];
        left_[size_t(i)] = duration_;
      }
      decision[i] = start ? 0.0f : 1.0f;
      ended[i] = decide ? 1.0f : 0.0f;
      --left_[size_t(i)];
    }
  }

  algos::MlshPolicyImpl& policy_;
  int duration_;
  at::Generator unused_;
  torch::Tensor obs_, z_;
  std::vector<int> left_;
  std::optional<models::ActionBounds> bounds_;
};

}  // namespace


namespace {

using MlshBinding = io::Binding<MlshSettings>;
template <class T>
using MlshField = MlshBinding::Field<T>;

// The mlsh.* keys, each bound once to its field (the default is the field's).
const MlshBinding& mlsh_binding() {
  static const MlshBinding bound = [] {
    MlshBinding b;
    b.add("mlsh.duration", &MlshSettings::duration,
          "mlsh: N, steps between the master's sub-policy choices (fixed option duration)", 1, 100000);
    b.add("mlsh.epsilon", &MlshSettings::epsilon, "mlsh: probability that a choice is a uniformly random sub-policy", 0.0,
          1.0);
    b.add("mlsh.rollout_steps", &MlshSettings::rollout_steps, "mlsh: T, steps per env per rollout", 1, 1000000);
    b.add("mlsh.warmup", MlshField<int>([](MlshSettings& s) -> int& { return s.schedule.warmup; }),
          "mlsh: W, warm-up rollouts per task iteration (masters only)", 0, 1000000);
    b.add("mlsh.joint", MlshField<int>([](MlshSettings& s) -> int& { return s.schedule.joint; }),
          "mlsh: U, joint rollouts per task iteration (masters and sub-policies)", 1, 1000000);
    b.choice<bool>("mlsh.schedule", MlshField<bool>([](MlshSettings& s) -> bool& { return s.schedule.staggered; }),
                   "mlsh: staggered = the reference's (task k's first iteration k(W+U)/tasks rollouts longer, each "
                   "master re-initialised at its own iteration's start with the masters' Adam kept, the sub-policies "
                   "stepping at every rollout on the joint tasks' rows); lockstep = every task in step (all masters "
                   "and their Adam re-initialised together, the sub-policies stepping every W+U rollouts)",
                   {{"staggered", true}, {"lockstep", false}});
    b.add("mlsh.hidden", &MlshSettings::hidden, "mlsh: width of every network's hidden layers (tanh)", 1, 65536);
    b.add("mlsh.layers", &MlshSettings::layers, "mlsh: hidden layers of every network", 0, 16);
    b.add("mlsh.gamma", MlshField<double>([](MlshSettings& s) -> double& { return s.returns.gamma; }),
          "mlsh: discount (per step for sub-policies, per decision for masters)", 0.0, 1.0);
    b.add("mlsh.gae_lambda", MlshField<double>([](MlshSettings& s) -> double& { return s.returns.lambda; }),
          "mlsh: GAE lambda", 0.0, 1.0);
    b.add("mlsh.clip", MlshField<double>([](MlshSettings& s) -> double& { return s.master_ppo.clip; }),
          "mlsh: PPO clip epsilon", 0.0, 10.0, true);
    b.add("mlsh.epochs", MlshField<int>([](MlshSettings& s) -> int& { return s.master_ppo.epochs; }),
          "mlsh: PPO epochs per update", 1, 1000);
    b.add("mlsh.master_lr", &MlshSettings::master_lr, "mlsh: Adam learning rate of the masters", 0.0, 10.0, true);
    b.add("mlsh.master_minibatch", MlshField<int64_t>([](MlshSettings& s) -> int64_t& { return s.master_ppo.minibatch_rows; }),
          "mlsh: master decisions per task per PPO minibatch", 1, 1000000);
    b.add("mlsh.subpolicy_lr", &MlshSettings::subpolicy_lr, "mlsh: Adam learning rate of the sub-policies", 0.0, 10.0,
          true);
    b.add("mlsh.subpolicy_minibatches",
          MlshField<int>([](MlshSettings& s) -> int& { return s.subpolicy_ppo.minibatches; }),
          "mlsh: PPO minibatches per epoch of each sub-policy", 1, 100000);
    b.add("mlsh.value_coef", MlshField<double>([](MlshSettings& s) -> double& { return s.master_ppo.value_coef; }),
          "mlsh: weight of the value loss (V - R)^2", 0.0, 1e6);
    b.add("mlsh.entropy", MlshField<double>([](MlshSettings& s) -> double& { return s.master_ppo.entropy_coef; }),
          "mlsh: PPO entropy bonus", 0.0, 1e3);
    b.add("mlsh.goal_episodes", &MlshSettings::diagnostic_episodes,
          "mlsh on moving-bandits and point-bandits: episodes per sub-policy of the option-goal diagnostic in summary.json", 1, 100000);
    b.then([](MlshSettings& s) {  // one key per PPO setting for both levels
      s.subpolicy_ppo.clip = s.master_ppo.clip;
      s.subpolicy_ppo.epochs = s.master_ppo.epochs;
      s.subpolicy_ppo.value_coef = s.master_ppo.value_coef;
      s.subpolicy_ppo.entropy_coef = s.master_ppo.entropy_coef;
    });
    return b;
  }();
  return bound;
}

}  // namespace

MlshSettings mlsh_settings(const io::Config& c) {
  MlshSettings s = mlsh_binding().read(c);
  s.subpolicies = int(c.get_int("model.options"));  // shared keys
  s.returns.truncation_bootstrap = c.get_bool("optim.truncation_bootstrap");
  return s;
}

MlshLearner::MlshLearner(algos::MlshPolicy policy, const envs::TaskFamily& family, envs::Phase phase, int envs_per_task,
                         const MlshSettings& settings, bool transfer, uint64_t seed, uint64_t stream, at::Generator& gen)
    : policy_(std::move(policy)), settings_(settings), transfer_(transfer),
      env_(family, phase, envs_per_task, seed, stream), gen_(gen) {
  if (policy_->config().num_tasks != env_.num_tasks())
    throw std::logic_error("mlsh learner: the policy's masters do not match the engine's tasks");
  const int n = env_.num_envs();
  rollout_.allocate(settings_.rollout_steps, n, env_.spec().obs_dim, env_.spec().action_dim);
  if (env_.continuous()) bounds_.emplace(env_.spec().action_low, env_.spec().action_high);
  z_cur_ = torch::zeros({n}, torch::kInt64);
  steps_left_ = torch::zeros({n}, torch::kInt64);
  master_entropy_ = torch::zeros({int64_t(settings_.rollout_steps) * n});
  new_master_optimizer();
  subpolicy_opt_ = std::make_unique<algos::FusedAdam>(
      policy_->subpolicy_parameters(), torch::optim::AdamOptions(settings_.subpolicy_lr).eps(kAdamEps));
  env_.reset();
}

void MlshLearner::new_master_optimizer() {
  master_opt_ = std::make_unique<algos::FusedAdam>(policy_->master_parameters(),
                                                   torch::optim::AdamOptions(settings_.master_lr).eps(kAdamEps));
}

void MlshLearner::save(CheckpointWriter& out) {
  out.optimizer("master", *master_opt_);
  out.optimizer("subpolicy", *subpolicy_opt_);
  out.engine(env_);
  out.tensor("subpolicy", z_cur_);
  out.tensor("steps_left", steps_left_);
}

void MlshLearner::load(const Checkpoint& in) {
  in.load_optimizer("master", *master_opt_);
  in.load_optimizer("subpolicy", *subpolicy_opt_);
  in.load_engine(env_);
  in.load_tensor("subpolicy", z_cur_);
  in.load_tensor("steps_left", steps_left_);
}

void MlshLearner::collect() {
  torch::NoGradGuard no_grad;
  const algos::StageScope stage(algos::Stage::Rollout);
  const int64_t n = env_.num_envs(), dim = env_.spec().obs_dim, steps = settings_.rollout_steps;
  rollout_.decision.zero_();
  rollout_.final_obs.zero_();
  master_entropy_.zero_();
  float* master_entropy = master_entropy_.data_ptr<float>();
  float* obs = rollout_.obs.data_ptr<float>();
  float* final_obs = rollout_.final_obs.data_ptr<float>();
  float* decision = rollout_.decision.data_ptr<float>();
  float* reward = rollout_.reward.data_ptr<float>();
  float* terminated = rollout_.terminated.data_ptr<float>();
  float* truncated = rollout_.truncated.data_ptr<float>();
  int64_t* z_store = rollout_.z.data_ptr<int64_t>();
  int64_t* z = z_cur_.data_ptr<int64_t>();
  int64_t* left = steps_left_.data_ptr<int64_t>();
  for (int64_t t = 0; t < steps; ++t) {
    const int64_t row0 = t * n;
    env_.write_dense_obs(obs + row0 * dim);
    const torch::Tensor obs_t = rollout_.obs[t];
    standardise(obs_t);
    // The master chooses at every episode start and then every `duration` steps: a fixed option duration.
    const uint8_t* start = env_.episode_start();
    bool any = false;
    for (int64_t i = 0; i < n; ++i) any |= start[i] || left[i] <= 0;
    if (any) {
      const torch::Tensor master_logp = policy_->master_logp(obs_t);
      const torch::Tensor choice =
          algos::choose_subpolicies(master_logp, settings_.epsilon, false, gen_).contiguous();
      const torch::Tensor entropy = (-(master_logp.exp() * master_logp).sum(-1)).contiguous();
      const int64_t* c = choice.data_ptr<int64_t>();
      const float* h = entropy.data_ptr<float>();
      for (int64_t i = 0; i < n; ++i)
        if (start[i] || left[i] <= 0) {
          z[i] = c[i];
          left[i] = settings_.duration;
          decision[row0 + i] = 1.0f;
          master_entropy[row0 + i] = h[i];
        }
    }
    for (int64_t i = 0; i < n; ++i) {
      --left[i];
      z_store[row0 + i] = z[i];
    }
    if (bounds_) {
      const models::GaussianSample a = models::sample_squashed(policy_->subpolicy_gaussian(obs_t, z_cur_), gen_);
      rollout_.a[t].copy_(a.pre_tanh);
      const torch::Tensor action = bounds_->to_bounds(a.action).contiguous();
      const algos::StageScope env_stage(algos::Stage::Env);
      env_.step(action.data_ptr<float>());
    } else {
      int64_t* a_store = rollout_.a.data_ptr<int64_t>();
      const torch::Tensor a =
          models::sample_categorical(policy_->subpolicy_logp(obs_t, z_cur_), gen_).contiguous();
      std::memcpy(a_store + row0, a.data_ptr<int64_t>(), size_t(n) * sizeof(int64_t));
      const algos::StageScope env_stage(algos::Stage::Env);
      env_.step(a_store + row0);
    }
    for (int64_t i = 0; i < n; ++i) {
      reward[row0 + i] = env_.rewards()[i];
      terminated[row0 + i] = env_.terminated()[i];
      truncated[row0 + i] = env_.truncated()[i];
      if (env_.truncated()[i]) {
        env_.write_dense_final_obs(int(i), final_obs + (row0 + i) * dim);
        if (policy_->obs_norm()) {
          const torch::Tensor row = rollout_.final_obs[t].narrow(0, i, 1);
          row.copy_(policy_->normalize(row));
        }
      }
    }
  }
  env_.write_dense_obs(rollout_.next_obs.data_ptr<float>());
  if (policy_->obs_norm()) rollout_.next_obs.copy_(policy_->normalize(rollout_.next_obs));
}

// Observation statistics (obs_norm): the sub-policies' learning phase merges this step's raw observations into
// them; every phase then stores the rows standardised (frozen statistics at transfer).
void MlshLearner::standardise(const torch::Tensor& obs_t) {
  if (!policy_->obs_norm()) return;
  if (!transfer_) policy_->observe(obs_t);
  obs_t.copy_(policy_->normalize(obs_t));
}

MlshLearner::Report MlshLearner::iterate(int64_t rollout) {
  if (settings_.schedule.staggered && !transfer_) return iterate_staggered(rollout);
  Report r;
  r.step = settings_.schedule.at(rollout, transfer_);
  if (r.step.reset_masters) {
    policy_->reset_masters(gen_);
    new_master_optimizer();
    r.masters_reset = env_.num_tasks();
  }
  r.tasks = env_.num_tasks();
  collect();
  std::optional<algos::StageScope> stage(std::in_place, algos::Stage::Forward);
  const algos::MlshTargets targets = algos::mlsh_targets(*policy_, rollout_, settings_.returns);
  stage.reset();
  if (r.step.update_masters) r.master = algos::update_masters(*policy_, targets, settings_.master_ppo, *master_opt_, gen_);
  if (r.step.update_subpolicies)
    r.subpolicy = algos::update_subpolicies(*policy_, targets, settings_.subpolicy_ppo, *subpolicy_opt_, gen_);
  r.usage = usage();
  return r;
}

// The reference's schedule: each task re-initialises its master when its own iteration starts (the masters'
// Adam carries on, as openai/mlsh's MpiAdam does), every rollout updates every master, and the sub-policies
// learn from the rows of the tasks in their joint phase. A rollout with no task in it steps the sub-policies'
// Adam on zero gradients as often as an update would (the reference's warming-up workers do), so that its
// moments decay as there.
MlshLearner::Report MlshLearner::iterate_staggered(int64_t rollout) {
  Report r;
  const int tasks = env_.num_tasks();
  r.tasks = tasks;
  std::vector<char> joint(size_t(tasks), 0);
  for (int k = 0; k < tasks; ++k) {
    const algos::MlshSchedule::Step s = settings_.schedule.at_task(rollout, k, tasks, false);
    if (s.reset_masters) {
      policy_->reset_master(k, gen_);
      ++r.masters_reset;
    }
    joint[size_t(k)] = s.update_subpolicies ? 1 : 0;
    r.step.update_subpolicies = r.step.update_subpolicies || s.update_subpolicies;
  }
  r.step.reset_masters = r.masters_reset > 0;
  collect();
  std::optional<algos::StageScope> stage(std::in_place, algos::Stage::Forward);
  const algos::MlshTargets targets = algos::mlsh_targets(*policy_, rollout_, settings_.returns, &joint);
  stage.reset();
  r.master = algos::update_masters(*policy_, targets, settings_.master_ppo, *master_opt_, gen_);
  if (r.step.update_subpolicies) {
    r.subpolicy = algos::update_subpolicies(*policy_, targets, settings_.subpolicy_ppo, *subpolicy_opt_, gen_);
  } else {
    const std::vector<torch::Tensor> params = policy_->subpolicy_parameters();
    torch::NoGradGuard no_grad;
    for (const torch::Tensor& p : params) p.mutable_grad() = torch::zeros_like(p);
    for (int k = 0; k < settings_.subpolicy_ppo.epochs * settings_.subpolicy_ppo.minibatches; ++k) subpolicy_opt_->step();
    algos::release_grads(params);
  }
  r.usage = usage();
  return r;
}

std::vector<double> MlshLearner::usage() const {
  torch::NoGradGuard no_grad;
  const int m = policy_->config().num_subpolicies;
  const torch::Tensor chosen =
      (torch::one_hot(rollout_.z, m).to(torch::kFloat) * rollout_.decision.unsqueeze(-1)).flatten(0, 1).sum(0).to(torch::kFloat64);
  const torch::Tensor usage = chosen / chosen.sum().clamp_min(1.0);
  return {usage.data_ptr<double>(), usage.data_ptr<double>() + m};
}

EvalResult evaluate_mlsh(algos::MlshPolicyImpl& policy, const envs::TaskFamily& family, envs::Phase phase,
                         int episodes_per_task, int duration, uint64_t seed, uint64_t stream) {
  MlshEvalActor actor(policy, duration);
  return evaluate(actor, family, phase, episodes_per_task, seed, stream);
}

namespace {

// The option diagnostics of MLSH: no prior to take a KL to; the master is a stochastic policy.
OptionColumnSet mlsh_option_columns(int m) { return {m, false, true}; }

// The extra metrics columns: five PPO terms per level, the number of master re-initialisations, usage, then the
// option diagnostics (not in the window: computed per rollout by OptionStats).
enum Column : size_t { kMasterTerms = 0, kSubTerms = 5, kMastersReset = 10, kUsage = 11 };
std::vector<std::string> extra_columns(int m) {
  std::vector<std::string> c = {"master_policy_loss", "master_value_loss", "master_entropy", "master_clip_fraction",
                                "master_approx_kl", "sub_policy_loss", "sub_value_loss", "sub_entropy",
                                "sub_clip_fraction", "sub_approx_kl", "masters_reset"};
  for (int k = 0; k < m; ++k) c.push_back(fmt::format("usage_{}", k));
  const std::vector<std::string> options = option_columns(mlsh_option_columns(m));
  c.insert(c.end(), options.begin(), options.end());
  return c;
}

// Means over the rollouts since the last metrics row; a level that did not update in the window logs NaN.
// Float64 tensors, so that checkpoints carry them exactly.
struct Window {
  torch::Tensor sums, counts;
  explicit Window(size_t width)
      : sums(torch::zeros({int64_t(width)}, torch::kFloat64)), counts(torch::zeros({int64_t(width)}, torch::kFloat64)) {}
  void add(size_t i, double v) {
    sums.data_ptr<double>()[i] += v;
    counts.data_ptr<double>()[i] += 1.0;
  }
  std::vector<double> take() {
    const double* s = sums.data_ptr<double>();
    const double* c = counts.data_ptr<double>();
    std::vector<double> out(size_t(sums.numel()));
    for (size_t i = 0; i < out.size(); ++i) out[i] = c[i] > 0 ? s[i] / c[i] : kNaN;
    sums.zero_();
    counts.zero_();
    return out;
  }
};

void add_report(Window& w, const MlshLearner::Report& r) {
  auto add_ppo = [&](size_t at, const algos::PpoStats& s) {
    if (s.steps == 0) return;  // this level did not learn on this rollout
    for (double v : {s.policy, s.value, s.entropy, s.clip_fraction, s.approx_kl}) w.add(at++, v);
  };
  add_ppo(kMasterTerms, r.master);
  add_ppo(kSubTerms, r.subpolicy);
  // Task iterations begun in the window over the number of tasks: a count of rounds, not a mean (lockstep: each
  // re-initialisation of every master is one).
  w.sums.data_ptr<double>()[kMastersReset] += double(r.masters_reset) / double(r.tasks);
  w.counts.data_ptr<double>()[kMastersReset] = 1.0;
  for (size_t k = 0; k < r.usage.size(); ++k) w.add(kUsage + k, r.usage[k]);
}

// The collapse measure of the sub-policies on the states of the last rollout.
OptionDistances subpolicy_distances(algos::MlshPolicyImpl& policy, const algos::MlshRollout& rollout) {
  torch::NoGradGuard no_grad;
  const int m = policy.config().num_subpolicies;
  const torch::Tensor obs = rollout.obs.flatten(0, 1);
  if (policy.config().continuous()) {
    std::vector<torch::Tensor> means, log_stds;
    for (int k = 0; k < m; ++k) {
      const models::SquashedGaussian g = policy.subpolicy_gaussian(obs, torch::full({obs.size(0)}, k, torch::kInt64));
      means.push_back(g.mean);
      log_stds.push_back(g.log_std);
    }
    const torch::Tensor mean = torch::stack(means, 1).contiguous(), log_std = torch::stack(log_stds, 1).contiguous();
    return gaussian_option_distances(mean.data_ptr<float>(), log_std.data_ptr<float>(), mean.size(0), m,
                                     int(mean.size(2)));
  }
  std::vector<torch::Tensor> probs;
  for (int k = 0; k < m; ++k)
    probs.push_back(policy.subpolicy_logp(obs, torch::full({obs.size(0)}, k, torch::kInt64)).exp());
  const torch::Tensor p = torch::stack(probs, 1).contiguous();  // [rows, m, A]
  return option_distances(p.data_ptr<float>(), p.size(0), m, int(p.size(2)));
}

// One MLSH phase for the run loop: the phase engine above, its metrics window and the run's RNG.
class MlshPhase : public Learner {
 public:
  MlshPhase(algos::MlshPolicy policy, const envs::TaskFamily& family, const RunConfig& rc, const MlshSettings& ms,
            const PhasePlan& plan, at::Generator& gen)
      : policy_(policy), family_(family), rc_(rc), ms_(ms), plan_(plan), gen_(gen),
        learner_(policy, family, plan.env_phase, rc.env.envs_per_task, ms, plan.transfer, rc.seed, plan.engine_stream,
                 gen),
        window_(size_t(kUsage + ms.subpolicies)), option_stats_(ms.subpolicies, learner_.engine().num_envs()) {}
  envs::VecEnv& engine() override { return learner_.engine(); }
  int64_t speed_cycle() const override { return plan_.transfer ? 1 : int64_t(ms_.schedule.warmup + ms_.schedule.joint); }
  void update(int64_t rollout) override {
    add_report(window_, learner_.iterate(rollout));
    const algos::MlshRollout& r = learner_.rollout();
    const torch::Tensor ended = torch::maximum(r.terminated, r.truncated).contiguous();
    option_stats_.add({r.z.size(0), r.z.data_ptr<int64_t>(), r.decision.data_ptr<float>(), ended.data_ptr<float>(),
                       nullptr, learner_.master_entropy().data_ptr<float>()});
  }
  std::vector<double> take_window(int64_t) override {
    std::vector<double> row = window_.take();
    const OptionDistances d = subpolicy_distances(*policy_, learner_.rollout());
    report_ = {option_stats_.take(), d.closest, d.mean_tv};
    const std::vector<double> options =
        option_row(mlsh_option_columns(ms_.subpolicies), report_, rc_.collapse_threshold);
    row.insert(row.end(), options.begin(), options.end());
    return row;
  }
  const OptionReport* option_report() const override { return &report_; }
  std::string non_finite() const override {
    const double* s = window_.sums.data_ptr<double>();
    const std::vector<std::string> names = extra_columns(ms_.subpolicies);
    for (size_t i = 0; i < size_t(window_.sums.numel()); ++i)
      if (!std::isfinite(s[i])) return names[i];
    return "";
  }
  EvalResult evaluate() override {
    return evaluate_mlsh(*policy_, family_, plan_.env_phase, rc_.eval_episodes_per_task, ms_.duration, rc_.seed,
                         plan_.eval_stream);
  }
  void save(CheckpointWriter& out) override {
    out.rng(gen_);
    learner_.save(out);
    out.tensor("window_sums", window_.sums);
    out.tensor("window_counts", window_.counts);
    out.tensor("option_stats", torch::tensor(option_stats_.state(), torch::kFloat64));
  }
  void load(const Checkpoint& in) override {
    learner_.load(in);
    in.load_tensor("window_sums", window_.sums);
    in.load_tensor("window_counts", window_.counts);
    torch::Tensor saved = torch::zeros({int64_t(option_stats_.state().size())}, torch::kFloat64);
    in.load_tensor("option_stats", saved);
    option_stats_.set_state({saved.data_ptr<double>(), saved.data_ptr<double>() + saved.numel()});
  }

 private:
  algos::MlshPolicy policy_;
  const envs::TaskFamily& family_;
  const RunConfig& rc_;
  const MlshSettings& ms_;
  PhasePlan plan_;
  at::Generator& gen_;
  MlshLearner learner_;
  Window window_;
  OptionStats option_stats_;
  OptionReport report_;
};

class MlshMethod : public Method {
 public:
  explicit MlshMethod(const MethodContext& ctx)
      : rc_(ctx.rc), family_(ctx.family), ms_(mlsh_settings(ctx.config)),
        gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(ctx.rc.seed, 7919))) {}

  std::vector<std::string> metric_columns() const override { return extra_columns(ms_.subpolicies); }
  void check_from(bool has_from) const override { require_trained_for_transfer(rc_, has_from); }

  void init(Start how, const Checkpoint* c, const std::string& label) override {
    const envs::EnvSpec& es = family_.spec();
    const int train_tasks = int(family_.tasks(envs::Phase::Train).size());
    const algos::MlshNetConfig net{es.obs_dim,  es.num_actions, ms_.subpolicies, train_tasks, ms_.hidden,
                                   ms_.layers,  es.action_dim,  rc_.normalize.obs,  rc_.normalize.clip_obs};
    if (how == Start::Fresh) {
      policy_ = algos::MlshPolicy(net, gen_);
      return;
    }
    algos::MlshNetConfig saved;
    try {
      saved = structure_from_json(c->structure());
    } catch (const std::exception& e) {
      throw std::runtime_error(fmt::format("{}: checkpoint '{}' is not an MLSH checkpoint: {}", label, c->path(), e.what()));
    }
    if (saved.obs_dim != net.obs_dim || saved.num_actions != net.num_actions || saved.action_dim != net.action_dim ||
        saved.num_subpolicies != net.num_subpolicies || saved.hidden != net.hidden || saved.layers != net.layers ||
        saved.obs_norm != net.obs_norm)
      throw std::runtime_error(fmt::format("{}: the checkpoint's networks (obs_dim {}, actions {}, action_dim {}, "
                                           "sub-policies {}, {}x{}, normalize.obs = {}) do not fit this config", label,
                                           saved.obs_dim, saved.num_actions, saved.action_dim, saved.num_subpolicies,
                                           saved.layers, saved.hidden, saved.obs_norm));
    policy_ = algos::MlshPolicy(saved, gen_);
    c->load_model(*policy_);
    if (how == Start::Resume) c->load_rng(gen_);  // the run's one RNG continues; --from keeps this run's
  }

  torch::nn::Module& model() override { return *policy_; }
  nlohmann::json structure() const override { return structure_json(policy_->config()); }

  // Hard options: the sub-policies are kept as they are; fresh masters learn the test tasks.
  void before_transfer() override { policy_->replace_masters(int(family_.tasks(envs::Phase::Test).size()), gen_); }

  std::unique_ptr<Learner> learner(const PhasePlan& plan) override {
    return std::make_unique<MlshPhase>(policy_, family_, rc_, ms_, plan, gen_);
  }
  int64_t frames_per_update(const PhasePlan&) const override {
    return int64_t(rc_.env.envs_per_task) * ms_.rollout_steps;
  }

  nlohmann::json summary_extra(const RunSummary& summary) override {
    nlohmann::json extra;
    extra["subpolicy_goals"] = nullptr;
    if (summary.train) {
      const int64_t per_iteration = ms_.schedule.warmup + ms_.schedule.joint;
      extra["train_iterations"] = double(summary.train->updates) / double(per_iteration);
      extra["train_ends_at_iteration_position"] = summary.train->updates % per_iteration;
    }
    // Sub-policies never change at transfer, so the goals after the run are those after option learning.
    std::optional<std::vector<OptionGoal>> goals;
    if (rc_.env.family == "moving-bandits")
      goals = moving_bandits_option_goals(mlsh_subpolicy_actor(*policy_), ms_.subpolicies, ms_.diagnostic_episodes,
                                          rc_.env.family_settings.time_limit, rc_.env.family_settings.plus_action,
                                          rc_.seed, 200);
    if (rc_.env.family == "point-bandits") {
      const models::ActionBounds bounds(family_.spec().action_low, family_.spec().action_high);
      goals = point_bandits_option_goals(mlsh_continuous_subpolicy_actor(*policy_, bounds), ms_.subpolicies,
                                         ms_.diagnostic_episodes, rc_.env.family_settings.time_limit, rc_.seed, 200);
    }
    if (goals) {
      extra["subpolicy_goals"] = option_goals_json(*goals);
      if (ms_.subpolicies >= 2) extra["option_goal_verdict"] = option_goal_verdict_json(option_goal_verdict(*goals));
    }
    extra["mlsh"] = {{"subpolicies", ms_.subpolicies}, {"duration", ms_.duration}, {"rollout_steps", ms_.rollout_steps},
                     {"frames_per_rollout", int64_t(rc_.env.envs_per_task) * ms_.rollout_steps},
                     {"warmup", ms_.schedule.warmup}, {"joint", ms_.schedule.joint}};
    return extra;
  }

 private:
  const RunConfig& rc_;
  const envs::TaskFamily& family_;
  MlshSettings ms_;
  at::Generator gen_;
  algos::MlshPolicy policy_{nullptr};
};

}  // namespace

void check_mlsh(const io::Config& config, const RunConfig& rc) {
  if (rc.ppo.enabled)
    throw io::ConfigError("optim.method = \"ppo\" applies to msol, distral and flat; algo = \"mlsh\" has its own "
                          "optimiser settings: remove optim.method");
  const int64_t frames_per_rollout = int64_t(rc.env.envs_per_task) * config.get_int("mlsh.rollout_steps");
  for (const auto& [name, frames, on] : {std::tuple{"train", rc.train.frames_per_task, rc.run_train},
                                         std::tuple{"transfer", rc.transfer.frames_per_task, rc.run_transfer}})
    if (on && frames < frames_per_rollout)
      throw io::ConfigError(fmt::format("{}.frames_per_task = {} is less than one MLSH rollout ({} frames per task = "
                                        "env.envs_per_task x mlsh.rollout_steps); raise it", name, frames,
                                        frames_per_rollout));
}

std::unique_ptr<Method> make_mlsh_method(const MethodContext& ctx) { return std::make_unique<MlshMethod>(ctx); }

void add_mlsh_keys(io::ConfigSchema& schema) { mlsh_binding().add_to(schema); }

}  // namespace msol::train
