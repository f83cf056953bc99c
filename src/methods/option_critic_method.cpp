// Option-Critic's method: A2C-style option learning on the training tasks with the task id as input, then
// training on the test tasks (new task-id slots for unseen tasks); the run loop (train/run_loop.h) drives its
// learner.
#include "methods/option_critic_method.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <nlohmann/json.hpp>

#include "algos/fused_optim.h"
#include "algos/returns.h"
#include "algos/stage_clock.h"
#include "diag/option_stats.h"
#include "io/bind.h"
#include "train/obs.h"
#include "train/run_loop.h"

namespace msol::train {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

nlohmann::json structure_json(const models::OptionCriticNetConfig& c, const TaskSlots& slots) {
  return {{"obs_dim", c.obs_dim}, {"task_slots", c.task_slots}, {"num_options", c.num_options},
          {"num_actions", c.num_actions}, {"hidden", c.hidden}, {"hidden2", c.hidden2}, {"slot_names", slots.names}};
}

// The greedy Option-Critic policy with the task id of each env's task.
class OptionCriticEvalActor : public EvalActor {
 public:
  OptionCriticEvalActor(models::OptionCriticNetImpl& net, const std::vector<int64_t>& slots)
      : net_(net), slots_(slots), unused_(at::make_generator<at::CPUGeneratorImpl>(0)) {}
  void act(const envs::VecEnv& env, int64_t* actions, float* decision, float* ended) override {
    torch::NoGradGuard no_grad;
    const int n = env.num_envs(), dim = env.spec().obs_dim, m = net_.config().num_options;
    if (!obs_.defined()) {
      std::vector<int64_t> per_env;
      for (int i = 0; i < n; ++i) per_env.push_back(slots_[size_t(env.task_of(i))]);
      slot_ = torch::tensor(per_env, torch::kInt64);
      obs_ = torch::zeros({n, dim});
      z_cur_ = torch::full({n}, m, torch::kInt64);
    }
    env.write_dense_obs(obs_.data_ptr<float>());
    const torch::Tensor start = flags_view(env.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
    const algos::OptionCriticDecision d =
        algos::option_critic_decide(net_.forward(obs_, slot_), z_prev, start, 0.0, true, unused_);
    std::memcpy(actions, d.a.contiguous().data_ptr<int64_t>(), size_t(n) * sizeof(int64_t));
    const torch::Tensor b = d.b.contiguous();
    for (int i = 0; i < n; ++i) {
      decision[i] = env.episode_start()[i] ? 0.0f : 1.0f;
      ended[i] = b.data_ptr<float>()[i];
    }
    z_cur_ = d.z;
  }

 private:
  models::OptionCriticNetImpl& net_;
  std::vector<int64_t> slots_;
  at::Generator unused_;
  torch::Tensor slot_, obs_, z_cur_;
};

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

namespace {

// The oc.* keys, each bound once to its field of algos::OptionCriticSettings (the default is the field's).
const io::Binding<algos::OptionCriticSettings>& oc_binding() {
  using S = algos::OptionCriticSettings;
  static const io::Binding<S> bound = [] {
    io::Binding<S> b;
    b.add("oc.epsilon", &S::epsilon,
          "option-critic: epsilon-greedy over options (also in V = (1-eps) max Q + eps mean Q)", 0.0, 1.0);
    b.add("oc.xi", &S::xi, "option-critic: termination regulariser xi in beta (Q(s,o) - V(s) + xi)", 0.0, 1e3);
    b.add("oc.entropy", &S::entropy, "option-critic: entropy bonus of the intra-option policies", 0.0, 1e3);
    return b;
  }();
  return bound;
}

// Where the transfer phase starts: the trained network (the paper's Option-Critic) or a fresh one, the ablation
// that tells what the trained network brings to the unseen tasks.
struct OcStart {
  bool scratch = false;
};
const io::Binding<OcStart>& oc_start_binding() {
  static const io::Binding<OcStart> bound = [] {
    io::Binding<OcStart> b;
    b.choice<bool>("oc.start", [](OcStart& s) -> bool& { return s.scratch; },
                   "option-critic transfer: trained = the network of the option-learning phase (or --from); scratch "
                   "= a fresh network learns the test tasks (phases = \"transfer\", no --from)",
                   {{"trained", false}, {"scratch", true}});
    return b;
  }();
  return bound;
}

}  // namespace

OptionCriticLearnerSettings option_critic_settings(const io::Config& c, const RunConfig& rc, bool transfer) {
  OptionCriticLearnerSettings s;
  s.oc = oc_binding().read(c);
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
  opt_ = std::make_unique<algos::FusedRmsprop>(
      net_->parameters(),
      torch::optim::RMSpropOptions(settings_.lr).alpha(settings_.rms_alpha).eps(settings_.rms_eps));
  env_.reset();
}

void OptionCriticLearner::save(CheckpointWriter& out) {
  out.optimizer("rmsprop", *opt_);
  out.engine(env_);
  out.tensor("option", z_cur_);
  out.tensor("final_obs", final_obs_buf_);
}

void OptionCriticLearner::load(const Checkpoint& in) {
  in.load_optimizer("rmsprop", *opt_);
  in.load_engine(env_);
  in.load_tensor("option", z_cur_);
  in.load_tensor("final_obs", final_obs_buf_);
}

void OptionCriticLearner::rollout() {
  torch::NoGradGuard no_grad;
  const algos::StageScope stage(algos::Stage::Rollout);
  const int64_t n = env_.num_envs(), dim = env_.spec().obs_dim;
  const int m = net_->config().num_options;
  const double eps = settings_.oc.epsilon;
  for (int64_t t = 0; t < settings_.n_steps; ++t) {
    env_.write_dense_obs(obs_[t].data_ptr<float>());
    const torch::Tensor start = flags_view(env_.episode_start(), n);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(z_cur_, m), z_cur_);
    const models::OptionCriticOutput out = net_->forward(obs_[t], slots_);
    const algos::OptionCriticDecision d = algos::option_critic_decide(out, z_prev, start, eps, false, gen_);
    const torch::Tensor a = d.a.contiguous();
    {
      const algos::StageScope env_stage(algos::Stage::Env);
      env_.step(a.data_ptr<int64_t>());
    }
    torch::Tensor reward = torch::from_blob(const_cast<float*>(env_.rewards()), {n}, torch::kFloat).clone();
    const torch::Tensor truncated = flags_view(env_.truncated(), n);
    bool any_truncated = false;
    for (int64_t i = 0; i < n; ++i)
      if (env_.truncated()[i]) {
        any_truncated = true;
        env_.write_dense_final_obs(int(i), final_obs_buf_.data_ptr<float>() + i * dim);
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
  env_.write_dense_obs(next_obs_.data_ptr<float>());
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
  std::optional<algos::StageScope> stage(std::in_place, algos::Stage::Forward);
  const torch::Tensor returns = algos::n_step_returns(reward_, done_, bootstrap, settings_.gamma);
  const models::OptionCriticOutput out = net_->forward(obs_.view({steps * n, dim}), row_slots_);
  algos::OptionCriticBatch batch{z_prev_.view({-1}), z_.view({-1}), a_.view({-1}), mask_.view({-1}), returns.view({-1})};
  const algos::OptionCriticLoss loss = algos::option_critic_loss(out, batch, settings_.oc);
  stage.emplace(algos::Stage::Backward);
  opt_->zero_grad();
  loss.total.backward();
  stage.emplace(algos::Stage::Optimizer);
  torch::nn::utils::clip_grad_norm_(net_->parameters(), settings_.max_grad_norm);
  opt_->step();
  stage.reset();
  torch::NoGradGuard no_grad;
  const torch::Tensor head = torch::stack({loss.critic.detach(), loss.policy.detach(), loss.termination.detach(),
                                           loss.entropy.detach(), (b_ * mask_).sum(), mask_.sum()});
  return torch::cat({head.to(torch::kFloat64), torch::one_hot(z_.view({-1}), m).sum(0).to(torch::kFloat64)});
}

EvalResult evaluate_option_critic(models::OptionCriticNetImpl& net, const envs::TaskFamily& family, envs::Phase phase,
                                  const std::vector<int64_t>& slots, int episodes_per_task, uint64_t seed,
                                  uint64_t stream) {
  OptionCriticEvalActor actor(net, slots);
  return evaluate(actor, family, phase, episodes_per_task, seed, stream);
}

namespace {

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


const std::vector<std::string>& window_names() {
  static const std::vector<std::string> names = {"value_loss", "policy_loss", "termination_loss", "entropy",
                                                 "terminations", "decisions"};
  return names;
}

// The option diagnostics of Option-Critic: no prior to take a KL to; its epsilon-greedy choice over Q has no
// entropy worth reporting.
OptionColumnSet oc_option_columns(int m) { return {m, false, false}; }

// The collapse measure of the intra-option policies on the states of the last rollout (with their task ids).
OptionDistances intra_option_distances(models::OptionCriticNetImpl& net, const OptionCriticLearner::RolloutView& r) {
  torch::NoGradGuard no_grad;
  const torch::Tensor probs = net.forward(r.obs.flatten(0, 1), r.row_slots).action_logp.exp().contiguous();
  return option_distances(probs.data_ptr<float>(), probs.size(0), int(probs.size(1)), int(probs.size(2)));
}

// One Option-Critic phase for the run loop: the phase engine above, its metrics window and the run's RNG.
class OptionCriticPhase : public Learner {
 public:
  OptionCriticPhase(models::OptionCriticNet net, const envs::TaskFamily& family, const io::Config& config,
                    const RunConfig& rc, const TaskSlots& slots, const PhasePlan& plan, at::Generator& gen)
      : net_(net), family_(family), rc_(rc), plan_(plan), gen_(gen), slots_(plan.transfer ? slots.test : slots.train),
        m_(rc.model.options),
        learner_(net, family, plan.env_phase, rc.env.envs_per_task, slots_,
                 option_critic_settings(config, rc, plan.transfer), rc.seed, plan.engine_stream, gen),
        window_(torch::zeros({OptionCriticLearner::kStatSlots + m_}, torch::kFloat64)),
        option_stats_(m_, learner_.engine().num_envs()) {}
  envs::VecEnv& engine() override { return learner_.engine(); }
  void update(int64_t) override {
    window_ += learner_.update();
    const OptionCriticLearner::RolloutView r = learner_.last_rollout();
    option_stats_.add({r.z.size(0), r.z.data_ptr<int64_t>(), r.b.data_ptr<float>(), r.done.data_ptr<float>(), nullptr,
                       nullptr});
  }
  std::vector<double> take_window(int64_t updates) override {
    std::vector<double> row = window_row(window_, updates, m_);
    window_.zero_();
    const OptionDistances d = intra_option_distances(*net_, learner_.last_rollout());
    report_ = {option_stats_.take(), d.closest, d.mean_tv};
    const std::vector<double> options = option_row(oc_option_columns(m_), report_, rc_.collapse_threshold);
    row.insert(row.end(), options.begin(), options.end());
    return row;
  }
  const OptionReport* option_report() const override { return &report_; }
  std::string non_finite() const override {
    const double* v = window_.data_ptr<double>();
    for (int64_t k = 0; k < window_.numel(); ++k)
      if (!std::isfinite(v[k]))
        return k < OptionCriticLearner::kStatSlots ? window_names()[size_t(k)]
                                                   : fmt::format("usage_{}", k - OptionCriticLearner::kStatSlots);
    return "";
  }
  EvalResult evaluate() override {
    return evaluate_option_critic(*net_, family_, plan_.env_phase, slots_, rc_.eval_episodes_per_task, rc_.seed,
                                  plan_.eval_stream);
  }
  void save(CheckpointWriter& out) override {
    out.rng(gen_);
    learner_.save(out);
    out.tensor("window", window_);
    out.tensor("option_stats", torch::tensor(option_stats_.state(), torch::kFloat64));
  }
  void load(const Checkpoint& in) override {
    learner_.load(in);
    in.load_tensor("window", window_);
    torch::Tensor saved = torch::zeros({int64_t(option_stats_.state().size())}, torch::kFloat64);
    in.load_tensor("option_stats", saved);
    option_stats_.set_state({saved.data_ptr<double>(), saved.data_ptr<double>() + saved.numel()});
  }

 private:
  models::OptionCriticNet net_;
  const envs::TaskFamily& family_;
  const RunConfig& rc_;
  PhasePlan plan_;
  at::Generator& gen_;
  std::vector<int64_t> slots_;
  int m_;
  OptionCriticLearner learner_;
  torch::Tensor window_;
  OptionStats option_stats_;
  OptionReport report_;
};

class OptionCriticMethod : public Method {
 public:
  explicit OptionCriticMethod(const MethodContext& ctx)
      : config_(ctx.config), rc_(ctx.rc), family_(ctx.family), slots_(task_slots(ctx.family)),
        gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(ctx.rc.seed, 7919))),
        scratch_(oc_start_binding().read(ctx.config).scratch) {
    const envs::EnvSpec& es = family_.spec();
    net_config_ = {es.obs_dim, slots_.count(), rc_.model.options, es.num_actions, rc_.model.hidden, rc_.model.hidden2};
  }

  std::vector<std::string> metric_columns() const override {
    std::vector<std::string> c = {"value_loss", "policy_loss", "termination_loss", "entropy", "termination_rate"};
    for (int k = 0; k < rc_.model.options; ++k) c.push_back(fmt::format("usage_{}", k));
    const std::vector<std::string> options = option_columns(oc_option_columns(rc_.model.options));
    c.insert(c.end(), options.begin(), options.end());
    return c;
  }
  void check_from(bool has_from) const override {
    if (!scratch_) return require_trained_for_transfer(rc_, has_from);
    if (rc_.run_train)
      throw io::ConfigError("oc.start = \"scratch\" learns the test tasks with a fresh network and no option "
                            "learning: set phases = \"transfer\" (--set phases=transfer)");
    if (has_from)
      throw io::ConfigError("oc.start = \"scratch\" starts from a fresh network: drop --from, or set oc.start = "
                            "\"trained\" to transfer the trained one");
  }

  void init(Start how, const Checkpoint* c, const std::string& label) override {
    net_ = models::OptionCriticNet(net_config_, gen_);
    if (how == Start::Fresh) return;
    if (c->structure() != structure())
      throw std::runtime_error(fmt::format("{}: the checkpoint's network or task slots {} do not fit this config",
                                           label, c->structure().dump()));
    c->load_model(*net_);
    if (how == Start::Resume) c->load_rng(gen_);  // the run's one RNG continues; --from keeps this run's
  }

  torch::nn::Module& model() override { return *net_; }
  nlohmann::json structure() const override { return structure_json(net_config_, slots_); }
  void before_transfer() override {}  // the same network; the test tasks read their own task-id slots

  std::unique_ptr<Learner> learner(const PhasePlan& plan) override {
    return std::make_unique<OptionCriticPhase>(net_, family_, config_, rc_, slots_, plan, gen_);
  }
  int64_t frames_per_update(const PhasePlan&) const override {
    return int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps;
  }
  nlohmann::json summary_extra(const RunSummary&) override {
    nlohmann::json extra;
    extra["task_slots"] = {{"names", slots_.names}, {"train", slots_.train}, {"transfer", slots_.test}};
    return extra;
  }

 private:
  const io::Config& config_;
  const RunConfig& rc_;
  const envs::TaskFamily& family_;
  TaskSlots slots_;
  at::Generator gen_;
  models::OptionCriticNetConfig net_config_;
  bool scratch_;
  models::OptionCriticNet net_{nullptr};
};

}  // namespace

void check_option_critic(const io::Config&, const RunConfig& rc) {
  if (rc.ppo.enabled)
    throw io::ConfigError("optim.method = \"ppo\" applies to msol, distral and flat; algo = \"option-critic\" has its "
                          "own optimiser settings: remove optim.method");
}

std::unique_ptr<Method> make_option_critic_method(const MethodContext& ctx) {
  return std::make_unique<OptionCriticMethod>(ctx);
}

// Option-Critic (Bacon et al. 2017), A2C style: optim.* (n_steps, gamma, RMSprop, clip, value_coef),
// train.lr / transfer.lr, model.options, model.hidden and model.hidden2 (relu trunk) are shared keys.
void add_option_critic_keys(io::ConfigSchema& schema) {
  oc_binding().add_to(schema);
  oc_start_binding().add_to(schema);
}

}  // namespace msol::train
