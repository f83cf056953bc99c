// The hierarchical policy: shapes, agreement with the straightforward architecture, transfer set-up.
#include <gtest/gtest.h>

#include "reference_policy.h"
#include "random_obs.h"
#include "test_support.h"

namespace msol {
namespace {

models::PolicyConfig tiny(int obs_active = 1, int tasks = 3, int options = 2) {
  return testing::tiny_policy_config(obs_active, tasks, options);
}

using testing::random_obs;

TEST(Policy, PassReturnsOneDistributionPerRowForEveryHead) {
  torch::manual_seed(0);
  for (int options : {1, 2, 4}) {
    const auto c = tiny(1, 3, options);
    models::HierarchicalPolicy p(c);
    const int64_t rows = 3 * 5;
    models::PolicyPass pass(*p, random_obs(c, rows));
    const torch::Tensor z = torch::randint(0, options, {rows}, torch::kInt64);
    EXPECT_EQ(pass.master_logp().sizes(), (std::vector<int64_t>{rows, options}));
    EXPECT_EQ(pass.termination_logp(z).sizes(), (std::vector<int64_t>{rows, 2}));
    EXPECT_EQ(pass.value(z).sizes(), (std::vector<int64_t>{rows}));
    EXPECT_EQ(pass.action_logp(z).sizes(), (std::vector<int64_t>{rows, 3}));
    EXPECT_EQ(pass.prior_action_logp(z).sizes(), (std::vector<int64_t>{rows, 3}));
    EXPECT_NEAR(pass.action_logp(z).exp().sum(-1).mean().item<double>(), 1.0, 1e-6);
  }
}

// The option-vector decomposition and the embedding look-up are the paper's concatenation architecture.
TEST(Policy, OptimisedForwardEqualsConcatenationArchitectureForSeveralTasksAndOptions) {
  torch::manual_seed(1);
  for (int obs_active : {0, 1, 2}) {
    for (int options : {1, 3}) {
      const auto c = tiny(obs_active, 4, options);
      models::HierarchicalPolicy p(c);
      // Non-trivial heads: the default init copies priors into posteriors and uses a tiny gain.
      {
        torch::NoGradGuard g;
        for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
      }
      const int64_t rows = 4 * 3;
      const torch::Tensor obs = random_obs(c, rows);
      const torch::Tensor z = torch::randint(0, options + 1, {rows}, torch::kInt64);  // includes "no option"
      const torch::Tensor none = torch::full({rows}, options, torch::kInt64);
      testing::ReferencePolicy ref{*p};
      models::PolicyPass pass(*p, obs);
      const torch::Tensor fz = ref.features(0, obs, z), fn = ref.features(0, obs, none);
      EXPECT_TRUE(torch::allclose(pass.master_logp(), torch::log_softmax(ref.task_heads(p->master_, fn), -1), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(pass.termination_logp(z), torch::log_softmax(ref.task_heads(p->termination_, fz), -1), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(pass.value(z), ref.task_heads(p->value_, fz).squeeze(-1), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(pass.action_logp(z), torch::log_softmax(ref.task_heads(p->option_policy_, fz), -1), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(pass.prior_action_logp(z), torch::log_softmax(p->prior_policy_->forward(fz), -1), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(pass.prior_termination_logp(z), torch::log_softmax(p->prior_termination_->forward(fz), -1), 1e-5, 1e-5));
    }
  }
}

TEST(Policy, OptimisedGradientsEqualConcatenationArchitecture) {
  torch::manual_seed(2);
  const auto c = tiny(2, 2, 3);
  models::HierarchicalPolicy p(c);
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
  }
  const int64_t rows = 2 * 4;
  const torch::Tensor obs = random_obs(c, rows);
  const torch::Tensor z = torch::randint(0, 3, {rows}, torch::kInt64);
  auto grads = [&](bool optimised) {
    p->zero_grad();
    torch::Tensor loss;
    if (optimised) {
      models::PolicyPass pass(*p, obs);
      loss = pass.action_logp(z).pow(2).sum() + pass.value(z).pow(2).sum() + pass.master_logp().sum();
    } else {
      testing::ReferencePolicy ref{*p};
      const torch::Tensor fz = ref.features(0, obs, z), fn = ref.features(0, obs, torch::full({rows}, 3, torch::kInt64));
      loss = torch::log_softmax(ref.task_heads(p->option_policy_, fz), -1).pow(2).sum() +
             ref.task_heads(p->value_, fz).squeeze(-1).pow(2).sum() +
             torch::log_softmax(ref.task_heads(p->master_, fn), -1).sum();
    }
    loss.backward();
    std::vector<torch::Tensor> g;
    for (auto& t : p->parameters()) g.push_back(t.grad().defined() ? t.grad().clone() : torch::zeros_like(t));
    return g;
  };
  const auto a = grads(true), b = grads(false);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(torch::allclose(a[i], b[i], 1e-4, 1e-5)) << "parameter " << i;
}

TEST(Policy, StateTablesAndDeduplicatedBatchesGiveTheSameDistributionsAsThePlainForward) {
  torch::manual_seed(5);
  const auto c = tiny(1, 3, 2);
  models::HierarchicalPolicy p(c);
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
  }
  p->prepare_transfer({3, true, false, false});  // three distinct encoders
  const int64_t rows = 3 * 6;
  const torch::Tensor obs = torch::randint(0, c.obs_dim, {rows, 1}, torch::kInt64);  // many repeats
  const torch::Tensor z = torch::randint(0, 3, {rows}, torch::kInt64);
  testing::ReferencePolicy ref{*p};
  const models::StateTables tables = models::tabulate_states(*p);
  models::PolicyPass plain(*p, obs), tabled(*p, obs, &tables);
  const int option_encoder = p->encoder_of(models::Role::Option);
  EXPECT_TRUE(torch::allclose(plain.action_logp(z),
                              torch::log_softmax(ref.task_heads(p->option_policy_, ref.features(option_encoder, obs, z)), -1),
                              1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(plain.action_logp(z), tabled.action_logp(z), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(plain.master_logp(), tabled.master_logp(), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(plain.value(z), tabled.value(z), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(plain.prior_termination_logp(z), tabled.prior_termination_logp(z), 1e-5, 1e-5));
}

// The per-task heads' row-by-row product (TaskHeadsImpl::apply) against a batched matrix product under autograd:
// outputs, and the gradients of weights, biases and inputs, for several widths, output counts and task counts.
TEST(TaskHeads, RowByRowProductAndItsGradientsEqualTheBatchedMatrixProduct) {
  torch::manual_seed(7);
  for (int64_t tasks : {1, 3}) {
    for (int64_t out : {1, 2, 6, 9}) {
      for (int64_t in : {5, 16, 37}) {
        const int64_t per_task = 4;
        const torch::Tensor x0 = torch::randn({tasks * per_task, in}), w0 = torch::randn({tasks, in, out}),
                            b0 = torch::randn({tasks, out}), upstream = torch::randn({tasks * per_task, out});
        auto leaf = [](const torch::Tensor& t) { return t.clone().requires_grad_(true); };
        torch::Tensor x1 = leaf(x0), w1 = leaf(w0), b1 = leaf(b0), x2 = leaf(x0), w2 = leaf(w0), b2 = leaf(b0);
        const torch::Tensor want =
            torch::baddbmm(b1.unsqueeze(1), x1.view({tasks, per_task, in}), w1).view({tasks * per_task, out});
        const torch::Tensor got = models::TaskHeadsImpl::apply(x2, w2, b2);
        const std::string what = std::to_string(tasks) + " tasks, " + std::to_string(in) + " -> " + std::to_string(out);
        EXPECT_TRUE(torch::allclose(want, got, 1e-5, 1e-5)) << what;
        (want * upstream).sum().backward();
        (got * upstream).sum().backward();
        EXPECT_TRUE(torch::allclose(w1.grad(), w2.grad(), 1e-5, 1e-5)) << what << ": weight";
        EXPECT_TRUE(torch::allclose(b1.grad(), b2.grad(), 1e-5, 1e-5)) << what << ": bias";
        EXPECT_TRUE(torch::allclose(x1.grad(), x2.grad(), 1e-5, 1e-5)) << what << ": input";
      }
    }
  }
}

TEST(TaskHeads, RefuseRowsThatDoNotSplitIntoTheTasksBlocks) {
  EXPECT_THROW(models::TaskHeadsImpl::apply(torch::randn({7, 4}), torch::randn({3, 4, 2}), torch::randn({3, 2})),
               std::invalid_argument);
}

TEST(Policy, OptionVectorsWithoutAutogradAreKeptUntilTheirParametersChange) {
  models::PolicyConfig c = testing::tiny_policy_config(0, 3, 2);
  auto p = testing::random_policy(c, 21, 0.5);
  models::EncoderImpl& e = *p->encoder(0);
  auto fresh = [&] {
    torch::Tensor with_grad = e.option_part();  // autograd on: always computed, never kept
    return with_grad.detach();
  };
  torch::Tensor first, second;
  {
    torch::NoGradGuard g;
    first = e.option_part();
    second = e.option_part();
  }
  EXPECT_TRUE(first.is_same(second));
  EXPECT_TRUE(torch::equal(first, fresh()));
  EXPECT_TRUE(e.option_part().requires_grad());
  auto params = e.named_parameters(true);
  {
    torch::NoGradGuard g;
    params["option_embed.weight"].add_(0.25);  // an in-place step
  }
  torch::Tensor stepped;
  {
    torch::NoGradGuard g;
    stepped = e.option_part();
  }
  EXPECT_FALSE(torch::equal(stepped, first));
  EXPECT_TRUE(torch::equal(stepped, fresh()));
  {
    torch::NoGradGuard g;
    params["last_option_weight"].set_data(torch::randn_like(params["last_option_weight"]));  // new storage
    EXPECT_TRUE(torch::equal(e.option_part(), fresh()));
  }
}

TEST(Policy, NewPolicyStartsWithPosteriorsEqualToPriors) {
  models::HierarchicalPolicy p(tiny());
  models::PolicyPass pass(*p, random_obs(tiny(), 9));
  const torch::Tensor z = torch::randint(0, 2, {9}, torch::kInt64);
  EXPECT_TRUE(torch::allclose(pass.action_logp(z), pass.prior_action_logp(z)));
  EXPECT_TRUE(torch::allclose(pass.termination_logp(z), pass.prior_termination_logp(z)));
}

TEST(Policy, TransferCopiesPriorsIntoPosteriorsFreezesPriorsAndResizesTasks) {
  torch::manual_seed(3);
  models::HierarchicalPolicy p(tiny(1, 3, 2));
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
  }
  p->prepare_transfer({5, true, true, false});
  EXPECT_EQ(p->master_->tasks(), 5);
  EXPECT_EQ(p->num_encoders(), 3);
  for (auto& t : p->prior_policy_->parameters()) EXPECT_FALSE(t.requires_grad());
  for (auto& t : p->encoder(p->encoder_of(models::Role::Prior))->parameters()) EXPECT_FALSE(t.requires_grad());
  for (auto& t : p->encoder(p->encoder_of(models::Role::Option))->parameters()) EXPECT_TRUE(t.requires_grad());
  models::PolicyPass pass(*p, random_obs(tiny(), 10));
  const torch::Tensor z = torch::randint(0, 2, {10}, torch::kInt64);
  EXPECT_TRUE(torch::allclose(pass.action_logp(z), pass.prior_action_logp(z), 1e-6, 1e-6));
  EXPECT_TRUE(torch::allclose(pass.termination_logp(z), pass.prior_termination_logp(z), 1e-6, 1e-6));
}

// transfer.posteriors = "fresh": the new tasks' posteriors keep their fresh heads (trainable, unlike the priors'
// copies), so they no longer equal the priors; the encoders are prepared as in the soft transfer.
TEST(Policy, TransferWithFreshPosteriorsLeavesThemUnlikeThePriors) {
  torch::manual_seed(3);
  models::HierarchicalPolicy p(tiny(1, 3, 2));
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
  }
  models::HierarchicalPolicyImpl::TransferSetup setup{5, true, true, false};
  setup.posteriors_from_priors = false;
  p->prepare_transfer(setup);
  EXPECT_EQ(p->option_policy_->tasks(), 5);
  for (auto& t : p->option_policy_->parameters()) EXPECT_TRUE(t.requires_grad());
  for (auto& t : p->prior_policy_->parameters()) EXPECT_FALSE(t.requires_grad());
  models::PolicyPass pass(*p, random_obs(tiny(), 10));
  const torch::Tensor z = torch::randint(0, 2, {10}, torch::kInt64);
  EXPECT_GT((pass.action_logp(z) - pass.prior_action_logp(z)).abs().max().item<float>(), 1e-2);
  EXPECT_GT((pass.termination_logp(z) - pass.prior_termination_logp(z)).abs().max().item<float>(), 1e-2);
}

TEST(Policy, FrozenTransferLeavesOnlyMasterAndValueTrainable) {
  models::HierarchicalPolicy p(tiny(1, 3, 2));
  p->prepare_transfer({4, true, true, true});
  const auto trainable = p->trainable_parameters();
  size_t expected = 0;
  for (auto* m : {&p->master_, &p->value_}) expected += (*m)->parameters().size();
  expected += p->encoder(p->encoder_of(models::Role::Master))->parameters().size();
  EXPECT_EQ(trainable.size(), expected);
  EXPECT_EQ(p->encoder_of(models::Role::Option), p->encoder_of(models::Role::Prior));
}

TEST(Policy, TaskResetGivesPosteriorsThePriorsAndLeavesOtherTasksAlone) {
  torch::manual_seed(4);
  models::HierarchicalPolicy p(tiny(1, 3, 2));
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.copy_(torch::randn_like(t));
  }
  const torch::Tensor other = p->option_policy_->weight_[2].clone();
  const torch::Tensor master_before = p->master_->weight_[1].clone();
  p->reset_task(1);
  EXPECT_TRUE(torch::equal(p->option_policy_->weight_[1], p->prior_policy_->weight.t()));
  EXPECT_TRUE(torch::equal(p->termination_->bias_[1], p->prior_termination_->bias));
  EXPECT_FALSE(torch::equal(p->master_->weight_[1], master_before));
  EXPECT_TRUE(torch::equal(p->option_policy_->weight_[2], other));
}

}  // namespace
}  // namespace msol
