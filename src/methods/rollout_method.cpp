// The run loop's Method and Learner for a RolloutPolicy: n-step rollouts over every env of the phase, the
// policy's update, the window of its columns, checkpoints of RNG, engine, window and the policy's own state,
// and the greedy evaluation through an actor with its own generator.
#include "methods/rollout_method.h"

#include "algos/fused_optim.h"
#include "algos/running_norm.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "envs/env.h"
#include "train/run_loop.h"

namespace msol::train {
namespace {

// The generator the policy's networks start from and the run's sampling RNG: separate streams of the run seed.
constexpr uint64_t kInitStream = 4211, kRunStream = 4213, kEvalStream = 4217;

torch::Tensor dense_obs(const envs::VecEnv& env) {
  torch::Tensor out = torch::empty({env.num_envs(), env.spec().obs_dim});
  env.write_dense_obs(out.data_ptr<float>());
  return out;
}

torch::Tensor episode_starts(const envs::VecEnv& env) {
  torch::Tensor out = torch::empty({env.num_envs()});
  for (int i = 0; i < env.num_envs(); ++i) out.data_ptr<float>()[i] = env.episode_start()[i] ? 1.0f : 0.0f;
  return out;
}

torch::Tensor task_of_envs(const envs::VecEnv& env) {
  torch::Tensor t = torch::empty({env.num_envs()}, torch::kInt64);
  for (int i = 0; i < env.num_envs(); ++i) t.data_ptr<int64_t>()[i] = env.task_of(i);
  return t;
}

// Actions of the policy, checked: one int64 in [0, num_actions) per env, or for a continuous family one row of
// action_dim floats per env (their values are the environment's to check: it names the env and the component).
torch::Tensor checked_actions(torch::Tensor a, const envs::VecEnv& env) {
  if (env.continuous()) {
    const int64_t dim = env.spec().action_dim;
    if (a.dim() != 2 || a.size(0) != env.num_envs() || a.size(1) != dim || a.scalar_type() != torch::kFloat)
      throw std::logic_error(fmt::format("RolloutPolicy::act must return float [{}, {}], got {} {}", env.num_envs(),
                                         dim, std::string(c10::toString(a.scalar_type())), fmt::join(a.sizes(), "x")));
    return a.contiguous();
  }
  if (a.dim() != 1 || a.size(0) != env.num_envs() || a.scalar_type() != torch::kInt64)
    throw std::logic_error(fmt::format("RolloutPolicy::act must return int64 [{}], got {} {}", env.num_envs(),
                                       std::string(c10::toString(a.scalar_type())), fmt::join(a.sizes(), "x")));
  a = a.contiguous();
  const int64_t* p = a.data_ptr<int64_t>();
  for (int i = 0; i < env.num_envs(); ++i)
    if (p[i] < 0 || p[i] >= env.spec().num_actions)
      throw std::logic_error(fmt::format("RolloutPolicy::act: action {} of env {} is outside [0, {})", p[i], i,
                                         env.spec().num_actions));
  return a;
}

class PolicyActor : public EvalActor {
 public:
  PolicyActor(RolloutPolicy& policy, at::Generator& gen) : policy_(policy), gen_(gen) {}
  void act(const envs::VecEnv& env, int64_t* actions, float* decision, float* ended) override {
    const torch::Tensor a = act(env, decision, ended);
    std::copy_n(a.data_ptr<int64_t>(), a.numel(), actions);
  }
  void act_continuous(const envs::VecEnv& env, float* actions, float* decision, float* ended) override {
    const torch::Tensor a = act(env, decision, ended);
    std::copy_n(a.data_ptr<float>(), a.numel(), actions);
  }

 private:
  torch::Tensor act(const envs::VecEnv& env, float* decision, float* ended) {
    torch::NoGradGuard no_grad;
    if (!tasks_.defined() || tasks_.size(0) != env.num_envs()) tasks_ = task_of_envs(env);
    const torch::Tensor obs = dense_obs(env), start = episode_starts(env);
    torch::Tensor a = checked_actions(policy_.act({obs, tasks_, start, true}, gen_), env);
    policy_.evaluation_flags(decision, ended, env.num_envs());
    return a;
  }

  RolloutPolicy& policy_;
  at::Generator& gen_;
  torch::Tensor tasks_;  // the evaluation engine's tasks per env
};

class RolloutLearner : public Learner {
 public:
  RolloutLearner(RolloutPolicy& policy, const envs::TaskFamily& family, const RunConfig& rc, const PhasePlan& plan,
                 at::Generator& gen)
      : policy_(policy), family_(family), rc_(rc), plan_(plan), gen_(gen),
        env_(family, plan.env_phase, rc.env.envs_per_task, rc.seed, plan.engine_stream),
        columns_(policy.update_columns()), window_(columns_.size(), 0.0) {
    const int64_t s = rc.optim.n_steps, n = env_.num_envs(), d = env_.spec().obs_dim;
    r_.obs = torch::zeros({s, n, d});
    r_.final_obs = torch::zeros({s, n, d});
    r_.actions = env_.continuous() ? torch::zeros({s, n, int64_t(env_.spec().action_dim)})
                                   : torch::zeros({s, n}, torch::kInt64);
    for (torch::Tensor* t : {&r_.rewards, &r_.done, &r_.terminated}) *t = torch::zeros({s, n});
    r_.tasks = task_of_envs(env_);
    start_ = torch::zeros({n});
    env_.reset();
  }

  envs::VecEnv& engine() override { return env_; }

  void update(int64_t u) override {
    policy_.before_rollout(u);
    rollout();
    const std::vector<double> values = policy_.update(r_);
    if (values.size() != columns_.size())
      throw std::logic_error(fmt::format("RolloutPolicy::update returned {} values for its {} update_columns()",
                                         values.size(), columns_.size()));
    for (size_t k = 0; k < values.size(); ++k) window_[k] += values[k];
  }

  std::vector<double> take_window(int64_t updates) override {
    std::vector<double> row;
    for (double& v : window_) {
      row.push_back(v / double(std::max<int64_t>(updates, 1)));
      v = 0.0;
    }
    const OptionColumnSet options = policy_.option_column_set();
    if (options.options > 0) {
      report_ = policy_.take_option_report();
      const std::vector<double> o = option_row(options, report_, rc_.collapse_threshold);
      row.insert(row.end(), o.begin(), o.end());
    }
    return row;
  }

  const OptionReport* option_report() const override {
    return policy_.option_column_set().options > 0 ? &report_ : nullptr;
  }

  std::string non_finite() const override {
    for (size_t k = 0; k < window_.size(); ++k)
      if (!std::isfinite(window_[k])) return columns_[k];
    return "";
  }

  EvalResult evaluate() override {
    // Its own generator, from the same seed at every evaluation: a stochastic policy's evaluation repeats, and
    // draws nothing from the run's RNG.
    at::Generator eval_gen = at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc_.seed, kEvalStream));
    PolicyActor actor(policy_, eval_gen);
    return train::evaluate(actor, family_, plan_.env_phase, rc_.eval_episodes_per_task, rc_.seed, plan_.eval_stream);
  }

  void save(CheckpointWriter& out) override {
    out.rng(gen_);
    out.engine(env_);
    out.tensor("window", torch::tensor(window_, torch::kFloat64));
    policy_.save(out);
  }

  void load(const Checkpoint& in) override {  // the RNG is the method's (loaded with the networks on resume)
    in.load_engine(env_);
    torch::Tensor w = torch::zeros({int64_t(window_.size())}, torch::kFloat64);
    in.load_tensor("window", w);
    for (size_t k = 0; k < window_.size(); ++k) window_[k] = w.data_ptr<double>()[k];
    policy_.load(in);
  }

 private:
  void rollout() {
    const int64_t n = env_.num_envs(), d = env_.spec().obs_dim;
    r_.final_obs.zero_();
    for (int64_t t = 0; t < rc_.optim.n_steps; ++t) {
      torch::Tensor obs = r_.obs[t];
      env_.write_dense_obs(obs.data_ptr<float>());
      for (int64_t i = 0; i < n; ++i) start_.data_ptr<float>()[i] = env_.episode_start()[i] ? 1.0f : 0.0f;
      torch::Tensor a;
      {
        torch::NoGradGuard no_grad;
        a = checked_actions(policy_.act({obs, r_.tasks, start_, false}, gen_), env_);
      }
      r_.actions[t].copy_(a);
      if (env_.continuous())
        env_.step(a.data_ptr<float>());
      else
        env_.step(a.data_ptr<int64_t>());
      float* reward = r_.rewards[t].data_ptr<float>();
      float* done = r_.done[t].data_ptr<float>();
      float* terminated = r_.terminated[t].data_ptr<float>();
      for (int64_t i = 0; i < n; ++i) {
        reward[i] = env_.rewards()[i];
        terminated[i] = env_.terminated()[i] ? 1.0f : 0.0f;
        done[i] = env_.terminated()[i] || env_.truncated()[i] ? 1.0f : 0.0f;
        if (done[i] != 0.0f) env_.write_dense_final_obs(int(i), r_.final_obs[t].data_ptr<float>() + i * d);
      }
    }
    r_.next_obs = dense_obs(env_);
  }

  RolloutPolicy& policy_;
  const envs::TaskFamily& family_;
  const RunConfig& rc_;
  PhasePlan plan_;
  at::Generator& gen_;
  envs::VecEnv env_;
  std::vector<std::string> columns_;
  std::vector<double> window_;  // sums of update()'s values since the last row
  Rollout r_;
  torch::Tensor start_;  // float [N]: this step's episode starts
  OptionReport report_;  // options: the last row's
};

class RolloutMethod : public Method {
 public:
  RolloutMethod(const MethodContext& ctx, std::string name, const PolicyFactory& factory)
      : rc_(ctx.rc), family_(ctx.family), name_(std::move(name)),
        gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(ctx.rc.seed, kRunStream))) {
    shape_.obs_dim = family_.spec().obs_dim;
    shape_.num_actions = family_.spec().num_actions;
    shape_.action_dim = family_.spec().action_dim;
    shape_.action_low = family_.spec().action_low;
    shape_.action_high = family_.spec().action_high;
    shape_.train_tasks = int(family_.tasks(envs::Phase::Train).size());
    shape_.test_tasks = int(family_.tasks(envs::Phase::Test).size());
    at::Generator init = at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(ctx.rc.seed, kInitStream));
    policy_ = factory(ctx, shape_, init);
    if (!policy_) throw std::logic_error("the PolicyFactory of algo = \"" + name_ + "\" made no policy");
  }

  std::vector<std::string> metric_columns() const override {
    std::vector<std::string> c = policy_->update_columns();
    const OptionColumnSet options = policy_->option_column_set();
    if (options.options > 0) {
      const std::vector<std::string> o = option_columns(options);
      c.insert(c.end(), o.begin(), o.end());
    }
    return c;
  }
  // --from starts the networks from a trained run: optional unless the policy transfers what training learnt.
  void check_from(bool has_from) const override {
    if (policy_->transfer_needs_training()) require_trained_for_transfer(rc_, has_from);
  }

  void init(Start how, const Checkpoint* c, const std::string& label) override {
    if (how == Start::Fresh || c == nullptr) return;
    if (how == Start::Resume && c->structure().value("transfer_prepared", false) && !prepared_) before_transfer();
    if (c->structure() != structure())
      throw std::runtime_error(fmt::format("{}: the checkpoint's networks {} do not fit this config's {}", label,
                                           c->structure().dump(), structure().dump()));
    c->load_model(policy_->model());
    if (how == Start::Resume) c->load_rng(gen_);  // the run's RNG continues; --from keeps this run's own
  }

  torch::nn::Module& model() override { return policy_->model(); }

  nlohmann::json structure() const override {
    nlohmann::json parameters = nlohmann::json::array();
    for (const auto& p : policy_->model().named_parameters()) parameters.push_back({p.key(), p.value().sizes().vec()});
    nlohmann::json s = {{"method", name_},
                        {"obs_dim", shape_.obs_dim},
                        {"num_actions", shape_.num_actions},
                        {"train_tasks", shape_.train_tasks},
                        {"test_tasks", shape_.test_tasks},
                        {"parameters", parameters},
                        {"transfer_prepared", prepared_}};
    if (shape_.action_dim > 0) s["action_dim"] = shape_.action_dim;  // only then: older checkpoints keep fitting
    return s;
  }

  void before_transfer() override {
    policy_->before_transfer(shape_.test_tasks);
    prepared_ = true;
  }

  std::unique_ptr<Learner> learner(const PhasePlan& plan) override {
    return std::make_unique<RolloutLearner>(*policy_, family_, rc_, plan, gen_);
  }
  int64_t frames_per_update(const PhasePlan&) const override {
    return int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps;
  }
  nlohmann::json summary_extra(const RunSummary&) override { return policy_->summary_extra(); }

 private:
  const RunConfig& rc_;
  const envs::TaskFamily& family_;
  std::string name_;
  PolicyShape shape_;
  at::Generator gen_;
  std::unique_ptr<RolloutPolicy> policy_;
  bool prepared_ = false;  // before_transfer() was called: the networks are the transfer phase's
};

}  // namespace

void load_inspected_model(const Checkpoint& checkpoint, torch::nn::Module& model) {
  try {
    checkpoint.load_model(model);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' does not fit the run's config: {}", checkpoint.path(), e.what()));
  }
}

std::unique_ptr<torch::optim::Optimizer> phase_optimizer(const RunConfig& rc, const std::vector<torch::Tensor>& params,
                                                         double lr) {
  // FusedAdam: torch's Adam bit for bit (algos/fused_optim.h), one pass per parameter.
  if (rc.ppo.enabled) return std::make_unique<algos::FusedAdam>(params, torch::optim::AdamOptions(lr).eps(rc.ppo.adam_eps));
  return std::make_unique<torch::optim::RMSprop>(
      params, torch::optim::RMSpropOptions(lr).alpha(rc.optim.rms_alpha).eps(rc.optim.rms_eps));
}

std::unique_ptr<Method> make_rollout_method(const MethodContext& ctx, const std::string& name, PolicyFactory factory) {
  return std::make_unique<RolloutMethod>(ctx, name, factory);
}

torch::Tensor scaled_rewards(algos::RewardScaler* scaler, const Rollout& r) {
  if (!scaler) return r.rewards;
  torch::Tensor rewards = r.rewards.clone().contiguous();
  const torch::Tensor done = r.done.contiguous();
  const int64_t s = rewards.size(0), n = rewards.size(1);
  for (int64_t t = 0; t < s; ++t) scaler->scale(rewards.data_ptr<float>() + t * n, done.data_ptr<float>() + t * n);
  return rewards;
}

}  // namespace msol::train
