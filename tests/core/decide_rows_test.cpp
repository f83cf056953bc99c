// The rollout's row-by-row sampler (algos::decide_rows, models/row_kernels) against the straightforward tensor
// implementation (algos::decide_tensors): the same choices from the same generator, and the same log-ratios and
// entropies up to float rounding, for training and every transfer set-up, several tasks, options and encoders.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "algos/msol.h"
#include "algos/msol_act.h"
#include "models/row_kernels.h"
#include "models/simd.h"
#include "random_obs.h"
#include "test_support.h"

namespace msol {
namespace {

using testing::random_policy;

TEST(RowKernels, AffineMapsEqualADoubleSumForEveryWidthAndLayout) {
  std::mt19937 rng(3);
  std::normal_distribution<float> normal;
  for (int64_t k : {1, 3, 8, 16, 17, 37, 64}) {
    for (int64_t n : {1, 2, 5, 8, 9, 12, 17}) {
      std::vector<float> x(static_cast<size_t>(k)), w(static_cast<size_t>(k * n)), b(static_cast<size_t>(n)),
          in_major(static_cast<size_t>(n)), out_major(static_cast<size_t>(n));
      for (auto* v : {&x, &w, &b})
        for (float& e : *v) e = normal(rng);
      models::rows::affine_in_major(x.data(), w.data(), b.data(), k, n, in_major.data());  // w as [k, n]
      models::rows::affine_out_major(x.data(), w.data(), b.data(), k, n, out_major.data());  // w as [n, k]
      for (int64_t j = 0; j < n; ++j) {
        double in = b[size_t(j)], out = b[size_t(j)];
        for (int64_t i = 0; i < k; ++i) {
          in += double(x[size_t(i)]) * double(w[size_t(i * n + j)]);
          out += double(x[size_t(i)]) * double(w[size_t(j * k + i)]);
        }
        EXPECT_NEAR(in_major[size_t(j)], in, 1e-4) << "k " << k << " n " << n << " j " << j;
        EXPECT_NEAR(out_major[size_t(j)], out, 1e-4) << "k " << k << " n " << n << " j " << j;
      }
    }
  }
}

TEST(RowKernels, GradientKernelsAreFusedMultiplyAddChainsOverRowsThenOutputsBitForBitAtEveryVectorWidth) {
  const simd::Level before = simd::level();
  for (int level = 0; level <= int(simd::supported()); ++level) {
    simd::limit(simd::Level(level));
    SCOPED_TRACE(simd::name(simd::Level(level)));
    std::mt19937 rng(4);
    std::normal_distribution<float> normal;
    // Widths through every block size: 64 and 32 columns (AVX-512, AVX2), 16, 8 and single columns.
    for (int64_t k : {1, 7, 8, 16, 37, 64, 100, 136, 512}) {
      for (int64_t n : {1, 2, 6, 8, 9, 17}) {
        for (int64_t rows : {1, 5, 15}) {
          std::vector<float> dy(size_t(rows * n)), x(size_t(rows * k)), w(size_t(n * k)), y(size_t(rows * k));
          for (auto* v : {&dy, &x, &w, &y})
            for (float& e : *v) e = normal(rng);
          std::vector<float> want_w = w, want_y = y, got_w = w, got_y = y;
          for (int64_t r = 0; r < rows; ++r)
            for (int64_t j = 0; j < n; ++j)
              for (int64_t i = 0; i < k; ++i) {
                const size_t at_w = size_t(j * k + i), at_y = size_t(r * k + i);
                want_w[at_w] = std::fma(dy[size_t(r * n + j)], x[size_t(r * k + i)], want_w[at_w]);
                want_y[at_y] = std::fma(dy[size_t(r * n + j)], w[size_t(j * k + i)], want_y[at_y]);
              }
          models::rows::rank_update(dy.data(), x.data(), rows, k, n, got_w.data());
          models::rows::rows_times(dy.data(), w.data(), rows, k, n, got_y.data());
          EXPECT_EQ(got_w, want_w) << "rank_update k " << k << " n " << n << " rows " << rows;
          EXPECT_EQ(got_y, want_y) << "rows_times k " << k << " n " << n << " rows " << rows;
        }
      }
    }
  }
  simd::limit(before);
}

TEST(RowKernels, SamplingAndLogSoftmaxAgreeWithTheTensorVersions) {
  torch::manual_seed(5);
  const torch::Tensor logits = 3.0 * torch::randn({500, 7});
  const torch::Tensor logp = torch::log_softmax(logits, -1);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(11);
  const torch::Tensor expected = models::sample_categorical(logp, gen);
  at::Generator again = at::make_generator<at::CPUGeneratorImpl>(11);
  const torch::Tensor u = torch::rand({500}, again, torch::kFloat);
  for (int64_t i = 0; i < 500; ++i) {
    std::vector<float> row(logits[i].data_ptr<float>(), logits[i].data_ptr<float>() + 7);
    models::rows::log_softmax(row.data(), 7);
    for (int64_t j = 0; j < 7; ++j) EXPECT_NEAR(row[size_t(j)], logp[i][j].item<float>(), 1e-5);
    EXPECT_EQ(models::rows::sample(logp[i].data_ptr<float>(), 7, u[i].item<float>()), expected[i].item<int64_t>()) << i;
    EXPECT_EQ(models::rows::argmax(logp[i].data_ptr<float>(), 7), logp[i].argmax().item<int64_t>());
  }
}

struct RowCase {
  const char* name;
  int obs_active;
  bool tables;
  int options;
  bool hierarchical;
  bool transfer;
  models::HierarchicalPolicyImpl::TransferSetup transfer_setup;
};

models::PolicyConfig config_for(const RowCase& s) {
  models::PolicyConfig c;
  c.obs_dim = s.obs_active > 0 ? 12 : 5;
  c.obs_active = s.obs_active;
  c.num_actions = 9;  // with primitives the master has options + 9 outputs: more than one 8-wide block
  c.num_options = s.options;
  c.num_tasks = 4;
  c.hidden = 10;
  c.hidden2 = 7;
  c.option_embed = 3;
  c.features = 37;  // not a multiple of 8 or 16: the kernels' tails
  return c;
}

void expect_same_decision(const algos::Decision& want, const algos::Decision& got, const std::string& what) {
  EXPECT_TRUE(torch::equal(want.b, got.b)) << what << ": b";
  EXPECT_TRUE(torch::equal(want.z, got.z)) << what << ": z";
  EXPECT_TRUE(torch::equal(want.a, got.a)) << what << ": a";
  EXPECT_TRUE(torch::equal(want.b_tilde, got.b_tilde)) << what << ": b_tilde";
  EXPECT_TRUE(torch::equal(want.mask, got.mask)) << what << ": mask";
  EXPECT_TRUE(torch::allclose(want.action_log_ratio, got.action_log_ratio, 1e-5, 1e-5)) << what << ": action log-ratio";
  EXPECT_TRUE(torch::allclose(want.termination_log_ratio, got.termination_log_ratio, 1e-5, 1e-5))
      << what << ": termination log-ratio";
  EXPECT_TRUE(torch::allclose(want.master_entropy, got.master_entropy, 1e-5, 1e-5)) << what << ": master entropy";
}

TEST(DecideRows, GivesTheTensorImplementationsChoicesAndLogRatiosInTrainingAndEveryTransferSetup) {
  const std::vector<RowCase> setups = {
      {"training, tabulated one-hot", 1, true, 3, true, false, {}},
      {"training, one-hot without tables", 1, false, 3, true, false, {}},
      {"training, two hot entries", 2, false, 2, true, false, {}},
      {"training, dense", 0, false, 4, true, false, {}},
      {"training, one option", 1, true, 1, true, false, {}},
      {"Distral (no hierarchy)", 1, true, 1, false, false, {}},
      {"soft transfer, split encoders", 1, true, 3, true, true, {4, true, true, false, false}},
      {"soft transfer, master copied", 0, false, 3, true, true, {4, true, false, false, false}},
      {"soft transfer, one encoder", 1, true, 3, true, true, {4, false, false, false, false}},
      {"hard options", 1, true, 3, true, true, {4, true, true, true, false}},
      {"hard options + primitives", 1, true, 3, true, true, {4, true, true, true, true}},
      {"hard options + primitives, dense", 0, false, 2, true, true, {4, true, true, true, true}},
  };
  int seed = 0;
  for (const RowCase& s : setups) {
    for (bool greedy : {false, true}) {
      const std::string what = std::string(s.name) + (greedy ? ", greedy" : ", sampled");
      const models::PolicyConfig c = config_for(s);
      models::HierarchicalPolicy p = random_policy(c, uint64_t(++seed), 0.4);
      if (s.transfer) {
        p->prepare_transfer(s.transfer_setup);
        torch::NoGradGuard g;
        for (auto& t : p->parameters()) t.copy_(0.4 * torch::randn_like(t));  // posteriors away from the priors
      }
      const int m = p->config().num_options, primitives = p->config().num_primitives;
      const int64_t n = 4 * 60;
      const torch::Tensor obs = testing::random_obs(c, n);
      const torch::Tensor start = (torch::rand({n}) < 0.3).to(torch::kFloat);
      const torch::Tensor any = torch::randint(0, m + 1 + primitives, {n}, torch::kInt64);
      const torch::Tensor z_prev = torch::where(start > 0.5, torch::full_like(any, m), any);
      algos::ActOptions o;
      o.hierarchical = s.hierarchical;
      o.greedy = greedy;
      o.fixed_termination_prior = !s.transfer;
      torch::NoGradGuard no_grad;
      const models::StateTables tables = s.tables ? models::tabulate_states(*p) : models::StateTables{};
      at::Generator g1 = at::make_generator<at::CPUGeneratorImpl>(100 + uint64_t(seed));
      at::Generator g2 = at::make_generator<at::CPUGeneratorImpl>(100 + uint64_t(seed));
      models::PolicyPass tensor_pass(*p, obs), row_pass(*p, obs, s.tables ? &tables : nullptr);
      const algos::Decision want = algos::decide_tensors(tensor_pass, z_prev, start, o, g1);
      const algos::Decision got = algos::decide_rows(row_pass, z_prev, start, o, g2);
      expect_same_decision(want, got, what);
      EXPECT_TRUE(torch::equal(torch::rand({3}, g1), torch::rand({3}, g2))) << what << ": the generators moved alike";
      if (s.hierarchical && !greedy) {
        EXPECT_GT(got.b.sum().item<double>(), start.sum().item<double>()) << what << ": some options terminate";
      }
      if (!p->tied()) {  // tied: q = p, both ratios are exactly 0
        EXPECT_GT(got.action_log_ratio.abs().sum().item<double>(), 0.0) << what;
        if (s.hierarchical) {
          EXPECT_GT(got.termination_log_ratio.abs().sum().item<double>(), 0.0) << what;
        }
      }
    }
  }
}

TEST(DecideRows, OneRanksTaskWindowAndRowSliceGiveThoseRowsOfTheWholeDecision) {
  const RowCase s{"training", 1, true, 3, true, false, {}};
  const models::PolicyConfig c = config_for(s);
  models::HierarchicalPolicy p = random_policy(c, 9, 0.4);
  const int64_t per_task = 30, n = 4 * per_task;
  const torch::Tensor obs = testing::random_obs(c, n);
  const torch::Tensor start = (torch::rand({n}) < 0.3).to(torch::kFloat);
  const torch::Tensor z_prev = torch::where(start > 0.5, torch::full({n}, 3, torch::kInt64), torch::randint(0, 4, {n}, torch::kInt64));
  torch::NoGradGuard no_grad;
  const models::StateTables tables = models::tabulate_states(*p);
  algos::ActOptions o;
  at::Generator g1 = at::make_generator<at::CPUGeneratorImpl>(4);
  models::PolicyPass whole_pass(*p, obs, &tables);
  const algos::Decision whole = algos::decide_tensors(whole_pass, z_prev, start, o, g1);
  // The rank that runs tasks 1 and 2.
  p->set_task_window(1, 2);
  o.rows = {per_task, n};
  const torch::Tensor mine = torch::arange(per_task, 3 * per_task);
  at::Generator g2 = at::make_generator<at::CPUGeneratorImpl>(4);
  models::PolicyPass rank_pass(*p, obs.index_select(0, mine), &tables);
  const algos::Decision rank = algos::decide_rows(rank_pass, z_prev.index_select(0, mine), start.index_select(0, mine), o, g2);
  algos::Decision expected = whole;
  for (torch::Tensor* t : {&expected.b, &expected.z, &expected.a, &expected.b_tilde, &expected.mask,
                           &expected.action_log_ratio, &expected.termination_log_ratio, &expected.master_entropy})
    *t = t->index_select(0, mine);
  expect_same_decision(expected, rank, "tasks 1-2 of 4");
}

TEST(DecideRows, IsWhatDecideRunsWithoutGradients) {
  const RowCase s{"training", 1, true, 2, true, false, {}};
  const models::PolicyConfig c = config_for(s);
  models::HierarchicalPolicy p = random_policy(c, 12, 0.4);
  const int64_t n = 4 * 20;
  const torch::Tensor obs = testing::random_obs(c, n);
  const torch::Tensor z_prev = torch::randint(0, 3, {n}, torch::kInt64);
  const torch::Tensor start = torch::zeros({n});
  at::Generator g1 = at::make_generator<at::CPUGeneratorImpl>(8), g2 = at::make_generator<at::CPUGeneratorImpl>(8);
  torch::NoGradGuard no_grad;
  models::PolicyPass a(*p, obs), b(*p, obs);
  const algos::Decision via_decide = algos::decide(a, z_prev, start, {}, g1);
  const algos::Decision rows = algos::decide_rows(b, z_prev, start, {}, g2);
  EXPECT_TRUE(torch::equal(via_decide.action_log_ratio, rows.action_log_ratio));  // bit for bit: the same code
  EXPECT_TRUE(torch::equal(via_decide.termination_log_ratio, rows.termination_log_ratio));
}

// PPO's per-epoch targets row by row (algos::score_rows) against msol_terms and log_ratios as tensors: values,
// the samples' log-probabilities and both log-ratios within float rounding, for decisions the policy itself took.
TEST(ScoreRows, GiveTheTensorTermsAndLogRatiosOfStepsAlreadyTaken) {
  const std::vector<RowCase> setups = {
      {"training, tabulated one-hot", 1, true, 3, true, false, {}},
      {"training, one-hot without tables", 1, false, 3, true, false, {}},
      {"training, dense", 0, false, 4, true, false, {}},
      {"Distral (no hierarchy)", 1, true, 1, false, false, {}},
      {"soft transfer, split encoders", 1, true, 3, true, true, {4, true, true, false, false}},
      {"soft transfer, one encoder", 0, false, 2, true, true, {4, false, false, false, false}},
  };
  int seed = 200;
  for (const RowCase& s : setups) {
    const models::PolicyConfig c = config_for(s);
    models::HierarchicalPolicy p = random_policy(c, uint64_t(++seed), 0.4);
    if (s.transfer) {
      p->prepare_transfer(s.transfer_setup);
      torch::NoGradGuard g;
      for (auto& t : p->parameters()) t.copy_(0.4 * torch::randn_like(t));
    }
    const int m = p->config().num_options;
    const int64_t n = 4 * 50;
    const torch::Tensor obs = testing::random_obs(c, n);
    const torch::Tensor start = (torch::rand({n}) < 0.3).to(torch::kFloat);
    const torch::Tensor z_prev = torch::where(start > 0.5, torch::full({n}, m, torch::kInt64), torch::randint(0, m, {n}, torch::kInt64));
    algos::ActOptions o;
    o.hierarchical = s.hierarchical;
    o.fixed_termination_prior = !s.transfer;
    torch::NoGradGuard no_grad;
    const models::StateTables tables = s.tables ? models::tabulate_states(*p) : models::StateTables{};
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(uint64_t(seed));
    models::PolicyPass tensor_pass(*p, obs), row_pass(*p, obs, s.tables ? &tables : nullptr);
    const algos::Decision d = algos::decide_tensors(tensor_pass, z_prev, start, o, gen);
    algos::MsolBatch batch{obs, z_prev, d.b, d.z, d.a, d.b_tilde, d.mask, torch::Tensor()};
    algos::MsolCoefficients coef;
    coef.hierarchical = s.hierarchical;
    coef.learn_priors = false;
    const algos::MsolTerms want = algos::msol_terms(tensor_pass, batch, coef);
    const algos::LogRatios want_ratios = algos::log_ratios(tensor_pass, z_prev, d.b, d.z, d.a, d.mask, o);
    ASSERT_TRUE(algos::scores_by_rows(row_pass)) << s.name;
    const algos::StepScores got = algos::score_rows(row_pass, z_prev, d.b, d.z, d.a, d.mask, o);
    EXPECT_TRUE(torch::allclose(want.value, got.value, 1e-5, 1e-5)) << s.name << ": value";
    EXPECT_TRUE(torch::allclose(want.log_q, got.log_q, 1e-5, 1e-5)) << s.name << ": log q";
    EXPECT_TRUE(torch::allclose(want_ratios.action, got.ratios.action, 1e-5, 1e-5)) << s.name << ": action log-ratio";
    EXPECT_TRUE(torch::allclose(want_ratios.termination, got.ratios.termination, 1e-5, 1e-5))
        << s.name << ": termination log-ratio";
    EXPECT_GT(got.value.abs().sum().item<double>(), 0.0) << s.name;
    EXPECT_GT(got.ratios.action.abs().sum().item<double>(), 0.0) << s.name;
    // The decision's own log-ratios are the same quantities at sampling time.
    EXPECT_TRUE(torch::allclose(d.action_log_ratio, got.ratios.action, 1e-5, 1e-5)) << s.name;
  }
}

TEST(ScoreRows, ServesOnlyPassesWithoutAutogradTiedPosteriorsOrPrimitives) {
  const RowCase s{"training", 1, true, 2, true, false, {}};
  const models::PolicyConfig c = config_for(s);
  models::HierarchicalPolicy p = random_policy(c, 14, 0.4);
  const torch::Tensor obs = testing::random_obs(c, 8);
  {
    models::PolicyPass with_grad(*p, obs);
    EXPECT_FALSE(algos::scores_by_rows(with_grad));
    const torch::Tensor z = torch::zeros({8}, torch::kInt64);
    EXPECT_THROW(algos::score_rows(with_grad, z, torch::ones({8}), z, z, torch::ones({8}), {}), std::logic_error);
  }
  p->prepare_transfer({4, true, true, true, false});  // hard options: q is p
  torch::NoGradGuard no_grad;
  models::PolicyPass tied(*p, obs);
  EXPECT_FALSE(algos::scores_by_rows(tied));
}

TEST(DecideRows, RefusesRowsThatDoNotSplitIntoTheTasksBlocks) {
  const RowCase s{"training", 1, true, 2, true, false, {}};
  models::HierarchicalPolicy p = random_policy(config_for(s), 13, 0.4);  // 4 tasks
  const int64_t n = 4 * 5 + 1;
  torch::NoGradGuard no_grad;
  models::PolicyPass pass(*p, testing::random_obs(config_for(s), n));
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  EXPECT_THROW(algos::decide_rows(pass, torch::zeros({n}, torch::kInt64), torch::ones({n}), {}, gen), std::invalid_argument);
}

}  // namespace
}  // namespace msol
