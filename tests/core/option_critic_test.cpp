// Option-Critic: V and U, each loss term against hand values on a tiny network whose outputs are its biases,
// the signs of the termination and intra-option gradients, the decisions, task-id slots for unseen tasks,
// the run directory and a CI-sized learning test on Taxi.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "algos/option_critic.h"
#include "envs/task_family.h"
#include "io/config.h"
#include "models/mlp.h"
#include "methods/option_critic_method.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

using testing::fresh_dir;

io::Config taxi_config(const std::vector<std::string>& sets) {
  return testing::config_from("taxi-option-critic.toml", sets);
}

// Two options, two actions, one hidden unit with zero weights: Q = (1, 3), beta = (0.5, 0.75),
// pi(.|o=0) = (0.25, 0.75), pi(.|o=1) = (0.5, 0.5), for every state.
models::OptionCriticNet bias_only_net(at::Generator& gen) {
  models::OptionCriticNet net(models::OptionCriticNetConfig{1, 1, 2, 2, 1, 0}, gen);
  torch::NoGradGuard g;
  for (auto& p : net->parameters()) p.zero_();
  auto params = net->named_parameters();
  params["q.bias"].copy_(torch::tensor({1.0f, 3.0f}));
  params["termination.bias"].copy_(torch::tensor({0.0f, std::log(3.0f)}));
  params["policy.bias"].copy_(torch::tensor({0.0f, std::log(3.0f), 0.0f, 0.0f}));
  return net;
}

models::OptionCriticOutput forward(models::OptionCriticNet& net, int64_t rows) {
  return net->forward(torch::zeros({rows, 1}), torch::zeros({rows}, torch::kInt64));
}

TEST(OptionCriticValues, VIsEpsilonGreedyOverQAndUMixesContinuingAndTerminating) {
  const torch::Tensor q = torch::tensor({{1.0f, 3.0f}});
  EXPECT_NEAR(algos::option_value(q, 0.1)[0].item<float>(), 0.9 * 3 + 0.1 * 2, 1e-6);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  models::OptionCriticNet net = bias_only_net(gen);
  const models::OptionCriticOutput out = forward(net, 2);
  EXPECT_NEAR(out.termination[0][1].item<float>(), 0.75, 1e-6);
  const torch::Tensor u = algos::arrival_value(out, torch::tensor({0, 1}, torch::kInt64), 0.1);
  EXPECT_NEAR(u[0].item<float>(), 0.5 * 1 + 0.5 * 2.9, 1e-5);
  EXPECT_NEAR(u[1].item<float>(), 0.25 * 3 + 0.75 * 2.9, 1e-5);
}

// Row 0: an episode start (no termination term), option 1, action 0, return 2.
// Row 1: option 0 continued from option 0, action 1, return 0.5.
algos::OptionCriticBatch two_rows() {
  return {torch::tensor({2, 0}, torch::kInt64), torch::tensor({1, 0}, torch::kInt64), torch::tensor({0, 1}, torch::kInt64),
          torch::tensor({0.0f, 1.0f}), torch::tensor({2.0f, 0.5f})};
}

TEST(OptionCriticLoss, EachTermMatchesHandValues) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  models::OptionCriticNet net = bias_only_net(gen);
  const algos::OptionCriticSettings s{0.1, 0.01, 0.01, 0.5};
  const algos::OptionCriticLoss l = algos::option_critic_loss(forward(net, 2), two_rows(), s);
  // Critic: ((2 - 3)^2 + (0.5 - 1)^2) / 2.
  EXPECT_NEAR(l.critic.item<float>(), (1.0 + 0.25) / 2, 1e-6);
  // Intra-option: -(G - Q) ln pi(a|s,o): -(-1) ln 0.5 and -(-0.5) ln 0.75.
  EXPECT_NEAR(l.policy.item<float>(), (std::log(0.5) + 0.5 * std::log(0.75)) / 2, 1e-6);
  const double h1 = -(0.25 * std::log(0.25) + 0.75 * std::log(0.75));
  EXPECT_NEAR(l.entropy.item<float>(), (std::log(2.0) + h1) / 2, 1e-6);
  // Termination: beta(s, 0) (Q(s, 0) - V(s) + xi) = 0.5 (1 - 2.9 + 0.01) on row 1 only, averaged over both rows.
  EXPECT_NEAR(l.termination.item<float>(), 0.5 * (1 - 2.9 + 0.01) / 2, 1e-6);
  EXPECT_NEAR(l.total.item<float>(),
              0.5 * 0.625 + (std::log(0.5) + 0.5 * std::log(0.75)) / 2 - 0.01 * (std::log(2.0) + h1) / 2 +
                  0.5 * (1 - 2.9 + 0.01) / 2,
              1e-6);
}

TEST(OptionCriticGradients, TerminationRisesForAnOptionWorseThanVAndFallsForOneBetter) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  const algos::OptionCriticSettings s{0.1, 0.01, 0.0, 0.5};
  // Option 0 (Q = 1 < V = 2.9) was running: the gradient must push beta(s, 0) up.
  {
    models::OptionCriticNet net = bias_only_net(gen);
    algos::option_critic_loss(forward(net, 2), two_rows(), s).termination.backward();
    const torch::Tensor g = net->named_parameters()["termination.bias"].grad();
    EXPECT_LT(g[0].item<float>(), 0.0f) << "descent must raise the termination of the worse option";
    EXPECT_EQ(g[1].item<float>(), 0.0f);
  }
  // Option 1 (Q = 3 > V - xi) was running: beta(s, 1) must go down.
  {
    models::OptionCriticNet net = bias_only_net(gen);
    algos::OptionCriticBatch b = two_rows();
    b.z_prev = torch::tensor({2, 1}, torch::kInt64);
    algos::option_critic_loss(forward(net, 2), b, s).termination.backward();
    EXPECT_GT(net->named_parameters()["termination.bias"].grad()[1].item<float>(), 0.0f);
  }
  // The xi margin: an option exactly as good as V still terminates less (gradient > 0 at Q = V).
  {
    models::OptionCriticNet net = bias_only_net(gen);
    {
      torch::NoGradGuard g;
      net->named_parameters()["q.bias"].copy_(torch::tensor({2.0f, 2.0f}));
    }
    algos::option_critic_loss(forward(net, 2), two_rows(), s).termination.backward();
    EXPECT_GT(net->named_parameters()["termination.bias"].grad()[0].item<float>(), 0.0f);
  }
}

TEST(OptionCriticGradients, IntraOptionStepRaisesActionsThatBeatQAndLowersOthersAndTheCriticMovesToG) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  const algos::OptionCriticSettings s{0.1, 0.01, 0.0, 0.5};
  models::OptionCriticNet net = bias_only_net(gen);
  algos::OptionCriticBatch b = two_rows();
  b.returns = torch::tensor({4.0f, 0.5f});  // row 0 beats Q(s, 1) = 3, row 1 falls short of Q(s, 0) = 1
  const models::OptionCriticOutput before = forward(net, 1);
  algos::option_critic_loss(forward(net, 2), b, s).total.backward();
  // The critic's gradient on Q's bias is value_coef * 2 (Q - G) / rows; the other terms hold their Q fixed.
  const torch::Tensor gq = net->named_parameters()["q.bias"].grad();
  EXPECT_NEAR(gq[1].item<float>(), 0.5 * 2 * (3 - 4) / 2, 1e-6);
  EXPECT_NEAR(gq[0].item<float>(), 0.5 * 2 * (1 - 0.5) / 2, 1e-6);
  torch::optim::SGD sgd(net->parameters(), torch::optim::SGDOptions(0.1));
  sgd.step();
  const models::OptionCriticOutput after = forward(net, 1);
  EXPECT_GT(after.action_logp[0][1][0].item<float>(), before.action_logp[0][1][0].item<float>());
  EXPECT_LT(after.action_logp[0][0][1].item<float>(), before.action_logp[0][0][1].item<float>());
  EXPECT_GT(after.q[0][1].item<float>(), before.q[0][1].item<float>());
  EXPECT_LT(after.q[0][0].item<float>(), before.q[0][0].item<float>());
}

TEST(OptionCriticDecide, EpisodeStartsAlwaysChooseGreedyFollowsQAndBetaAndKeepsTheOptionOtherwise) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  models::OptionCriticNet net = bias_only_net(gen);
  const models::OptionCriticOutput out = forward(net, 3);
  // Row 0: episode start; row 1: option 0 (beta 0.5 -> greedy keeps it, not > 0.5); row 2: option 1 (beta 0.75).
  const torch::Tensor z_prev = torch::tensor({2, 0, 1}, torch::kInt64);
  const torch::Tensor start = torch::tensor({1.0f, 0.0f, 0.0f});
  const algos::OptionCriticDecision g = algos::option_critic_decide(out, z_prev, start, 0.1, true, gen);
  EXPECT_TRUE(torch::equal(g.b, torch::tensor({1.0f, 0.0f, 1.0f})));
  EXPECT_TRUE(torch::equal(g.z, torch::tensor({1, 0, 1}, torch::kInt64)));
  EXPECT_EQ(g.a[1].item<int64_t>(), 1);  // argmax of (0.25, 0.75)
  // Sampling: terminations follow beta.
  const int64_t n = 20000;
  const models::OptionCriticOutput big = forward(net, n);
  const algos::OptionCriticDecision d =
      algos::option_critic_decide(big, torch::ones({n}, torch::kInt64), torch::zeros({n}), 0.0, false, gen);
  EXPECT_NEAR(d.b.mean().item<float>(), 0.75, 0.015);
  EXPECT_TRUE(torch::all(d.z == 1).item<bool>());  // eps 0: kept or re-chosen greedily, both option 1
}

TEST(OptionCriticSlots, UnseenTestTasksGetNewTaskIdsSeenOnesKeepTheirs) {
  envs::FamilySettings gen_split;
  gen_split.split = "gen";
  const train::TaskSlots g = train::task_slots(*envs::make_family("taxi", gen_split));
  EXPECT_EQ(g.count(), 12);
  EXPECT_EQ(g.train, (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6, 7}));
  EXPECT_EQ(g.test, (std::vector<int64_t>{8, 9, 10, 11}));
  EXPECT_EQ(g.names[8], "R-B");
  const train::TaskSlots all = train::task_slots(*envs::make_family("taxi", {}));
  EXPECT_EQ(all.count(), 12);
  EXPECT_EQ(all.test, all.train);
}

TEST(OptionCriticRun, WritesTheSameRunDirectoryAsMsol) {
  const fs::path dir = fresh_dir("oc_rundir");
  const io::Config c = taxi_config({"train.frames_per_task=600", "transfer.frames_per_task=300", "log.interval_frames=150",
                                    "eval.interval_frames=300", "eval.episodes_per_task=2", "model.hidden=32",
                                    "model.hidden2=16", "env.split=gen"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  ASSERT_TRUE(s.train && s.transfer);
  EXPECT_EQ(s.train->frames_per_task, 600);
  EXPECT_EQ(s.transfer->final_eval_task_returns.size(), 4u);
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "train-final.ckpt"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints" / "transfer-final.ckpt"));
  std::ifstream mf(dir / "metrics.csv");
  std::string header, line;
  std::getline(mf, header);
  EXPECT_EQ(header.rfind("step,phase,update,frames_per_task,train_return,task_return_0,", 0), 0u) << header;
  EXPECT_NE(header.find("eval_return,value_loss,policy_loss,termination_loss,entropy,termination_rate"), std::string::npos);
  int rows = 0;
  while (std::getline(mf, line)) ++rows;
  EXPECT_EQ(rows, 1 + 4 + 1 + 2);  // an evaluation row before each phase's first update
  std::ifstream sf(dir / "summary.json");
  const nlohmann::json j = nlohmann::json::parse(sf);
  EXPECT_NEAR(j.at("train_return").get<double>(), s.train->final_eval_return, 1e-9);
  EXPECT_NEAR(j.at("transfer_return").get<double>(), s.transfer->final_eval_return, 1e-9);
  EXPECT_EQ(j.at("frames_per_task").get<int64_t>(), 900);
  EXPECT_EQ(j.at("task_slots").at("transfer"), nlohmann::json({8, 9, 10, 11}));
  // Transfer-only from the trained run.
  const fs::path again = fresh_dir("oc_from");
  o.out_dir = again.string();
  o.from_checkpoint = dir.string();
  io::Config t = c;
  t.set("phases=transfer");
  EXPECT_TRUE(train::run(t, o).transfer.has_value());
  fs::remove_all(dir);
  fs::remove_all(again);
}

// oc.start = "scratch": the ablation of Fig. 4a, a fresh network on the held-out tasks; it refuses option learning
// and --from, each with a line naming the fix.
TEST(OptionCriticRun, ScratchStartLearnsTheTestTasksWithAFreshNetworkAndRefusesTrainingAndFrom) {
  const fs::path dir = fresh_dir("oc_scratch");
  const std::vector<std::string> small = {"transfer.frames_per_task=300", "log.interval_frames=150",
                                          "eval.interval_frames=300", "eval.episodes_per_task=2", "model.hidden=32",
                                          "model.hidden2=16", "env.split=gen", "oc.start=scratch"};
  std::vector<std::string> sets = small;
  sets.push_back("phases=transfer");
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(taxi_config(sets), o);
  EXPECT_FALSE(s.train.has_value());
  ASSERT_TRUE(s.transfer.has_value());
  EXPECT_EQ(s.transfer->final_eval_task_returns.size(), 4u);
  std::ifstream sf(dir / "summary.json");
  EXPECT_EQ(nlohmann::json::parse(sf).at("task_slots").at("transfer"), nlohmann::json({8, 9, 10, 11}));

  const fs::path other = fresh_dir("oc_scratch_refused");
  o.out_dir = other.string();
  try {
    train::run(taxi_config(small), o);  // phases = train+transfer
    ADD_FAILURE() << "oc.start = scratch with option learning ran";
  } catch (const io::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("phases = \"transfer\""), std::string::npos) << e.what();
  }
  o.from_checkpoint = dir.string();
  try {
    train::run(taxi_config(sets), o);
    ADD_FAILURE() << "oc.start = scratch with --from ran";
  } catch (const io::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("drop --from"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
  fs::remove_all(other);
}

// CI-sized learning test (fixed seed): Option-Critic on the 12 Taxi tasks rises clearly above the random
// policy's return (about -4.7).
TEST(OptionCriticLearning, TaxiTrainingReturnRisesClearlyWithinASmallBudget) {
  const fs::path dir = fresh_dir("oc_learn");
  const io::Config c = taxi_config({"phases=train", "train.frames_per_task=30000", "eval.interval_frames=100000",
                                    "log.interval_frames=3000"});
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  const train::RunSummary s = train::run(c, o);
  EXPECT_GT(s.train->final_eval_return, -3.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
