// The rollout method base (methods/rollout_method.h) as a method author relies on it: the rollout it hands to
// update() is what the engine did (observations acted on, actions, rewards, episode ends, each env's task), the
// window holds the means of update()'s values, the evaluation draws from its own generator (the run's RNG is
// untouched and the evaluation repeats), and a checkpoint continues the phase exactly.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <memory>
#include <vector>

#include "envs/task_family.h"
#include "test_support.h"
#include "train/checkpoint.h"
#include "methods/rollout_method.h"
#include "train/run_config.h"
#include "train/run.h"
#include "train/run_phases.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

// Uniform actions; keeps every observation and action it gave in training, and its update returns the mean
// reward and a count.
class RecordingPolicy : public train::RolloutPolicy {
 public:
  explicit RecordingPolicy(int actions) : actions_(actions) {}
  torch::nn::Module& model() override { return module_; }
  torch::Tensor act(const train::ActInput& in, at::Generator& gen) override {
    torch::Tensor a = torch::randint(actions_, {in.obs.size(0)}, gen, torch::kInt64);
    if (!in.evaluation) {
      seen_obs.push_back(in.obs.clone());
      seen_tasks.push_back(in.tasks.clone());
      seen_starts.push_back(in.start.clone());
      given.push_back(a.clone());
    }
    return a;
  }
  std::vector<std::string> update_columns() const override { return {"mean_reward", "updates"}; }
  std::vector<double> update(const train::Rollout& r) override {
    rollouts.push_back({r.obs.clone(), r.actions.clone(), r.rewards.clone(), r.done.clone(), r.terminated.clone(),
                        r.final_obs.clone(), r.next_obs.clone(), r.tasks.clone()});
    return {r.rewards.mean().item<double>(), 1.0};
  }
  std::vector<torch::Tensor> seen_obs, seen_tasks, seen_starts, given;
  std::vector<train::Rollout> rollouts;

 private:
  int actions_;
  torch::nn::Module module_;
};

struct Fixture {
  explicit Fixture(const std::vector<std::string>& sets = {})
      : config(testing::config_from("moving-bandits-random.toml", sets)), rc(train::resolve_run_config(config)),
        family(envs::make_family(rc.env.family, rc.env.family_settings)) {
    method = train::make_rollout_method({config, rc, *family}, "recording",
                                        [this](const train::MethodContext&, const train::PolicyShape& s, at::Generator&) {
                                          auto p = std::make_unique<RecordingPolicy>(s.num_actions);
                                          policy = p.get();
                                          return p;
                                        });
    method->init(train::Start::Fresh, nullptr, "");
    learner = method->learner(train::loop::train_plan(rc));
  }
  io::Config config;
  train::RunConfig rc;
  std::unique_ptr<envs::TaskFamily> family;
  RecordingPolicy* policy = nullptr;
  std::unique_ptr<train::Method> method;
  std::unique_ptr<train::Learner> learner;
};

const std::vector<std::string> kSmallBandits = {"env.bandit_tasks=3", "env.envs_per_task=2", "optim.n_steps=4"};

TEST(RolloutMethod, TheRolloutIsWhatTheEngineDidForTheActionsThePolicyGave) {
  Fixture f(kSmallBandits);
  for (int u = 0; u < 30; ++u) f.learner->update(u);  // 120 steps: Moving Bandits' 50-step episodes end
  const int64_t s = 4, n = 6;
  ASSERT_EQ(f.policy->rollouts.size(), 30u);
  ASSERT_EQ(f.policy->given.size(), size_t(30 * s));
  double episodes_ended = 0.0;
  for (size_t u = 0; u < f.policy->rollouts.size(); ++u) {
    const train::Rollout& r = f.policy->rollouts[u];
    ASSERT_EQ(r.obs.sizes(), (std::vector<int64_t>{s, n, f.family->spec().obs_dim}));
    EXPECT_TRUE(torch::equal(r.tasks, torch::tensor({0, 0, 1, 1, 2, 2}, torch::kInt64)));
    for (int64_t t = 0; t < s; ++t) {
      EXPECT_TRUE(torch::equal(r.obs[t], f.policy->seen_obs[u * s + t])) << u << " " << t;
      EXPECT_TRUE(torch::equal(r.actions[t], f.policy->given[u * s + t]));
      EXPECT_TRUE(torch::equal(f.policy->seen_tasks[u * s + t], r.tasks));
      // An observation starts an episode at the phase's first step and after every step that ended one.
      const torch::Tensor expected_start = u == 0 && t == 0 ? torch::ones({n})
                                           : t > 0        ? r.done[t - 1]
                                                          : f.policy->rollouts[u - 1].done[s - 1];
      EXPECT_TRUE(torch::equal(f.policy->seen_starts[u * s + t], expected_start)) << u << " " << t;
      // Where a step ended the episode, its last observation is kept apart (the next one starts a new episode).
      for (int64_t i = 0; i < n; ++i) {
        if (r.done[t][i].item<float>() == 0.0f) {
          EXPECT_TRUE(torch::equal(r.final_obs[t][i], torch::zeros_like(r.final_obs[t][i])));
        } else {
          episodes_ended += 1.0;
          EXPECT_FALSE(torch::equal(r.final_obs[t][i], torch::zeros_like(r.final_obs[t][i])));
        }
      }
    }
  }
  EXPECT_EQ(episodes_ended, 12.0);  // 120 steps of 6 envs, episodes of 50 steps (truncated): 2 each
  // The window: the mean of each value over the updates since the last row.
  double mean = 0.0;
  for (const auto& r : f.policy->rollouts) mean += r.rewards.mean().item<double>() / 30.0;
  const std::vector<double> row = f.learner->take_window(30);
  ASSERT_EQ(row.size(), 2u);
  EXPECT_NEAR(row[0], mean, 1e-12);
  EXPECT_DOUBLE_EQ(row[1], 1.0);
  EXPECT_EQ(f.learner->take_window(1), (std::vector<double>{0.0, 0.0}));
}

TEST(RolloutMethod, TheEvaluationDrawsFromItsOwnGeneratorAndRepeats) {
  Fixture a(kSmallBandits), b(kSmallBandits);
  a.learner->update(0);
  b.learner->update(0);
  const train::EvalResult first = a.learner->evaluate();
  const train::EvalResult second = a.learner->evaluate();
  EXPECT_EQ(first.task_returns, second.task_returns);
  a.learner->update(1);
  b.learner->update(1);  // b never evaluated: its next rollout is a's if the evaluation took nothing of the RNG
  EXPECT_TRUE(torch::equal(a.policy->rollouts.back().actions, b.policy->rollouts.back().actions));
}

TEST(RolloutMethod, ACheckpointContinuesThePhaseExactly) {
  const fs::path dir = testing::fresh_dir("rollout_method_ckpt");
  fs::create_directories(dir);
  Fixture whole(kSmallBandits), first(kSmallBandits);
  for (int u = 0; u < 20; ++u) whole.learner->update(u);
  for (int u = 0; u < 7; ++u) first.learner->update(u);
  train::CheckpointWriter out(nlohmann::json{{"method", "recording"}, {"phase", "train"}, {"update", 7},
                                             {"structure", first.method->structure()}});
  out.model(first.method->model());
  first.learner->save(out);
  out.write((dir / "c.ckpt").string());

  Fixture resumed(kSmallBandits);
  const train::Checkpoint c = train::Checkpoint::read((dir / "c.ckpt").string());
  resumed.method->init(train::Start::Resume, &c, "test");
  resumed.learner = resumed.method->learner(train::loop::train_plan(resumed.rc));
  resumed.learner->load(c);
  for (int u = 7; u < 20; ++u) resumed.learner->update(u);
  for (int u = 0; u < 13; ++u) {
    const train::Rollout& w = whole.policy->rollouts[size_t(7 + u)];
    const train::Rollout& r = resumed.policy->rollouts[size_t(u)];
    EXPECT_TRUE(torch::equal(w.obs, r.obs)) << u;
    EXPECT_TRUE(torch::equal(w.actions, r.actions)) << u;
    EXPECT_TRUE(torch::equal(w.rewards, r.rewards)) << u;
  }
  EXPECT_EQ(whole.learner->take_window(20), resumed.learner->take_window(20))
      << "the resumed window continues from the saved one";
  fs::remove_all(dir);
}

TEST(RolloutMethod, ARandomRunEvaluatesFarBelowTheOptimumAndDependsOnItsSeed) {
  const fs::path dir = testing::fresh_dir("random_method_run");
  int runs = 0;
  auto run = [&](int seed) {
    io::Config c = testing::config_from("moving-bandits-random.toml",
                                        {"train.frames_per_task=600", "transfer.frames_per_task=300",
                                         "seed=" + std::to_string(seed), "env.bandit_tasks=4"});
    train::RunOptions o;
    o.out_dir = (dir / std::to_string(runs++)).string();
    o.quiet = true;
    return train::run(c, o);
  };
  const train::RunSummary one = run(1), again = run(1), other = run(2);
  ASSERT_TRUE(one.transfer);
  EXPECT_EQ(one.transfer->final_eval_return, again.transfer->final_eval_return);
  EXPECT_NE(one.transfer->final_eval_return, other.transfer->final_eval_return);
  EXPECT_LT(one.transfer->final_eval_return, 0.25 * 43.7);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
