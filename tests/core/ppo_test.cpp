// PPO pieces against values computed by hand: GAE, the clipped surrogate with value and entropy terms, grouped
// rows and minibatches, per-group advantage normalisation, and one update moving a policy the right way.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "algos/ppo.h"
#include "models/mlp.h"

namespace msol {
namespace {

TEST(PpoGae, MatchesTheRecursionByHandAndStopsAtEpisodeEnds) {
  // Env 0: no episode end, gamma 0.9, lambda 0.8, V = (0.5, 1, 1.5), bootstrap 2.
  // Env 1: V = 0, the episode ends at step 1, bootstrap 5.
  const torch::Tensor rewards = torch::tensor({{1.0f, 1.0f}, {0.0f, 1.0f}, {2.0f, 1.0f}});
  const torch::Tensor values = torch::tensor({{0.5f, 0.0f}, {1.0f, 0.0f}, {1.5f, 0.0f}});
  const torch::Tensor dones = torch::tensor({{0.0f, 0.0f}, {0.0f, 1.0f}, {0.0f, 0.0f}});
  const torch::Tensor next = algos::shifted_values(values, torch::tensor({2.0f, 5.0f}));
  const algos::Advantages g = algos::gae(rewards, values, next, dones, 0.9, 0.8);
  // delta_2 = 2 + 0.9*2 - 1.5 = 2.3; delta_1 = 0 + 0.9*1.5 - 1 = 0.35; delta_0 = 1 + 0.9*1 - 0.5 = 1.4.
  EXPECT_NEAR(g.advantages[2][0].item<float>(), 2.3, 1e-5);
  EXPECT_NEAR(g.advantages[1][0].item<float>(), 0.35 + 0.72 * 2.3, 1e-5);
  EXPECT_NEAR(g.advantages[0][0].item<float>(), 1.4 + 0.72 * (0.35 + 0.72 * 2.3), 1e-5);
  EXPECT_NEAR(g.returns[0][0].item<float>(), 0.5 + 1.4 + 0.72 * (0.35 + 0.72 * 2.3), 1e-5);
  EXPECT_NEAR(g.advantages[2][1].item<float>(), 1.0 + 0.9 * 5.0, 1e-5);
  EXPECT_NEAR(g.advantages[1][1].item<float>(), 1.0, 1e-5);  // done: neither bootstrap nor the next episode
  EXPECT_NEAR(g.advantages[0][1].item<float>(), 1.0 + 0.72 * 1.0, 1e-5);
}

TEST(PpoGae, PaddingRowsContributeNothing) {
  const torch::Tensor r = torch::tensor({{1.0f}, {0.0f}}), v = torch::tensor({{0.5f}, {0.0f}});
  const torch::Tensor nv = torch::tensor({{2.0f}, {0.0f}}), d = torch::tensor({{0.0f}, {1.0f}});
  const algos::Advantages g = algos::gae(r, v, nv, d, 0.9, 0.95);
  EXPECT_NEAR(g.advantages[0][0].item<float>(), 1.0 + 0.9 * 2.0 - 0.5, 1e-6);
  EXPECT_EQ(g.advantages[1][0].item<float>(), 0.0f);
}

algos::PpoSamples four_rows(const torch::Tensor& new_logp) {
  // Ratios 1.5, 0.5, 1.0, 0.5 against advantages 1, 1, -2, -1.
  algos::PpoSamples s;
  s.old_logp = torch::zeros({4});
  s.new_logp = new_logp;
  s.advantages = torch::tensor({1.0f, 1.0f, -2.0f, -1.0f});
  s.values = torch::tensor({1.0f, 2.0f, 3.0f, 4.0f});
  s.returns = torch::tensor({1.5f, 2.0f, 2.0f, 4.0f});
  s.entropy = torch::ones({4});
  s.weight = torch::full({4}, 0.25f);
  return s;
}

TEST(PpoLossTerms, ClippedSurrogateValueAndEntropyMatchHandValues) {
  const torch::Tensor new_logp =
      torch::tensor({std::log(1.5f), std::log(0.5f), 0.0f, std::log(0.5f)}).set_requires_grad(true);
  algos::PpoSettings s;
  s.clip = 0.2;
  s.value_coef = 0.5;
  s.entropy_coef = 0.01;
  const algos::PpoLoss l = algos::ppo_loss(four_rows(new_logp), s);
  // -min(rho A, clip(rho) A): -1.2 (clipped above), -0.5, +2, +0.8 (clipped below, negative advantage).
  EXPECT_NEAR(l.policy, (-1.2 - 0.5 + 2.0 + 0.8) / 4.0, 1e-6);
  EXPECT_NEAR(l.value, (0.25 + 0.0 + 1.0 + 0.0) / 4.0, 1e-6);
  EXPECT_NEAR(l.entropy, 1.0, 1e-6);
  EXPECT_NEAR(l.total.item<float>(), 0.275 + 0.5 * 0.3125 - 0.01, 1e-6);
  EXPECT_NEAR(l.clip_fraction, 0.75, 1e-6);
  EXPECT_NEAR(l.approx_kl, -(std::log(1.5) + 2 * std::log(0.5)) / 4.0, 1e-6);
  l.total.backward();
  // Clipped rows give no gradient; unclipped ones give -rho A w.
  const torch::Tensor g = new_logp.grad();
  EXPECT_EQ(g[0].item<float>(), 0.0f);
  EXPECT_NEAR(g[1].item<float>(), -0.5 * 1.0 * 0.25, 1e-6);
  EXPECT_NEAR(g[2].item<float>(), -1.0 * -2.0 * 0.25, 1e-6);
  EXPECT_EQ(g[3].item<float>(), 0.0f);
}

// The loss as LibTorch operations, as ppo_loss computed it before it was one node: the reference its values and
// gradients must equal.
struct ReferenceLoss {
  torch::Tensor total;
  double policy, value, entropy, penalty, clip_fraction, approx_kl;
};
ReferenceLoss reference_ppo_loss(const algos::PpoSamples& s, const algos::PpoSettings& settings) {
  const torch::Tensor& w = s.weight;
  const torch::Tensor ratio = torch::exp(s.new_logp - s.old_logp);
  const torch::Tensor unclipped = ratio * s.advantages;
  const torch::Tensor clipped = torch::clamp(ratio, 1.0 - settings.clip, 1.0 + settings.clip) * s.advantages;
  const torch::Tensor policy = -(w * torch::min(unclipped, clipped)).sum();
  torch::Tensor total = policy, value = torch::zeros({}), entropy = torch::zeros({}), penalty = torch::zeros({});
  if (s.values.defined()) {
    value = (w * (s.values - s.returns).square()).sum();
    total = total + settings.value_coef * value;
  }
  if (s.entropy.defined()) {
    entropy = (w * s.entropy).sum();
    total = total - settings.entropy_coef * entropy;
  }
  if (s.penalty.defined()) {
    penalty = (w * s.penalty).sum();
    total = total + s.penalty_coef * penalty;
  }
  torch::NoGradGuard no_grad;
  const double groups =
      w.dim() >= 2 ? std::max(1.0, (w.flatten(1).sum(1) > 0).sum().item<double>()) : 1.0;
  return {total,
          policy.item<double>() / groups,
          value.item<double>() / groups,
          entropy.item<double>() / groups,
          penalty.item<double>() / groups,
          (w * ((ratio - 1.0).abs() > settings.clip).to(torch::kFloat)).sum().item<double>() / groups,
          (w * (s.old_logp - s.new_logp)).sum().item<double>() / groups};
}

TEST(PpoLossTerms, OneNodeGivesTheTensorExpressionsValuesAndGradientsBitForBitTiesAndBoundsIncluded) {
  torch::manual_seed(17);
  struct Case {
    std::vector<int64_t> shape;
    bool value, entropy, penalty;
  };
  const std::vector<Case> cases = {{{180}, true, true, true}, {{3, 7}, true, true, false}, {{4, 5}, false, false, false},
                                   {{64}, true, false, true}};
  for (const Case& c : cases) {
    algos::PpoSettings settings;
    settings.clip = 0.2;
    settings.value_coef = 0.7;
    settings.entropy_coef = 0.03;
    const torch::Tensor old_logp = -torch::rand(c.shape) * 2.0;
    // Ratios spread over [0.5, 1.5]; every fourth row exactly 1 (min's tie), two rows exactly at the bounds.
    torch::Tensor delta = (torch::rand(c.shape) - 0.5).flatten();
    for (int64_t i = 0; i < delta.numel(); i += 4) delta[i] = 0.0f;
    delta[1] = float(std::log(0.8f)), delta[2] = float(std::log(1.2f));
    const torch::Tensor new_logp = (old_logp + delta.view(c.shape)).detach();
    torch::Tensor weight = torch::rand(c.shape);
    weight = weight / weight.sum(-1, true);  // each group's mean, as the updates weigh rows
    if (c.shape.size() == 2) weight[0].zero_();  // a group absent from the minibatch
    torch::Tensor advantages = torch::randn(c.shape);
    advantages.flatten()[4] = 0.0f;  // a tie with both sides zero
    const torch::Tensor values = torch::randn(c.shape), returns = torch::randn(c.shape);
    const torch::Tensor entropy = torch::rand(c.shape), penalty = torch::rand(c.shape);
    auto samples = [&](std::vector<torch::Tensor>& leaves) {
      algos::PpoSamples s;
      auto leaf = [&](const torch::Tensor& x) {
        leaves.push_back(x.clone().set_requires_grad(true));
        return leaves.back();
      };
      s.new_logp = leaf(new_logp);
      s.old_logp = old_logp;
      s.advantages = advantages;
      s.weight = weight;
      if (c.value) {
        s.values = leaf(values);
        s.returns = returns;
      }
      if (c.entropy) s.entropy = leaf(entropy);
      if (c.penalty) {
        s.penalty = leaf(penalty);
        s.penalty_coef = 0.4;
      }
      return s;
    };
    // Under backward()'s upstream gradient of 1 the gradients are the tensor expression's bit for bit; under any
    // other, equal to rounding.
    for (const double upstream : {1.0, 3.0}) {
      std::vector<torch::Tensor> want_leaves, got_leaves;
      const ReferenceLoss want = reference_ppo_loss(samples(want_leaves), settings);
      const algos::PpoLoss got = algos::ppo_loss(samples(got_leaves), settings);
      EXPECT_NEAR(got.total.item<double>(), want.total.item<double>(), 1e-5);
      EXPECT_NEAR(got.policy, want.policy, 1e-5);
      EXPECT_NEAR(got.value, want.value, 1e-5);
      EXPECT_NEAR(got.entropy, want.entropy, 1e-5);
      EXPECT_NEAR(got.penalty, want.penalty, 1e-5);
      EXPECT_NEAR(got.clip_fraction, want.clip_fraction, 1e-6);
      EXPECT_NEAR(got.approx_kl, want.approx_kl, 1e-5);
      (upstream * want.total).backward();
      (upstream * got.total).backward();
      ASSERT_EQ(want_leaves.size(), got_leaves.size());
      for (size_t i = 0; i < want_leaves.size(); ++i) {
        ASSERT_TRUE(got_leaves[i].grad().defined()) << i;
        EXPECT_EQ(got_leaves[i].grad().sizes(), want_leaves[i].grad().sizes()) << i;
        if (upstream == 1.0)
          EXPECT_TRUE(torch::equal(got_leaves[i].grad(), want_leaves[i].grad())) << "input " << i;
        else
          EXPECT_TRUE(torch::allclose(got_leaves[i].grad(), want_leaves[i].grad(), 1e-5, 1e-7)) << "input " << i;
      }
    }
  }
}

TEST(PpoLossTerms, GroupedLossIsTheSumOfEachGroupsOwnMean) {
  algos::PpoSettings s;
  algos::PpoSamples a = four_rows(torch::tensor({std::log(1.5f), std::log(0.5f), 0.0f, std::log(0.5f)}));
  // As two groups of two rows: weights 1/2 within each group.
  algos::PpoSamples g;
  for (auto [dst, src] : {std::pair{&g.new_logp, &a.new_logp}, std::pair{&g.old_logp, &a.old_logp},
                          std::pair{&g.advantages, &a.advantages}, std::pair{&g.values, &a.values},
                          std::pair{&g.returns, &a.returns}, std::pair{&g.entropy, &a.entropy}})
    *dst = src->view({2, 2});
  g.weight = torch::full({2, 2}, 0.5f);
  const algos::PpoLoss grouped = algos::ppo_loss(g, s);
  auto half = [&](int64_t lo) {
    algos::PpoSamples h;
    for (auto [dst, src] : {std::pair{&h.new_logp, &a.new_logp}, std::pair{&h.old_logp, &a.old_logp},
                            std::pair{&h.advantages, &a.advantages}, std::pair{&h.values, &a.values},
                            std::pair{&h.returns, &a.returns}, std::pair{&h.entropy, &a.entropy}})
      *dst = src->slice(0, lo, lo + 2);
    h.weight = torch::full({2}, 0.5f);
    return algos::ppo_loss(h, s).total.item<float>();
  };
  EXPECT_NEAR(grouped.total.item<float>(), half(0) + half(2), 1e-6);
  EXPECT_NEAR(grouped.policy, (-1.2 - 0.5 + 2.0 + 0.8) / 4.0, 1e-6);  // logged as the mean over groups
}

TEST(PpoRows, GroupRowsGathersAndScattersBackInOrder) {
  const std::vector<int64_t> group = {1, -1, 0, 1, 1};
  const algos::GroupedRows g = algos::group_rows(group.data(), 5, 2);
  EXPECT_EQ(g.counts, (std::vector<int64_t>{1, 3}));
  const torch::Tensor x = torch::tensor({10.0f, 11.0f, 12.0f, 13.0f, 14.0f});
  const torch::Tensor gathered = g.gather(x);
  EXPECT_EQ(gathered[0][0].item<float>(), 12.0f);
  EXPECT_TRUE(torch::equal(gathered[1], torch::tensor({10.0f, 13.0f, 14.0f})));
  EXPECT_TRUE(torch::equal(g.mask, torch::tensor({{1.0f, 0.0f, 0.0f}, {1.0f, 1.0f, 1.0f}})));
  torch::Tensor out = torch::zeros({5});
  g.scatter_into(out, gathered * 2);
  EXPECT_TRUE(torch::equal(out, torch::tensor({20.0f, 0.0f, 24.0f, 26.0f, 28.0f})));
}

TEST(PpoRows, NormalisationIsPerGroupOverValidRowsAndLeavesPaddingZero) {
  const torch::Tensor adv = torch::tensor({{1.0f, 3.0f, 99.0f}, {-2.0f, 0.0f, 2.0f}});
  const torch::Tensor mask = torch::tensor({{1.0f, 1.0f, 0.0f}, {1.0f, 1.0f, 1.0f}});
  const torch::Tensor n = algos::normalize_per_group(adv, mask);
  EXPECT_NEAR(n[0][0].item<float>(), -1.0, 1e-5);
  EXPECT_NEAR(n[0][1].item<float>(), 1.0, 1e-5);
  EXPECT_EQ(n[0][2].item<float>(), 0.0f);
  EXPECT_NEAR(n[1][2].item<float>(), 2.0 / std::sqrt(8.0 / 3.0), 1e-5);
}

TEST(PpoRows, EachEpochVisitsEveryValidRowOfEveryGroupOnce) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const std::vector<int64_t> counts = {10, 3, 0};
  const std::vector<algos::Minibatch> mbs = algos::epoch_minibatches(counts, 4, gen);
  ASSERT_EQ(mbs.size(), 4u);
  std::vector<std::multiset<int64_t>> seen(3);
  for (const auto& mb : mbs) {
    for (int64_t g = 0; g < 3; ++g) {
      const float rows = mb.mask[g].sum().item<float>();
      for (int64_t p = 0; p < mb.position.size(1); ++p)
        if (mb.mask[g][p].item<float>() > 0) {
          seen[size_t(g)].insert(mb.position[g][p].item<int64_t>());
          EXPECT_NEAR(mb.weight[g][p].item<float>(), 1.0 / rows, 1e-6);
        }
    }
  }
  for (int64_t g = 0; g < 3; ++g) {
    EXPECT_EQ(int64_t(seen[size_t(g)].size()), counts[size_t(g)]);
    for (int64_t k = 0; k < counts[size_t(g)]; ++k) EXPECT_EQ(seen[size_t(g)].count(k), 1u);
  }
  algos::PpoSettings s;
  s.minibatch_rows = 4;
  EXPECT_EQ(algos::minibatch_count(counts, s), 3);  // ceil(10 / 4)
}

TEST(PpoUpdate, RaisesThePositiveAdvantageActionAndTheClipBoundsTheStep) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(5);
  // One linear network on a constant input: a 3-armed bandit policy.
  models::GroupedMlp pi(1, 1, 1, 0, 3, models::Activation::Tanh, 0.01, gen);
  const torch::Tensor obs = torch::ones({1, 64, 1});
  const torch::Tensor actions = torch::arange(64, torch::kInt64).remainder(3).view({1, 64});
  const torch::Tensor adv = torch::where(actions == 2, torch::ones({1, 64}), torch::zeros({1, 64}));
  torch::Tensor old_logp;
  {
    torch::NoGradGuard g;
    old_logp = torch::log_softmax(pi->forward(obs), -1).gather(2, actions.unsqueeze(-1)).squeeze(-1);
  }
  algos::PpoSettings s;
  s.epochs = 10;
  s.minibatches = 4;
  s.normalize_advantages = false;
  // Plain SGD: no momentum to carry the step past the clip once the surrogate's gradient vanishes.
  torch::optim::SGD opt(pi->parameters(), torch::optim::SGDOptions(0.5));
  const algos::PpoStats stats = algos::ppo_update({64}, s, opt, pi->parameters(), gen, [&](const algos::Minibatch& mb) {
    algos::PpoSamples x;
    const torch::Tensor a = actions.gather(1, mb.position);
    x.new_logp = torch::log_softmax(pi->forward(obs.gather(1, mb.position.unsqueeze(-1))), -1)
                     .gather(2, a.unsqueeze(-1))
                     .squeeze(-1);
    x.old_logp = old_logp.gather(1, mb.position);
    x.advantages = adv.gather(1, mb.position);
    x.weight = mb.weight;
    return algos::ppo_loss(x, s);
  });
  EXPECT_EQ(stats.steps, 40);
  torch::NoGradGuard g;
  const torch::Tensor before = old_logp[0].slice(0, 0, 3).exp();
  const torch::Tensor after = torch::softmax(pi->forward(obs.slice(1, 0, 1)), -1).view({3});
  const float ratio = (after[2] / before[2]).item<float>();
  EXPECT_GT(ratio, 1.05f);
  EXPECT_LT(ratio, 1.0f + 0.2f + 0.1f) << "the clipped objective stops pushing past 1 + epsilon";
}

}  // namespace
}  // namespace msol
