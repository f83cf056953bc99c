// MLSH: the networks' routing, the master's semi-MDP transitions and both levels' PPO targets against values
// computed by hand on a tiny linear network; the warm-up / joint schedule (which rollouts update what); the
// fixed option duration; epsilon-random choices; frozen sub-policies at transfer; the run directory; and a
// CI-sized learning test on Moving Bandits.
#include <gtest/gtest.h>

#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "algos/mlsh.h"
#include "envs/task_family.h"
#include "io/config.h"
#include "methods/mlsh_method.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

using testing::fresh_dir;

io::Config bandits_config(const std::vector<std::string>& sets) {
  return testing::config_from("moving-bandits-mlsh.toml", sets);
}

// A linear (no hidden layer) MLSH policy with zero weights: every output is its bias.
algos::MlshPolicy linear_policy(int obs_dim, int actions, int subs, int tasks, at::Generator& gen) {
  algos::MlshPolicy p(algos::MlshNetConfig{obs_dim, actions, subs, tasks, 4, 0}, gen);
  torch::NoGradGuard g;
  for (auto& t : p->parameters()) t.zero_();
  return p;
}

void set_bias(models::GroupedMlp& net, int group, std::vector<float> bias) {
  torch::NoGradGuard g;
  net->biases_.back()[group][0].copy_(torch::tensor(bias));
}

std::vector<torch::Tensor> snapshot(const std::vector<torch::Tensor>& params) {
  std::vector<torch::Tensor> out;
  for (const auto& p : params) out.push_back(p.detach().clone());
  return out;
}

bool same(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  for (size_t i = 0; i < a.size(); ++i)
    if (!torch::equal(a[i], b[i])) return false;
  return true;
}

TEST(MlshNetworks, EachTaskHasItsOwnMasterAndEachRowItsActiveSubPolicy) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  algos::MlshPolicy p = linear_policy(2, 2, 2, 2, gen);
  set_bias(p->master_, 0, {0.0f, std::log(3.0f)});
  set_bias(p->master_, 1, {std::log(3.0f), 0.0f});
  {
    torch::NoGradGuard g;
    p->subpolicy_->weights_[0][0].copy_(torch::tensor({{1.0f, 0.0f}, {0.0f, 0.0f}}));  // sub 0: logits (x0, 0)
  }
  set_bias(p->subpolicy_, 1, {0.0f, 2.0f});
  set_bias(p->subpolicy_value_, 0, {1.0f});
  set_bias(p->subpolicy_value_, 1, {2.0f});
  const torch::Tensor obs = torch::tensor({{1.0f, 5.0f}, {0.0f, 5.0f}, {2.0f, 5.0f}, {3.0f, 5.0f}});  // 2 rows per task
  torch::NoGradGuard g;
  const torch::Tensor master = p->master_logp(obs).exp();
  EXPECT_NEAR(master[1][1].item<float>(), 0.75, 1e-6);  // task 0
  EXPECT_NEAR(master[2][0].item<float>(), 0.75, 1e-6);  // task 1
  const torch::Tensor z = torch::tensor({0, 1, 0, 1}, torch::kInt64);
  const torch::Tensor sub = p->subpolicy_logp(obs, z).exp();
  EXPECT_NEAR(sub[0][0].item<float>(), std::exp(1.0) / (std::exp(1.0) + 1.0), 1e-6);
  EXPECT_NEAR(sub[2][0].item<float>(), std::exp(2.0) / (std::exp(2.0) + 1.0), 1e-6);
  EXPECT_NEAR(sub[1][1].item<float>(), std::exp(2.0) / (std::exp(2.0) + 1.0), 1e-6);
  EXPECT_TRUE(torch::allclose(p->subpolicy_value(obs, z), torch::tensor({1.0f, 2.0f, 1.0f, 2.0f})));
}

TEST(MlshMacroSteps, MasterTransitionsSumRewardsUntilTheNextDecisionAndStopAtEpisodeEnds) {
  // Env 0: decisions at 0, 2, 3, 5; the episode ends at step 2. Env 1: its first decision is at step 2 (steps 0-1
  // belong to a choice of the previous rollout).
  const torch::Tensor decision = torch::tensor({{1.f, 0.f}, {0.f, 0.f}, {1.f, 1.f}, {1.f, 0.f}, {0.f, 0.f}, {1.f, 0.f}});
  const torch::Tensor reward = torch::tensor({{1.f, 1.f}, {2.f, 1.f}, {3.f, 1.f}, {4.f, 1.f}, {5.f, 1.f}, {6.f, 1.f}});
  const torch::Tensor done = torch::tensor({{0.f, 0.f}, {0.f, 0.f}, {1.f, 0.f}, {0.f, 0.f}, {0.f, 0.f}, {0.f, 0.f}});
  const torch::Tensor value = torch::tensor({{10.f, 0.f}, {0.f, 0.f}, {20.f, 7.f}, {30.f, 0.f}, {0.f, 0.f}, {50.f, 0.f}});
  const algos::MacroSteps m = algos::macro_steps(decision, reward, done, value, torch::tensor({60.f, 8.f}));
  ASSERT_EQ(m.reward.size(0), 4);
  EXPECT_TRUE(torch::equal(m.reward.select(1, 0), torch::tensor({3.f, 3.f, 9.f, 6.f})));
  EXPECT_TRUE(torch::equal(m.value.select(1, 0), torch::tensor({10.f, 20.f, 30.f, 50.f})));
  EXPECT_TRUE(torch::equal(m.done.select(1, 0), torch::tensor({0.f, 1.f, 0.f, 0.f})));
  EXPECT_EQ(m.next_value[0][0].item<float>(), 20.f);
  EXPECT_EQ(m.next_value[2][0].item<float>(), 50.f);
  EXPECT_EQ(m.next_value[3][0].item<float>(), 60.f);  // after the rollout: the bootstrap
  EXPECT_TRUE(torch::equal(m.row.select(1, 0), torch::tensor({0, 4, 6, 10}, torch::kInt64)));
  EXPECT_EQ(m.reward[0][1].item<float>(), 4.f);
  EXPECT_EQ(m.next_value[0][1].item<float>(), 8.f);
  EXPECT_EQ(m.row[1][1].item<int64_t>(), -1);  // padding
  EXPECT_EQ(m.done[1][1].item<float>(), 1.f);
  // GAE on these transitions (gamma 0.5, lambda 1), by hand for env 0.
  const algos::Advantages a = algos::gae(m.reward, m.value, m.next_value, m.done, 0.5, 1.0);
  EXPECT_NEAR(a.advantages[3][0].item<float>(), 6 + 0.5 * 60 - 50, 1e-5);
  EXPECT_NEAR(a.advantages[2][0].item<float>(), 9 + 0.5 * 50 - 30 + 0.5 * -14, 1e-5);
  EXPECT_NEAR(a.advantages[1][0].item<float>(), 3 - 20, 1e-5);
  EXPECT_NEAR(a.advantages[0][0].item<float>(), 3 + 0.5 * 20 - 10 + 0.5 * -17, 1e-5);
}

TEST(MlshTargets, BothLevelsAdvantagesReturnsAndOldLogProbsMatchHandValues) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  // Two tasks with one env each; sub-policy values are constants 1 and 2, master values 3 (task 0) and 4.
  algos::MlshPolicy p = linear_policy(1, 2, 2, 2, gen);
  set_bias(p->subpolicy_value_, 0, {1.0f});
  set_bias(p->subpolicy_value_, 1, {2.0f});
  set_bias(p->master_value_, 0, {3.0f});
  set_bias(p->master_value_, 1, {4.0f});
  set_bias(p->master_, 0, {0.0f, std::log(3.0f)});
  algos::MlshRollout ro;
  ro.allocate(3, 2, 1);
  ro.z.copy_(torch::tensor({{0, 1}, {0, 1}, {1, 1}}, torch::kInt64));
  ro.decision.copy_(torch::tensor({{1.f, 1.f}, {0.f, 0.f}, {1.f, 0.f}}));
  ro.reward.copy_(torch::tensor({{1.f, 0.f}, {2.f, 1.f}, {1.f, 0.f}}));
  algos::MlshReturnSettings s{0.5, 0.5, true};
  const algos::MlshTargets t = algos::mlsh_targets(*p, ro, s);
  // Sub-policies, env 0: V = (1, 1, 2), V' = (1, 2, 2): delta = (0.5, 2, 0), A = (0.5 + 0.25*2, 2, 0).
  const torch::Tensor adv = t.sub_step_advantages;
  EXPECT_NEAR(adv[2][0].item<float>(), 0.0, 1e-6);
  EXPECT_NEAR(adv[1][0].item<float>(), 2.0, 1e-6);
  EXPECT_NEAR(adv[0][0].item<float>(), 1.0, 1e-6);
  // Env 1: V = V' = 2, r = (0, 1, 0): delta = (-1, 0, -1).
  EXPECT_NEAR(adv[2][1].item<float>(), -1.0, 1e-6);
  EXPECT_NEAR(adv[1][1].item<float>(), -0.25, 1e-6);
  EXPECT_NEAR(adv[0][1].item<float>(), -1.0625, 1e-6);
  EXPECT_NEAR(t.sub_step_returns[0][1].item<float>(), 2.0 - 1.0625, 1e-6);
  // Sub-policy groups: sub 0 ran rows 0 and 2 (t = 0, 1 of env 0); old log-probs are ln 0.5 (zero logits).
  EXPECT_EQ(t.sub_rows.counts, (std::vector<int64_t>{2, 4}));
  EXPECT_NEAR(t.sub_advantages[0][1].item<float>(), 2.0, 1e-6);
  EXPECT_NEAR(t.sub_old_logp[1][0].item<float>(), std::log(0.5), 1e-6);
  // Masters, task 0: decisions at t = 0 (R = 3, next V = 3) and t = 2 (R = 1, bootstrap 3).
  EXPECT_EQ(t.master_rows.counts, (std::vector<int64_t>{2, 1}));
  EXPECT_NEAR(t.master_advantages[0][1].item<float>(), 1 + 0.5 * 3 - 3, 1e-6);
  EXPECT_NEAR(t.master_advantages[0][0].item<float>(), 3 + 0.5 * 3 - 3 + 0.25 * -0.5, 1e-6);
  EXPECT_NEAR(t.master_returns[0][0].item<float>(), 3 + 1.375, 1e-6);
  // Task 1: one decision, R = 1, bootstrap 4.
  EXPECT_NEAR(t.master_advantages[1][0].item<float>(), 1 + 0.5 * 4 - 4, 1e-6);
  EXPECT_NEAR(t.master_old_logp[0][0].item<float>(), std::log(0.25), 1e-6);  // chose 0 under (0.25, 0.75)
  EXPECT_NEAR(t.master_old_logp[0][1].item<float>(), std::log(0.75), 1e-6);
  EXPECT_NEAR(t.master_old_logp[1][0].item<float>(), std::log(0.5), 1e-6);
}

TEST(MlshTargets, TimeLimitTruncationBootstrapsFromTheTruncatedStateOnBothLevels) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  algos::MlshPolicy p = linear_policy(1, 2, 1, 1, gen);
  set_bias(p->subpolicy_value_, 0, {2.0f});
  set_bias(p->master_value_, 0, {4.0f});
  algos::MlshRollout ro;
  ro.allocate(2, 1, 1);
  ro.decision.copy_(torch::tensor({{1.f}, {1.f}}));
  ro.reward.copy_(torch::tensor({{1.f}, {0.f}}));
  ro.truncated.copy_(torch::tensor({{1.f}, {0.f}}));
  const algos::MlshTargets t = algos::mlsh_targets(*p, ro, algos::MlshReturnSettings{0.5, 1.0, true});
  EXPECT_NEAR(t.sub_step_advantages[0][0].item<float>(), 1 + 0.5 * 2 - 2, 1e-6);  // no chain into the next episode
  EXPECT_NEAR(t.master_advantages[0][0].item<float>(), 1 + 0.5 * 4 - 4, 1e-6);
  const algos::MlshTargets cut = algos::mlsh_targets(*p, ro, algos::MlshReturnSettings{0.5, 1.0, false});
  EXPECT_NEAR(cut.sub_step_advantages[0][0].item<float>(), 1 - 2, 1e-6);
}

TEST(MlshSchedule, EachTaskIterationResetsTheMastersThenWarmsUpThenTrainsJointly) {
  const algos::MlshSchedule s{9, 1};
  for (int64_t r = 0; r < 30; ++r) {
    const auto step = s.at(r, false);
    EXPECT_EQ(step.reset_masters, r % 10 == 0) << r;
    EXPECT_TRUE(step.update_masters) << r;
    EXPECT_EQ(step.update_subpolicies, r % 10 == 9) << r;
    const auto transfer = s.at(r, true);
    EXPECT_FALSE(transfer.reset_masters || transfer.update_subpolicies);
    EXPECT_TRUE(transfer.update_masters);
  }
  const algos::MlshSchedule two{2, 3};
  EXPECT_FALSE(two.at(1, false).update_subpolicies);
  EXPECT_TRUE(two.at(2, false).update_subpolicies && two.at(4, false).update_subpolicies);
  EXPECT_TRUE(two.at(5, false).reset_masters);
}

TEST(MlshSchedule, StaggeredTasksStartTogetherButTheirFirstIterationIsLongerByTheirOffset) {
  // openai/mlsh: 10 tasks, W = 9, U = 1: task k's first iteration is k rollouts longer, so from rollout 9 on
  // exactly one task is in its joint rollout at every rollout.
  const algos::MlshSchedule s{9, 1, true};
  for (int k = 0; k < 10; ++k) EXPECT_EQ(s.offset(k, 10), k);
  for (int64_t r = 0; r < 40; ++r) {
    int joint = 0, resets = 0;
    for (int k = 0; k < 10; ++k) {
      const auto step = s.at_task(r, k, 10, false);
      joint += step.update_subpolicies;
      resets += step.reset_masters;
      EXPECT_TRUE(step.update_masters);
      // Resets at 0 for all, then at k + 10, k + 20, ...; the joint rollout is the last of each iteration.
      EXPECT_EQ(step.reset_masters, r == 0 || (r > k && (r - k) % 10 == 0)) << r << " " << k;
      EXPECT_EQ(step.update_subpolicies, r >= k + 9 && (r - k) % 10 == 9) << r << " " << k;
      EXPECT_FALSE(s.at_task(r, k, 10, true).reset_masters || s.at_task(r, k, 10, true).update_subpolicies);
    }
    EXPECT_EQ(joint, r >= 9 ? 1 : 0) << r;
    EXPECT_EQ(resets, r == 0 ? 10 : r >= 10 ? 1 : 0) << r;
  }
  // 12 tasks over a period of 10: offsets k * 10 / 12.
  EXPECT_EQ(s.offset(11, 12), 9);
  EXPECT_EQ(s.offset(6, 12), 5);
  // Lockstep: every task as at().
  const algos::MlshSchedule lockstep{9, 1, false};
  for (int64_t r = 0; r < 20; ++r)
    EXPECT_EQ(lockstep.at_task(r, 7, 10, false).reset_masters, lockstep.at(r, false).reset_masters);
}

TEST(MlshSchedule, StaggeredSubPoliciesLearnFromTheJointTasksRowsAndEachMasterResetsAlone) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(2);
  const auto family = envs::make_family("moving-bandits", {});
  train::MlshSettings s = train::mlsh_settings(bandits_config({}));
  s.rollout_steps = 60;
  s.schedule = {2, 1, true};  // period 3 over 10 tasks: offsets 0,0,0,0,1,1,1,2,2,2
  s.master_ppo.epochs = s.subpolicy_ppo.epochs = 2;
  algos::MlshPolicy p(algos::MlshNetConfig{6, 5, 2, 10, 8, 2}, gen);
  train::MlshLearner learner(p, *family, envs::Phase::Train, 2, s, false, 1, 0, gen);
  const auto subs = snapshot(p->subpolicy_parameters());
  for (int64_t r = 0; r < 2; ++r) {  // no task joint yet: zero-gradient steps move nothing
    const auto report = learner.iterate(r);
    EXPECT_EQ(report.masters_reset, r == 0 ? 10 : 0);
    EXPECT_EQ(report.subpolicy.steps, 0);
    EXPECT_TRUE(same(subs, snapshot(p->subpolicy_parameters())));
  }
  const auto joint = learner.iterate(2);  // tasks 0-3 joint
  EXPECT_GT(joint.subpolicy.steps, 0);
  EXPECT_FALSE(same(subs, snapshot(p->subpolicy_parameters())));
  EXPECT_EQ(learner.iterate(3).masters_reset, 4);  // tasks 0-3 start their second iteration
  // One task's re-initialisation leaves every other task's master as it was.
  const std::vector<torch::Tensor> before = snapshot(p->master_parameters());
  p->reset_master(5, gen);
  const std::vector<torch::Tensor> after = snapshot(p->master_parameters());
  for (size_t i = 0; i < before.size(); ++i)
    for (int k = 0; k < 10; ++k) {
      const bool equal = torch::equal(before[i][k], after[i][k]);
      const bool bias = before[i].size(1) == 1;  // biases start at zero, and may still be
      if (k != 5) {
        EXPECT_TRUE(equal) << "task " << k << " tensor " << i;
      } else if (!bias) {
        EXPECT_FALSE(equal) << "tensor " << i;
      }
    }
}

train::MlshSettings small_settings(int rollout_steps) {
  train::MlshSettings s = train::mlsh_settings(bandits_config({}));
  s.rollout_steps = rollout_steps;
  s.schedule = {2, 1, false};
  s.master_ppo.epochs = s.subpolicy_ppo.epochs = 2;
  return s;
}

TEST(MlshSchedule, WarmUpRolloutsLeaveSubPoliciesAloneJointOnesTrainThemAndIterationsResetTheMasters) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(2);
  const auto family = envs::make_family("moving-bandits", {});
  const train::MlshSettings s = small_settings(60);
  algos::MlshPolicy p(algos::MlshNetConfig{6, 5, 2, 10, 8, 2}, gen);
  train::MlshLearner learner(p, *family, envs::Phase::Train, 2, s, false, 1, 0, gen);
  auto subs = snapshot(p->subpolicy_parameters());
  auto masters = snapshot(p->master_parameters());
  for (int64_t r = 0; r < 2; ++r) {  // warm-up
    const auto report = learner.iterate(r);
    EXPECT_EQ(report.step.reset_masters, r == 0);
    EXPECT_GT(report.master.steps, 0);
    EXPECT_EQ(report.subpolicy.steps, 0);
    EXPECT_TRUE(same(subs, snapshot(p->subpolicy_parameters()))) << "warm-up rollout " << r << " changed a sub-policy";
    EXPECT_FALSE(same(masters, snapshot(p->master_parameters())));
    masters = snapshot(p->master_parameters());
  }
  const auto joint = learner.iterate(2);
  EXPECT_GT(joint.subpolicy.steps, 0);
  EXPECT_FALSE(same(subs, snapshot(p->subpolicy_parameters())));
  // Rollout 3 starts a new task iteration: the masters are re-initialised before it collects.
  subs = snapshot(p->subpolicy_parameters());
  EXPECT_TRUE(learner.iterate(3).step.reset_masters);
  EXPECT_TRUE(same(subs, snapshot(p->subpolicy_parameters())));
  // A re-initialisation draws new master weights and keeps the sub-policies.
  masters = snapshot(p->master_parameters());
  p->reset_masters(gen);
  EXPECT_FALSE(same(masters, snapshot(p->master_parameters())));
  EXPECT_TRUE(same(subs, snapshot(p->subpolicy_parameters())));
}

TEST(MlshTransfer, SubPoliciesStayFrozenWhileFreshMastersLearn) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(2);
  const auto family = envs::make_family("moving-bandits", {});
  const train::MlshSettings s = small_settings(60);
  algos::MlshPolicy p(algos::MlshNetConfig{6, 5, 2, 10, 8, 2}, gen);
  p->replace_masters(10, gen);
  train::MlshLearner learner(p, *family, envs::Phase::Test, 2, s, true, 1, 1, gen);
  const auto subs = snapshot(p->subpolicy_parameters());
  const auto masters = snapshot(p->master_parameters());
  for (int64_t r = 0; r < 4; ++r) {
    const auto report = learner.iterate(r);
    EXPECT_FALSE(report.step.reset_masters);
    EXPECT_EQ(report.subpolicy.steps, 0);
  }
  EXPECT_TRUE(same(subs, snapshot(p->subpolicy_parameters())));
  EXPECT_FALSE(same(masters, snapshot(p->master_parameters())));
}

// Every env's decisions fall exactly on episode starts and every `duration` steps after, across rollouts, and
// the sub-policy does not change in between.
void expect_fixed_duration(const std::string& family_name, int duration, int rollout_steps) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(4);
  const auto family = envs::make_family(family_name, {});
  train::MlshSettings s = small_settings(rollout_steps);
  s.duration = duration;
  const envs::EnvSpec& es = family->spec();
  const int tasks = int(family->tasks(envs::Phase::Train).size());
  algos::MlshPolicy p(algos::MlshNetConfig{es.obs_dim, es.num_actions, 3, tasks, 8, 2, es.action_dim}, gen);
  train::MlshLearner learner(p, *family, envs::Phase::Train, 2, s, false, 1, 0, gen);
  const int n = learner.engine().num_envs();
  std::vector<int> since(size_t(n), 0);          // steps since the episode started
  std::vector<char> ended(size_t(n), 1);         // the previous step ended the episode (true before the first)
  std::vector<int64_t> last_z(size_t(n), -1);
  int decisions = 0, mid_option_restarts = 0;
  for (int r = 0; r < 3; ++r) {
    learner.collect();
    const auto& ro = learner.rollout();
    const auto dec = ro.decision.accessor<float, 2>(), term = ro.terminated.accessor<float, 2>(),
               trunc = ro.truncated.accessor<float, 2>();
    const auto z = ro.z.accessor<int64_t, 2>();
    for (int t = 0; t < rollout_steps; ++t)
      for (int i = 0; i < n; ++i) {
        if (ended[size_t(i)]) {
          mid_option_restarts += since[size_t(i)] % duration != 0;
          since[size_t(i)] = 0;
        }
        const bool decided = dec[t][i] > 0.5f;
        EXPECT_EQ(decided, since[size_t(i)] % duration == 0) << family_name << " rollout " << r << " t " << t << " env " << i;
        if (!decided) {
          EXPECT_EQ(z[t][i], last_z[size_t(i)]);
        }
        decisions += decided;
        last_z[size_t(i)] = z[t][i];
        ++since[size_t(i)];
        ended[size_t(i)] = term[t][i] + trunc[t][i] > 0.0f;
      }
  }
  EXPECT_GT(decisions, 0);
  if (family_name == "taxi") {
    EXPECT_GT(mid_option_restarts, 0) << "no episode ended in the middle of an option";
  }
}

TEST(MlshDuration, MovingBanditsChoicesComeExactlyEveryNStepsFromEpisodeStarts) { expect_fixed_duration("moving-bandits", 10, 73); }

TEST(MlshDuration, TaxiChoicesRestartAtEveryEpisodeStartEvenMidOption) { expect_fixed_duration("taxi", 7, 61); }

TEST(MlshDuration, PointBanditsChoicesComeExactlyEveryNStepsWithContinuousActions) {
  expect_fixed_duration("point-bandits", 10, 73);
}

// Continuous actions: each sub-policy is a squashed Gaussian with its own mean network and log-std vector; the
// log-probabilities PPO uses (targets and updates) are the squashed density of the stored pre-tanh draw.
TEST(MlshNetworks, ContinuousSubPoliciesAreSquashedGaussiansWithTheirOwnMeanAndLogStd) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  algos::MlshPolicy p(algos::MlshNetConfig{1, 0, 2, 1, 4, 0, 2}, gen);
  {
    torch::NoGradGuard g;
    for (auto& t : p->parameters()) t.zero_();
    p->subpolicy_log_std_.copy_(torch::tensor({{0.0f, 0.0f}, {-1.0f, 0.5f}}));
  }
  set_bias(p->subpolicy_, 0, {0.5f, -0.5f});
  set_bias(p->subpolicy_, 1, {1.0f, 2.0f});
  torch::NoGradGuard g;
  const torch::Tensor obs = torch::zeros({3, 1});
  const models::SquashedGaussian d = p->subpolicy_gaussian(obs, torch::tensor({1, 0, 1}, torch::kInt64));
  EXPECT_TRUE(torch::equal(d.mean, torch::tensor({{1.0f, 2.0f}, {0.5f, -0.5f}, {1.0f, 2.0f}})));
  EXPECT_TRUE(torch::equal(d.log_std, torch::tensor({{-1.0f, 0.5f}, {0.0f, 0.0f}, {-1.0f, 0.5f}})));
  // By hand: sum over components of log N(u; m, s) - log(1 - tanh(u)^2).
  auto logp = [](std::vector<double> u, std::vector<double> m, std::vector<double> ls) {
    double sum = 0.0;
    for (size_t k = 0; k < u.size(); ++k) {
      const double z = (u[k] - m[k]) / std::exp(ls[k]);
      sum += -0.5 * z * z - ls[k] - 0.5 * std::log(2.0 * M_PI) - std::log(1.0 - std::tanh(u[k]) * std::tanh(u[k]));
    }
    return sum;
  };
  // One rollout step of two envs of the one task: env 0 ran sub-policy 0, env 1 sub-policy 1.
  algos::MlshRollout ro;
  ro.allocate(1, 2, 1, 2);
  ASSERT_EQ(ro.a.scalar_type(), torch::kFloat);
  ro.z.copy_(torch::tensor({{0, 1}}, torch::kInt64));
  ro.a.copy_(torch::tensor({{{0.2f, -1.0f}, {1.5f, 0.3f}}}));
  ro.decision.fill_(1.0f);
  const algos::MlshTargets t = algos::mlsh_targets(*p, ro, algos::MlshReturnSettings{});
  EXPECT_EQ(t.sub_rows.counts, (std::vector<int64_t>{1, 1}));
  EXPECT_NEAR(t.sub_old_logp[0][0].item<float>(), logp({0.2, -1.0}, {0.5, -0.5}, {0.0, 0.0}), 1e-5);
  EXPECT_NEAR(t.sub_old_logp[1][0].item<float>(), logp({1.5, 0.3}, {1.0, 2.0}, {-1.0, 0.5}), 1e-5);
  const algos::MlshPolicyImpl::ActionTerms terms = p->subpolicy_terms(t.sub_obs, t.sub_action);
  EXPECT_NEAR(terms.entropy[1][0].item<float>(), -1.0 + 0.5 + 2.0 * 0.5 * std::log(2.0 * M_PI * M_E), 1e-5);
  // The log-std vectors are sub-policy parameters (what PPO steps and a transfer freezes).
  bool listed = false;
  for (const torch::Tensor& q : p->subpolicy_parameters()) listed |= q.is_same(p->subpolicy_log_std_);
  EXPECT_TRUE(listed);
}

// With continuous actions, warm-up rollouts leave the sub-policies (means and log-stds) alone, a joint one
// changes them, and a transfer keeps them frozen while fresh masters learn; every action stepped is in bounds.
TEST(MlshTransfer, ContinuousSubPoliciesLearnOnJointRolloutsAndStayFrozenAtTransfer) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const auto family = envs::make_family("point-bandits", {});
  const envs::EnvSpec& es = family->spec();
  const train::MlshSettings s = small_settings(40);
  algos::MlshPolicy p(algos::MlshNetConfig{es.obs_dim, 0, 2, 10, 8, 2, es.action_dim}, gen);
  {
    train::MlshLearner learner(p, *family, envs::Phase::Train, 2, s, false, 1, 0, gen);
    const auto before = snapshot(p->subpolicy_parameters());
    EXPECT_FALSE(learner.iterate(0).step.update_subpolicies);
    EXPECT_FALSE(learner.iterate(1).step.update_subpolicies);
    EXPECT_TRUE(same(before, snapshot(p->subpolicy_parameters())));
    EXPECT_EQ(learner.rollout().a.sizes(), (std::vector<int64_t>{40, 20, 2}));
    const auto r = learner.iterate(2);
    EXPECT_TRUE(r.step.update_subpolicies);
    EXPECT_GT(r.subpolicy.steps, 0);
    EXPECT_FALSE(torch::equal(before.back(), p->subpolicy_log_std_));
  }
  p->replace_masters(int(family->tasks(envs::Phase::Test).size()), gen);
  train::MlshLearner transfer(p, *family, envs::Phase::Test, 2, s, true, 1, 1, gen);
  const auto subs = snapshot(p->subpolicy_parameters());
  const auto masters = snapshot(p->master_parameters());
  for (int64_t r = 0; r < 3; ++r) EXPECT_EQ(transfer.iterate(r).subpolicy.steps, 0);
  EXPECT_TRUE(same(subs, snapshot(p->subpolicy_parameters())));
  EXPECT_FALSE(same(masters, snapshot(p->master_parameters())));
}

// normalize.obs with MLSH (continuous actions): every network reads the rows standardised by the running
// statistics at collection time; option learning merges its observations into them, a transfer leaves them alone.
TEST(MlshObservationStatistics, RolloutsStoreStandardisedRowsLearntInTrainingAndFrozenAtTransfer) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(5);
  const auto family = envs::make_family("ant-directions", {});
  const envs::EnvSpec& es = family->spec();
  const train::MlshSettings s = small_settings(20);
  algos::MlshNetConfig net{es.obs_dim, 0, 2, 4, 8, 2, es.action_dim};
  net.obs_norm = true;
  algos::MlshPolicy p(net, gen);
  ASSERT_TRUE(p->obs_norm());
  auto count = [&] { return p->named_buffers()["obs_count"].item<double>(); };
  train::MlshLearner learner(p, *family, envs::Phase::Train, 2, s, false, 1, 0, gen);
  learner.collect();
  EXPECT_NEAR(count(), 20 * 8 + 1e-4, 1e-9);  // 20 steps x 4 tasks x 2 envs
  torch::Tensor raw = torch::empty({8, es.obs_dim});
  learner.engine().write_dense_obs(raw.data_ptr<float>());
  const torch::Tensor stored = learner.rollout().next_obs;
  EXPECT_TRUE(torch::allclose(stored, p->normalize(raw)));
  EXPECT_FALSE(torch::allclose(stored, raw));  // the ant's speeds and joint angles are not standard already
  EXPECT_LE(stored.abs().max().item<double>(), net.clip_obs);
  const torch::Tensor mean = p->named_buffers()["obs_mean"].clone();
  p->replace_masters(int(family->tasks(envs::Phase::Test).size()), gen);
  train::MlshLearner transfer(p, *family, envs::Phase::Test, 2, s, true, 1, 1, gen);
  transfer.iterate(0);
  EXPECT_NEAR(count(), 20 * 8 + 1e-4, 1e-9);
  EXPECT_TRUE(torch::equal(mean, p->named_buffers()["obs_mean"]));
}

// The statistics travel in the run's checkpoints, so that the transfer (and `msol watch`) read what the
// sub-policies were trained on.
TEST(MlshObservationStatistics, TravelInCheckpointsThroughTheTransfer) {
  const fs::path dir = fresh_dir("mlsh_obs_norm");
  const io::Config c = testing::config_from(
      "point-bandits-mlsh.toml", {"env.bandit_tasks=3", "env.envs_per_task=2", "train.frames_per_task=600",
                                  "transfer.frames_per_task=300", "mlsh.rollout_steps=50", "mlsh.warmup=2",
                                  "mlsh.joint=1", "mlsh.epochs=1", "log.interval_frames=100",
                                  "eval.interval_frames=300", "eval.episodes_per_task=2", "mlsh.goal_episodes=10",
                                  "normalize.obs=true"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  ASSERT_TRUE(s.train && s.transfer);
  const auto trained = testing::network_tensors(dir / "checkpoints" / "train-final.ckpt");
  const auto transferred = testing::network_tensors(dir / "checkpoints" / "transfer-final.ckpt");
  for (const char* name : {"obs_mean", "obs_var", "obs_count"}) {
    ASSERT_TRUE(trained.count(name) && transferred.count(name)) << name;
    EXPECT_TRUE(torch::equal(trained.at(name), transferred.at(name))) << name << " changed in the transfer";
  }
  // 6 rollouts (600 frames per task in rollouts of 2 envs x 50 steps) x 50 steps x 6 envs.
  EXPECT_NEAR(trained.at("obs_count").item<double>(), 1800.0001, 1e-6);
  fs::remove_all(dir);
}

TEST(MlshChoice, EpsilonReplacesTheMastersChoiceByAUniformSubPolicy) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(6);
  const torch::Tensor logp = torch::log_softmax(torch::tensor({{-30.0f, 30.0f, -30.0f}}).repeat({20000, 1}), -1);
  EXPECT_TRUE(torch::all(algos::choose_subpolicies(logp, 0.0, false, gen) == 1).item<bool>());
  EXPECT_TRUE(torch::all(algos::choose_subpolicies(logp, 0.5, true, gen) == 1).item<bool>());  // greedy: no epsilon
  const torch::Tensor z = algos::choose_subpolicies(logp, 0.3, false, gen);
  // P(z != 1) = 0.3 * 2/3 = 0.2.
  EXPECT_NEAR((z != 1).to(torch::kFloat).mean().item<float>(), 0.2, 0.015);
  EXPECT_NEAR((z == 0).to(torch::kFloat).mean().item<float>(), 0.1, 0.01);
}

TEST(MlshRun, WritesTheSameRunDirectoryAsMsolWithTheSubPolicyGoalDiagnostic) {
  const fs::path dir = fresh_dir("mlsh_rundir");
  const io::Config c = bandits_config({"train.frames_per_task=600", "transfer.frames_per_task=300", "mlsh.rollout_steps=50",
                                       "env.envs_per_task=2", "mlsh.warmup=2", "mlsh.joint=1", "log.interval_frames=100",
                                       "eval.interval_frames=400", "eval.episodes_per_task=2", "mlsh.epochs=1",
                                       "mlsh.goal_episodes=10"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  ASSERT_TRUE(s.train && s.transfer);
  EXPECT_EQ(s.train->frames_per_task, 600);
  EXPECT_EQ(s.train->updates, 6);
  EXPECT_EQ(s.transfer->frames_per_task, 300);
  EXPECT_TRUE(fs::exists(dir / "config.toml"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "train-final.ckpt"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "transfer-final.ckpt"));
  std::ifstream mf(dir / "metrics.csv");
  std::string header, line;
  std::getline(mf, header);
  EXPECT_EQ(header.rfind("step,phase,update,frames_per_task,train_return,task_return_0,", 0), 0u) << header;
  EXPECT_NE(header.find("eval_return,master_policy_loss"), std::string::npos);
  // Usage, then the option diagnostics (train/option_stats.h), then the loop's timing.
  EXPECT_NE(header.find("usage_1,option_share_0,"), std::string::npos);
  EXPECT_NE(header.find(",option_collapse,fps,elapsed_s"), std::string::npos);
  int rows = 0;
  while (std::getline(mf, line)) ++rows;
  EXPECT_EQ(rows, 1 + 6 + 1 + 3);  // an evaluation row before each phase's first update
  std::ifstream sf(dir / "summary.json");
  const nlohmann::json j = nlohmann::json::parse(sf);
  EXPECT_NEAR(j.at("train_return").get<double>(), s.train->final_eval_return, 1e-9);
  EXPECT_NEAR(j.at("transfer_return").get<double>(), s.transfer->final_eval_return, 1e-9);
  EXPECT_EQ(j.at("frames_per_task").get<int64_t>(), 900);
  EXPECT_EQ(j.at("algo").get<std::string>(), "mlsh");
  ASSERT_EQ(j.at("subpolicy_goals").size(), 2u);
  for (const auto& g : j.at("subpolicy_goals"))
    EXPECT_NEAR(g.at("nearest_goal0").get<double>() + g.at("nearest_goal1").get<double>(), 1.0, 1e-9);
  // The trained checkpoint starts a transfer-only run.
  const fs::path again = fresh_dir("mlsh_from");
  o.out_dir = again.string();
  o.from_checkpoint = dir.string();
  io::Config t = c;
  t.set("phases=transfer");
  const train::RunSummary st = train::run(t, o);
  EXPECT_TRUE(st.transfer && !st.train);
  // A run directory that is not empty is never overwritten.
  o.from_checkpoint.clear();
  o.out_dir = dir.string();
  EXPECT_THROW(train::run(c, o), std::runtime_error);
  fs::remove_all(dir);
  fs::remove_all(again);
}

TEST(MlshRun, OneSeedFixesTheRun) {
  const io::Config c = bandits_config({"train.frames_per_task=400", "phases=train", "mlsh.rollout_steps=50",
                                       "env.envs_per_task=2", "mlsh.warmup=1", "mlsh.joint=1", "mlsh.epochs=2",
                                       "eval.episodes_per_task=2", "mlsh.goal_episodes=5"});
  std::vector<double> returns;
  for (int k = 0; k < 2; ++k) {
    const fs::path dir = fresh_dir("mlsh_seed" + std::to_string(k));
    train::RunOptions o;
    o.out_dir = dir.string();
    o.quiet = true;
    returns.push_back(train::run(c, o).train->final_eval_return);
    fs::remove_all(dir);
  }
  EXPECT_EQ(returns[0], returns[1]);
}

extern "C" void count_signal(int) {}

TEST(MlshRun, StopSignalsAreCaughtWhileABaselineRunsAndTheOldHandlersComeBack) {
  auto* before = std::signal(SIGTERM, count_signal);
  {
    const train::StopSignals stop;
    EXPECT_EQ(stop.pending(), 0);
    std::raise(SIGTERM);
    EXPECT_EQ(stop.pending(), SIGTERM);
  }
  EXPECT_EQ(std::signal(SIGTERM, before), &count_signal);
}

// CI-sized learning test (fixed seed, a few seconds): with short rollouts, a 2 + 2 schedule and a faster
// sub-policy learning rate, MLSH's deterministic training return on Moving Bandits rises from the random
// policy's (about 1-2 of 50) to reaching a goal (about 20).
TEST(MlshRun, PointBanditsRunsWithContinuousActionsAndReportsWhereEachSubPolicyEnds) {
  const fs::path dir = fresh_dir("mlsh_point");
  const io::Config c = testing::config_from(
      "point-bandits-mlsh.toml", {"env.bandit_tasks=3", "env.envs_per_task=2", "train.frames_per_task=600",
                                  "transfer.frames_per_task=300", "mlsh.rollout_steps=50", "mlsh.warmup=2",
                                  "mlsh.joint=1", "mlsh.epochs=1", "log.interval_frames=100",
                                  "eval.interval_frames=300", "eval.episodes_per_task=2", "mlsh.goal_episodes=10"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  ASSERT_TRUE(s.train && s.transfer);
  EXPECT_TRUE(std::isfinite(s.transfer->final_eval_return));
  const std::vector<std::map<std::string, std::string>> rows = testing::read_csv(dir / "metrics.csv");
  bool measured = false;  // the sub-policies' distance (the Gaussian bound) on a training row
  for (const auto& r : rows)
    if (r.at("phase") == "train" && r.at("option_distance_min") != "" && r.at("option_distance_min") != "nan") {
      const double d = std::stod(r.at("option_distance_min"));
      EXPECT_GE(d, 0.0);
      EXPECT_LE(d, 1.0);
      measured = true;
    }
  EXPECT_TRUE(measured);
  std::ifstream sf(dir / "summary.json");
  const nlohmann::json j = nlohmann::json::parse(sf);
  ASSERT_EQ(j.at("subpolicy_goals").size(), 2u);
  for (const auto& g : j.at("subpolicy_goals")) {
    EXPECT_EQ(g.at("episodes").get<int>(), 10);
    EXPECT_NEAR(g.at("nearest_goal0").get<double>() + g.at("nearest_goal1").get<double>(), 1.0, 1e-9);
  }
  EXPECT_TRUE(j.contains("option_goal_verdict"));
  fs::remove_all(dir);
}

TEST(MlshLearning, MovingBanditsTrainingReturnRisesWellAboveRandomWithinASmallBudget) {
  const fs::path dir = fresh_dir("mlsh_learn");
  const io::Config c = bandits_config({"phases=train", "train.frames_per_task=36000", "mlsh.rollout_steps=200",
                                       "mlsh.warmup=2", "mlsh.joint=2", "mlsh.subpolicy_lr=1e-2",
                                       "eval.interval_frames=100000", "log.interval_frames=1200", "mlsh.goal_episodes=20"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  EXPECT_GT(s.train->final_eval_return, 10.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
