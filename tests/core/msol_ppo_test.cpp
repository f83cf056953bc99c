// PPO as MSOL's optimiser: its first step equals the A2C step, the regularised reward is re-computed before
// every epoch under the current posteriors, and a short Taxi run learns.
#include <gtest/gtest.h>

#include <filesystem>

#include "algos/msol.h"
#include "models/hierarchical_policy.h"
#include "test_support.h"
#include "update_rows.h"
#include "algos/msol_ppo.h"
#include "train/run_loop.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

constexpr int kTasks = 2, kSteps = 4, kEnvs = 3, kOptions = 2;  // N = kTasks * kEnvs columns

models::HierarchicalPolicy random_policy(uint64_t seed) {
  return testing::random_policy(testing::tiny_policy_config(1, kTasks, kOptions), seed, 0.5);
}

// A consistent rollout: b = 1 wherever z_prev is "no option" (episode start), z = z_prev unless b = 1.
algos::MsolRollout random_rollout(uint64_t seed) {
  torch::manual_seed(seed);
  const int64_t n = kTasks * kEnvs;
  algos::MsolRollout r;
  r.tasks = kTasks;
  r.obs = torch::randint(0, 7, {kSteps, n, 1}, torch::kInt64);
  r.z_prev = torch::randint(0, kOptions + 1, {kSteps, n}, torch::kInt64);
  const torch::Tensor start = r.z_prev == kOptions;
  r.mask = (~start).to(torch::kFloat);
  r.b = torch::maximum(torch::randint(0, 2, {kSteps, n}).to(torch::kFloat), start.to(torch::kFloat));
  r.z = torch::where(r.b > 0.5, torch::randint(0, kOptions, {kSteps, n}, torch::kInt64), r.z_prev);
  r.a = torch::randint(0, 3, {kSteps, n}, torch::kInt64);
  r.b_tilde = torch::randint(0, 2, {kSteps, n}, torch::kInt64);
  r.reward = torch::randn({kSteps, n});
  r.done = (torch::rand({kSteps, n}) < 0.2).to(torch::kFloat);
  r.last_obs = torch::randint(0, 7, {n, 1}, torch::kInt64);
  r.last_z_prev = torch::randint(0, kOptions + 1, {n}, torch::kInt64);
  return r;
}

algos::MsolPpoOptions options() {
  algos::MsolPpoOptions o;
  o.ppo.epochs = 1;
  o.ppo.minibatches = 1;
  o.ppo.value_coef = 0.5;
  o.ppo.normalize_advantages = false;
  o.ppo.max_grad_norm = 0.0;
  o.gamma = 0.9;
  o.gae_lambda = 1.0;
  o.beta = 0.3;
  o.entropy_coef = 0.05;
  o.coef.value = 0.5;
  o.coef.entropy = 0.05;
  o.coef.prior = 1.0;
  o.act.fixed_termination_prior = true;
  o.act.termination_alpha = 0.9;
  return o;
}

// With one epoch, one minibatch, lambda = 1 and raw advantages, the PPO step is the A2C step: the ratio is 1,
// the lambda-return is the k-step return, and the value, entropy and prior terms are the same.
TEST(MsolPpo, FirstStepWithLambdaOneAndOneMinibatchEqualsTheA2cStep) {
  const algos::MsolRollout r = random_rollout(11);
  const algos::MsolPpoOptions o = options();
  models::HierarchicalPolicy a2c = random_policy(5), ppo = random_policy(5);

  // A2C: the regularised reward under the current parameters, k-step returns, the MSOL loss.
  algos::MsolBatch batch = algos::task_major_rows(r);
  const algos::MsolTargets t = algos::msol_targets(*a2c, r, batch, o);
  torch::Tensor bootstrap;
  {
    torch::NoGradGuard g;
    models::PolicyPass last(*a2c, r.last_obs);
    bootstrap = last.value(r.last_z_prev);
  }
  batch.returns = algos::to_task_major(algos::n_step_returns(t.regularised_reward, r.done, bootstrap, o.gamma), kTasks);
  EXPECT_TRUE(torch::allclose(batch.returns, t.returns, 1e-5, 1e-5));  // GAE(lambda = 1) returns = k-step returns
  torch::optim::SGD sgd_a2c(a2c->parameters(), torch::optim::SGDOptions(0.1));
  models::PolicyPass pass(*a2c, batch.obs);
  const algos::MsolLoss loss = algos::msol_loss(pass, batch, o.coef);
  sgd_a2c.zero_grad();
  loss.total.backward();
  sgd_a2c.step();

  torch::optim::SGD sgd_ppo(ppo->parameters(), torch::optim::SGDOptions(0.1));
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const auto params = ppo->parameters();
  const algos::MsolPpoStats st = algos::msol_ppo_update(*ppo, r, o, sgd_ppo, params, gen);
  // The surrogate's value at ratio 1 is -mean(A) (its gradient, -A grad ln q, is A2C's).
  EXPECT_NEAR(st.policy.item<double>(), -t.advantages.mean().item<double>(), 1e-5);
  EXPECT_NEAR(st.value.item<double>(), loss.value.item<double>(), 1e-5);
  EXPECT_NEAR(st.prior.item<double>(), loss.prior.item<double>(), 1e-5);
  EXPECT_NEAR(st.entropy.item<double>(), loss.entropy.item<double>(), 1e-5);
  auto pa = a2c->named_parameters(true), pp = ppo->named_parameters(true);
  for (const auto& item : pa) {
    EXPECT_TRUE(torch::allclose(item.value(), pp[item.key()], 1e-5, 1e-6)) << item.key();
  }
}

// Before every epoch the reward is r + beta [ln p^L(a) - ln q^L(a)] + beta [ln p^T(b) - ln q^T(b)] mask under the
// parameters of that moment (computed here from the policy's heads directly), so it changes as they do.
TEST(MsolPpo, RegularisedRewardIsRecomputedBeforeEveryEpoch) {
  const algos::MsolRollout r = random_rollout(12);
  algos::MsolPpoOptions o = options();
  o.ppo.epochs = 3;
  o.ppo.minibatches = 2;
  o.ppo.normalize_advantages = true;
  o.ppo.max_grad_norm = 0.5;
  models::HierarchicalPolicy policy = random_policy(6);
  std::vector<torch::Tensor> seen;
  o.on_epoch = [&](int epoch, const torch::Tensor& reward) {
    EXPECT_EQ(epoch, int(seen.size()));
    seen.push_back(reward.clone());
    torch::NoGradGuard g;
    const algos::MsolBatch rows = algos::task_major_rows(r);
    models::PolicyPass pass(*policy, rows.obs);
    auto pick = [](const torch::Tensor& logp, const torch::Tensor& i) { return logp.gather(1, i.unsqueeze(1)).squeeze(1); };
    const torch::Tensor b = rows.b.to(torch::kInt64);
    const torch::Tensor log_prior_t = torch::where(b == 1, torch::full({b.size(0)}, std::log(0.1)),
                                                   torch::full({b.size(0)}, std::log(0.9)));
    const torch::Tensor ratios = pick(pass.prior_action_logp(rows.z), rows.a) - pick(pass.action_logp(rows.z), rows.a) +
                                 (log_prior_t - pick(pass.termination_logp(rows.z_prev), b)) * rows.mask;
    const torch::Tensor expected = algos::to_task_major(r.reward, kTasks) + o.beta * ratios;
    EXPECT_TRUE(torch::allclose(algos::to_task_major(reward, kTasks), expected, 1e-5, 1e-6)) << "epoch " << epoch;
  };
  torch::optim::Adam adam(policy->parameters(), torch::optim::AdamOptions(0.01));
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(4);
  const auto params = policy->parameters();
  algos::msol_ppo_update(*policy, r, o, adam, params, gen);
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_GT((seen[1] - seen[0]).abs().max().item<float>(), 1e-4f);
  EXPECT_GT((seen[2] - seen[1]).abs().max().item<float>(), 1e-4f);
}

TEST(MsolPpo, ConfigChecksMinibatchesAndAlgorithms) {
  auto message = [](const std::string& file, const std::vector<std::string>& sets) {
    try {
      train::resolve_run_config(testing::config_from(file, sets));
    } catch (const io::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("taxi-msol-ppo.toml", {}), "no error");
  EXPECT_NE(message("taxi-msol-ppo.toml", {"ppo.minibatches=61"}).find("lower it or lengthen optim.n_steps"),
            std::string::npos);
  EXPECT_NE(message("taxi-mlsh.toml", {"optim.method=ppo"}).find("remove optim.method"), std::string::npos);
}

// CI-sized learning test (fixed seed): PPO-MSOL on the 12 Taxi tasks leaves the random policy's return (about -4.7)
// far behind within 12k frames per task (the same run reaches the optimum 0.944 by 24k).
TEST(Learning, MsolWithPpoOnTaxiLearnsWithinASmallBudget) {
  const fs::path dir = testing::fresh_dir("learn_ppo");
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = dir.string();
  const train::RunSummary s = train::run(testing::config_from("taxi-msol-ppo.toml",
                                                              {"phases=train", "train.frames_per_task=12000",
                                                               "eval.interval_frames=6000", "log.interval_frames=3000"}),
                                         o);
  const auto rows = testing::update_rows(testing::read_csv(dir / "metrics.csv"));
  EXPECT_LT(std::stod(rows.front().at("train_return")), -3.0);
  EXPECT_GT(s.train->final_eval_return, -2.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
