// GAE, grouped minibatches and the clipped-surrogate PPO loss and update loop.
#include "algos/ppo.h"

#include <algorithm>
#include <optional>
#include <stdexcept>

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

PpoLoss ppo_loss(const PpoSamples& s, const PpoSettings& settings) {
  const torch::Tensor& w = s.weight;
  // Rho_t = pi(a|s) / pi_old(a|s); the surrogate is pessimistic: the smaller of the clipped and unclipped terms.
  const torch::Tensor ratio = torch::exp(s.new_logp - s.old_logp);
  const torch::Tensor unclipped = ratio * s.advantages;
  const torch::Tensor clipped = torch::clamp(ratio, 1.0 - settings.clip, 1.0 + settings.clip) * s.advantages;
  PpoLoss l;
  const torch::Tensor policy = -(w * torch::min(unclipped, clipped)).sum();
  l.total = policy;
  const torch::Tensor zero = torch::zeros({});
  torch::Tensor value = zero, entropy = zero;
  if (s.values.defined()) {
    value = (w * (s.values - s.returns).square()).sum();  // (V - R)^2, R the lambda-return
    l.total = l.total + settings.value_coef * value;
  }
  if (s.entropy.defined()) {
    entropy = (w * s.entropy).sum();
    l.total = l.total - settings.entropy_coef * entropy;
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor groups = w.dim() >= 2 ? (w.flatten(1).sum(1) > 0).sum().to(torch::kFloat).clamp_min(1.0)
                                            : torch::ones({});
  l.policy = policy.detach() / groups;
  l.value = value.detach() / groups;
  l.entropy = entropy.detach() / groups;
  l.clip_fraction = (w * ((ratio - 1.0).abs() > settings.clip).to(torch::kFloat)).sum() / groups;
  l.approx_kl = (w * (s.old_logp - s.new_logp)).sum().detach() / groups;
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
  torch::Tensor sums = torch::zeros({5}, torch::kFloat64);
  for (int e = 0; e < settings.epochs; ++e) {
    for (const Minibatch& mb : epoch_minibatches(counts, count, gen)) {
      std::optional<StageScope> stage(std::in_place, Stage::Forward);
      const PpoLoss l = loss_fn(mb);
      stage.emplace(Stage::Backward);
      optimizer.zero_grad();
      l.total.backward();
      stage.emplace(Stage::Optimizer);
      if (settings.max_grad_norm > 0.0) torch::nn::utils::clip_grad_norm_(params, settings.max_grad_norm);
      optimizer.step();
      stage.reset();
      sums += torch::stack({l.policy, l.value, l.entropy, l.clip_fraction, l.approx_kl}).to(torch::kFloat64);
      ++stats.steps;
    }
  }
  const double* v = sums.data_ptr<double>();
  const double n = double(std::max<int64_t>(stats.steps, 1));
  stats.policy = v[0] / n;
  stats.value = v[1] / n;
  stats.entropy = v[2] / n;
  stats.clip_fraction = v[3] / n;
  stats.approx_kl = v[4] / n;
  return stats;
}

}  // namespace msol::algos
