// GAE, grouped minibatches and the clipped-surrogate PPO loss and update loop.
#include "algos/ppo.h"

#include "algos/fused_optim.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

#include "algos/stage_clock.h"

namespace msol::algos {

Advantages gae(const torch::Tensor& rewards, const torch::Tensor& values, const torch::Tensor& next_values,
               const torch::Tensor& dones, double gamma, double lambda) {
  if (rewards.dim() != 2 || values.sizes() != rewards.sizes() || next_values.sizes() != rewards.sizes() ||
      dones.sizes() != rewards.sizes())
    throw std::invalid_argument("gae: rewards, values, next_values and dones must all be [S, N]");
  const torch::Tensor r = rewards.detach().to(torch::kFloat).contiguous();
  const torch::Tensor v = values.detach().to(torch::kFloat).contiguous();
  const torch::Tensor nv = next_values.detach().to(torch::kFloat).contiguous();
  const torch::Tensor d = dones.detach().to(torch::kFloat).contiguous();
  const int64_t steps = r.size(0), n = r.size(1);
  torch::Tensor adv = torch::empty({steps, n});
  const float *rp = r.data_ptr<float>(), *vp = v.data_ptr<float>(), *nvp = nv.data_ptr<float>(), *dp = d.data_ptr<float>();
  float* ap = adv.data_ptr<float>();
  const auto g = static_cast<float>(gamma), gl = static_cast<float>(gamma * lambda);
  // A sequential recursion over time: a plain loop beats S small tensor ops.
  for (int64_t i = 0; i < n; ++i) {
    float next_adv = 0.0f;
    for (int64_t t = steps - 1; t >= 0; --t) {
      const int64_t k = t * n + i;
      const float live = 1.0f - dp[k];
      const float delta = rp[k] + g * live * nvp[k] - vp[k];
      next_adv = delta + gl * live * next_adv;
      ap[k] = next_adv;
    }
  }
  return {adv, adv + v};
}

torch::Tensor shifted_values(const torch::Tensor& values, const torch::Tensor& bootstrap) {
  return torch::cat({values.slice(0, 1), bootstrap.reshape({1, values.size(1)}).to(values.dtype())}, 0);
}

torch::Tensor GroupedRows::gather(const torch::Tensor& x) const {
  std::vector<int64_t> shape = {index.size(0), index.size(1)};
  for (int64_t d = 1; d < x.dim(); ++d) shape.push_back(x.size(d));
  return x.index_select(0, index.reshape({-1})).view(shape);
}

void GroupedRows::scatter_into(torch::Tensor& out, const torch::Tensor& grouped) const {
  const torch::Tensor valid = mask.reshape({-1}) > 0.5;
  out.index_copy_(0, index.reshape({-1}).masked_select(valid), grouped.flatten(0, 1).index({valid}).to(out.dtype()));
}

GroupedRows group_rows(const int64_t* group_of_row, int64_t rows, int groups) {
  GroupedRows g;
  g.counts.assign(size_t(groups), 0);
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t k = group_of_row[r];
    if (k < -1 || k >= groups) throw std::out_of_range("group_rows: group id outside [-1, groups)");
    if (k >= 0) ++g.counts[size_t(k)];
  }
  const int64_t width = std::max<int64_t>(1, *std::max_element(g.counts.begin(), g.counts.end()));
  g.index = torch::zeros({groups, width}, torch::kInt64);
  g.mask = torch::zeros({groups, width});
  int64_t* ip = g.index.data_ptr<int64_t>();
  float* mp = g.mask.data_ptr<float>();
  std::vector<int64_t> fill(size_t(groups), 0);
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t k = group_of_row[r];
    if (k < 0) continue;
    const int64_t at = k * width + fill[size_t(k)]++;
    ip[at] = r;
    mp[at] = 1.0f;
  }
  return g;
}

torch::Tensor normalize_per_group(const torch::Tensor& advantages, const torch::Tensor& mask) {
  const torch::Tensor n = mask.sum(1, true).clamp_min(1.0);
  const torch::Tensor mean = (advantages * mask).sum(1, true) / n;
  const torch::Tensor centred = (advantages - mean) * mask;
  const torch::Tensor std = (centred.square().sum(1, true) / n).sqrt();
  return centred / (std + 1e-8);
}

int minibatch_count(const std::vector<int64_t>& counts, const PpoSettings& s) {
  if (s.minibatch_rows <= 0) return std::max(1, s.minibatches);
  const int64_t most = counts.empty() ? 0 : *std::max_element(counts.begin(), counts.end());
  return int(std::max<int64_t>(1, (most + s.minibatch_rows - 1) / s.minibatch_rows));
}

std::vector<Minibatch> epoch_minibatches(const std::vector<int64_t>& counts, int count, at::Generator& gen) {
  if (count < 1) throw std::invalid_argument("epoch_minibatches: count must be at least 1");
  const int64_t groups = int64_t(counts.size());
  std::vector<torch::Tensor> perms;
  int64_t width = 1;
  for (int64_t n : counts) {
    perms.push_back(torch::randperm(n, gen, torch::TensorOptions().dtype(torch::kInt64)));
    width = std::max(width, (n + count - 1) / count);
  }
  std::vector<Minibatch> out;
  for (int j = 0; j < count; ++j) {
    Minibatch mb;
    mb.position = torch::zeros({groups, width}, torch::kInt64);
    mb.mask = torch::zeros({groups, width});
    mb.weight = torch::zeros({groups, width});
    int64_t* pp = mb.position.data_ptr<int64_t>();
    float* mp = mb.mask.data_ptr<float>();
    float* wp = mb.weight.data_ptr<float>();
    for (int64_t g = 0; g < groups; ++g) {
      const int64_t n = counts[size_t(g)];
      const int64_t lo = n * j / count, hi = n * (j + 1) / count;
      const int64_t* perm = perms[size_t(g)].data_ptr<int64_t>();
      for (int64_t p = lo; p < hi; ++p) {
        pp[g * width + (p - lo)] = perm[p];
        mp[g * width + (p - lo)] = 1.0f;
        wp[g * width + (p - lo)] = 1.0f / float(hi - lo);
      }
    }
    out.push_back(std::move(mb));
  }
  return out;
}

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The float [N] rows of a sample tensor (any shape with N elements), or null for an undefined one.
const float* rows_of(const torch::Tensor& x, int64_t n, const char* what, torch::Tensor& keep) {
  if (!x.defined()) return nullptr;
  if (x.numel() != n) throw std::invalid_argument(std::string("ppo_loss: ") + what + " must have one entry per row");
  keep = x.detach().to(torch::kFloat).contiguous();
  return keep.data_ptr<float>();
}

struct PpoConstants {
  torch::Tensor old_logp, advantages, returns, weight;
  PpoSettings settings;
  double penalty_coef = 0.0;
  std::array<int, 4> input{};  // where new_logp, values, entropy and penalty sit among the inputs (-1: absent)
};

// Inputs new_logp, values, entropy, penalty (the last three may be absent: PpoConstants::input); outputs the loss and, not
// differentiable, float64 [6]: the sums of w times the surrogate, (V - R)^2, H, the penalty, |rho - 1| > eps and
// ln pi_old - ln pi, each divided by the number of groups present.
class PpoLossNode : public torch::autograd::Function<PpoLossNode> {
 public:
  static variable_list forward(AutogradContext* ctx, at::TensorList in, const PpoConstants& k) {
    auto input = [&](int j) { return k.input[size_t(j)] >= 0 ? in[size_t(k.input[size_t(j)])] : torch::Tensor(); };
    const torch::Tensor new_logp = input(0), values = input(1), entropy = input(2), penalty = input(3);
    const int64_t n = new_logp.numel();
    std::array<torch::Tensor, 8> keep;
    const float* lp = rows_of(new_logp, n, "new_logp", keep[0]);
    const float* old = rows_of(k.old_logp, n, "old_logp", keep[1]);
    const float* adv = rows_of(k.advantages, n, "advantages", keep[2]);
    const float* w = rows_of(k.weight, n, "weight", keep[3]);
    const float* v = rows_of(values, n, "values", keep[4]);
    const float* ret = v ? rows_of(k.returns, n, "returns", keep[5]) : nullptr;
    const float* h = rows_of(entropy, n, "entropy", keep[6]);
    const float* pen = rows_of(penalty, n, "penalty", keep[7]);
    if (v && !ret) throw std::invalid_argument("ppo_loss: values need returns");
    // rho by LibTorch's exp (its vectorised exp and std::exp differ in the last bit): then the gradients below are
    // those of the tensor expression bit for bit under an upstream gradient of 1, as `backward()` gives.
    torch::Tensor ratio = torch::exp(new_logp.detach() - k.old_logp).to(torch::kFloat).contiguous();
    const float* ratios = ratio.data_ptr<float>();
    const auto lo = float(1.0 - k.settings.clip), hi = float(1.0 + k.settings.clip), eps = float(k.settings.clip);
    const auto c_v = float(k.settings.value_coef), c_h = float(k.settings.entropy_coef), c_p = float(k.penalty_coef);
    // d total / d input per row, for the backward pass: new_logp, values, entropy, penalty.
    torch::Tensor local = torch::zeros({4, n});
    float* d = local.data_ptr<float>();
    double surrogate = 0.0, value = 0.0, ent = 0.0, pen_sum = 0.0, clipped = 0.0, kl = 0.0;
    for (int64_t i = 0; i < n; ++i) {
      const float rho = ratios[i];
      const float unclipped = rho * adv[i], in_range = rho >= lo && rho <= hi ? 1.0f : 0.0f;
      const float clipped_term = std::min(std::max(rho, lo), hi) * adv[i];
      surrogate += double(w[i]) * double(std::min(unclipped, clipped_term));
      // min's gradient goes to the smaller side (half to each on a tie), and the clipped side's passes the clip only
      // inside [lo, hi]; either side is A rho, and d rho / d ln pi = rho.
      const float side = unclipped < clipped_term   ? 1.0f
                         : unclipped > clipped_term ? in_range
                                                    : 0.5f + 0.5f * in_range;
      d[i] = -w[i] * side * adv[i] * rho;
      clipped += std::fabs(rho - 1.0f) > eps ? double(w[i]) : 0.0;
      kl += double(w[i]) * double(old[i] - lp[i]);
      if (v) {
        const float err = v[i] - ret[i];
        value += double(w[i]) * double(err * err);
        d[n + i] = c_v * w[i] * 2.0f * err;
      }
      if (h) {
        ent += double(w[i]) * double(h[i]);
        d[2 * n + i] = -c_h * w[i];
      }
      if (pen) {
        pen_sum += double(w[i]) * double(pen[i]);
        d[3 * n + i] = c_p * w[i];
      }
    }
    const double total = -surrogate + double(c_v) * value - double(c_h) * ent + double(c_p) * pen_sum;
    double groups = 1.0;
    if (k.weight.dim() >= 2 && k.weight.size(0) > 0) {
      const int64_t g = k.weight.size(0), per = n / g;
      groups = 0.0;
      for (int64_t j = 0; j < g; ++j) {
        double sum = 0.0;
        for (int64_t i = j * per; i < (j + 1) * per; ++i) sum += double(w[i]);
        groups += sum > 0.0 ? 1.0 : 0.0;
      }
      groups = std::max(groups, 1.0);
    }
    torch::Tensor logged = torch::empty({6}, torch::kFloat64);
    double* out = logged.data_ptr<double>();
    const double sums[6] = {-surrogate, value, ent, pen_sum, clipped, kl};
    for (int j = 0; j < 6; ++j) out[j] = sums[j] / groups;
    ctx->saved_data["local"] = local;
    ctx->saved_data["shape"] = new_logp.sizes().vec();
    ctx->saved_data["input"] = std::vector<int64_t>(k.input.begin(), k.input.end());
    ctx->mark_non_differentiable({logged});
    return {torch::scalar_tensor(float(total), torch::kFloat), logged};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const torch::Tensor local = ctx->saved_data["local"].toTensor();
    const int64_t n = local.size(1);
    const std::vector<int64_t> shape = ctx->saved_data["shape"].toIntVector();
    const float g = grad_out[0].defined() ? grad_out[0].item<float>() : 0.0f;
    const std::vector<int64_t> input = ctx->saved_data["input"].toIntVector();
    variable_list grads(size_t(*std::max_element(input.begin(), input.end())) + 2);  // + the constants argument
    const float* d = local.data_ptr<float>();
    for (size_t j = 0; j < 4; ++j) {
      if (input[j] < 0 || !ctx->needs_input_grad(size_t(input[j]))) continue;
      torch::Tensor out = torch::empty({n});
      float* o = out.data_ptr<float>();
      for (int64_t i = 0; i < n; ++i) o[i] = g * d[int64_t(j) * n + i];
      grads[size_t(input[j])] = out.view(shape);
    }
    return grads;
  }
};

}  // namespace

PpoLoss ppo_loss(const PpoSamples& s, const PpoSettings& settings) {
  if (!s.new_logp.defined() || !s.old_logp.defined() || !s.advantages.defined() || !s.weight.defined())
    throw std::invalid_argument("ppo_loss: new_logp, old_logp, advantages and weight are needed");
  PpoConstants k{s.old_logp, s.advantages, s.returns, s.weight, settings, s.penalty_coef, {}};
  std::vector<torch::Tensor> in;
  int j = 0;
  for (const torch::Tensor* x : {&s.new_logp, &s.values, &s.entropy, &s.penalty}) {
    k.input[size_t(j++)] = x->defined() ? int(in.size()) : -1;
    if (x->defined()) in.push_back(*x);
  }
  const variable_list out = PpoLossNode::apply(at::TensorList(in), k);
  const double* logged = out[1].data_ptr<double>();
  PpoLoss l;
  l.total = out[0];
  l.policy = logged[0];
  l.value = logged[1];
  l.entropy = logged[2];
  l.penalty = logged[3];
  l.clip_fraction = logged[4];
  l.approx_kl = logged[5];
  return l;
}

PpoStats ppo_update(const std::vector<int64_t>& counts, const PpoSettings& settings, torch::optim::Optimizer& optimizer,
                    const std::vector<torch::Tensor>& params, at::Generator& gen,
                    const std::function<PpoLoss(const Minibatch&)>& loss_fn) {
  PpoStats stats;
  int64_t total_rows = 0;
  for (int64_t n : counts) total_rows += n;
  if (total_rows == 0) return stats;
  const int count = minibatch_count(counts, settings);
  for (int e = 0; e < settings.epochs; ++e) {
    for (const Minibatch& mb : epoch_minibatches(counts, count, gen)) {
      std::optional<StageScope> stage(std::in_place, Stage::Forward);
      const PpoLoss l = loss_fn(mb);
      stage.emplace(Stage::Backward);
      optimizer.zero_grad();
      l.total.backward();
      stage.emplace(Stage::Optimizer);
      // FusedAdam folds the clip into its pass, bit for bit as clip_grad_norm_ and step (algos/fused_optim.h).
      auto* fused = dynamic_cast<FusedAdam*>(&optimizer);
      if (fused && settings.max_grad_norm > 0.0) {
        fused->clip_and_step(params, settings.max_grad_norm);
      } else {
        if (settings.max_grad_norm > 0.0) torch::nn::utils::clip_grad_norm_(params, settings.max_grad_norm);
        optimizer.step();
      }
      stage.reset();
      stats.policy += l.policy;
      stats.value += l.value;
      stats.entropy += l.entropy;
      stats.clip_fraction += l.clip_fraction;
      stats.approx_kl += l.approx_kl;
      ++stats.steps;
    }
  }
  const double n = double(std::max<int64_t>(stats.steps, 1));
  for (double* v : {&stats.policy, &stats.value, &stats.entropy, &stats.clip_fraction, &stats.approx_kl}) *v /= n;
  return stats;
}

}  // namespace msol::algos
