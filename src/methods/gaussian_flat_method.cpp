// Flat A2C for continuous actions (`algo = "flat"` on a MuJoCo family): the Gaussian actor-critic of
// models/gaussian_policy.h on methods/rollout_method.h. Actions are tanh-squashed draws scaled to the family's
// bounds; the loss is the A2C loss of the flat baseline (policy gradient on n-step advantages with the
// truncation bootstrap, value regression, an entropy bonus on the Gaussian before squashing), with RMSprop and
// the gradient-norm clip of optim.*; or (optim.method = "ppo") PPO with Adam on GAE advantages (algos/ppo.h). The learning rate and entropy coefficient are each phase's (`lr`,
// `entropy_start`, held constant); a transfer keeps the torso and starts fresh heads and a fresh optimiser.
#include <fmt/format.h>
#include <torch/torch.h>

#include <memory>
#include <stdexcept>
#include <vector>

#include "algos/ppo.h"
#include "algos/returns.h"
#include "envs/env.h"
#include "models/gaussian_policy.h"
#include "train/checkpoint.h"
#include "methods/gaussian_flat_method.h"
#include "methods/rollout_method.h"

namespace msol::train {
namespace {

class GaussianFlatPolicy : public RolloutPolicy {
 public:
  GaussianFlatPolicy(const RunConfig& rc, const PolicyShape& shape, at::Generator& init)
      : rc_(rc), init_(init.clone()),
        ppo_gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 4231))),
        bounds_(shape.action_low, shape.action_high),
        net_(std::make_shared<models::GaussianActorCritic>(
            models::GaussianActorCriticShape{shape.obs_dim, shape.action_dim, shape.train_tasks, rc.model.hidden,
                                             rc.model.hidden2},
            init_)) {
    start_phase(rc.train);
  }

  torch::nn::Module& model() override { return *net_; }

  torch::Tensor act(const ActInput& in, at::Generator& gen) override {
    const models::GaussianActorCritic::Out out = net_->forward(in.obs, in.tasks);
    torch::Tensor squashed;
    if (in.evaluation) {
      squashed = models::mode_squashed(out.dist);
    } else {
      const models::GaussianSample s = models::sample_squashed(out.dist, gen);
      pre_tanh_.push_back(s.pre_tanh);
      squashed = s.action;
    }
    return bounds_.to_bounds(squashed);
  }

  std::vector<std::string> update_columns() const override { return {"value_loss", "policy_loss", "entropy"}; }

  std::vector<double> update(const Rollout& r) override {
    const int64_t s = r.obs.size(0), n = r.obs.size(1);
    if (int64_t(pre_tanh_.size()) != s)
      throw std::logic_error(fmt::format("flat (continuous): {} actions drawn for a rollout of {} steps",
                                         pre_tanh_.size(), s));
    const torch::Tensor u = torch::stack(pre_tanh_).reshape({s * n, -1});
    pre_tanh_.clear();
    const torch::Tensor tasks = r.tasks.repeat({s}), obs = r.obs.reshape({s * n, -1});
    torch::Tensor rewards = r.rewards, bootstrap;
    {
      torch::NoGradGuard no_grad;
      bootstrap = net_->forward(r.next_obs, r.tasks).value;
      if (rc_.optim.truncation_bootstrap) {
        const torch::Tensor final_value = net_->forward(r.final_obs.reshape({s * n, -1}), tasks).value.reshape({s, n});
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
    const torch::Tensor advantage = returns - out.value.detach();
    const torch::Tensor policy_loss = -(models::squashed_log_prob(out.dist, u) * advantage).mean();
    const torch::Tensor value_loss = (returns - out.value).square().mean();
    const torch::Tensor entropy = models::gaussian_entropy(out.dist).mean();
    const torch::Tensor loss = policy_loss + rc_.optim.value_coef * value_loss - entropy_coef_ * entropy;
    optimizer_->zero_grad();
    loss.backward();
    torch::nn::utils::clip_grad_norm_(net_->parameters(), rc_.optim.max_grad_norm);
    optimizer_->step();
    return {value_loss.item<double>(), policy_loss.item<double>(), entropy.item<double>()};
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
    torch::Tensor old_logp, advantages, returns;
    {
      torch::NoGradGuard no_grad;
      const models::GaussianActorCritic::Out out = net_->forward(obs, tasks);
      old_logp = models::squashed_log_prob(out.dist, u).view({1, -1});
      const torch::Tensor values = out.value.reshape({s, n});
      const algos::Advantages a = algos::gae(rewards, values, algos::shifted_values(values, bootstrap), r.done,
                                             rc_.optim.gamma, rc_.ppo.gae_lambda);
      returns = a.returns.reshape({1, -1});
      advantages = a.advantages.reshape({1, -1});
      if (ps.normalize_advantages)
        advantages = algos::normalize_per_group(advantages, torch::ones_like(advantages));
    }
    const std::vector<int64_t> counts = {s * n};
    const std::vector<torch::Tensor> params = net_->parameters();
    const algos::PpoStats st = algos::ppo_update(counts, ps, *optimizer_, params, ppo_gen_, [&](const algos::Minibatch& mb) {
      const torch::Tensor idx = mb.position.reshape({-1});
      const models::GaussianActorCritic::Out out = net_->forward(obs.index_select(0, idx), tasks.index_select(0, idx));
      algos::PpoSamples samples;
      samples.new_logp = models::squashed_log_prob(out.dist, u.index_select(0, idx)).view({1, -1});
      samples.old_logp = old_logp.index_select(1, idx);
      samples.advantages = advantages.index_select(1, idx);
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
    start_phase(rc_.transfer);
  }

  void save(CheckpointWriter& out) override {
    out.optimizer("flat", *optimizer_);
    if (rc_.ppo.enabled) out.tensor("ppo_rng", ppo_gen_.get_state());  // A2C checkpoints keep their layout
  }
  void load(const Checkpoint& in) override {
    in.load_optimizer("flat", *optimizer_);
    if (!rc_.ppo.enabled) return;
    torch::Tensor state = ppo_gen_.get_state();
    in.load_tensor("ppo_rng", state);
    ppo_gen_.set_state(state);
  }

 private:
  void start_phase(const PhaseSettings& phase) {
    entropy_coef_ = phase.entropy_start;
    optimizer_ = phase_optimizer(rc_, net_->parameters(), phase.lr);
  }

  const RunConfig& rc_;
  at::Generator init_;     // the heads of a transfer are drawn from it
  at::Generator ppo_gen_;  // PPO's minibatch shuffles; saved in checkpoints
  models::ActionBounds bounds_;
  std::shared_ptr<models::GaussianActorCritic> net_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  double entropy_coef_ = 0.0;
  std::vector<torch::Tensor> pre_tanh_;  // this rollout's draws before squashing, one [N, A] per step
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
      models::GaussianActorCriticShape{family.spec().obs_dim, family.spec().action_dim,
                                       int(family.tasks(envs::Phase::Train).size()), rc.model.hidden, rc.model.hidden2},
      init);
  if (st.value("transfer_prepared", false)) net->reset_heads(int(family.tasks(envs::Phase::Test).size()), init);
  try {
    c.load_model(*net);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' does not fit the run's config: {}", checkpoint, e.what()));
  }
  return net;
}

}  // namespace msol::train
