// MSOL's PPO update: regularised reward, GAE and targets re-computed per epoch; task-balanced minibatches.
#include "algos/msol_ppo.h"

#include <array>
#include <optional>
#include <stdexcept>

#include "algos/fused_optim.h"
#include "algos/stage_clock.h"

namespace msol::algos {
torch::Tensor to_task_major(const torch::Tensor& x, int tasks) {
  const int64_t steps = x.size(0), per_task = x.size(1) / tasks;
  std::vector<int64_t> shape = {steps, tasks, per_task};
  std::vector<int64_t> flat = {steps * x.size(1)};
  for (int64_t d = 2; d < x.dim(); ++d) {
    shape.push_back(x.size(d));
    flat.push_back(x.size(d));
  }
  return x.reshape(shape).transpose(0, 1).reshape(flat);
}

namespace {

torch::Tensor to_time_major(const torch::Tensor& rows, int tasks, int64_t steps) {
  const int64_t per_task = rows.size(0) / (int64_t(tasks) * steps);
  return rows.reshape({tasks, steps, per_task}).transpose(0, 1).reshape({steps, tasks * per_task});
}

MsolBatch select_rows(const MsolBatch& b, const torch::Tensor& rows) {
  return {b.obs.index_select(0, rows),     b.z_prev.index_select(0, rows), b.b.index_select(0, rows),
          b.z.index_select(0, rows),       b.a.index_select(0, rows),      b.b_tilde.index_select(0, rows),
          b.mask.index_select(0, rows),    b.returns.index_select(0, rows)};
}

}  // namespace

MsolBatch task_major_rows(const MsolRollout& r) {
  auto tm = [&](const torch::Tensor& x) { return to_task_major(x, r.tasks); };
  return {tm(r.obs), tm(r.z_prev), tm(r.b), tm(r.z), tm(r.a), tm(r.b_tilde), tm(r.mask), torch::Tensor()};
}

MsolTargets msol_targets(models::HierarchicalPolicyImpl& policy, const MsolRollout& r, const MsolBatch& rows,
                         const MsolPpoOptions& o) {
  torch::NoGradGuard no_grad;
  const int64_t steps = r.reward.size(0);
  models::PolicyPass pass(policy, rows.obs);
  StepScores scores;
  if (scores_by_rows(pass)) {
    scores = score_rows(pass, rows.z_prev, rows.b, rows.z, rows.a, rows.mask, o.act);
  } else {
    MsolCoefficients c = o.coef;
    c.learn_priors = false;
    const MsolTerms terms = msol_terms(pass, rows, c);
    scores = {terms.value, terms.log_q, log_ratios(pass, rows.z_prev, rows.b, rows.z, rows.a, rows.mask, o.act)};
  }
  const LogRatios& lr = scores.ratios;
  const torch::Tensor values = to_time_major(scores.value, r.tasks, steps);
  models::PolicyPass last(policy, r.last_obs);
  const torch::Tensor bootstrap = last.value(r.last_z_prev);
  MsolTargets t;
  t.log_q = scores.log_q;
  t.regularised_reward = regularised_reward(r.reward, to_time_major(lr.action, r.tasks, steps),
                                                   to_time_major(lr.termination, r.tasks, steps), r.mask, o.beta);
  const Advantages adv = gae(t.regularised_reward, values, shifted_values(values, bootstrap),
                                           r.done, o.gamma, o.gae_lambda);
  t.advantages = to_task_major(adv.advantages, r.tasks);
  t.returns = to_task_major(adv.returns, r.tasks);
  return t;
}

MsolPpoStats msol_ppo_update(models::HierarchicalPolicyImpl& policy, const MsolRollout& r, const MsolPpoOptions& o,
                             torch::optim::Optimizer& optimizer, const std::vector<torch::Tensor>& params,
                             at::Generator& gen) {
  if (r.reward.size(1) % r.tasks != 0) throw std::invalid_argument("msol_ppo_update: columns must divide into tasks");
  MsolBatch rows = task_major_rows(r);
  const int64_t total = rows.z.size(0), per_task = total / r.tasks;
  torch::Tensor old_logp;  // under the parameters that sampled the rollout: from the first epoch's targets
  const std::vector<int64_t> counts(size_t(r.tasks), per_task);
  const int count = minibatch_count(counts, o.ppo);
  const torch::Tensor task_offset = (torch::arange(r.tasks, torch::kInt64) * per_task).unsqueeze(1);
  // value (0.5 (V - R)^2, as the A2C loss logs it), policy, prior, entropy, clip fraction, approx KL, grad norm
  std::array<double, 7> sums{};
  int64_t steps = 0;
  for (int e = 0; e < o.ppo.epochs; ++e) {
    std::optional<StageScope> stage(std::in_place, Stage::Forward);
    const MsolTargets t = msol_targets(policy, r, rows, o);
    if (e == 0) old_logp = t.log_q;
    if (o.on_epoch) o.on_epoch(e, t.regularised_reward);
    torch::Tensor advantages = t.advantages;
    if (o.ppo.normalize_advantages)
      advantages = (advantages - advantages.mean()) / (advantages.std(/*unbiased=*/false) + 1e-8);
    rows.returns = t.returns;
    for (const Minibatch& mb : epoch_minibatches(counts, count, gen)) {
      stage.emplace(Stage::Forward);
      // Every task contributes the same number of rows (padding has weight 0): per-task heads see equal blocks.
      const torch::Tensor index = (task_offset + mb.position).reshape({-1});
      const MsolBatch batch = select_rows(rows, index);
      models::PolicyPass pass(policy, batch.obs);
      const MsolTerms terms = msol_terms_fused(pass, batch, o.coef);
      PpoSamples s;
      s.new_logp = terms.log_q;
      s.old_logp = old_logp.index_select(0, index);
      s.advantages = advantages.index_select(0, index);
      s.values = terms.value;
      s.returns = batch.returns;
      s.entropy = terms.entropy;
      if (o.coef.learn_priors) {
        s.penalty = terms.prior_nll;
        s.penalty_coef = o.coef.prior;
      }
      s.weight = mb.weight.reshape({-1}) / double(r.tasks);  // the mean over tasks of each task's mean
      PpoSettings settings = o.ppo;
      settings.entropy_coef = o.entropy_coef;
      const PpoLoss l = ppo_loss(s, settings);
      stage.emplace(Stage::Backward);
      release_grads(params);
      l.total.backward();
      stage.emplace(Stage::Optimizer);
      double grad_norm = 0.0;
      if (o.ppo.max_grad_norm > 0.0) {
        auto* fused = dynamic_cast<FusedAdam*>(&optimizer);
        grad_norm = fused ? fused->clip_and_step(params, o.ppo.max_grad_norm)
                          : torch::nn::utils::clip_grad_norm_(params, o.ppo.max_grad_norm);
        if (!fused) optimizer.step();
      } else {
        optimizer.step();
      }
      stage.emplace(Stage::Other);
      const std::array<double, 7> logged = {0.5 * l.value, l.policy,  l.penalty,  l.entropy,
                                            l.clip_fraction, l.approx_kl, grad_norm};
      for (size_t j = 0; j < sums.size(); ++j) sums[j] += logged[j];
      ++steps;
    }
  }
  std::array<torch::Tensor, 7> mean;
  for (size_t j = 0; j < sums.size(); ++j)
    mean[j] = torch::scalar_tensor(sums[j] / double(std::max<int64_t>(steps, 1)), torch::kFloat64);
  return {mean[0], mean[1], mean[2], mean[3], mean[4], mean[5], mean[6]};
}

}  // namespace msol::algos
