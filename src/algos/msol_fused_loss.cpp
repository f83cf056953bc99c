// The MSOL loss (algos/msol.cpp msol_loss) with its gradient through the heads written out by hand.
//
// For a head with logits x, l = log_softmax(x), p = exp(l) and entropy H = -sum p l:
//   d l_k / d x_j = [k = j] - p_j          d H / d x_j = -p_j (l_j + H)
// The loss reads each head as a coefficient s on the log-probability of one index and e on the entropy, so
//   dL/dx = s (p - onehot) ... with the sign of -s ln q: -s (onehot - p) = s (p - onehot), and e p (l + H) for -e H.
// Per row (B rows, A = R - V, g = dL_total / B):
//   value            dV   = -2 lambda_V A g
//   q^L(a|s,z)       s = A g,            e = lambda_H g
//   q^H(z|s)         s = A b g,          e = lambda_H b g
//   q^T(b|s,z_prev)  s = A mask g,       e = lambda_H mask g
//   p^L(a|s,z)       s = lambda_P g,     e = 0
//   p^T(b~|s,z_prev) s = lambda_P mask g, e = 0
// and for the linear map x = f W + c: dW = f^T dx, dc = sum dx, df = dx W^T (per task for the task heads).
//
// The same node also serves as the per-row terms of msol_terms (value V, log q, entropy H, prior NLL), for losses
// built on them with autograd (PPO's clipped surrogate). Its backward then reads the upstream gradients
// dV, d ln q, dH and d nll per row and takes, per head,
//   value dV;   q^L s = -d ln q, e = -dH;   q^H s, e times b;   q^T s, e times mask;
//   p^L s = d nll;   p^T s = d nll mask
// (for -e H: dL/dx = dH dH/dx = -dH p (l + H), so e = -dH; for -s ln q: s = -d ln q).
#include <torch/torch.h>

#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "algos/msol.h"

namespace msol::algos {
namespace {

using models::Role;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

enum Head : int { kMaster = 0, kValue, kTermination, kAction, kPriorAction, kPriorTermination, kHeads };

// Where each head's features, weight and bias sit among the autograd inputs (-1: the head is not in the loss).
struct Layout {
  std::array<int, kHeads> features{}, weight{}, bias{};
  std::array<bool, kHeads> per_task{};
  int inputs = 0;
  bool terms = false;  // outputs the per-row terms (value, log q, entropy, prior nll) rather than the A2C loss
  MsolCoefficients coef;
  MsolBatch batch;
};

// The heads' own forward products: TaskHeads' per-task one, and Linear's.
torch::Tensor logits(const torch::Tensor& f, const torch::Tensor& w, const torch::Tensor& b, bool per_task) {
  return per_task ? models::TaskHeadsImpl::apply(f, w, b) : torch::nn::functional::linear(f, w, b);
}

// A per-row coefficient of the backward pass: none, or one float per row.
class Coefficients {
 public:
  Coefficients() = default;
  // The rows of an upstream gradient (of any strides, e.g. a mean's expanded one), times `sign`; none if undefined.
  static Coefficients of(const torch::Tensor& g, float sign = 1.0f) {
    Coefficients c;
    if (!g.defined()) return c;
    const auto a = g.accessor<float, 1>();
    c.v_.resize(size_t(a.size(0)));
    for (int64_t i = 0; i < a.size(0); ++i) c.v_[size_t(i)] = sign == 1.0f ? a[i] : -a[i];
    c.defined_ = true;
    return c;
  }
  static Coefficients times(const torch::Tensor& x, float k) { return of(x).times(k); }
  static Coefficients constant(float value, int64_t rows) {
    Coefficients c;
    c.v_.assign(size_t(rows), value);
    c.defined_ = true;
    return c;
  }
  bool defined() const { return defined_; }
  float operator[](int64_t i) const { return v_[size_t(i)]; }
  // Row by row times k, or times a float [rows] tensor (x * y as the tensors would round it); none stays none.
  Coefficients times(float k) const {
    Coefficients c = *this;
    for (float& v : c.v_) v = v * k;
    return c;
  }
  Coefficients times(const torch::Tensor& y) const {
    Coefficients c = *this;
    if (!defined_) return c;
    const auto a = y.accessor<float, 1>();
    for (size_t i = 0; i < c.v_.size(); ++i) c.v_[i] = c.v_[i] * a[int64_t(i)];
    return c;
  }
  torch::Tensor tensor() const { return torch::tensor(v_); }

 private:
  std::vector<float> v_;
  bool defined_ = false;
};

// dL/dx of a categorical head with probabilities p, log-probabilities l and entropies H: per row
// s p + (e p)(l + H), then -s added at the row's index (d.scatter_add(1, index, -s)); s = 0 where undefined.
torch::Tensor categorical_grad(const torch::Tensor& prob, const torch::Tensor& logp, const torch::Tensor& entropy,
                               const torch::Tensor& index, const Coefficients& s, const Coefficients& e,
                               int64_t rows) {
  const torch::Tensor p_t = prob.contiguous(), l_t = logp.contiguous(), h_t = entropy.contiguous();
  const torch::Tensor i_t = index.to(torch::kInt64).contiguous();
  const int64_t k = p_t.size(1);
  torch::Tensor out = torch::empty({rows, k});
  const float *p = p_t.data_ptr<float>(), *l = l_t.data_ptr<float>(), *h = h_t.data_ptr<float>();
  const int64_t* picked = i_t.data_ptr<int64_t>();
  float* d = out.data_ptr<float>();
  for (int64_t r = 0; r < rows; ++r) {
    const float sr = s.defined() ? s[r] : 0.0f;
    for (int64_t j = 0; j < k; ++j) {
      float v = sr * p[r * k + j];
      if (e.defined()) {
        const float ep = e[r] * p[r * k + j];
        v = v + ep * (l[r * k + j] + h[r]);
      }
      d[r * k + j] = v;
    }
    if (picked[r] < 0 || picked[r] >= k)
      throw std::out_of_range("msol loss: row " + std::to_string(r) + " picks index " + std::to_string(picked[r]) +
                              " of a head with " + std::to_string(k) + " outcomes");
    float& at = d[r * k + picked[r]];
    at = at + -sr;
  }
  return out;
}

class MsolHeadsLoss : public torch::autograd::Function<MsolHeadsLoss> {
 public:
  // Outputs: total, then (not differentiable) value, policy, prior, entropy.
  static variable_list forward(AutogradContext* ctx, at::TensorList in, const Layout& layout) {
    const MsolBatch& batch = layout.batch;
    const MsolCoefficients& c = layout.coef;
    auto has = [&](Head h) { return layout.weight[h] >= 0; };
    auto x_of = [&](Head h) {
      return logits(in[size_t(layout.features[h])], in[size_t(layout.weight[h])], in[size_t(layout.bias[h])],
                    layout.per_task[h]);
    };
    std::array<torch::Tensor, kHeads> logp, prob, entropy;
    for (Head h : {kMaster, kTermination, kAction, kPriorAction, kPriorTermination}) {
      if (!has(h)) continue;
      logp[h] = torch::log_softmax(x_of(h), -1);
      prob[h] = logp[h].exp();
      entropy[h] = -(prob[h] * logp[h]).sum(-1);
    }
    // As msol_terms and msol_loss, operation for operation.
    const torch::Tensor value = x_of(kValue).squeeze(-1);
    torch::Tensor log_q = pick(logp[kAction], batch.a);
    torch::Tensor ent = entropy[kAction];
    if (c.hierarchical) {
      log_q = log_q + pick(logp[kMaster], batch.z) * batch.b + pick(logp[kTermination], batch.b.to(torch::kInt64)) * batch.mask;
      ent = ent + entropy[kTermination] * batch.mask + entropy[kMaster] * batch.b;
    }
    torch::Tensor nll;
    if (c.learn_priors) {
      nll = -pick(logp[kPriorAction], batch.a);
      if (c.hierarchical) nll = nll - pick(logp[kPriorTermination], batch.b_tilde) * batch.mask;
    }
    for (int h = 0; h < kHeads; ++h)
      if (logp[size_t(h)].defined()) {
        ctx->saved_data["logp" + std::to_string(h)] = logp[size_t(h)];
        ctx->saved_data["prob" + std::to_string(h)] = prob[size_t(h)];
        ctx->saved_data["entropy" + std::to_string(h)] = entropy[size_t(h)];
      }
    ctx->save_for_backward(in.vec());
    save_layout(ctx, layout);
    if (layout.terms) {
      if (!nll.defined()) {
        nll = torch::zeros_like(value);
        ctx->mark_non_differentiable({nll});
      }
      return {value, log_q, ent, nll};
    }
    const torch::Tensor advantage = batch.returns - value;
    const torch::Tensor value_loss = 0.5 * advantage.pow(2).mean();
    const torch::Tensor policy_loss = -(advantage * log_q).mean();
    const torch::Tensor entropy_mean = ent.mean();
    torch::Tensor total = 2.0 * c.value * value_loss + policy_loss - c.entropy * entropy_mean;
    torch::Tensor prior_loss = torch::zeros({});
    if (c.learn_priors) {
      prior_loss = nll.mean();
      total = total + c.prior * prior_loss;
    }
    ctx->saved_data["advantage"] = advantage;
    variable_list out = {total, value_loss, policy_loss, prior_loss, entropy_mean};
    ctx->mark_non_differentiable({value_loss, policy_loss, prior_loss, entropy_mean});
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const Layout layout = load_layout(ctx);
    const MsolBatch& batch = layout.batch;
    const MsolCoefficients& c = layout.coef;
    const variable_list in = ctx->get_saved_variables();
    const int64_t rows = batch.a.size(0);
    auto saved = [&](const char* what, int h) { return ctx->saved_data[what + std::to_string(h)].toTensor(); };

    // Per row: dL/dV, and the coefficients s (on -ln q) and e (on -H) of the posteriors and s of the priors.
    // Written as plain float loops, each one the tensor expression's operations in their order (so the values are
    // those of the expression bit for bit: elementwise float products and sums round alike either way).
    Coefficients dvalue, sq, eq, sp;
    if (layout.terms) {
      dvalue = Coefficients::of(grad_out[0]);
      sq = Coefficients::of(grad_out[1], -1.0f);
      eq = Coefficients::of(grad_out[2], -1.0f);
      sp = Coefficients::of(grad_out[3]);
    } else {
      // grad_out[0] / rows, then the advantage times it, and the scalars as float, as the tensor operations round.
      const float g = grad_out[0].item<float>() / float(rows);
      const torch::Tensor advantage = ctx->saved_data["advantage"].toTensor().contiguous();
      sq = Coefficients::times(advantage, g);
      dvalue = sq.times(float(-2.0 * c.value));
      eq = Coefficients::constant(float(c.entropy) * g, rows);
      if (c.learn_priors) sp = Coefficients::constant(float(c.prior) * g, rows);
    }

    // dL/dx per head.
    std::array<torch::Tensor, kHeads> dx;
    auto categorical = [&](Head h, const torch::Tensor& index, const Coefficients& s, const Coefficients& e) {
      if (!s.defined() && !e.defined()) return;
      dx[h] = categorical_grad(saved("prob", h), saved("logp", h), saved("entropy", h), index, s, e, rows);
    };
    if (dvalue.defined()) dx[kValue] = dvalue.tensor().unsqueeze(1);
    categorical(kAction, batch.a, sq, eq);
    if (c.hierarchical) {
      categorical(kMaster, batch.z, sq.times(batch.b), eq.times(batch.b));
      categorical(kTermination, batch.b.to(torch::kInt64), sq.times(batch.mask), eq.times(batch.mask));
    }
    if (c.learn_priors && sp.defined()) {
      categorical(kPriorAction, batch.a, sp, Coefficients());
      if (c.hierarchical) categorical(kPriorTermination, batch.b_tilde, sp.times(batch.mask), Coefficients());
    }

    variable_list grads(size_t(layout.inputs) + 1);  // + the Layout argument
    auto accumulate = [&](int index, const torch::Tensor& d) {
      if (index < 0 || !ctx->needs_input_grad(size_t(index))) return;
      torch::Tensor& slot = grads[size_t(index)];
      slot = slot.defined() ? slot + d : d;
    };
    for (int h = 0; h < kHeads; ++h) {
      if (!dx[size_t(h)].defined()) continue;
      const torch::Tensor& f = in[size_t(layout.features[size_t(h)])];
      const torch::Tensor& w = in[size_t(layout.weight[size_t(h)])];
      const torch::Tensor& d = dx[size_t(h)];
      if (layout.per_task[size_t(h)]) {
        const models::TaskHeadsImpl::Grads g =
            models::TaskHeadsImpl::backward(f, w, d, ctx->needs_input_grad(size_t(layout.weight[size_t(h)])),
                                            ctx->needs_input_grad(size_t(layout.features[size_t(h)])));
        if (g.weight.defined()) accumulate(layout.weight[size_t(h)], g.weight);
        accumulate(layout.bias[size_t(h)], g.bias);
        if (g.x.defined()) accumulate(layout.features[size_t(h)], g.x);
      } else {
        if (ctx->needs_input_grad(size_t(layout.weight[size_t(h)]))) accumulate(layout.weight[size_t(h)], d.t().mm(f));
        accumulate(layout.bias[size_t(h)], d.sum(0));
        if (ctx->needs_input_grad(size_t(layout.features[size_t(h)]))) accumulate(layout.features[size_t(h)], d.mm(w));
      }
    }
    return grads;
  }

 private:
  // The layout travels with the node as IValues (what AutogradContext keeps).
  static void save_layout(AutogradContext* ctx, const Layout& l) {
    std::vector<int64_t> ints;
    for (int h = 0; h < kHeads; ++h)
      for (int64_t v : {int64_t(l.features[size_t(h)]), int64_t(l.weight[size_t(h)]), int64_t(l.bias[size_t(h)]),
                        int64_t(l.per_task[size_t(h)])})
        ints.push_back(v);
    for (int64_t v : {int64_t(l.inputs), int64_t(l.coef.hierarchical), int64_t(l.coef.learn_priors), int64_t(l.terms)})
      ints.push_back(v);
    ctx->saved_data["layout"] = ints;
    ctx->saved_data["coef"] = std::vector<double>{l.coef.value, l.coef.prior, l.coef.entropy};
    ctx->saved_data["z"] = l.batch.z;
    ctx->saved_data["a"] = l.batch.a;
    ctx->saved_data["b"] = l.batch.b;
    ctx->saved_data["b_tilde"] = l.batch.b_tilde;
    ctx->saved_data["mask"] = l.batch.mask;
  }
  static Layout load_layout(AutogradContext* ctx) {
    Layout l;
    const std::vector<int64_t> ints = ctx->saved_data["layout"].toIntVector();
    size_t k = 0;
    for (int h = 0; h < kHeads; ++h) {
      l.features[size_t(h)] = int(ints[k++]);
      l.weight[size_t(h)] = int(ints[k++]);
      l.bias[size_t(h)] = int(ints[k++]);
      l.per_task[size_t(h)] = ints[k++] != 0;
    }
    l.inputs = int(ints[k++]);
    l.coef.hierarchical = ints[k++] != 0;
    l.coef.learn_priors = ints[k++] != 0;
    l.terms = ints[k++] != 0;
    const std::vector<double> coef = ctx->saved_data["coef"].toDoubleVector();
    l.coef.value = coef[0];
    l.coef.prior = coef[1];
    l.coef.entropy = coef[2];
    l.batch.z = ctx->saved_data["z"].toTensor();
    l.batch.a = ctx->saved_data["a"].toTensor();
    l.batch.b = ctx->saved_data["b"].toTensor();
    l.batch.b_tilde = ctx->saved_data["b_tilde"].toTensor();
    l.batch.mask = ctx->saved_data["mask"].toTensor();
    return l;
  }
};

// The node's inputs for the pass's heads: each distinct feature map once, then every head's weight and bias.
variable_list apply_heads(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c, bool terms) {
  models::HierarchicalPolicyImpl& policy = pass.policy();
  Layout layout;
  layout.terms = terms;
  layout.coef = c;
  layout.batch = batch;
  layout.features.fill(-1);
  layout.weight.fill(-1);
  layout.bias.fill(-1);
  std::vector<torch::Tensor> in;
  // Each distinct feature tensor is one input (the pass caches them: in training one encoder serves every role).
  auto feature_input = [&](const torch::Tensor& f) {
    for (size_t i = 0; i < in.size(); ++i)
      if (in[i].is_same(f)) return int(i);
    in.push_back(f);
    return int(in.size() - 1);
  };
  const torch::Tensor z_prev = pass.option_index(batch.z_prev);
  auto task_head = [&](Head h, models::TaskHeadsImpl& heads, const torch::Tensor& f) {
    layout.features[h] = feature_input(f);
    layout.per_task[h] = true;
    const auto [w, b] = heads.window_parameters();
    in.push_back(w);
    layout.weight[h] = int(in.size() - 1);
    in.push_back(b);
    layout.bias[h] = int(in.size() - 1);
  };
  auto shared_head = [&](Head h, torch::nn::LinearImpl& linear, const torch::Tensor& f) {
    layout.features[h] = feature_input(f);
    in.push_back(linear.weight);
    layout.weight[h] = int(in.size() - 1);
    in.push_back(linear.bias);
    layout.bias[h] = int(in.size() - 1);
  };
  task_head(kValue, *policy.value_, pass.features(Role::Master, z_prev));
  task_head(kAction, *policy.option_policy_, pass.features(Role::Option, batch.z));
  if (c.hierarchical) {
    task_head(kMaster, *policy.master_, pass.features(Role::Master, pass.no_option()));
    task_head(kTermination, *policy.termination_, pass.features(Role::Option, z_prev));
  }
  if (c.learn_priors) {
    shared_head(kPriorAction, *policy.prior_policy_, pass.features(Role::Prior, batch.z));
    if (c.hierarchical) shared_head(kPriorTermination, *policy.prior_termination_, pass.features(Role::Prior, z_prev));
  }
  layout.inputs = int(in.size());
  return MsolHeadsLoss::apply(at::TensorList(in), layout);
}

bool fusable(models::PolicyPass& pass) {
  return !pass.policy().tied() && pass.config().num_primitives == 0 && torch::GradMode::is_enabled();
}

}  // namespace

MsolLoss msol_loss_fused(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c) {
  if (!fusable(pass)) return msol_loss(pass, batch, c);
  const variable_list out = apply_heads(pass, batch, c, /*terms=*/false);
  MsolLoss loss;
  loss.total = out[0];
  loss.value = out[1];
  loss.policy = out[2];
  loss.prior = out[3];
  loss.entropy = out[4];
  return loss;
}

MsolTerms msol_terms_fused(models::PolicyPass& pass, const MsolBatch& batch, const MsolCoefficients& c) {
  if (!fusable(pass)) return msol_terms(pass, batch, c);
  const variable_list out = apply_heads(pass, batch, c, /*terms=*/true);
  MsolTerms t;
  t.value = out[0];
  t.log_q = out[1];
  t.entropy = out[2];
  if (c.learn_priors) t.prior_nll = out[3];
  return t;
}

}  // namespace msol::algos
