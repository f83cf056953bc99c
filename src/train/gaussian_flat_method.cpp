// Flat A2C for continuous actions (`algo = "flat"` on a MuJoCo family): the Gaussian actor-critic of
// models/gaussian_policy.h on train/rollout_method.h. Actions are tanh-squashed draws scaled to the family's
// bounds; the loss is the A2C loss of the flat baseline (policy gradient on n-step advantages with the
// truncation bootstrap, value regression, an entropy bonus on the Gaussian before squashing), with RMSprop and
// the gradient-norm clip of optim.*. The learning rate and entropy coefficient are each phase's (`lr`,
// `entropy_start`, held constant); a transfer keeps the torso and starts fresh heads and a fresh optimiser.
#include <fmt/format.h>
#include <torch/torch.h>

#include <memory>
#include <stdexcept>
#include <vector>

#include "algos/returns.h"
#include "models/gaussian_policy.h"
#include "train/rollout_method.h"

namespace msol::train {
namespace {

class GaussianFlatPolicy : public RolloutPolicy {
 public:
  GaussianFlatPolicy(const RunConfig& rc, const PolicyShape& shape, at::Generator& init)
      : rc_(rc), init_(init.clone()), low_(torch::tensor(shape.action_low)),
        half_width_(0.5 * (torch::tensor(shape.action_high) - torch::tensor(shape.action_low))),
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
    // From (-1, 1) to the bounds; clamped so that rounding cannot step outside them.
    return torch::min(torch::max(low_ + (squashed + 1.0) * half_width_, low_), low_ + 2.0 * half_width_);
  }

  std::vector<std::string> update_columns() const override { return {"value_loss", "policy_loss", "entropy"}; }

  std::vector<double> update(const Rollout& r) override {
    const int64_t s = r.obs.size(0), n = r.obs.size(1);
    if (int64_t(pre_tanh_.size()) != s)
      throw std::logic_error(fmt::format("flat (continuous): {} actions drawn for a rollout of {} steps",
                                         pre_tanh_.size(), s));
    const torch::Tensor u = torch::stack(pre_tanh_).reshape({s * n, -1});
    pre_tanh_.clear();
    const torch::Tensor tasks = r.tasks.repeat({s});
    const models::GaussianActorCritic::Out out = net_->forward(r.obs.reshape({s * n, -1}), tasks);
    torch::Tensor rewards = r.rewards, returns;
    {
      torch::NoGradGuard no_grad;
      const torch::Tensor bootstrap = net_->forward(r.next_obs, r.tasks).value;
      if (rc_.optim.truncation_bootstrap) {
        const torch::Tensor final_value = net_->forward(r.final_obs.reshape({s * n, -1}), tasks).value.reshape({s, n});
        rewards = algos::bootstrap_truncated(rewards, final_value, r.done - r.terminated, rc_.optim.gamma);
      }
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

  void before_transfer(int tasks) override {
    net_->reset_heads(tasks, init_);
    start_phase(rc_.transfer);
  }

  void save(CheckpointWriter& out) override { out.optimizer("flat", *optimizer_); }
  void load(const Checkpoint& in) override { in.load_optimizer("flat", *optimizer_); }

 private:
  void start_phase(const PhaseSettings& phase) {
    entropy_coef_ = phase.entropy_start;
    optimizer_ = std::make_unique<torch::optim::RMSprop>(
        net_->parameters(),
        torch::optim::RMSpropOptions(phase.lr).alpha(rc_.optim.rms_alpha).eps(rc_.optim.rms_eps));
  }

  const RunConfig& rc_;
  at::Generator init_;  // the heads of a transfer are drawn from it
  torch::Tensor low_, half_width_;
  std::shared_ptr<models::GaussianActorCritic> net_;
  std::unique_ptr<torch::optim::RMSprop> optimizer_;
  double entropy_coef_ = 0.0;
  std::vector<torch::Tensor> pre_tanh_;  // this rollout's draws before squashing, one [N, A] per step
};

}  // namespace

std::unique_ptr<Method> make_gaussian_flat_method(const MethodContext& ctx) {
  return make_rollout_method(ctx, "flat", [](const MethodContext& c, const PolicyShape& shape, at::Generator& init) {
    return std::make_unique<GaussianFlatPolicy>(c.rc, shape, init);
  });
}

}  // namespace msol::train
