// The rollout's state-table cache against tabulating every rollout afresh: the same tables bit for bit, a
// frozen encoder encoded once, a trained one again after every change of its parameters; lazy tables hold each
// covered state's encoding, computed once per rollout.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "models/state_table_cache.h"
#include "perf/flop_counter.h"
#include "test_support.h"

namespace {

using msol::models::StateTables;

void expect_same_tables(const StateTables& a, const StateTables& b) {
  ASSERT_EQ(a.per_encoder.size(), b.per_encoder.size());
  for (size_t e = 0; e < a.per_encoder.size(); ++e) {
    EXPECT_TRUE(torch::equal(a.per_encoder[e].state_part, b.per_encoder[e].state_part)) << "encoder " << e;
    EXPECT_TRUE(torch::equal(a.per_encoder[e].option_part, b.per_encoder[e].option_part)) << "encoder " << e;
  }
}

// One optimiser-like in-place change of every trainable parameter.
void train_step(msol::models::HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard g;
  for (auto& p : policy.trainable_parameters()) p.add_(0.01 * torch::randn_like(p));
}

TEST(StateTableCache, TrainingPhaseTablesEqualFreshOnesAfterEveryParameterChange) {
  auto policy = msol::testing::random_policy(msol::testing::tiny_policy_config(1, 3, 2), 5);
  msol::models::StateTableCache cache;
  for (int rollout = 0; rollout < 4; ++rollout) {
    expect_same_tables(cache.tabulate(*policy), msol::models::tabulate_states(*policy));
    train_step(*policy);
  }
}

TEST(StateTableCache, TransferKeepsTheFrozenPriorsTableAndRetabulatesTheTrainedEncoders) {
  for (const bool tied : {false, true}) {
    auto policy = msol::testing::random_policy(msol::testing::tiny_policy_config(1, 3, 2), 6);
    msol::models::HierarchicalPolicyImpl::TransferSetup setup;
    setup.num_tasks = 2;
    setup.tie_posteriors = tied;
    policy->prepare_transfer(setup);
    msol::models::StateTableCache cache;
    const void* prior_before = cache.tabulate(*policy).per_encoder[0].state_part.data_ptr();
    const void* master_before = cache.tabulate(*policy).per_encoder[2].state_part.data_ptr();
    for (int rollout = 0; rollout < 3; ++rollout) {
      train_step(*policy);
      const StateTables& t = cache.tabulate(*policy);
      expect_same_tables(t, msol::models::tabulate_states(*policy));
      EXPECT_EQ(t.per_encoder[0].state_part.data_ptr(), prior_before) << "the frozen prior was re-encoded";
      EXPECT_NE(t.per_encoder[2].state_part.data_ptr(), master_before) << "the trained master kept a stale table";
      master_before = t.per_encoder[2].state_part.data_ptr();
    }
  }
}

TEST(StateTableCache, LazyTablesHoldEveryCoveredStatesEncodingEachComputedOncePerRollout) {
  for (const bool transfer : {false, true}) {
    const auto config = msol::testing::tiny_policy_config(1, 3, 2);
    auto policy = msol::testing::random_policy(config, 9);
    if (transfer) policy->prepare_transfer({2, true, true, false, false});
    msol::models::StateTableCache cache;
    for (int rollout = 0; rollout < 2; ++rollout) {
      cache.start_lazy(*policy);
      const torch::Tensor first = torch::tensor({3, 1, 3, 5}, torch::kInt64).unsqueeze(1);
      const torch::Tensor again = torch::tensor({5, 1, 1}, torch::kInt64).unsqueeze(1);
      cache.cover(first);
      double flops_again = 0.0;
      {
        msol::train::FlopCounter counter;
        cache.cover(again);
        flops_again = counter.flops();
      }
      EXPECT_EQ(flops_again, 0.0) << "states already covered were encoded again";
      const StateTables& lazy = cache.cover(torch::tensor({0}, torch::kInt64).unsqueeze(1));
      const StateTables whole = msol::models::tabulate_states(*policy);
      const torch::Tensor covered = torch::tensor({0, 1, 3, 5}, torch::kInt64);
      for (size_t e = 0; e < whole.per_encoder.size(); ++e) {
        EXPECT_TRUE(torch::allclose(lazy.per_encoder[e].state_part.index_select(0, covered),
                                    whole.per_encoder[e].state_part.index_select(0, covered), 1e-5, 1e-6))
            << "encoder " << e << ", transfer " << transfer;
        EXPECT_TRUE(torch::equal(lazy.per_encoder[e].option_part, whole.per_encoder[e].option_part));
      }
      train_step(*policy);  // the next rollout's parameters
    }
    // A whole table after lazy ones is computed afresh, not taken from the lazy rows.
    expect_same_tables(cache.tabulate(*policy), msol::models::tabulate_states(*policy));
  }
}

}  // namespace
