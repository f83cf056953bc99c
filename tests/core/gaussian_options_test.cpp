// Gaussian options (models/gaussian_options.h, algos/gaussian_msol.h): posteriors that start as the priors, the
// decision rule of the hierarchy, the transfer and task-reset surgery, and the loss's gradients against central
// differences in double precision.
#include "models/gaussian_options.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "algos/gaussian_msol.h"

namespace msol::models {
namespace {

constexpr int kObs = 5, kActions = 2, kOptions = 3, kTasks = 2;

struct Net {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(11);
  GaussianOptionPolicy policy{GaussianOptionShape{kObs, kActions, kOptions, kTasks, 8, 8, 6}, gen};
};

torch::Tensor floats(std::vector<float> v) { return torch::tensor(v); }

// Rows of every task, task-major: 4 per task.
torch::Tensor rows_tasks() { return torch::tensor({0, 0, 0, 0, 1, 1, 1, 1}, torch::kInt64); }
torch::Tensor some_obs(int64_t rows, uint64_t seed) {
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(seed);
  return torch::randn({rows, kObs}, g);
}

void expect_same(const SquashedGaussian& a, const SquashedGaussian& b, double tol = 0.0) {
  EXPECT_TRUE(torch::allclose(a.mean, b.mean, 0.0, tol));
  EXPECT_TRUE(torch::allclose(a.log_std, b.log_std, 0.0, tol));
}

// Moves every posterior head away from the priors (as training does).
void perturb_posteriors(GaussianOptionPolicy& p) {
  torch::NoGradGuard no_grad;
  const auto& h = p.heads();
  for (const at::Tensor& t : {h.mean_w, h.mean_b, h.log_std, h.termination_w, h.termination_b}) t.add_(0.3);
}

TEST(GaussianOptions, PosteriorsStartAsThePriorsSoTheRegularisedRewardStartsAtTheTaskReward) {
  Net n;
  const torch::Tensor obs = some_obs(8, 1), tasks = rows_tasks();
  GaussianOptionPass pass(n.policy, obs, tasks);
  for (int z = 0; z < kOptions; ++z) {
    const torch::Tensor zs = torch::full({8}, z, torch::kInt64);
    expect_same(pass.option(zs), pass.prior_option(zs), 1e-6);  // another product order: rounding only
    EXPECT_TRUE(torch::equal(pass.termination_logp(zs), pass.prior_termination_logp(zs)));
  }
  // The options differ from one another from the start (each has its own vector in the last layer).
  const SquashedGaussian a = pass.prior_option(torch::zeros({8}, torch::kInt64));
  const SquashedGaussian b = pass.prior_option(torch::ones({8}, torch::kInt64));
  EXPECT_FALSE(torch::allclose(a.mean, b.mean));
  algos::ActOptions o;
  o.fixed_termination_prior = false;
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(3);
  const algos::GaussianDecision d =
      algos::decide_gaussian(pass, torch::tensor({3, 0, 1, 2, 3, 2, 1, 0}, torch::kInt64), floats({1, 0, 0, 0, 1, 0, 0, 0}), o, g);
  EXPECT_TRUE(torch::allclose(d.action_log_ratio, torch::zeros({8}), 0.0, 1e-5));
  EXPECT_TRUE(torch::allclose(d.termination_log_ratio, torch::zeros({8}), 0.0, 1e-6));
}

TEST(GaussianOptions, ADecisionTerminatesAtEpisodeStartsKeepsTheOptionUnlessItEndsAndActsWithItsMean) {
  Net n;
  perturb_posteriors(n.policy);
  const torch::Tensor obs = some_obs(8, 2), tasks = rows_tasks();
  const torch::Tensor z_prev = torch::tensor({3, 0, 1, 2, 3, 2, 1, 0}, torch::kInt64);
  const torch::Tensor start = floats({1, 0, 0, 0, 1, 0, 0, 0});
  GaussianOptionPass pass(n.policy, obs, tasks);
  algos::ActOptions o;
  o.greedy = true;
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(3);
  const algos::GaussianDecision d = algos::decide_gaussian(pass, z_prev, start, o, g);
  const torch::Tensor ends = pass.termination_logp(z_prev).argmax(-1);
  const torch::Tensor master = pass.master_logp().argmax(-1);
  for (int i = 0; i < 8; ++i) {
    const bool b = start[i].item<float>() > 0 || ends[i].item<int64_t>() == 1;
    EXPECT_EQ(d.b[i].item<float>(), b ? 1.0f : 0.0f) << i;
    EXPECT_EQ(d.mask[i].item<float>(), start[i].item<float>() > 0 ? 0.0f : 1.0f) << i;
    EXPECT_EQ(d.z[i].item<int64_t>(), b ? master[i].item<int64_t>() : z_prev[i].item<int64_t>()) << i;
  }
  EXPECT_TRUE(torch::equal(d.action, pass.option(d.z).mean.tanh()));
  // The termination's log-ratio against the fixed prior Bernoulli(alpha) (p(b = 0) = alpha), 0 at starts.
  o.fixed_termination_prior = true;
  o.termination_alpha = 0.9;
  const algos::GaussianDecision f = algos::decide_gaussian(pass, z_prev, start, o, g);
  const torch::Tensor logq_t = pass.termination_logp(z_prev);
  for (int i = 0; i < 8; ++i) {
    const int64_t b = int64_t(f.b[i].item<float>());
    const double want = start[i].item<float>() > 0 ? 0.0 : (b ? std::log(0.1) : std::log(0.9)) - logq_t[i][b].item<double>();
    EXPECT_NEAR(f.termination_log_ratio[i].item<double>(), want, 1e-6) << i;
  }
  // Without hierarchy (Distral): one option that ends every step.
  o.hierarchical = false;
  const algos::GaussianDecision flat = algos::decide_gaussian(pass, z_prev, start, o, g);
  EXPECT_TRUE(torch::equal(flat.z, torch::zeros({8}, torch::kInt64)));
  EXPECT_TRUE(torch::equal(flat.b, torch::ones({8})));
}

TEST(GaussianOptions, ATransferSplitsTheTorsoFreezesThePriorsAndStartsThePosteriorsAtThem) {
  for (const bool tie : {false, true}) {
    Net n;
    perturb_posteriors(n.policy);
    const torch::Tensor obs = some_obs(6, 4), tasks = torch::tensor({0, 0, 1, 1, 2, 2}, torch::kInt64);
    const torch::Tensor z = torch::tensor({0, 1, 2, 0, 1, 2}, torch::kInt64);
    const torch::Tensor train_tasks = torch::zeros({6}, torch::kInt64);
    SquashedGaussian before;
    torch::Tensor before_t;
    {
      GaussianOptionPass p(n.policy, obs, train_tasks);
      before = p.prior_option(z);
      before_t = p.prior_termination_logp(z);
    }
    const size_t params_before = n.policy.trainable_parameters().size();
    n.policy.prepare_transfer({3, true, true, tie}, n.gen);
    EXPECT_EQ(n.policy.torsos(), 3);
    EXPECT_EQ(n.policy.shape().tasks, 3);
    GaussianOptionPass p(n.policy, obs, tasks);
    expect_same(p.prior_option(z), before);  // the priors are the trained ones
    EXPECT_TRUE(torch::equal(p.prior_termination_logp(z), before_t));
    expect_same(p.option(z), before, 1e-6);  // the posteriors start at them
    EXPECT_TRUE(torch::allclose(p.termination_logp(z), before_t, 0.0, 1e-6));
    // Nothing of the priors is trained: the prior torso and heads are out of the optimiser's parameters.
    const auto trainable = n.policy.trainable_parameters();
    for (const at::Tensor& t : trainable) {
      for (const at::Tensor& prior : {n.policy.heads().prior_mean_w, n.policy.heads().prior_log_std,
                                      n.policy.heads().prior_termination_w, n.policy.torso(GaussianOptionPolicy::Prior).w1})
        EXPECT_FALSE(t.is_same(prior));
      EXPECT_FALSE(t.is_same(n.policy.torso(GaussianOptionPolicy::Prior).option_vec));
    }
    // Two trainable torsos now (7 tensors each), less the tied posteriors' five unused heads, less the 5 priors.
    EXPECT_EQ(trainable.size(), params_before + 7 - 5 - (tie ? 5u : 0u)) << tie;
    if (tie) {  // frozen options: the posteriors are the priors, whatever their own heads hold
      perturb_posteriors(n.policy);
      expect_same(p.option(z), before);
    }
  }
}

TEST(GaussianOptions, ATaskResetRestartsThatTasksMasterAndValueAndSetsItsPosteriorsToThePriors) {
  Net n;
  perturb_posteriors(n.policy);
  const auto& h = n.policy.heads();
  const torch::Tensor master1 = h.master_w[1].clone(), mean1 = h.mean_w[1].clone(), master0 = h.master_w[0].clone();
  n.policy.reset_task(0, n.gen);
  EXPECT_TRUE(torch::equal(h.master_w[1], master1));  // task 1 untouched
  EXPECT_TRUE(torch::equal(h.mean_w[1], mean1));
  EXPECT_FALSE(torch::equal(h.master_w[0], master0));
  EXPECT_TRUE(torch::equal(h.mean_w[0], h.prior_mean_w));
  EXPECT_TRUE(torch::equal(h.log_std[0], h.prior_log_std));
  EXPECT_TRUE(torch::equal(h.termination_w[0], h.prior_termination_w));
  EXPECT_EQ(h.value_b[0].item<float>(), 0.0f);
  EXPECT_THROW(n.policy.reset_task(kTasks, n.gen), std::out_of_range);
}

TEST(GaussianOptions, TheLossGradientsMatchCentralDifferences) {
  Net n;
  perturb_posteriors(n.policy);
  n.policy.to(torch::kFloat64);
  const torch::Tensor obs = some_obs(8, 5).to(torch::kFloat64), tasks = rows_tasks();
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(6);
  algos::GaussianMsolBatch batch;
  batch.z_prev = torch::tensor({3, 0, 1, 2, 3, 2, 1, 0}, torch::kInt64);
  batch.z = torch::tensor({1, 0, 2, 2, 0, 1, 1, 0}, torch::kInt64);
  batch.b = floats({1, 0, 1, 0, 1, 1, 0, 0}).to(torch::kFloat64);
  batch.mask = floats({0, 1, 1, 1, 0, 1, 1, 1}).to(torch::kFloat64);
  batch.b_tilde = torch::tensor({1, 0, 1, 1, 0, 0, 1, 0}, torch::kInt64);
  batch.pre_tanh = torch::randn({8, kActions}, g, torch::kFloat64);
  batch.returns = torch::randn({8}, g, torch::kFloat64);
  algos::MsolCoefficients c;
  c.entropy = 0.05;
  auto terms = [&] {
    GaussianOptionPass p(n.policy, obs, tasks);
    return algos::gaussian_msol_terms(p, batch, c);
  };
  // The policy term holds the advantage fixed (a stop-gradient), so the differences are taken of the loss with
  // the advantage of the unperturbed parameters as a constant: appendix B's L written out by hand.
  const torch::Tensor advantage = (batch.returns - terms().value).detach();
  auto loss = [&] {
    const algos::MsolTerms t = terms();
    return (c.value * (batch.returns - t.value).square() - advantage * t.log_q - c.entropy * t.entropy +
            c.prior * t.prior_nll)
        .mean();
  };
  for (auto& p : n.policy.parameters()) p.mutable_grad() = torch::Tensor();
  algos::msol_loss_from_terms(terms(), batch.returns, c).total.backward();
  const auto& h = n.policy.heads();
  const auto& torso = n.policy.torso(GaussianOptionPolicy::Option);
  int checked = 0;
  for (const at::Tensor& p : {torso.w1, torso.option_vec, h.master_w, h.termination_w, h.value_w, h.mean_w, h.log_std,
                              h.prior_mean_w, h.prior_log_std, h.prior_termination_w}) {
    ASSERT_TRUE(p.grad().defined());
    const torch::Tensor flat = p.detach().view({-1});
    const torch::Tensor grad = p.grad().view({-1});
    for (const int64_t k : {int64_t(0), flat.numel() / 2, flat.numel() - 1}) {
      const double x = flat[k].item<double>(), eps = 1e-6;
      double up, down;
      {
        torch::NoGradGuard no_grad;
        flat[k].fill_(x + eps);
        up = loss().item<double>();
        flat[k].fill_(x - eps);
        down = loss().item<double>();
        flat[k].fill_(x);
      }
      EXPECT_NEAR(grad[k].item<double>(), (up - down) / (2 * eps), 1e-6) << checked;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 30);
}

TEST(GaussianOptions, WithPriorGradientHeadsTheDistillationTrainsThePriorHeadsAndLeavesTheTorsoAlone) {
  // The prior NLL alone, backpropagated: with the paper's form it reaches the shared torso; with
  // prior_trains_torso = false only the prior heads get its gradient, while the prior's values are unchanged.
  const torch::Tensor obs = some_obs(8, 7), tasks = rows_tasks();
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(8);
  const torch::Tensor z = torch::tensor({1, 0, 2, 2, 0, 1, 1, 0}, torch::kInt64);
  const torch::Tensor pre_tanh = torch::randn({8, kActions}, g);
  torch::Tensor nll[2];
  for (const bool trains_torso : {true, false}) {
    at::Generator init = at::make_generator<at::CPUGeneratorImpl>(11);
    GaussianOptionShape shape{kObs, kActions, kOptions, kTasks, 8, 8, 6};
    shape.prior_trains_torso = trains_torso;
    GaussianOptionPolicy net(shape, init);
    GaussianOptionPass pass(net, obs, tasks);
    const torch::Tensor loss =
        -(squashed_log_prob(pass.prior_option(z), pre_tanh).mean() + pass.prior_termination_logp(z).select(1, 1).mean());
    nll[trains_torso ? 0 : 1] = loss.detach();
    loss.backward();
    const auto& t = net.torso(GaussianOptionPolicy::Prior);
    for (const at::Tensor& p : {t.w1, t.w2, t.last_w, t.option_vec}) {
      const bool reached = p.grad().defined() && p.grad().abs().sum().item<double>() > 0.0;
      EXPECT_EQ(reached, trains_torso) << "torso gradient with prior_trains_torso = " << trains_torso;
    }
    for (const at::Tensor& p : {net.heads().prior_mean_w, net.heads().prior_log_std, net.heads().prior_termination_w})
      EXPECT_GT(p.grad().abs().sum().item<double>(), 0.0) << "the prior heads still learn";
  }
  EXPECT_TRUE(torch::equal(nll[0], nll[1])) << "the same priors: only the gradient's reach differs";
}

TEST(GaussianOptions, WithObsNormEveryPassReadsObservationsStandardisedByTheRunningStatistics) {
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(21);
  const torch::Tensor seen = torch::randn({400, kObs}, g) * 3.0 + 5.0;
  GaussianOptionShape shape{kObs, kActions, kOptions, kTasks, 8, 8, 6};
  at::Generator init_a = at::make_generator<at::CPUGeneratorImpl>(11), init_b = at::make_generator<at::CPUGeneratorImpl>(11);
  GaussianOptionPolicy plain(shape, init_a);
  shape.obs_norm = true;
  shape.clip_obs = 2.0;
  GaussianOptionPolicy norm(shape, init_b);
  norm.observe(seen);
  const auto buffers = norm.named_buffers();
  ASSERT_TRUE(buffers.contains("obs_mean") && buffers.contains("obs_var") && buffers.contains("obs_count"));
  EXPECT_TRUE(plain.named_buffers().is_empty()) << "no statistics without obs_norm";
  const torch::Tensor mean = seen.to(torch::kFloat64).mean(0), var = seen.to(torch::kFloat64).var(0, false);
  EXPECT_TRUE(torch::allclose(buffers["obs_mean"], mean, 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(buffers["obs_var"], var, 1e-4, 1e-4));
  // The same weights on observations standardised (and clipped to +-2) by hand give the same distributions.
  const torch::Tensor obs = some_obs(8, 3) * 4.0 + 5.0, tasks = rows_tasks();
  const torch::Tensor by_hand = ((obs.to(torch::kFloat64) - mean) / (var + 1e-8).sqrt()).clamp(-2.0, 2.0).to(torch::kFloat);
  const torch::Tensor z = torch::tensor({1, 0, 2, 2, 0, 1, 1, 0}, torch::kInt64);
  GaussianOptionPass raw_pass(norm, obs, tasks), hand_pass(plain, by_hand, tasks);
  expect_same(raw_pass.option(z), hand_pass.option(z), 1e-5);
  expect_same(raw_pass.prior_option(z), hand_pass.prior_option(z), 1e-5);
  EXPECT_TRUE(torch::allclose(raw_pass.value(z), hand_pass.value(z), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(raw_pass.master_logp(), hand_pass.master_logp(), 1e-5, 1e-5));
}

// model.value_network = "separate": the value reads a torso of its own, so the value loss's gradient reaches that
// torso only and the action's never does; a transfer keeps it (trainable) beside the three copies of the shared one.
TEST(GaussianOptions, ASeparateValueTorsoTakesTheValueGradientAloneAndSurvivesTheTransfer) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(11);
  GaussianOptionShape shape{kObs, kActions, kOptions, kTasks, 8, 8, 6};
  shape.separate_value = true;
  GaussianOptionPolicy policy(shape, gen);
  ASSERT_EQ(policy.torsos(), 2);
  const auto& value_torso = policy.torso(GaussianOptionPolicy::Value);
  const auto& shared = policy.torso(GaussianOptionPolicy::Option);
  EXPECT_FALSE(value_torso.w1.is_same(shared.w1));
  EXPECT_TRUE(shared.w1.is_same(policy.torso(GaussianOptionPolicy::Master).w1));
  const torch::Tensor obs = some_obs(8, 4), z = torch::tensor({0, 1, 2, 3, 0, 1, 2, 3}, torch::kInt64);
  {
    GaussianOptionPass p(policy, obs, rows_tasks());
    p.value(z).sum().backward();
  }
  EXPECT_GT(value_torso.w1.grad().abs().sum().item<double>(), 0.0);
  EXPECT_FALSE(shared.w1.grad().defined() && shared.w1.grad().abs().sum().item<double>() > 0.0);
  for (auto& t : policy.parameters())
    if (t.grad().defined()) t.grad().zero_();
  {
    GaussianOptionPass p(policy, obs, rows_tasks());
    const SquashedGaussian d = p.option(torch::tensor({0, 1, 2, 0, 1, 2, 0, 1}, torch::kInt64));
    (d.mean.sum() + p.master_logp().sum()).backward();
  }
  EXPECT_GT(shared.w1.grad().abs().sum().item<double>(), 0.0);
  EXPECT_EQ(value_torso.w1.grad().abs().sum().item<double>(), 0.0);
  // The transfer: prior, option and master copies of the shared torso beside the value torso, which is trained on.
  const torch::Tensor trained_value_w1 = value_torso.w1.clone();
  policy.prepare_transfer({3, true, true, false}, gen);
  EXPECT_EQ(policy.torsos(), 4);
  const auto& after = policy.torso(GaussianOptionPolicy::Value);
  EXPECT_TRUE(torch::equal(after.w1, trained_value_w1));
  EXPECT_TRUE(after.w1.requires_grad());
  bool listed = false;
  for (const at::Tensor& t : policy.trainable_parameters()) listed |= t.is_same(after.w1);
  EXPECT_TRUE(listed);
  for (GaussianOptionPolicy::Role r : {GaussianOptionPolicy::Prior, GaussianOptionPolicy::Option, GaussianOptionPolicy::Master})
    EXPECT_FALSE(policy.torso(r).w1.is_same(after.w1)) << r;
}

TEST(GaussianOptions, ATransferToAnotherNumberOfTasksTrainsAfterTheTrainingPhasesGradients) {
  // Option learning on 2 tasks leaves gradients on the [2, ...] heads; the transfer's heads are [3, ...], and the
  // first backward after it must start their gradients afresh (ant-directions: 4 training tasks, 6 test tasks).
  Net n;
  const torch::Tensor obs = some_obs(8, 4);
  algos::MsolCoefficients c;
  algos::GaussianMsolBatch batch;
  batch.z_prev = torch::tensor({3, 0, 1, 2, 3, 2, 1, 0}, torch::kInt64);
  batch.z = torch::tensor({1, 0, 2, 2, 0, 1, 1, 0}, torch::kInt64);
  batch.b = floats({1, 0, 1, 0, 1, 1, 0, 0});
  batch.mask = floats({0, 1, 1, 1, 0, 1, 1, 1});
  batch.b_tilde = torch::tensor({1, 0, 1, 1, 0, 0, 1, 0}, torch::kInt64);
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(6);
  batch.pre_tanh = torch::randn({8, kActions}, g);
  batch.returns = torch::randn({8}, g);
  auto backward = [&](const torch::Tensor& tasks) {
    GaussianOptionPass p(n.policy, obs, tasks);
    algos::msol_loss_from_terms(algos::gaussian_msol_terms(p, batch, c), batch.returns, c).total.backward();
  };
  backward(rows_tasks());
  ASSERT_TRUE(n.policy.heads().master_w.grad().defined());
  n.policy.prepare_transfer({3, true, true, false}, n.gen);
  EXPECT_EQ(n.policy.heads().master_w.sizes()[0], 3);
  EXPECT_FALSE(n.policy.heads().master_w.grad().defined()) << "the training heads' gradient is gone";
  c.learn_priors = false;
  backward(torch::tensor({0, 1, 2, 0, 1, 2, 2, 1}, torch::kInt64));
  for (const at::Tensor& p : n.policy.trainable_parameters()) {
    if (p.grad().defined()) {
      EXPECT_EQ(p.grad().sizes(), p.sizes());
    }
  }
  EXPECT_GT(n.policy.heads().master_w.grad().select(0, 2).abs().sum().item<double>(), 0.0) << "task 2 learns";
}

}  // namespace
}  // namespace msol::models
