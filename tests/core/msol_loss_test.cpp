// The MSOL objective: regularised reward, returns, each loss term, masking, b~ and the schedules, checked
// against values computed by hand (or element by element from the straightforward architecture).
#include <gtest/gtest.h>

#include <cmath>

#include "algos/msol.h"
#include "reference_policy.h"
#include "algos/msol_act.h"
#include "train/schedule.h"

namespace msol {
namespace {

TEST(RegularisedReward, AddsBetaTimesBothLogRatiosAndMasksTheTerminationTermAtEpisodeStart) {
  const torch::Tensor r = torch::tensor({-0.1f, -0.1f, 1.9f});
  const torch::Tensor action_ratio = torch::tensor({std::log(0.2f) - std::log(0.5f), 0.0f, -0.3f});
  const torch::Tensor term_ratio = torch::tensor({std::log(0.95f) - std::log(0.8f), 0.7f, 0.2f});
  const torch::Tensor mask = torch::tensor({1.0f, 0.0f, 1.0f});
  const torch::Tensor got = algos::regularised_reward(r, action_ratio, term_ratio, mask, 0.1);
  EXPECT_NEAR(got[0].item<float>(), -0.1 + 0.1 * (std::log(0.2) - std::log(0.5)) + 0.1 * (std::log(0.95) - std::log(0.8)), 1e-6);
  EXPECT_NEAR(got[1].item<float>(), -0.1, 1e-6);  // episode start: no termination term
  EXPECT_NEAR(got[2].item<float>(), 1.9 - 0.03 + 0.02, 1e-6);
}

TEST(RegularisedReward, FixedTerminationPriorIsBernoulliWithAlphaForContinuing) {
  const torch::Tensor lp = algos::fixed_termination_prior_logp(torch::tensor({0.0f, 1.0f}), 0.95);
  EXPECT_NEAR(lp[0].item<float>(), std::log(0.95), 1e-6);
  EXPECT_NEAR(lp[1].item<float>(), std::log(0.05), 1e-6);
}

TEST(Returns, NStepReturnsDiscountBootstrapAndStopAtEpisodeEnds) {
  // Two envs, three steps; env 1 ends at step 1 (its reward there already holds any truncation bootstrap).
  const torch::Tensor rewards = torch::tensor({{1.0f, 2.0f}, {0.5f, 3.0f}, {-1.0f, 4.0f}});
  const torch::Tensor dones = torch::tensor({{0.0f, 0.0f}, {0.0f, 1.0f}, {0.0f, 0.0f}});
  const torch::Tensor boot = torch::tensor({10.0f, 20.0f});
  const torch::Tensor g = algos::n_step_returns(rewards, dones, boot, 0.9);
  EXPECT_NEAR(g[2][0].item<float>(), -1.0 + 0.9 * 10.0, 1e-5);
  EXPECT_NEAR(g[1][0].item<float>(), 0.5 + 0.9 * (-1.0 + 9.0), 1e-5);
  EXPECT_NEAR(g[0][0].item<float>(), 1.0 + 0.9 * (0.5 + 0.9 * 8.0), 1e-5);
  EXPECT_NEAR(g[2][1].item<float>(), 4.0 + 0.9 * 20.0, 1e-5);
  EXPECT_NEAR(g[1][1].item<float>(), 3.0, 1e-5);  // done: nothing from the next episode
  EXPECT_NEAR(g[0][1].item<float>(), 2.0 + 0.9 * 3.0, 1e-5);
}

TEST(Returns, NStepReturnsInFloatLoopsEqualTheTensorRecursionBitForBit) {
  // The float loop (no gradient wanted) against the tensor recursion autograd would follow (a bootstrap that
  // requires grad), on random rewards, episode ends and a discount that does not round to a short float.
  torch::manual_seed(3);
  const torch::Tensor rewards = torch::randn({5, 37});
  const torch::Tensor dones = (torch::rand({5, 37}) < 0.2).to(torch::kFloat);
  const torch::Tensor boot = torch::randn({37}) * 10.0;
  const torch::Tensor fast = algos::n_step_returns(rewards, dones, boot, 0.99);
  const torch::Tensor slow = algos::n_step_returns(rewards, dones, boot.clone().requires_grad_(), 0.99);
  EXPECT_TRUE(slow.requires_grad());
  EXPECT_TRUE(torch::equal(fast, slow.detach()));
}

TEST(Returns, TruncatedStepBootstrapsFromTheTruncatedStateNotTheNextEpisode) {
  // Env 0 is truncated at the last rollout step; env 1 terminates there. V(s_T) = 2 for both.
  const torch::Tensor reward = torch::tensor({-0.1f, 1.9f});
  const torch::Tensor folded = algos::bootstrap_truncated(reward, torch::tensor({2.0f, 2.0f}), torch::tensor({1.0f, 0.0f}), 0.95);
  const torch::Tensor g = algos::n_step_returns(folded.unsqueeze(0), torch::ones({1, 2}), torch::tensor({100.0f, 100.0f}), 0.95);
  EXPECT_NEAR(g[0][0].item<float>(), -0.1 + 0.95 * 2.0, 1e-5);
  EXPECT_NEAR(g[0][1].item<float>(), 1.9, 1e-5);  // terminal: no bootstrap at all
}

TEST(Schedules, LinearScheduleHitsStartMiddleAndEndAtChosenUpdates) {
  const train::LinearSchedule beta{0.02, 0.1, 101};
  EXPECT_DOUBLE_EQ(beta.at(0), 0.02);
  EXPECT_NEAR(beta.at(50), 0.06, 1e-12);
  EXPECT_NEAR(beta.at(100), 0.1, 1e-12);
  EXPECT_NEAR(beta.at(1000), 0.1, 1e-12);
  const train::LinearSchedule entropy{0.1, 0.05, 5};
  EXPECT_NEAR(entropy.at(1), 0.0875, 1e-12);
}

models::PolicyConfig loss_tiny() {
  models::PolicyConfig c;
  c.obs_dim = 5;
  c.obs_active = 1;
  c.num_actions = 3;
  c.num_options = 2;
  c.num_tasks = 2;
  c.hidden = 4;
  c.hidden2 = 0;
  c.option_embed = 2;
  c.features = 3;
  return c;
}

struct Fixture {
  models::HierarchicalPolicy p{loss_tiny()};
  algos::MsolBatch batch;
  Fixture() {
    torch::manual_seed(11);
    {
      torch::NoGradGuard g;
      for (auto& t : p->parameters()) t.copy_(torch::randn_like(t) * 0.7);
    }
    // 2 tasks x 3 rows; row 0 and 3 are episode starts (b forced to 1, z_prev = no option).
    batch.obs = torch::tensor({0, 1, 2, 3, 4, 0}, torch::kInt64).view({6, 1});
    batch.z_prev = torch::tensor({2, 0, 1, 2, 1, 1}, torch::kInt64);
    batch.b = torch::tensor({1.0f, 0.0f, 1.0f, 1.0f, 1.0f, 0.0f});
    batch.z = torch::tensor({1, 0, 0, 0, 0, 1}, torch::kInt64);
    batch.a = torch::tensor({2, 0, 1, 1, 2, 0}, torch::kInt64);
    batch.b_tilde = torch::tensor({1, 0, 1, 1, 0, 1}, torch::kInt64);
    batch.mask = torch::tensor({0.0f, 1.0f, 1.0f, 0.0f, 1.0f, 1.0f});
    batch.returns = torch::tensor({0.3f, -0.2f, 1.0f, -1.5f, 0.0f, 0.8f});
  }
};

// Element by element from the straightforward architecture, as written in appendix B.
TEST(MsolLoss, EveryTermMatchesTheAppendixFormulaComputedRowByRow) {
  Fixture f;
  algos::MsolCoefficients c;
  c.value = 0.5;
  c.prior = 1.0;
  c.entropy = 0.07;
  models::PolicyPass pass(*f.p, f.batch.obs);
  const algos::MsolLoss loss = algos::msol_loss(pass, f.batch, c);

  torch::NoGradGuard g;
  testing::ReferencePolicy ref{*f.p};
  const auto& b = f.batch;
  const torch::Tensor none = torch::full({6}, 2, torch::kInt64);
  const torch::Tensor f_prev = ref.features(0, b.obs, b.z_prev), f_z = ref.features(0, b.obs, b.z),
                      f_none = ref.features(0, b.obs, none);
  const torch::Tensor lq_h = torch::log_softmax(ref.task_heads(f.p->master_, f_none), -1);
  const torch::Tensor lq_t = torch::log_softmax(ref.task_heads(f.p->termination_, f_prev), -1);
  const torch::Tensor lq_l = torch::log_softmax(ref.task_heads(f.p->option_policy_, f_z), -1);
  const torch::Tensor v = ref.task_heads(f.p->value_, f_prev).squeeze(-1);
  const torch::Tensor lp_l = torch::log_softmax(f.p->prior_policy_->forward(f_z), -1);
  const torch::Tensor lp_t = torch::log_softmax(f.p->prior_termination_->forward(f_prev), -1);
  auto H = [](const torch::Tensor& lp, int64_t i) { return -(lp[i].exp() * lp[i]).sum().item<double>(); };
  double value = 0, policy = 0, prior = 0, entropy = 0;
  for (int64_t i = 0; i < 6; ++i) {
    const double A = b.returns[i].item<double>() - v[i].item<double>();
    const double bi = b.b[i].item<double>(), mi = b.mask[i].item<double>();
    value += 0.5 * A * A / 6;
    policy += -A * (lq_l[i][b.a[i].item<int64_t>()].item<double>() + bi * lq_h[i][b.z[i].item<int64_t>()].item<double>() +
                    mi * lq_t[i][int64_t(bi)].item<double>()) / 6;
    prior += -(lp_l[i][b.a[i].item<int64_t>()].item<double>() + mi * lp_t[i][b.b_tilde[i].item<int64_t>()].item<double>()) / 6;
    entropy += (H(lq_l, i) + mi * H(lq_t, i) + bi * H(lq_h, i)) / 6;
  }
  EXPECT_NEAR(loss.value.item<double>(), value, 1e-5);
  EXPECT_NEAR(loss.policy.item<double>(), policy, 1e-5);
  EXPECT_NEAR(loss.prior.item<double>(), prior, 1e-5);
  EXPECT_NEAR(loss.entropy.item<double>(), entropy, 1e-5);
  EXPECT_NEAR(loss.total.item<double>(), 2 * 0.5 * value + policy + 1.0 * prior - 0.07 * entropy, 1e-5);
}

TEST(MsolLoss, DistralHasNoMasterOrTerminationGradient) {
  Fixture f;
  algos::MsolCoefficients c;
  c.hierarchical = false;
  f.batch.z.zero_();
  models::PolicyPass pass(*f.p, f.batch.obs);
  algos::msol_loss(pass, f.batch, c).total.backward();
  EXPECT_FALSE(f.p->master_->weight_.grad().defined());
  EXPECT_FALSE(f.p->termination_->weight_.grad().defined());
  EXPECT_FALSE(f.p->prior_termination_->weight.grad().defined());
  EXPECT_TRUE(f.p->option_policy_->weight_.grad().defined());
}

TEST(MsolLoss, FrozenPriorsGetNoDistillationTerm) {
  Fixture f;
  algos::MsolCoefficients c;
  c.learn_priors = false;
  models::PolicyPass pass(*f.p, f.batch.obs);
  const algos::MsolLoss loss = algos::msol_loss(pass, f.batch, c);
  EXPECT_EQ(loss.prior.item<double>(), 0.0);
  loss.total.backward();
  EXPECT_FALSE(f.p->prior_policy_->weight.grad().defined());
}

TEST(Decide, EpisodeStartForcesTerminationAndZeroesTheTerminationTerm) {
  Fixture f;
  torch::NoGradGuard g;
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(5);
  const torch::Tensor obs = torch::tensor({0, 1, 2, 3}, torch::kInt64).view({4, 1});
  models::PolicyPass pass(*f.p, obs);
  const torch::Tensor start = torch::ones({4});
  const torch::Tensor z_prev = torch::full({4}, 2, torch::kInt64);
  for (int rep = 0; rep < 20; ++rep) {
    const algos::Decision d = algos::decide(pass, z_prev, start, {}, gen);
    EXPECT_TRUE(torch::equal(d.b, torch::ones({4})));
    EXPECT_TRUE(torch::equal(d.mask, torch::zeros({4})));
    EXPECT_TRUE(torch::equal(d.termination_log_ratio, torch::zeros({4})));
  }
}

TEST(Decide, NoTerminationKeepsThePreviousOption) {
  Fixture f;
  torch::NoGradGuard g;
  // Make q^T put all mass on b = 0.
  f.p->termination_->weight_.zero_();
  f.p->termination_->bias_.select(1, 0).fill_(50.0);
  f.p->termination_->bias_.select(1, 1).fill_(-50.0);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(6);
  const torch::Tensor obs = torch::tensor({0, 1, 2, 3}, torch::kInt64).view({4, 1});
  models::PolicyPass pass(*f.p, obs);
  const torch::Tensor z_prev = torch::tensor({0, 1, 1, 0}, torch::kInt64);
  const algos::Decision d = algos::decide(pass, z_prev, torch::zeros({4}), {}, gen);
  EXPECT_TRUE(torch::equal(d.b, torch::zeros({4})));
  EXPECT_TRUE(torch::equal(d.z, z_prev));
  // ln p^T(b=0) - ln q^T(b=0) = ln 0.95 - ln 1
  EXPECT_NEAR(d.termination_log_ratio[0].item<float>(), std::log(0.95), 1e-5);
}

TEST(Decide, DistillationTargetIsOneExactlyWhenAFreshMasterSampleDiffersFromThePreviousOption) {
  Fixture f;
  torch::NoGradGuard g;
  // A master certain of option 1 in every task.
  f.p->master_->weight_.zero_();
  f.p->master_->bias_.select(1, 0).fill_(-50.0);
  f.p->master_->bias_.select(1, 1).fill_(50.0);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(7);
  const torch::Tensor obs = torch::tensor({0, 1, 2, 3}, torch::kInt64).view({4, 1});
  models::PolicyPass pass(*f.p, obs);
  const torch::Tensor z_prev = torch::tensor({1, 0, 1, 0}, torch::kInt64);
  const algos::Decision d = algos::decide(pass, z_prev, torch::zeros({4}), {}, gen);
  EXPECT_TRUE(torch::equal(d.b_tilde, torch::tensor({0, 1, 0, 1}, torch::kInt64)));
}

}  // namespace
}  // namespace msol
