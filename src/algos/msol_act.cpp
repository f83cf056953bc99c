// Sampling order and regularised-reward terms of one step.
#include "algos/msol_act.h"


#include "algos/msol.h"

namespace msol::algos {
namespace {

torch::Tensor pick(const torch::Tensor& logp, const torch::Tensor& index) {
  return logp.gather(1, index.unsqueeze(1)).squeeze(1);
}

torch::Tensor choose(const torch::Tensor& logp, bool greedy, at::Generator& gen, models::RowSlice rows) {
  return greedy ? logp.argmax(-1) : models::sample_categorical(logp, gen, rows);
}

// ln p^T(b): the fixed Bernoulli prior during option learning, the learned p^T_theta at transfer.
torch::Tensor termination_prior_logp(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& b,
                                     const ActOptions& o) {
  return o.fixed_termination_prior ? fixed_termination_prior_logp(b, o.termination_alpha)
                                   : pick(pass.prior_termination_logp(z_prev), b.to(torch::kInt64));
}

}  // namespace

LogRatios log_ratios(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& b,
                     const torch::Tensor& z, const torch::Tensor& a, const torch::Tensor& mask, const ActOptions& o) {
  LogRatios r;
  r.action = pick(pass.prior_action_logp(z), a) - pick(pass.action_logp(z), a);
  r.termination = o.hierarchical ? (termination_prior_logp(pass, z_prev, b, o) -
                                    pick(pass.termination_logp(z_prev), b.to(torch::kInt64))) * mask
                                 : torch::zeros_like(mask);
  return r;
}

Decision decide(models::PolicyPass& pass, const torch::Tensor& z_prev,
                const torch::Tensor& start, const ActOptions& o, at::Generator& gen) {
  Decision d;
  const int64_t n = z_prev.size(0);
  const int m = pass.config().num_options;
  const bool primitives = pass.config().num_primitives > 0;
  // The previous choice ends for certain at an episode start and after a primitive action's one step.
  const torch::Tensor forced = primitives ? torch::maximum(start, (z_prev >= m).to(torch::kFloat)) : start;
  d.mask = 1.0 - forced;
  if (o.hierarchical) {
    const torch::Tensor logq_t = pass.termination_logp(z_prev);
    d.b = torch::maximum(choose(logq_t, o.greedy, gen, o.rows).to(torch::kFloat), forced);
    const torch::Tensor logq_h = pass.master_logp();
    const torch::Tensor z_master = choose(logq_h, o.greedy, gen, o.rows);
    d.master_entropy = -(logq_h.exp() * logq_h).sum(-1);
    d.z = torch::where(d.b > 0.5, z_master, z_prev);
    // The termination prior learns whether the master would have switched, from a fresh sample.
    d.b_tilde = (models::sample_categorical(logq_h, gen, o.rows) != z_prev).to(torch::kInt64);
    d.termination_log_ratio =
        (termination_prior_logp(pass, z_prev, d.b, o) - pick(logq_t, d.b.to(torch::kInt64))) * d.mask;
  } else {
    d.b = torch::ones({n});
    d.z = torch::zeros({n}, torch::kInt64);
    d.b_tilde = torch::zeros({n}, torch::kInt64);
    d.termination_log_ratio = torch::zeros({n});
    d.master_entropy = torch::zeros({n});
  }
  const torch::Tensor logq_l = pass.action_logp(d.z);
  d.a = choose(logq_l, o.greedy, gen, o.rows);
  if (primitives) d.a = torch::where(d.z >= m, d.z - m, d.a);  // the point mass, whatever the sampler's rounding
  d.action_log_ratio = pick(pass.prior_action_logp(d.z), d.a) - pick(logq_l, d.a);
  return d;
}


}  // namespace msol::algos
