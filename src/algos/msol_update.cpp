// The A2C and PPO update strategies of MSOL's learner.
#include "algos/msol_update.h"

#include <optional>

#include "algos/fused_optim.h"
#include "algos/stage_clock.h"

namespace msol::algos {
namespace {

class A2cUpdater : public MsolUpdater {
 public:
  A2cUpdater(std::vector<torch::Tensor> params, const A2cSettings& s)
      : params_(std::move(params)), settings_(s),
        opt_(params_, torch::optim::RMSpropOptions(s.lr).alpha(s.rms_alpha).eps(s.rms_eps)) {}
  torch::optim::Optimizer& optimizer() override { return opt_; }

  MsolUpdateStats update(models::HierarchicalPolicyImpl& policy, const MsolRollout& rollout, const MsolStep& step,
                         at::Generator&) override {
    std::optional<StageScope> stage(std::in_place, Stage::Forward);
    MsolBatch batch = task_major_rows(rollout);  // per-task heads need each task's rows contiguous
    batch.returns = to_task_major(n_step_returns(step.regularised_reward, rollout.done, step.bootstrap, settings_.gamma),
                                  rollout.tasks);
    models::PolicyPass pass(policy, batch.obs, rollout.tables);
    const MsolLoss loss = msol_loss_fused(pass, batch, step.coef);
    stage.emplace(Stage::Backward);
    release_grads(params_);
    loss.total.backward();
    if (settings_.reduce_gradients) settings_.reduce_gradients(params_);
    stage.emplace(Stage::Optimizer);
    const torch::Tensor grad_norm =
        torch::scalar_tensor(float(opt_.clip_and_step(params_, settings_.max_grad_norm)), torch::kFloat);
    return {loss.value.detach(), loss.policy.detach(), loss.prior.detach(), loss.entropy.detach(), grad_norm};
  }

 private:
  std::vector<torch::Tensor> params_;
  A2cSettings settings_;
  FusedRmsprop opt_;
};

class PpoUpdater : public MsolUpdater {
 public:
  PpoUpdater(std::vector<torch::Tensor> params, double lr, double adam_eps, const MsolPpoOptions& o)
      : params_(std::move(params)), options_(o), opt_(params_, torch::optim::AdamOptions(lr).eps(adam_eps)) {}
  torch::optim::Optimizer& optimizer() override { return opt_; }

  MsolUpdateStats update(models::HierarchicalPolicyImpl& policy, const MsolRollout& rollout, const MsolStep& step,
                         at::Generator& gen) override {
    options_.beta = step.beta;
    options_.entropy_coef = step.coef.entropy;
    options_.coef = step.coef;
    options_.act = step.act;
    const MsolPpoStats s = msol_ppo_update(policy, rollout, options_, opt_, params_, gen);
    return {s.value, s.policy, s.prior, s.entropy, s.grad_norm};
  }

 private:
  std::vector<torch::Tensor> params_;
  MsolPpoOptions options_;
  FusedAdam opt_;
};

}  // namespace

std::unique_ptr<MsolUpdater> make_a2c_updater(std::vector<torch::Tensor> params, const A2cSettings& settings) {
  return std::make_unique<A2cUpdater>(std::move(params), settings);
}

std::unique_ptr<MsolUpdater> make_ppo_updater(std::vector<torch::Tensor> params, double lr, double adam_eps,
                                              const MsolPpoOptions& options) {
  return std::make_unique<PpoUpdater>(std::move(params), lr, adam_eps, options);
}

}  // namespace msol::algos
