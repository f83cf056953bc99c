// The MSOL loss with the hand-derived backward pass (algos::msol_loss_fused) against the loss as the paper's
// equations with autograd (algos::msol_loss): the same values, and every parameter's gradient within float
// tolerance, for training, Distral, transfer, several tasks and options, dense and one-hot encoders, and one
// rank's task window; and the per-row terms (algos::msol_terms_fused) under a loss built on them.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "algos/msol.h"
#include "gradient_check.h"
#include "random_obs.h"
#include "test_support.h"

namespace msol {
namespace {

struct Case {
  const char* name;
  int obs_active;
  int options;
  bool hierarchical;
  bool learn_priors;
  bool transfer;
  bool split_encoders;
};

// Training, Distral, flat and transfer set-ups, several tasks and options, dense and one-hot encoders.
const std::vector<Case> kCases = {
    {"MSOL training, one-hot", 1, 3, true, true, false, false},
    {"MSOL training, dense", 0, 2, true, true, false, false},
    {"MSOL training, one option", 1, 1, true, true, false, false},
    {"Distral (priors, no hierarchy)", 1, 1, false, true, false, false},
    {"flat (no priors, no hierarchy)", 0, 1, false, false, false, false},
    {"soft transfer, split encoders", 1, 3, true, false, true, true},
    {"soft transfer, one encoder", 0, 2, true, false, true, false},
};

// Every trainable parameter's gradient of `loss` (zeros where none flows).
std::vector<torch::Tensor> gradients_of(models::HierarchicalPolicyImpl& policy, const torch::Tensor& loss) {
  return testing::gradients_of(policy.trainable_parameters(), loss);
}

// A random policy of the case (4 tasks; after transfer, posteriors away from the priors) and a random batch of
// 9 rows per task.
struct CaseSetup {
  models::HierarchicalPolicy policy{nullptr};
  algos::MsolBatch batch;
};

CaseSetup set_up(const Case& k, int seed) {
  models::PolicyConfig config = testing::tiny_policy_config(k.obs_active, 4, k.options);
  config.features = 13;
  CaseSetup s;
  s.policy = testing::random_policy(config, uint64_t(seed), 0.5);
  if (k.transfer) {
    s.policy->prepare_transfer({4, k.split_encoders, true, false, false});
    torch::NoGradGuard g;
    for (auto& t : s.policy->parameters()) t.copy_(0.5 * torch::randn_like(t));
  }
  torch::manual_seed(uint64_t(50 + seed));
  s.batch = testing::random_batch(config, k.options, 4 * 9);
  return s;
}

struct Result {
  algos::MsolLoss loss;
  std::vector<torch::Tensor> grads;
};

Result run(models::HierarchicalPolicyImpl& policy, const algos::MsolBatch& batch, const algos::MsolCoefficients& c,
           bool fused) {
  models::PolicyPass pass(policy, batch.obs);
  Result r;
  r.loss = fused ? algos::msol_loss_fused(pass, batch, c) : algos::msol_loss(pass, batch, c);
  r.grads = gradients_of(policy, r.loss.total);
  return r;
}

TEST(MsolFusedLoss, EqualsTheAutogradLossAndItsGradientsInTrainingDistralAndTransfer) {
  int seed = 0;
  for (const Case& k : kCases) {
    CaseSetup set = set_up(k, ++seed);
    auto& policy = set.policy;
    const algos::MsolBatch& batch = set.batch;
    algos::MsolCoefficients c;
    c.hierarchical = k.hierarchical;
    c.learn_priors = k.learn_priors;
    c.entropy = 0.07;
    c.prior = 0.8;
    c.value = 0.6;
    const Result want = run(*policy, batch, c, false), got = run(*policy, batch, c, true);
    for (auto [a, b, what] : {std::tuple{want.loss.total, got.loss.total, "total"}, {want.loss.value, got.loss.value, "value"},
                              {want.loss.policy, got.loss.policy, "policy"}, {want.loss.prior, got.loss.prior, "prior"},
                              {want.loss.entropy, got.loss.entropy, "entropy"}})
      EXPECT_TRUE(torch::equal(a, b)) << k.name << ": " << what << " " << a.item<double>() << " vs " << b.item<double>();
    testing::expect_close_gradients(want.grads, got.grads, k.name);
  }
}

// A loss on the per-row terms with a different random weight per row and term, so that every upstream gradient
// the node's backward reads (dV, d ln q, dH, d nll) is exercised row by row.
struct TermsResult {
  algos::MsolTerms terms;
  std::vector<torch::Tensor> grads;
};

TermsResult run_terms(models::HierarchicalPolicyImpl& policy, const algos::MsolBatch& batch,
                      const algos::MsolCoefficients& c, const torch::Tensor& weights, bool fused) {
  models::PolicyPass pass(policy, batch.obs);
  TermsResult r;
  r.terms = fused ? algos::msol_terms_fused(pass, batch, c) : algos::msol_terms(pass, batch, c);
  torch::Tensor loss = (weights[0] * r.terms.value.square()).sum() + (weights[1] * r.terms.log_q).sum() +
                       (weights[2] * r.terms.entropy).sum();
  if (c.learn_priors) loss = loss + (weights[3] * r.terms.prior_nll).sum();
  r.grads = gradients_of(policy, loss);
  return r;
}

TEST(MsolFusedTerms, EqualTheAutogradTermsAndTheirGradientsUnderAnyPerRowLoss) {
  int seed = 100;
  for (const Case& k : kCases) {
    CaseSetup set = set_up(k, ++seed);
    auto& policy = set.policy;
    const algos::MsolBatch& batch = set.batch;
    const torch::Tensor weights = torch::randn({4, 4 * 9});
    algos::MsolCoefficients c;
    c.hierarchical = k.hierarchical;
    c.learn_priors = k.learn_priors;
    const TermsResult want = run_terms(*policy, batch, c, weights, false);
    const TermsResult got = run_terms(*policy, batch, c, weights, true);
    EXPECT_TRUE(torch::equal(want.terms.value, got.terms.value)) << k.name;
    EXPECT_TRUE(torch::equal(want.terms.log_q, got.terms.log_q)) << k.name;
    EXPECT_TRUE(torch::equal(want.terms.entropy, got.terms.entropy)) << k.name;
    ASSERT_EQ(want.terms.prior_nll.defined(), got.terms.prior_nll.defined()) << k.name;
    if (k.learn_priors) {
      EXPECT_TRUE(torch::equal(want.terms.prior_nll, got.terms.prior_nll)) << k.name;
    }
    testing::expect_close_gradients(want.grads, got.grads, k.name);
  }
}

TEST(MsolFusedTerms, ATermOutsideTheLossContributesNoGradient) {
  // Only the value enters the loss: the policy heads get nothing, exactly as with autograd.
  models::PolicyConfig config = testing::tiny_policy_config(1, 4, 2);
  auto policy = testing::random_policy(config, 41, 0.5);
  torch::manual_seed(42);
  const algos::MsolBatch batch = testing::random_batch(config, 2, 4 * 5);
  models::PolicyPass pass(*policy, batch.obs);
  const algos::MsolTerms t = algos::msol_terms_fused(pass, batch, algos::MsolCoefficients{});
  for (auto& p : policy->trainable_parameters()) p.mutable_grad().reset();
  t.value.sum().backward();
  const torch::Tensor g = policy->option_policy_->weight_.grad();
  EXPECT_TRUE(!g.defined() || g.abs().sum().item<double>() == 0.0);
  EXPECT_GT(policy->value_->weight_.grad().abs().sum().item<double>(), 0.0);
}

TEST(MsolFusedLoss, OneRanksTaskWindowGetsTheGradientsOfItsTasksRows) {
  models::PolicyConfig config = testing::tiny_policy_config(1, 4, 2);
  auto policy = testing::random_policy(config, 31, 0.5);
  torch::manual_seed(32);
  const algos::MsolBatch batch = testing::random_batch(config, 2, 2 * 7);  // the rows of tasks 1 and 2
  policy->set_task_window(1, 2);
  algos::MsolCoefficients c;
  const Result want = run(*policy, batch, c, false), got = run(*policy, batch, c, true);
  EXPECT_TRUE(torch::equal(want.loss.total, got.loss.total));
  for (size_t i = 0; i < want.grads.size(); ++i)
    EXPECT_TRUE(torch::allclose(want.grads[i], got.grads[i], 1e-4, 1e-6)) << "parameter " << i;
  // Tasks 0 and 3 are not this rank's: their heads get no gradient.
  EXPECT_EQ(got.grads.size(), policy->trainable_parameters().size());
  const torch::Tensor master_grad = policy->master_->weight_.grad();
  EXPECT_EQ(master_grad[0].abs().sum().item<double>(), 0.0);
  EXPECT_GT(master_grad[1].abs().sum().item<double>(), 0.0);
}

}  // namespace
}  // namespace msol
