// Gaussian options' sampling and loss terms, as whole-batch LibTorch operations.
#include "algos/gaussian_msol.h"

#include "models/categorical.h"

namespace msol::algos {
namespace {

torch::Tensor choose(const torch::Tensor& logp, bool greedy, at::Generator& gen) {
  return greedy ? logp.argmax(-1) : models::sample_categorical(logp, gen);
}

torch::Tensor entropy_of(const torch::Tensor& logp) { return -(logp.exp() * logp).sum(-1); }

}  // namespace

GaussianDecision decide_gaussian(models::GaussianOptionPass& pass, const torch::Tensor& z_prev, const torch::Tensor& start,
                                 const ActOptions& o, at::Generator& gen) {
  GaussianDecision d;
  const int64_t n = z_prev.size(0);
  d.mask = 1.0 - start;
  if (o.hierarchical) {
    const torch::Tensor logq_t = pass.termination_logp(z_prev);
    d.b = torch::maximum(choose(logq_t, o.greedy, gen).to(torch::kFloat), start);
    const torch::Tensor logq_h = pass.master_logp();
    d.master_entropy = entropy_of(logq_h);
    d.z = torch::where(d.b > 0.5, choose(logq_h, o.greedy, gen), z_prev);
    // The termination prior learns whether the master would have switched, from a fresh sample.
    d.b_tilde = (models::sample_categorical(logq_h, gen) != z_prev).to(torch::kInt64);
  } else {
    d.b = torch::ones({n});
    d.z = torch::zeros({n}, torch::kInt64);
    d.b_tilde = torch::zeros({n}, torch::kInt64);
    d.termination_log_ratio = torch::zeros({n});
    d.master_entropy = torch::zeros({n});
  }
  const models::SquashedGaussian q = pass.option(d.z);
  d.pre_tanh = o.greedy ? q.mean : models::sample_squashed(q, gen).pre_tanh;
  d.action = d.pre_tanh.tanh();
  LogRatios r = gaussian_log_ratios(pass, z_prev, d.b, d.z, d.pre_tanh, d.mask, o);
  d.action_log_ratio = r.action;
  if (o.hierarchical) d.termination_log_ratio = r.termination;
  return d;
}

LogRatios gaussian_log_ratios(models::GaussianOptionPass& pass, const torch::Tensor& z_prev, const torch::Tensor& b,
                              const torch::Tensor& z, const torch::Tensor& pre_tanh, const torch::Tensor& mask,
                              const ActOptions& o) {
  LogRatios r;
  r.action = models::gaussian_log_prob(pass.prior_option(z), pre_tanh) - models::gaussian_log_prob(pass.option(z), pre_tanh);
  if (!o.hierarchical) {
    r.termination = torch::zeros_like(mask);
    return r;
  }
  const torch::Tensor b_index = b.to(torch::kInt64);
  const torch::Tensor prior_t = o.fixed_termination_prior ? fixed_termination_prior_logp(b, o.termination_alpha)
                                                          : pick(pass.prior_termination_logp(z_prev), b_index);
  r.termination = (prior_t - pick(pass.termination_logp(z_prev), b_index)) * mask;
  return r;
}

MsolTerms gaussian_msol_terms(models::GaussianOptionPass& pass, const GaussianMsolBatch& batch, const MsolCoefficients& c) {
  MsolTerms t;
  t.value = pass.value(batch.z_prev);
  const models::SquashedGaussian q = pass.option(batch.z);
  t.log_q = models::squashed_log_prob(q, batch.pre_tanh);
  t.entropy = !c.action_entropy   ? torch::zeros_like(t.value)
              : c.squashed_entropy ? models::squashed_entropy_at(q, batch.pre_tanh)
                                   : models::gaussian_entropy(q);
  if (c.hierarchical) {
    const torch::Tensor logq_h = pass.master_logp();
    const torch::Tensor logq_t = pass.termination_logp(batch.z_prev);
    t.log_q = t.log_q + pick(logq_h, batch.z) * batch.b + pick(logq_t, batch.b.to(torch::kInt64)) * batch.mask;
    t.entropy = t.entropy + entropy_of(logq_t) * batch.mask + entropy_of(logq_h) * batch.b;
  }
  if (c.learn_priors) {
    t.prior_nll = -models::squashed_log_prob(pass.prior_option(batch.z), batch.pre_tanh);
    if (c.hierarchical)
      t.prior_nll = t.prior_nll - pick(pass.prior_termination_logp(batch.z_prev), batch.b_tilde) * batch.mask;
  }
  return t;
}

}  // namespace msol::algos
