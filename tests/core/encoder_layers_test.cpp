// The encoder's state layers as one autograd node with a hand-derived backward (EncoderImpl::forward with
// autograd on), and the A2C update reading the rollout table's activations instead of running the layers again
// (EncoderImpl::forward_from_table through PolicyPass): the same values and, within float rounding, the same
// gradients as autograd on the straightforward layers, for one and two hot entries, with and without a second
// layer, repeated rows, training and transfer, whole and lazy tables.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <stdexcept>

#include "algos/msol.h"
#include "gradient_check.h"
#include "models/state_table_cache.h"
#include "random_obs.h"
#include "test_support.h"

namespace msol {
namespace {

using testing::expect_close_gradients;
using testing::gradients_of;

TEST(EncoderLayers, TheHandDerivedNodeEqualsAutogradOnTheLayersForOneAndTwoHotEntries) {
  for (const int active : {1, 2}) {
    for (const int hidden2 : {5, 0}) {
      models::PolicyConfig config = testing::tiny_policy_config(active, 2, 3);
      config.obs_dim = 12;
      config.hidden2 = hidden2;
      const std::string what = "obs_active " + std::to_string(active) + ", hidden2 " + std::to_string(hidden2);
      torch::manual_seed(uint64_t(10 * active + hidden2));
      models::Encoder encoder(config);
      {
        torch::NoGradGuard g;
        for (auto& p : encoder->parameters()) p.copy_(0.7 * torch::randn_like(p));
      }
      // 40 rows over few distinct ones: the gradients of repeated rows must add up.
      const torch::Tensor obs = testing::random_obs(config, 40);
      const torch::Tensor weight = torch::randn({40, config.features});
      const std::vector<torch::Tensor> params = encoder->parameters();
      const torch::Tensor want_part = encoder->state_part(obs);  // autograd through the plain layers
      const std::vector<torch::Tensor> want = gradients_of(params, (want_part * weight).sum());
      const models::EncodedState got_enc = encoder->forward(obs);
      EXPECT_TRUE(got_enc.state_part.grad_fn() != nullptr) << what;
      EXPECT_TRUE(torch::allclose(want_part, got_enc.state_part, 1e-5, 1e-6)) << what;
      expect_close_gradients(want, gradients_of(params, (got_enc.state_part * weight).sum()), what);
    }
  }
}

struct TableCase {
  const char* name;
  bool transfer;
  bool lazy;
  int obs_active = 1;
};

// The A2C loss of a batch whose states the rollout covered, with the rollout's tables and without.
TEST(EncoderLayers, TheUpdateReadingTheRolloutsTablesGetsTheSameLossAndGradients) {
  const std::vector<TableCase> setups = {{"training, whole table", false, false},
                                     {"training, lazy table", false, true},
                                     {"soft transfer (split encoders), whole table", true, false},
                                     {"soft transfer (split encoders), lazy table", true, true},
                                     {"training, (state, last action): keyed table", false, true, 2},
                                     {"soft transfer, (state, last action): keyed table", true, true, 2}};
  int seed = 0;
  for (const TableCase& s : setups) {
    const int tasks = 3, options = 2, rows = tasks * 8;
    models::PolicyConfig config = testing::tiny_policy_config(s.obs_active, tasks, options);
    if (s.obs_active == 2) config.obs_dim = 10;  // hot entries in [0, 5) and [5, 10)
    auto policy = testing::random_policy(config, uint64_t(++seed), 0.6);
    if (s.transfer) {
      policy->prepare_transfer({tasks, true, true, false, false});
      torch::NoGradGuard g;
      for (auto& t : policy->parameters()) t.copy_(0.6 * torch::randn_like(t));
    }
    torch::manual_seed(uint64_t(70 + seed));
    algos::MsolBatch batch = testing::random_batch(config, options, rows);
    // With one hot entry, states 5 and 6 never occur; with two, 24 rows over 25 pairs.
    batch.obs = s.obs_active == 1 ? torch::randint(0, config.obs_dim - 2, {rows, 1}, torch::kInt64) : testing::random_obs(config, rows);
    algos::MsolCoefficients c;
    c.learn_priors = !s.transfer;
    c.entropy = 0.05;
    c.prior = 0.7;
    models::StateTableCache cache;
    if (s.lazy) {
      cache.start_lazy(*policy);
      cache.cover(batch.obs.narrow(0, 0, rows / 2));
      cache.cover(batch.obs.narrow(0, rows / 2, rows - rows / 2));
    } else {
      cache.tabulate(*policy);
    }
    const models::StateTables* tables = cache.current(*policy);
    ASSERT_NE(tables, nullptr) << s.name;
    const std::vector<torch::Tensor> params = policy->trainable_parameters();
    models::PolicyPass plain(*policy, batch.obs);
    const algos::MsolLoss want_loss = algos::msol_loss_fused(plain, batch, c);
    const std::vector<torch::Tensor> want = gradients_of(params, want_loss.total);
    models::PolicyPass from_tables(*policy, batch.obs, tables);
    const algos::MsolLoss got_loss = algos::msol_loss_fused(from_tables, batch, c);
    EXPECT_TRUE(torch::allclose(want_loss.total, got_loss.total, 1e-5, 1e-6))
        << s.name << ": " << want_loss.total.item<double>() << " vs " << got_loss.total.item<double>();
    expect_close_gradients(want, gradients_of(params, got_loss.total), s.name);
  }
}

TEST(EncoderLayers, KeyedTablesHoldEachReachedObservationOnceInEveryEncoder) {
  models::PolicyConfig config = testing::tiny_policy_config(2, 2, 2);
  config.obs_dim = 10;
  auto policy = testing::random_policy(config, 4, 0.5);
  policy->prepare_transfer({2, true, true, false, false});  // a frozen prior, trained option and master encoders
  models::StateTableCache cache;
  cache.start_lazy(*policy);
  const torch::Tensor first = torch::tensor({1, 7, 2, 5, 1, 7}, torch::kInt64).view({3, 2});
  cache.cover(first);
  // More pairs than the first allocation holds: the tables grow and keep what they hold.
  std::vector<int64_t> all;
  for (int64_t s = 0; s < 5; ++s)
    for (int64_t a = 5; a < 10; ++a) all.insert(all.end(), {s, a});
  const torch::Tensor every = torch::tensor(all, torch::kInt64).view({25, 2});
  const models::StateTables& t = cache.cover(every);
  EXPECT_EQ(t.slot_of_key.size(), 25u);
  EXPECT_EQ(t.rows_of(first).index({0}).item<int64_t>(), 0) << "the first observation's row moved";
  EXPECT_EQ(t.rows_of(first).index({2}).item<int64_t>(), 0) << "a repeated observation got a second row";
  torch::NoGradGuard g;
  for (int e = 0; e < policy->num_encoders(); ++e)
    EXPECT_TRUE(torch::allclose(t.per_encoder[size_t(e)].state_part.index_select(0, t.rows_of(every)),
                                policy->encoder(e)->state_part(every), 1e-5, 1e-6))
        << "encoder " << e;
  EXPECT_THROW(t.rows_of(torch::tensor({0, 1}, torch::kInt64).view({1, 2})), std::logic_error) << "a pair never covered";
}

TEST(EncoderLayers, StaleTablesAreNotOfferedAndUncoveredStatesAreRefused) {
  models::PolicyConfig config = testing::tiny_policy_config(1, 2, 2);
  auto policy = testing::random_policy(config, 3, 0.5);
  models::StateTableCache cache;
  EXPECT_EQ(cache.current(*policy), nullptr) << "no rollout yet";
  cache.start_lazy(*policy);
  cache.cover(torch::tensor({1, 2}, torch::kInt64).unsqueeze(1));
  const models::StateTables* tables = cache.current(*policy);
  ASSERT_NE(tables, nullptr);
  // A state the rollout never reached has no activations in the table.
  models::PolicyPass pass(*policy, torch::tensor({1, 4}, torch::kInt64).unsqueeze(1), tables);
  EXPECT_THROW(pass.value(torch::tensor({0, 1}, torch::kInt64)), std::logic_error);
  {
    torch::NoGradGuard g;
    policy->encoder(0)->parameters()[0].add_(0.01);  // an optimiser step
  }
  EXPECT_EQ(cache.current(*policy), nullptr) << "the table was offered after its encoder changed";
}

}  // namespace
TEST(EncoderFeatures, TheFusedNodeGivesTheTensorExpressionsValuesAndGradientsBitForBit) {
  torch::manual_seed(31);
  const int64_t rows = 57, width = 37, options = 5;  // widths off the 8-lane blocks
  for (const bool option_grad : {true, false}) {
    const torch::Tensor state = torch::randn({rows, width}), option_part = torch::randn({options, width});
    const torch::Tensor option = torch::randint(0, options, {rows}, torch::kInt64);  // options repeat across rows
    const torch::Tensor upstream = torch::randn({rows, width});
    auto leaves = [&]() {
      return std::pair{state.clone().set_requires_grad(true), option_part.clone().set_requires_grad(option_grad)};
    };
    auto [ws, wo] = leaves();
    const torch::Tensor want = torch::relu(ws + wo.index_select(0, option));
    (want * upstream).sum().backward();
    auto [gs, go] = leaves();
    const torch::Tensor got = models::EncoderImpl::features(models::EncodedState{gs, go}, option);
    (got * upstream).sum().backward();
    EXPECT_TRUE(torch::equal(got, want));
    EXPECT_GT((want == 0).sum().item<int64_t>(), 0);  // the relu's zero side is exercised
    EXPECT_TRUE(torch::equal(gs.grad(), ws.grad()));
    if (option_grad) {
      EXPECT_TRUE(torch::equal(go.grad(), wo.grad()));
    } else {
      EXPECT_FALSE(go.grad().defined());
    }
  }
  const torch::Tensor bad = torch::full({rows}, options, torch::kInt64);
  EXPECT_THROW(models::EncoderImpl::features(models::EncodedState{torch::randn({rows, width}), torch::randn({options, width})}, bad),
               std::out_of_range);
}

}  // namespace msol
