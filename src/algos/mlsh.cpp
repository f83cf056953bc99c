// MLSH: networks, schedule, the master's semi-MDP transitions, PPO targets and updates for both levels.
#include "algos/mlsh.h"

#include <algorithm>
#include <functional>
#include <stdexcept>

#include "models/categorical.h"

namespace msol::algos {
namespace {

constexpr double kPolicyGain = 0.01;
constexpr double kValueGain = 1.0;

// Rows (of [N, ...] inputs) picked by an int64 index per row from a [N, G, k] tensor of every network's output.
torch::Tensor pick_group(const torch::Tensor& all, const torch::Tensor& z) {
  // all: [G, N, k] -> [N, k] with row i taken from network z[i].
  const int64_t n = all.size(1), k = all.size(2);
  return all.transpose(0, 1).gather(1, z.view({n, 1, 1}).expand({n, 1, k})).squeeze(1);
}

// Log-probabilities and entropies of a categorical from logits, last dimension.
struct Categorical {
  torch::Tensor logp, entropy;
};
Categorical categorical(const torch::Tensor& logits) {
  Categorical c;
  c.logp = torch::log_softmax(logits, -1);
  c.entropy = -(c.logp.exp() * c.logp).sum(-1);
  return c;
}

// x [G, C, ...] at positions [G, P] of its second axis.
torch::Tensor at_positions(const torch::Tensor& x, const torch::Tensor& pos) {
  if (x.dim() == 2) return x.gather(1, pos);
  return x.gather(1, pos.unsqueeze(-1).expand({pos.size(0), pos.size(1), x.size(2)}));
}

using TermsFn = std::function<MlshPolicyImpl::ActionTerms(const torch::Tensor& x, const torch::Tensor& action)>;

// PPO over grouped rows for one level: its policy's log-probabilities and entropies, its grouped value network.
PpoStats grouped_ppo(const TermsFn& policy, models::GroupedMlp& value, const GroupedRows& rows,
                     const torch::Tensor& obs, const torch::Tensor& action, const torch::Tensor& old_logp,
                     const torch::Tensor& advantages, const torch::Tensor& returns, const PpoSettings& settings,
                     torch::optim::Optimizer& optimizer, const std::vector<torch::Tensor>& params, at::Generator& gen) {
  const torch::Tensor adv = settings.normalize_advantages ? normalize_per_group(advantages, rows.mask) : advantages;
  auto loss_fn = [&](const Minibatch& mb) {
    const torch::Tensor x = at_positions(obs, mb.position);
    const MlshPolicyImpl::ActionTerms pi = policy(x, at_positions(action, mb.position));
    PpoSamples s;
    s.new_logp = pi.logp;
    s.old_logp = at_positions(old_logp, mb.position);
    s.advantages = at_positions(adv, mb.position);
    s.values = value->forward(x).squeeze(-1);
    s.returns = at_positions(returns, mb.position);
    s.entropy = pi.entropy;
    s.weight = mb.weight;
    return ppo_loss(s, settings);
  };
  return ppo_update(rows.counts, settings, optimizer, params, gen, loss_fn);
}

std::vector<torch::Tensor> parameters_of(std::initializer_list<models::GroupedMlp*> nets) {
  std::vector<torch::Tensor> out;
  for (auto* n : nets)
    for (auto& p : (*n)->parameters()) out.push_back(p);
  return out;
}

}  // namespace

MlshPolicyImpl::MlshPolicyImpl(const MlshNetConfig& c, at::Generator& gen) : config_(c) {
  if (c.obs_dim < 1 || (c.num_actions < 1) == (c.action_dim < 1) || c.num_subpolicies < 1 || c.num_tasks < 1)
    throw std::invalid_argument("mlsh: obs_dim, num_subpolicies, num_tasks and one of num_actions and action_dim must be "
                                "positive");
  if (c.obs_norm && !c.continuous()) throw std::invalid_argument("mlsh: obs_norm needs continuous actions");
  const models::Activation tanh = models::Activation::Tanh;
  const int out = c.continuous() ? c.action_dim : c.num_actions;
  subpolicy_ = register_module(
      "subpolicy", models::GroupedMlp(c.num_subpolicies, c.obs_dim, c.hidden, c.layers, out, tanh, kPolicyGain, gen));
  if (c.continuous())
    subpolicy_log_std_ = register_parameter("subpolicy_log_std", torch::zeros({c.num_subpolicies, c.action_dim}));
  subpolicy_value_ = register_module(
      "subpolicy_value", models::GroupedMlp(c.num_subpolicies, c.obs_dim, c.hidden, c.layers, 1, tanh, kValueGain, gen));
  build_masters(c.num_tasks, gen);
  if (c.obs_norm) obs_norm_ = models::ObsNormalizer(*this, c.obs_dim, c.clip_obs);
}

void MlshPolicyImpl::build_masters(int num_tasks, at::Generator& gen) {
  const models::Activation tanh = models::Activation::Tanh;
  const MlshNetConfig& c = config_;
  models::GroupedMlp master(num_tasks, c.obs_dim, c.hidden, c.layers, c.num_subpolicies, tanh, kPolicyGain, gen);
  models::GroupedMlp value(num_tasks, c.obs_dim, c.hidden, c.layers, 1, tanh, kValueGain, gen);
  if (master_) {
    master_ = replace_module("master", master);
    master_value_ = replace_module("master_value", value);
  } else {
    master_ = register_module("master", master);
    master_value_ = register_module("master_value", value);
  }
  config_.num_tasks = num_tasks;
}

void MlshPolicyImpl::reset_masters(at::Generator& gen) {
  master_->reset_parameters(gen);
  master_value_->reset_parameters(gen);
}

void MlshPolicyImpl::reset_master(int task, at::Generator& gen) {
  master_->reset_group(task, gen);
  master_value_->reset_group(task, gen);
}

void MlshPolicyImpl::replace_masters(int num_tasks, at::Generator& gen) { build_masters(num_tasks, gen); }

torch::Tensor MlshPolicyImpl::master_logp(const torch::Tensor& obs) {
  const int64_t n = obs.size(0), tasks = config_.num_tasks;
  const torch::Tensor y = master_->forward(obs.view({tasks, n / tasks, obs.size(1)}));
  return torch::log_softmax(y.reshape({n, config_.num_subpolicies}), -1);
}

torch::Tensor MlshPolicyImpl::master_value(const torch::Tensor& obs) {
  const int64_t n = obs.size(0), tasks = config_.num_tasks;
  return master_value_->forward(obs.view({tasks, n / tasks, obs.size(1)})).reshape({n});
}

torch::Tensor MlshPolicyImpl::subpolicy_logp(const torch::Tensor& obs, const torch::Tensor& z) {
  return torch::log_softmax(pick_group(subpolicy_->forward_all(obs), z), -1);
}

models::SquashedGaussian MlshPolicyImpl::subpolicy_gaussian(const torch::Tensor& obs, const torch::Tensor& z) {
  return {pick_group(subpolicy_->forward_all(obs), z), subpolicy_log_std_.index_select(0, z)};
}

MlshPolicyImpl::ActionTerms MlshPolicyImpl::subpolicy_terms(const torch::Tensor& x, const torch::Tensor& action) {
  const torch::Tensor y = subpolicy_->forward(x);
  if (config_.continuous()) {
    const models::SquashedGaussian d{y, subpolicy_log_std_.unsqueeze(1)};  // [m, 1, A] against [m, C, A]
    return {models::squashed_log_prob(d, action), models::gaussian_entropy(d)};
  }
  const Categorical pi = categorical(y);
  return {pi.logp.gather(2, action.unsqueeze(-1)).squeeze(-1), pi.entropy};
}

torch::Tensor MlshPolicyImpl::subpolicy_value(const torch::Tensor& obs, const torch::Tensor& z) {
  return pick_group(subpolicy_value_->forward_all(obs), z).squeeze(1);
}

std::vector<torch::Tensor> MlshPolicyImpl::master_parameters() { return parameters_of({&master_, &master_value_}); }
std::vector<torch::Tensor> MlshPolicyImpl::subpolicy_parameters() {
  std::vector<torch::Tensor> out = parameters_of({&subpolicy_, &subpolicy_value_});
  if (subpolicy_log_std_.defined()) out.push_back(subpolicy_log_std_);
  return out;
}

MlshSchedule::Step MlshSchedule::at(int64_t rollout, bool transfer) const {
  Step s;
  if (transfer) return s;  // masters only, never re-initialised
  const int64_t position = rollout % int64_t(warmup + joint);
  s.reset_masters = position == 0;
  s.update_subpolicies = position >= warmup;
  return s;
}

int64_t MlshSchedule::offset(int task, int tasks) const {
  return staggered && tasks > 0 ? int64_t(task) * int64_t(warmup + joint) / tasks : 0;
}

MlshSchedule::Step MlshSchedule::at_task(int64_t rollout, int task, int tasks, bool transfer) const {
  if (!staggered || transfer) return at(rollout, transfer);
  Step s;
  const int64_t period = warmup + joint, since = rollout - offset(task, tasks);
  // Before its offset a task is still warming up in its first, longer iteration.
  const int64_t position = since < 0 ? since : since % period;
  s.reset_masters = rollout == 0 || (since > 0 && position == 0);
  s.update_subpolicies = position >= warmup;
  return s;
}

torch::Tensor choose_subpolicies(const torch::Tensor& master_logp, double epsilon, bool greedy, at::Generator& gen) {
  if (greedy) return master_logp.argmax(-1);
  const int64_t n = master_logp.size(0), m = master_logp.size(1);
  const torch::Tensor sampled = models::sample_categorical(master_logp, gen);
  if (epsilon <= 0.0) return sampled;
  const torch::Tensor random = torch::randint(m, {n}, gen, torch::kInt64);
  return torch::where(torch::rand({n}, gen) < epsilon, random, sampled);
}

void MlshRollout::allocate(int64_t steps, int64_t envs, int64_t obs_dim, int64_t action_dim) {
  obs = torch::zeros({steps, envs, obs_dim});
  final_obs = torch::zeros({steps, envs, obs_dim});
  z = torch::zeros({steps, envs}, torch::kInt64);
  a = action_dim > 0 ? torch::zeros({steps, envs, action_dim}) : torch::zeros({steps, envs}, torch::kInt64);
  for (torch::Tensor* t : {&decision, &reward, &terminated, &truncated}) *t = torch::zeros({steps, envs});
  next_obs = torch::zeros({envs, obs_dim});
}

MacroSteps macro_steps(const torch::Tensor& decision, const torch::Tensor& reward, const torch::Tensor& done,
                       const torch::Tensor& value, const torch::Tensor& bootstrap) {
  const torch::Tensor dec = decision.to(torch::kFloat).contiguous(), r = reward.to(torch::kFloat).contiguous();
  const torch::Tensor d = done.to(torch::kFloat).contiguous(), v = value.to(torch::kFloat).contiguous();
  const torch::Tensor boot = bootstrap.to(torch::kFloat).contiguous();
  const int64_t steps = dec.size(0), n = dec.size(1);
  const float *decp = dec.data_ptr<float>(), *rp = r.data_ptr<float>(), *dp = d.data_ptr<float>(),
              *vp = v.data_ptr<float>(), *bp = boot.data_ptr<float>();
  int64_t most = 1;
  for (int64_t i = 0; i < n; ++i) {
    int64_t c = 0;
    for (int64_t t = 0; t < steps; ++t) c += decp[t * n + i] > 0.5f;
    most = std::max(most, c);
  }
  MacroSteps m;
  m.reward = torch::zeros({most, n});
  m.value = torch::zeros({most, n});
  m.next_value = torch::zeros({most, n});
  m.done = torch::ones({most, n});
  m.row = torch::full({most, n}, -1, torch::kInt64);
  float *mr = m.reward.data_ptr<float>(), *mv = m.value.data_ptr<float>(), *mnv = m.next_value.data_ptr<float>(),
        *md = m.done.data_ptr<float>();
  int64_t* mrow = m.row.data_ptr<int64_t>();
  for (int64_t i = 0; i < n; ++i) {
    int64_t k = -1;
    for (int64_t t = 0; t < steps; ++t) {
      const int64_t idx = t * n + i;
      if (decp[idx] > 0.5f) {
        if (k >= 0) mnv[k * n + i] = vp[idx];  // the previous macro step continues into this decision
        ++k;
        mrow[k * n + i] = idx;
        mv[k * n + i] = vp[idx];
        md[k * n + i] = 0.0f;
      }
      if (k < 0) continue;  // still in a macro step chosen in the previous rollout
      mr[k * n + i] += rp[idx];
      if (dp[idx] > 0.5f) md[k * n + i] = 1.0f;
    }
    if (k >= 0 && md[k * n + i] < 0.5f) mnv[k * n + i] = bp[i];
  }
  return m;
}

namespace {

// A rollout's rows as both levels' targets read them.
struct TargetRows {
  int64_t steps, n, dim, rows, per_task;
  int m, tasks;
  torch::Tensor obs, z, done, truncated_rows, final_obs;
  bool fold;  // fold gamma V(s_T) of truncated steps into their rewards
};

// Sub-policies: every step, grouped by the active sub-policy.
void subpolicy_targets(MlshPolicyImpl& policy, const MlshRollout& ro, const MlshReturnSettings& settings,
                       const TargetRows& r, MlshTargets& t, const std::vector<char>* tasks) {
  if (tasks) {
    std::vector<int64_t> group(size_t(r.rows));
    const int64_t* z = r.z.data_ptr<int64_t>();
    for (int64_t row = 0; row < r.rows; ++row) group[size_t(row)] = (*tasks)[size_t((row % r.n) / r.per_task)] ? z[row] : -1;
    t.sub_rows = group_rows(group.data(), r.rows, r.m);
  } else {
    t.sub_rows = group_rows(r.z.data_ptr<int64_t>(), r.rows, r.m);
  }
  t.sub_obs = t.sub_rows.gather(r.obs);
  t.sub_action = t.sub_rows.gather(ro.a.flatten(0, 1));
  t.sub_old_logp = policy.subpolicy_terms(t.sub_obs, t.sub_action).logp;
  torch::Tensor sub_values = torch::zeros({r.rows});
  t.sub_rows.scatter_into(sub_values, policy.subpolicy_value_->forward(t.sub_obs).squeeze(-1));
  sub_values = sub_values.view({r.steps, r.n});
  const torch::Tensor sub_bootstrap = policy.subpolicy_value(ro.next_obs, ro.z[r.steps - 1]);
  torch::Tensor sub_reward = ro.reward.clone();
  if (r.fold)  // r_T += gamma V_{z_T}(s_T): a time limit is not a terminal state
    sub_reward.view({r.rows}).index_add_(
        0, r.truncated_rows,
        settings.gamma * policy.subpolicy_value(r.final_obs, r.z.index_select(0, r.truncated_rows)));
  const Advantages sub = gae(sub_reward, sub_values, shifted_values(sub_values, sub_bootstrap), r.done, settings.gamma,
                             settings.lambda);
  t.sub_step_advantages = sub.advantages;
  t.sub_step_returns = sub.returns;
  t.sub_advantages = t.sub_rows.gather(sub.advantages.reshape({r.rows}));
  t.sub_returns = t.sub_rows.gather(sub.returns.reshape({r.rows}));
}

// Masters: decision rows, grouped by task, with semi-MDP (macro-step) returns.
void master_targets(MlshPolicyImpl& policy, const MlshRollout& ro, const MlshReturnSettings& settings,
                    const TargetRows& r, MlshTargets& t) {
  std::vector<int64_t> task_of_row(size_t(r.rows), -1);
  const torch::Tensor decision = ro.decision.contiguous();
  const float* dec = decision.data_ptr<float>();
  for (int64_t row = 0; row < r.rows; ++row)
    if (dec[row] > 0.5f) task_of_row[size_t(row)] = (row % r.n) / r.per_task;
  t.master_rows = group_rows(task_of_row.data(), r.rows, r.tasks);
  t.master_obs = t.master_rows.gather(r.obs);
  t.master_choice = t.master_rows.gather(r.z);
  t.master_old_logp =
      torch::log_softmax(policy.master_->forward(t.master_obs), -1).gather(2, t.master_choice.unsqueeze(-1)).squeeze(-1);
  torch::Tensor master_values = torch::zeros({r.rows});
  t.master_rows.scatter_into(master_values, policy.master_value_->forward(t.master_obs).squeeze(-1));
  torch::Tensor master_reward = ro.reward.clone();
  if (r.fold) {
    std::vector<int64_t> task_of_truncated(size_t(r.truncated_rows.numel()));
    const int64_t* tr = r.truncated_rows.data_ptr<int64_t>();
    for (size_t k = 0; k < task_of_truncated.size(); ++k) task_of_truncated[k] = (tr[k] % r.n) / r.per_task;
    const GroupedRows by_task = group_rows(task_of_truncated.data(), int64_t(task_of_truncated.size()), r.tasks);
    torch::Tensor final_values = torch::zeros({r.truncated_rows.numel()});
    by_task.scatter_into(final_values, policy.master_value_->forward(by_task.gather(r.final_obs)).squeeze(-1));
    master_reward.view({r.rows}).index_add_(0, r.truncated_rows, settings.gamma * final_values);
  }
  const MacroSteps macro = macro_steps(ro.decision, master_reward, r.done, master_values.view({r.steps, r.n}),
                                       policy.master_value(ro.next_obs));
  const Advantages master = gae(macro.reward, macro.value, macro.next_value, macro.done, settings.gamma, settings.lambda);
  const torch::Tensor valid = macro.row.reshape({-1}) >= 0;
  const torch::Tensor macro_rows = macro.row.reshape({-1}).masked_select(valid);
  torch::Tensor adv = torch::zeros({r.rows}), ret = torch::zeros({r.rows});
  adv.index_copy_(0, macro_rows, master.advantages.reshape({-1}).masked_select(valid));
  ret.index_copy_(0, macro_rows, master.returns.reshape({-1}).masked_select(valid));
  t.master_advantages = t.master_rows.gather(adv);
  t.master_returns = t.master_rows.gather(ret);
}

}  // namespace

MlshTargets mlsh_targets(MlshPolicyImpl& policy, const MlshRollout& ro, const MlshReturnSettings& settings,
                         const std::vector<char>* subpolicy_tasks) {
  torch::NoGradGuard no_grad;
  TargetRows r;
  r.steps = ro.obs.size(0);
  r.n = ro.obs.size(1);
  r.dim = ro.obs.size(2);
  r.rows = r.steps * r.n;
  r.m = policy.config().num_subpolicies;
  r.tasks = policy.config().num_tasks;
  r.per_task = r.n / r.tasks;
  r.obs = ro.obs.view({r.rows, r.dim});
  r.z = ro.z.reshape({r.rows}).contiguous();
  r.done = torch::maximum(ro.terminated, ro.truncated);
  r.truncated_rows = ro.truncated.reshape({r.rows}).nonzero().reshape({-1});
  r.fold = settings.truncation_bootstrap && r.truncated_rows.numel() > 0;
  if (r.fold) r.final_obs = ro.final_obs.view({r.rows, r.dim}).index_select(0, r.truncated_rows);
  MlshTargets t;
  if (subpolicy_tasks && subpolicy_tasks->size() != size_t(r.tasks))
    throw std::invalid_argument("mlsh_targets: one sub-policy flag per task");
  subpolicy_targets(policy, ro, settings, r, t, subpolicy_tasks);
  master_targets(policy, ro, settings, r, t);
  return t;
}

PpoStats update_masters(MlshPolicyImpl& policy, const MlshTargets& t, const PpoSettings& settings,
                        torch::optim::Optimizer& optimizer, at::Generator& gen) {
  const TermsFn master = [&policy](const torch::Tensor& x, const torch::Tensor& choice) {
    const Categorical pi = categorical(policy.master_->forward(x));
    return MlshPolicyImpl::ActionTerms{pi.logp.gather(2, choice.unsqueeze(-1)).squeeze(-1), pi.entropy};
  };
  return grouped_ppo(master, policy.master_value_, t.master_rows, t.master_obs, t.master_choice,
                     t.master_old_logp, t.master_advantages, t.master_returns, settings, optimizer,
                     policy.master_parameters(), gen);
}

PpoStats update_subpolicies(MlshPolicyImpl& policy, const MlshTargets& t, const PpoSettings& settings,
                            torch::optim::Optimizer& optimizer, at::Generator& gen) {
  const TermsFn sub = [&policy](const torch::Tensor& x, const torch::Tensor& action) {
    return policy.subpolicy_terms(x, action);
  };
  return grouped_ppo(sub, policy.subpolicy_value_, t.sub_rows, t.sub_obs, t.sub_action, t.sub_old_logp,
                     t.sub_advantages, t.sub_returns, settings, optimizer, policy.subpolicy_parameters(), gen);
}

}  // namespace msol::algos
