// Sampling order and regularised-reward terms of one step.
#include "algos/msol_act.h"


#include "algos/msol.h"
#include "models/row_kernels.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace msol::algos {
namespace {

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

Decision decide(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& start,
                const ActOptions& o, at::Generator& gen) {
  return torch::GradMode::is_enabled() ? decide_tensors(pass, z_prev, start, o, gen)
                                       : decide_rows(pass, z_prev, start, o, gen);
}

Decision decide_tensors(models::PolicyPass& pass, const torch::Tensor& z_prev, const torch::Tensor& start,
                        const ActOptions& o, at::Generator& gen) {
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


namespace {

namespace rows = models::rows;
using models::Role;

// One head's weights for the row kernels: TaskHeads ([T, F, out], inputs major) or a shared Linear ([out, F]).
struct Head {
  torch::Tensor weight, bias;  // kept contiguous and alive
  int64_t out = 0;
  bool per_task = false;
  int64_t count = 0;  // rows evaluated, for the FLOP tally
  const float* w = nullptr;
  const float* b = nullptr;

  static Head of(models::TaskHeadsImpl& h) {
    Head x{h.weight_.contiguous(), h.bias_.contiguous(), h.weight_.size(2), true};
    x.w = x.weight.data_ptr<float>();
    x.b = x.bias.data_ptr<float>();
    return x;
  }
  static Head of(torch::nn::LinearImpl& l) {
    Head x{l.weight.contiguous(), l.bias.contiguous(), l.weight.size(0), false};
    x.w = x.weight.data_ptr<float>();
    x.b = x.bias.data_ptr<float>();
    return x;
  }
  // The head's outputs for `task` on features f (width k) into y.
  void apply(const float* f, int64_t k, int64_t task, float* y) {
    ++count;
    if (per_task)
      rows::affine_in_major(f, w + task * k * out, b + task * out, k, out, y);
    else
      rows::affine_out_major(f, w, b, k, out, y);
  }
  // Log-probabilities of the head of `task` on features f (width k) into y.
  void logp(const float* f, int64_t k, int64_t task, float* y) {
    apply(f, k, task, y);
    rows::log_softmax(y, out);
  }
};

// The policy's heads for the row kernels, and where each row's task is: rows are task-major, the same count per
// task, over the heads' window of tasks. `caller` names the kernel in the error when the rows do not split.
struct PolicyHeads {
  Head master, termination, option_policy, prior_policy, prior_termination, value;
  int64_t first_task = 0, rows_per_task = 1;

  PolicyHeads(models::HierarchicalPolicyImpl& policy, int64_t n, const char* caller, bool with_value)
      : master(Head::of(*policy.master_)), termination(Head::of(*policy.termination_)),
        option_policy(Head::of(*policy.option_policy_)), prior_policy(Head::of(*policy.prior_policy_)),
        prior_termination(Head::of(*policy.prior_termination_)),
        value(with_value ? Head::of(*policy.value_) : Head{}), first_task(policy.master_->first_task()) {
    const int64_t tasks = policy.master_->window_tasks();
    if (tasks <= 0 || n % tasks != 0)
      throw std::invalid_argument(std::string(caller) + ": " + std::to_string(n) + " rows do not split into " +
                                  std::to_string(tasks) +
                                  " tasks' equal blocks (rows must be task-major, the same count per task)");
    rows_per_task = n / tasks;
  }
  int64_t task_of(int64_t row) const { return first_task + row / rows_per_task; }
  // The rows each head evaluated, to the FLOP tally.
  void tally(int64_t width) const {
    for (const Head* h : {&master, &termination, &option_policy, &prior_policy, &prior_termination, &value})
      if (h->count > 0) rows::tally(h->count, width, h->out);
  }
};

// The feature vectors relu(state_part + c_option) of one row, each (encoder, option) computed once.
class RowFeatures {
 public:
  RowFeatures(models::PolicyPass& pass, int64_t width) : pass_(pass), width_(width), buffer_(kSlots * size_t(width)) {}
  void start_row(int64_t row) {
    row_ = row;
    used_ = 0;
  }
  const float* of(Role role, int64_t option) {
    const Encoder& e = encoder(role);
    for (size_t k = 0; k < used_; ++k)
      if (keys_[k].first == e.index && keys_[k].second == option) return buffer_.data() + k * size_t(width_);
    if (used_ == kSlots) used_ = 0;  // more distinct vectors than slots: recompute (never with today's heads)
    float* out = buffer_.data() + used_ * size_t(width_);
    keys_[used_++] = {e.index, option};
    const int64_t state_row = e.row_of ? e.row_of[row_] : row_;
    rows::relu_sum(e.state + state_row * width_, e.option + option * width_, width_, out);
    return out;
  }

 private:
  static constexpr size_t kSlots = 6;
  struct Encoder {
    int index = -1;
    models::PolicyPass::Rows tensors;
    const float* state = nullptr;
    const float* option = nullptr;
    const int64_t* row_of = nullptr;
  };
  const Encoder& encoder(Role role) {
    Encoder& e = encoders_[size_t(role)];
    if (e.index < 0) {
      e.tensors = pass_.encoded_rows(role);
      e.state = e.tensors.state_part.data_ptr<float>();
      e.option = e.tensors.option_part.data_ptr<float>();
      e.row_of = e.tensors.row_of.defined() ? e.tensors.row_of.data_ptr<int64_t>() : nullptr;
      e.index = pass_.policy().encoder_of(role);
    }
    return e;
  }
  models::PolicyPass& pass_;
  int64_t width_;
  std::vector<float> buffer_;
  std::array<std::pair<int, int64_t>, kSlots> keys_{};
  size_t used_ = 0;
  int64_t row_ = 0;
  std::array<Encoder, 3> encoders_{};
};

// The termination's log-ratio in the regularised reward, (ln p^T(b|s,z_prev) - ln q^T(b|s,z_prev)) mask, from
// q^T's log-probabilities: p^T is the fixed prior (ln alpha to continue, ln(1 - alpha) to end) or the prior head
// on the prior's features of z_prev (into `scratch`, 2 floats).
struct TerminationPrior {
  bool fixed;
  float log_stay, log_end;
  explicit TerminationPrior(const ActOptions& o)
      : fixed(o.fixed_termination_prior), log_stay(float(std::log(o.termination_alpha))),
        log_end(float(std::log(1.0 - o.termination_alpha))) {}
  float log_ratio(int64_t b, const float* logq_t, float mask, PolicyHeads& heads, RowFeatures& features,
                  int64_t z_index, int64_t width, float* scratch) const {
    float prior_b;
    if (fixed) {
      prior_b = b == 1 ? log_end : log_stay;
    } else {
      heads.prior_termination.logp(features.of(Role::Prior, z_index), width, 0, scratch);
      prior_b = scratch[b];
    }
    return (prior_b - logq_t[b]) * mask;
  }
};

// The draws of decide_tensors, in its order: b, the master's z, the fresh master sample of b~, a (argmax
// choices draw nothing; b~ always draws). One uniform per row of the whole draw (every rank's rows).
struct RowUniforms {
  RowUniforms(const ActOptions& o, int64_t n, bool hier, at::Generator& gen)
      : total(o.rows.total > 0 ? o.rows.total : n), first(o.rows.total > 0 ? o.rows.first : 0) {
    const int count = hier ? (o.greedy ? 1 : 4) : (o.greedy ? 0 : 1);
    if (count > 0) uniforms = torch::rand({count, total}, gen, torch::kFloat);
    u = count > 0 ? uniforms.data_ptr<float>() + first : nullptr;
  }
  float at(int draw, int64_t i) const { return u[draw * total + i]; }
  int64_t total, first;
  torch::Tensor uniforms;
  const float* u = nullptr;
};

// One row's distributions: ln q^T (2), ln p^T (2), ln q^H over the choices, ln q^L and ln p^L over the actions.
struct RowScratch {
  RowScratch(int64_t choices, int64_t actions) : buffer(size_t(4 * (choices + actions + 2))) {
    logq_t = buffer.data();
    prior_t = logq_t + 2;
    logq_h = prior_t + 2;
    logq_l = logq_h + choices;
    prior_l = logq_l + actions;
  }
  std::vector<float> buffer;
  float *logq_t, *prior_t, *logq_h, *logq_l, *prior_l;
};

// The decision's tensors for n rows, to be filled row by row.
Decision empty_decision(int64_t n) {
  Decision d;
  d.b = torch::empty({n});
  d.z = torch::empty({n}, torch::kInt64);
  d.a = torch::empty({n}, torch::kInt64);
  d.b_tilde = torch::empty({n}, torch::kInt64);
  d.action_log_ratio = torch::empty({n});
  d.termination_log_ratio = torch::empty({n});
  d.mask = torch::empty({n});
  d.master_entropy = torch::empty({n});
  return d;
}

}  // namespace

Decision decide_rows(models::PolicyPass& pass, const torch::Tensor& z_prev_in, const torch::Tensor& start_in,
                     const ActOptions& o, at::Generator& gen) {
  torch::NoGradGuard no_grad;
  models::HierarchicalPolicyImpl& policy = pass.policy();
  const models::PolicyConfig& c = pass.config();
  const int64_t n = z_prev_in.size(0), width = c.features, m = c.num_options, primitives = c.num_primitives;
  const bool tied = policy.tied(), hier = o.hierarchical;
  const torch::Tensor z_prev_t = z_prev_in.to(torch::kInt64).contiguous();
  const torch::Tensor start_t = start_in.to(torch::kFloat).contiguous();
  const int64_t* z_prev = z_prev_t.data_ptr<int64_t>();
  const float* start = start_t.data_ptr<float>();

  const RowUniforms draws(o, n, hier, gen);
  const int u_b = 0, u_z = 1, u_tilde = o.greedy ? 0 : 2, u_a = hier ? 3 : 0;
  auto uniform = [&](int draw, int64_t i) { return draws.at(draw, i); };

  PolicyHeads heads(policy, n, "decide_rows", /*with_value=*/false);

  Decision d = empty_decision(n);
  float *b_out = d.b.data_ptr<float>(), *alr = d.action_log_ratio.data_ptr<float>(),
        *tlr = d.termination_log_ratio.data_ptr<float>(), *mask = d.mask.data_ptr<float>(),
        *entropy = d.master_entropy.data_ptr<float>();
  int64_t *z_out = d.z.data_ptr<int64_t>(), *a_out = d.a.data_ptr<int64_t>(), *tilde = d.b_tilde.data_ptr<int64_t>();

  const TerminationPrior termination_prior(o);
  RowScratch scratch(m + primitives, c.num_actions);
  float *logq_t = scratch.logq_t, *prior_t = scratch.prior_t, *logq_h = scratch.logq_h, *logq_l = scratch.logq_l,
        *prior_l = scratch.prior_l;
  RowFeatures features(pass, width);
  const int64_t actions = c.num_actions;
  // ln p^L(.|s,z) into y: the point mass of a primitive z, else the prior head on the prior's features.
  auto prior_action = [&](int64_t z, float* y) {
    if (primitives > 0 && z >= m) {
      std::fill(y, y + actions, -1e30f);
      y[z - m] = 0.0f;
    } else {
      heads.prior_policy.logp(features.of(Role::Prior, z), width, 0, y);
    }
  };
  for (int64_t i = 0; i < n; ++i) {
    features.start_row(i);
    const int64_t task = heads.task_of(i), zp = z_prev[i];
    const float forced = primitives > 0 ? std::max(start[i], zp >= m ? 1.0f : 0.0f) : start[i];
    mask[i] = 1.0f - forced;
    const int64_t z_index = primitives > 0 ? std::min(zp, m) : zp;  // a primitive's successor reads "no option"
    int64_t z = 0;
    if (hier) {
      if (tied)
        heads.prior_termination.logp(features.of(Role::Prior, z_index), width, 0, logq_t);
      else
        heads.termination.logp(features.of(Role::Option, z_index), width, task, logq_t);
      const int64_t sampled_b = o.greedy ? rows::argmax(logq_t, 2) : rows::sample(logq_t, 2, uniform(u_b, i));
      b_out[i] = std::max(float(sampled_b), forced);
      const int64_t b = b_out[i] > 0.5f ? 1 : 0;
      heads.master.logp(features.of(Role::Master, m), width, task, logq_h);
      const int64_t choices = m + primitives;
      const int64_t z_master = o.greedy ? rows::argmax(logq_h, choices) : rows::sample(logq_h, choices, uniform(u_z, i));
      entropy[i] = rows::entropy(logq_h, choices);
      z = b == 1 ? z_master : zp;
      tilde[i] = rows::sample(logq_h, choices, uniform(u_tilde, i)) != zp ? 1 : 0;
      tlr[i] = termination_prior.log_ratio(b, logq_t, mask[i], heads, features, z_index, width, prior_t);
    } else {  // one option (Distral, flat): b = 1 at every step, no master
      b_out[i] = 1.0f, tilde[i] = 0, tlr[i] = 0.0f, entropy[i] = 0.0f;
    }
    z_out[i] = z;
    if (tied)
      prior_action(z, logq_l);
    else
      heads.option_policy.logp(features.of(Role::Option, z), width, task, logq_l);
    int64_t a = o.greedy ? rows::argmax(logq_l, actions) : rows::sample(logq_l, actions, uniform(u_a, i));
    if (primitives > 0 && z >= m) a = z - m;  // the point mass, whatever the sampler's rounding
    a_out[i] = a;
    if (!tied) prior_action(z, prior_l);  // tied: q^L is p^L, the ratio is exactly 0
    alr[i] = tied ? logq_l[a] - logq_l[a] : prior_l[a] - logq_l[a];
  }
  heads.tally(width);
  return d;
}

bool scores_by_rows(models::PolicyPass& pass) {
  return !torch::GradMode::is_enabled() && !pass.policy().tied() && pass.config().num_primitives == 0;
}

StepScores score_rows(models::PolicyPass& pass, const torch::Tensor& z_prev_in, const torch::Tensor& b_in,
                      const torch::Tensor& z_in, const torch::Tensor& a_in, const torch::Tensor& mask_in,
                      const ActOptions& o) {
  if (!scores_by_rows(pass))
    throw std::logic_error("score_rows: needs autograd off, untied posteriors and no primitive actions");
  models::HierarchicalPolicyImpl& policy = pass.policy();
  const models::PolicyConfig& c = pass.config();
  const int64_t n = z_prev_in.size(0), width = c.features, m = c.num_options, actions = c.num_actions;
  const bool hier = o.hierarchical;
  const torch::Tensor z_prev_t = z_prev_in.to(torch::kInt64).contiguous(), z_t = z_in.to(torch::kInt64).contiguous(),
                      a_t = a_in.to(torch::kInt64).contiguous(), b_t = b_in.to(torch::kFloat).contiguous(),
                      mask_t = mask_in.to(torch::kFloat).contiguous();
  const int64_t *z_prev = z_prev_t.data_ptr<int64_t>(), *zs = z_t.data_ptr<int64_t>(), *as = a_t.data_ptr<int64_t>();
  const float *bs = b_t.data_ptr<float>(), *mask = mask_t.data_ptr<float>();

  PolicyHeads heads(policy, n, "score_rows", /*with_value=*/true);

  StepScores out;
  out.value = torch::empty({n});
  out.log_q = torch::empty({n});
  out.ratios.action = torch::empty({n});
  out.ratios.termination = torch::empty({n});
  float *v_out = out.value.data_ptr<float>(), *q_out = out.log_q.data_ptr<float>(),
        *alr = out.ratios.action.data_ptr<float>(), *tlr = out.ratios.termination.data_ptr<float>();
  const TerminationPrior termination_prior(o);
  std::vector<float> scratch(size_t(2 * (m + 2 + actions) + 1));
  float* logq_t = scratch.data();
  float* prior_t = logq_t + 2;
  float* logq_h = prior_t + 2;
  float* logq_l = logq_h + m;
  float* prior_l = logq_l + actions;
  RowFeatures features(pass, width);
  for (int64_t i = 0; i < n; ++i) {
    features.start_row(i);
    const int64_t task = heads.task_of(i), zp = z_prev[i], z = zs[i], a = as[i];
    heads.value.apply(features.of(Role::Master, zp), width, task, v_out + i);
    heads.option_policy.logp(features.of(Role::Option, z), width, task, logq_l);
    heads.prior_policy.logp(features.of(Role::Prior, z), width, 0, prior_l);
    alr[i] = prior_l[a] - logq_l[a];
    // As msol_terms: ln q^L(a) + ln q^H(z) b + ln q^T(b) mask. A term whose factor is 0 adds a zero, so its head is
    // not evaluated (the master's where the option went on, the termination's at episode starts): the same sums.
    float log_q = logq_l[a];
    tlr[i] = 0.0f;
    if (hier) {
      const int64_t b = bs[i] > 0.5f ? 1 : 0;
      if (bs[i] != 0.0f) {
        heads.master.logp(features.of(Role::Master, m), width, task, logq_h);
        log_q = log_q + logq_h[z] * bs[i];
      }
      if (mask[i] != 0.0f) {
        heads.termination.logp(features.of(Role::Option, zp), width, task, logq_t);
        log_q = log_q + logq_t[b] * mask[i];
        tlr[i] = termination_prior.log_ratio(b, logq_t, mask[i], heads, features, zp, width, prior_t);
      }
    }
    q_out[i] = log_q;
  }
  heads.tally(width);
  return out;
}

}  // namespace msol::algos
