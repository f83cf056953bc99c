// MSOL loss terms, written as the paper's equations (appendix B).
#include "algos/msol.h"

#include <cmath>

namespace msol::algos {
namespace {

torch::Tensor entropy_of(const torch::Tensor& logp) { return -(logp.exp() * logp).sum(-1); }

}  // namespace

torch::Tensor pick(const torch::Tensor& logp, const torch::Tensor& index) {
  return logp.gather(1, index.unsqueeze(1)).squeeze(1);
}

torch::Tensor regularised_reward(const torch::Tensor& reward, const torch::Tensor& action_log_ratio,
                                 const torch::Tensor& termination_log_ratio, const torch::Tensor& mask, double beta) {
  return reward + beta * action_log_ratio + beta * termination_log_ratio * mask;
}

torch::Tensor fixed_termination_prior_logp(const torch::Tensor& b, double alpha) {
  return torch::where(b > 0.5, torch::full_like(b, std::log(1.0 - alpha)), torch::full_like(b, std::log(alpha)));
}

MsolTerms msol_terms(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c) {
  MsolTerms t;
  t.value = pass.value(batch.z_prev);
  const torch::Tensor logq_l = pass.action_logp(batch.z);
  t.log_q = pick(logq_l, batch.a);
  t.entropy = entropy_of(logq_l);
  if (c.hierarchical) {
    const torch::Tensor logq_h = pass.master_logp();
    const torch::Tensor logq_t = pass.termination_logp(batch.z_prev);
    t.log_q = t.log_q + pick(logq_h, batch.z) * batch.b + pick(logq_t, batch.b.to(torch::kInt64)) * batch.mask;
    t.entropy = t.entropy + entropy_of(logq_t) * batch.mask + entropy_of(logq_h) * batch.b;
  }
  if (c.learn_priors) {
    t.prior_nll = -pick(pass.prior_action_logp(batch.z), batch.a);
    if (c.hierarchical)
      t.prior_nll = t.prior_nll - pick(pass.prior_termination_logp(batch.z_prev), batch.b_tilde) * batch.mask;
  }
  return t;
}

MsolLoss msol_loss(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c) {
  return msol_loss_from_terms(msol_terms(pass, batch, c), batch.returns, c);
}

torch::Tensor standardize_per_task(const torch::Tensor& x, const torch::Tensor& task, int tasks) {
  const torch::Tensor zeros = torch::zeros({tasks}, x.options());
  const torch::Tensor count = zeros.index_add(0, task, torch::ones_like(x)).clamp_min(1.0);
  const torch::Tensor centred = x - (zeros.index_add(0, task, x) / count).index_select(0, task);
  const torch::Tensor std = (zeros.index_add(0, task, centred.square()) / count).sqrt();
  return centred / (std.index_select(0, task) + 1e-8);
}

MsolLoss msol_loss_from_terms(const MsolTerms& t, const torch::Tensor& returns, const MsolCoefficients& c,
                              const PolicyAdvantage& scale) {
  MsolLoss out;
  const torch::Tensor advantage = returns - t.value;
  out.value = 0.5 * advantage.pow(2).mean();
  const torch::Tensor policy_advantage =
      scale.task.defined() ? standardize_per_task(advantage.detach(), scale.task, scale.tasks) : advantage.detach();
  out.policy = -(policy_advantage * t.log_q).mean();
  out.entropy = t.entropy.mean();
  out.total = 2.0 * c.value * out.value + out.policy - c.entropy * out.entropy;
  if (c.learn_priors) {
    out.prior = t.prior_nll.mean();
    out.total = out.total + c.prior * out.prior;
  } else {
    out.prior = torch::zeros({});
  }
  return out;
}

}  // namespace msol::algos
