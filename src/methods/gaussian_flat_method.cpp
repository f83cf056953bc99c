// Flat A2C or PPO for continuous actions (`algo = "flat"` on a MuJoCo family): the Gaussian actor-critic of
// models/gaussian_policy.h on methods/rollout_method.h. Actions are tanh-squashed (or clipped) draws scaled to the
// family's bounds; the loss is the A2C loss of the flat baseline (policy gradient on n-step advantages with the
// truncation bootstrap, value regression, an entropy bonus on the Gaussian before squashing), with RMSprop and
// the gradient-norm clip of optim.*; or (optim.method = "ppo") PPO with Adam on GAE advantages (algos/ppo.h).
// With normalize.obs the network standardises what it sees by running statistics it updates while acting in
// training (and keeps frozen in evaluation); with normalize.reward the rollout's rewards are divided by the
// running std of the discounted return before the returns are formed (algos/running_norm.h). The learning rate
// and entropy coefficient are each phase's (`lr`, `entropy_start`, held constant); a transfer keeps the torso
// and the observation statistics and starts fresh heads, a fresh optimiser and a fresh reward scale.
#include <fmt/format.h>
#include <torch/torch.h>

#include <memory>
#include <stdexcept>
#include <vector>

#include "algos/a2c.h"
#include "algos/ppo.h"
#include "algos/running_norm.h"
#include "algos/returns.h"
#include "envs/env.h"
#include "models/gaussian_policy.h"
#include "train/checkpoint.h"
#include "methods/gaussian_flat_method.h"
#include "methods/rollout_method.h"

namespace msol::train {

models::GaussianActorCriticShape gaussian_flat_shape(const RunConfig& rc, int obs_dim, int action_dim, int tasks) {
  models::GaussianActorCriticShape s;
  s.obs_dim = obs_dim;
  s.action_dim = action_dim;
  s.tasks = tasks;
  s.hidden = rc.model.hidden;
  s.hidden2 = rc.model.hidden2;
  s.initial_log_std = rc.model.initial_log_std;
  s.separate_value = rc.model.separate_value;
  s.squash = rc.model.squash_actions;
  s.orthogonal = rc.model.orthogonal_init;
  s.obs_norm = rc.normalize.obs;
  s.clip_obs = rc.normalize.clip_obs;
  return s;
}

namespace {

class GaussianFlatPolicy : public RolloutPolicy {
 public:
  GaussianFlatPolicy(const RunConfig& rc, const PolicyShape& shape, at::Generator& init)
      : rc_(rc), init_(init.clone()),
        ppo_gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 4231))),
        bounds_(shape.action_low, shape.action_high),
        net_(std::make_shared<models::GaussianActorCritic>(
            gaussian_flat_shape(rc, shape.obs_dim, shape.action_dim, shape.train_tasks), init_)) {
    start_phase(rc.train, shape.train_tasks);
  }

  torch::nn::Module& model() override { return *net_; }

  torch::Tensor act(const ActInput& in, at::Generator& gen) override {
    const bool norm = net_->shape().obs_norm;
    if (norm && !in.evaluation) net_->observe(in.obs);
    const torch::Tensor obs = net_->normalize(in.obs);
    if (norm && !in.evaluation) norm_obs_.push_back(obs);  // what the update learns from, as acted on
    const models::GaussianActorCritic::Out out = net_->forward(obs, in.tasks, false);
    const models::UnitAction a = net_->act(out.dist, in.evaluation, gen);
    if (!in.evaluation) draws_.push_back(a.draw);
    return bounds_.to_bounds(a.action);
  }

  std::vector<std::string> update_columns() const override { return {"value_loss", "policy_loss", "entropy"}; }

  std::vector<double> update(const Rollout& r) override {
    const int64_t s = r.obs.size(0), n = r.obs.size(1);
    if (int64_t(draws_.size()) != s)
      throw std::logic_error(fmt::format("flat (continuous): {} actions drawn for a rollout of {} steps",
                                         draws_.size(), s));
    const torch::Tensor u = torch::stack(draws_).reshape({s * n, -1});
    draws_.clear();
    const bool norm = net_->shape().obs_norm;
    const torch::Tensor tasks = r.tasks.repeat({s});
    const torch::Tensor obs = norm ? torch::stack(norm_obs_).reshape({s * n, -1}) : r.obs.reshape({s * n, -1});
    norm_obs_.clear();
    torch::Tensor rewards = scaled_rewards(scaler_.get(), r), bootstrap;
    {
      torch::NoGradGuard no_grad;
      bootstrap = net_->forward(net_->normalize(r.next_obs), r.tasks).value;
      if (rc_.optim.truncation_bootstrap) {
        const torch::Tensor final_obs = net_->normalize(r.final_obs.reshape({s * n, -1}));
        const torch::Tensor final_value = net_->forward(final_obs, tasks).value.reshape({s, n});
        rewards = algos::bootstrap_truncated(rewards, final_value, r.done - r.terminated, rc_.optim.gamma);
      }
    }
    if (rc_.ppo.enabled) return ppo_update(r, obs, tasks, u, rewards, bootstrap);
    const models::GaussianActorCritic::Out out = net_->forward(obs, tasks);
    torch::Tensor returns;
    {
      torch::NoGradGuard no_grad;
      returns = algos::n_step_returns(rewards, r.done, bootstrap, rc_.optim.gamma).reshape({s * n});
    }
    const algos::A2cLoss l = algos::a2c_loss(net_->log_prob(out.dist, u), out.value, returns,
                                             models::gaussian_entropy(out.dist), rc_.optim.value_coef, entropy_coef_);
    optimizer_->zero_grad();
    l.total.backward();
    torch::nn::utils::clip_grad_norm_(net_->parameters(), rc_.optim.max_grad_norm);
    optimizer_->step();
    return {l.value.item<double>(), l.policy.item<double>(), l.entropy.item<double>()};
  }

  // PPO: GAE advantages and lambda-returns once from the rollout's values, then epochs of clipped-surrogate
  // minibatch steps (algos/ppo.h) against the rollout's log-probabilities.
  std::vector<double> ppo_update(const Rollout& r, const torch::Tensor& obs, const torch::Tensor& tasks,
                                 const torch::Tensor& u, const torch::Tensor& rewards, const torch::Tensor& bootstrap) {
    const int64_t s = r.obs.size(0), n = r.obs.size(1);
    algos::PpoSettings ps;
    ps.clip = rc_.ppo.clip;
    ps.epochs = rc_.ppo.epochs;
    ps.minibatches = rc_.ppo.minibatches;
    ps.value_coef = rc_.optim.value_coef;
    ps.entropy_coef = entropy_coef_;
    ps.normalize_advantages = rc_.ppo.normalize_advantages;
    ps.max_grad_norm = rc_.optim.max_grad_norm;
    const bool per_minibatch =
        ps.normalize_advantages && rc_.ppo.advantage_norm == PpoRunSettings::AdvantageNorm::Minibatch;
    torch::Tensor old_logp, advantages, returns;
    {
      torch::NoGradGuard no_grad;
      const models::GaussianActorCritic::Out out = net_->forward(obs, tasks);
      old_logp = net_->log_prob(out.dist, u).view({1, -1});
      const torch::Tensor values = out.value.reshape({s, n});
      const algos::Advantages a = algos::gae(rewards, values, algos::shifted_values(values, bootstrap), r.done,
                                             rc_.optim.gamma, rc_.ppo.gae_lambda);
      returns = a.returns.reshape({1, -1});
      advantages = a.advantages.reshape({1, -1});
      if (ps.normalize_advantages && !per_minibatch)
        advantages = algos::normalize_per_group(advantages, torch::ones_like(advantages));
    }
    const std::vector<int64_t> counts = {s * n};
    const std::vector<torch::Tensor> params = net_->parameters();
    const algos::PpoStats st = algos::ppo_update(counts, ps, *optimizer_, params, ppo_gen_, [&](const algos::Minibatch& mb) {
      const torch::Tensor idx = mb.position.reshape({-1});
      const models::GaussianActorCritic::Out out = net_->forward(obs.index_select(0, idx), tasks.index_select(0, idx));
      algos::PpoSamples samples;
      samples.new_logp = net_->log_prob(out.dist, u.index_select(0, idx)).view({1, -1});
      samples.old_logp = old_logp.index_select(1, idx);
      samples.advantages = advantages.index_select(1, idx);
      if (per_minibatch)  // as SB3: standardised within the minibatch (unbiased std)
        samples.advantages = (samples.advantages - samples.advantages.mean()) / (samples.advantages.std() + 1e-8);
      samples.values = out.value.view({1, -1});
      samples.returns = returns.index_select(1, idx);
      samples.entropy = models::gaussian_entropy(out.dist).view({1, -1});
      samples.weight = mb.weight;
      return algos::ppo_loss(samples, ps);
    });
    return {st.value, st.policy, st.entropy};
  }

  void before_transfer(int tasks) override {
    net_->reset_heads(tasks, init_);
    start_phase(rc_.transfer, tasks);
  }

  void save(CheckpointWriter& out) override {
    out.optimizer("flat", *optimizer_);
    if (rc_.ppo.enabled) out.tensor("ppo_rng", ppo_gen_.get_state());  // A2C checkpoints keep their layout
    if (scaler_) {
      const std::vector<double> st = scaler_->state();
      out.tensor("reward_scale", torch::tensor(st, torch::TensorOptions().dtype(torch::kFloat64)));
    }
  }
  void load(const Checkpoint& in) override {
    in.load_optimizer("flat", *optimizer_);
    if (scaler_) {
      torch::Tensor st = torch::zeros({int64_t(scaler_->state().size())}, torch::TensorOptions().dtype(torch::kFloat64));
      in.load_tensor("reward_scale", st);
      try {
        scaler_->load_state(std::vector<double>(st.data_ptr<double>(), st.data_ptr<double>() + st.numel()));
      } catch (const std::invalid_argument& e) {
        throw std::runtime_error(fmt::format("checkpoint '{}': {}", in.path(), e.what()));
      }
    }
    if (!rc_.ppo.enabled) return;
    torch::Tensor state = ppo_gen_.get_state();
    in.load_tensor("ppo_rng", state);
    ppo_gen_.set_state(state);
  }

 private:
  void start_phase(const PhaseSettings& phase, int tasks) {
    entropy_coef_ = phase.entropy_start;
    optimizer_ = phase_optimizer(rc_, net_->parameters(), phase.lr);
    if (rc_.normalize.reward)
      scaler_ = std::make_unique<algos::RewardScaler>(tasks * rc_.env.envs_per_task, rc_.optim.gamma,
                                                      rc_.normalize.clip_reward);
  }


  const RunConfig& rc_;
  at::Generator init_;     // the heads of a transfer are drawn from it
  at::Generator ppo_gen_;  // PPO's minibatch shuffles; saved in checkpoints
  models::ActionBounds bounds_;
  std::shared_ptr<models::GaussianActorCritic> net_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  double entropy_coef_ = 0.0;
  std::vector<torch::Tensor> draws_;     // this rollout's draws before squashing or clipping, one [N, A] per step
  std::vector<torch::Tensor> norm_obs_;  // normalize.obs: the standardised observations acted on, one [N, D] per step
  std::unique_ptr<algos::RewardScaler> scaler_;  // normalize.reward
};

}  // namespace

std::unique_ptr<Method> make_gaussian_flat_method(const MethodContext& ctx) {
  return make_rollout_method(ctx, "flat", [](const MethodContext& c, const PolicyShape& shape, at::Generator& init) {
    return std::make_unique<GaussianFlatPolicy>(c.rc, shape, init);
  });
}

std::shared_ptr<models::GaussianActorCritic> load_gaussian_flat(const RunConfig& rc, const envs::TaskFamily& family,
                                                                const std::string& checkpoint) {
  const Checkpoint c = Checkpoint::read(checkpoint);
  const nlohmann::json& st = c.structure();
  if (st.value("method", "") != "flat" || !st.contains("action_dim"))
    throw std::runtime_error(fmt::format("checkpoint '{}' is not of flat with continuous actions", checkpoint));
  at::Generator init = at::make_generator<at::CPUGeneratorImpl>(0);  // every value is the checkpoint's
  auto net = std::make_shared<models::GaussianActorCritic>(
      gaussian_flat_shape(rc, family.spec().obs_dim, family.spec().action_dim,
                          int(family.tasks(envs::Phase::Train).size())),
      init);
  if (st.value("transfer_prepared", false)) net->reset_heads(int(family.tasks(envs::Phase::Test).size()), init);
  load_inspected_model(c, *net);
  return net;
}

}  // namespace msol::train
