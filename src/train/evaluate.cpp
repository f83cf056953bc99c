// The evaluation driver: fresh engine, greedy actor, returns until every env has finished one episode.
#include "train/evaluate.h"

#include "dist/distributed.h"

#include <stdexcept>
#include <vector>

namespace msol::train {

void EvalActor::act_continuous(const envs::VecEnv&, float*, float*, float*) {
  throw std::logic_error("this method's evaluation picks discrete actions only");
}

EvalResult evaluate(EvalActor& actor, const envs::TaskFamily& family, envs::Phase phase, int episodes_per_task,
                    uint64_t seed, uint64_t stream, int first_task, int task_count) {
  envs::VecEnv env(family, phase, episodes_per_task, seed, stream, first_task, task_count);
  env.reset();
  const int n = env.num_envs();
  EvalResult r;
  r.optimal_return = family.optimal_start_return(env);
  r.task_optimal_returns.assign(size_t(env.num_tasks()), 0.0);
  for (int i = 0; i < n; ++i)
    r.task_optimal_returns[size_t(env.task_of(i))] += family.optimal_return(env.env(i)) / episodes_per_task;
  std::vector<double> returns(size_t(n), 0.0);
  std::vector<char> finished(size_t(n), 0);
  std::vector<int64_t> actions(size_t(n), 0);
  std::vector<float> continuous(env.continuous() ? size_t(n) * size_t(env.spec().action_dim) : 0, 0.0f);
  std::vector<float> decision(size_t(n), 0.0f), ended(size_t(n), 0.0f);
  double terminations = 0.0, decisions = 0.0;
  int remaining = n;
  while (remaining > 0) {
    if (env.continuous())
      actor.act_continuous(env, continuous.data(), decision.data(), ended.data());
    else
      actor.act(env, actions.data(), decision.data(), ended.data());
    for (size_t i = 0; i < size_t(n); ++i) {
      if (finished[i] || decision[i] == 0.0f) continue;
      terminations += ended[i];
      decisions += 1.0;
    }
    if (env.continuous())
      env.step(continuous.data());
    else
      env.step(actions.data());
    for (int i = 0; i < n; ++i) {
      if (finished[size_t(i)]) continue;
      returns[size_t(i)] += env.rewards()[i];
      if (env.terminated()[i] || env.truncated()[i]) {
        finished[size_t(i)] = 1;
        --remaining;
      }
    }
  }
  r.task_returns.assign(size_t(env.num_tasks()), 0.0);
  for (int i = 0; i < n; ++i) r.task_returns[size_t(env.task_of(i))] += returns[size_t(i)] / episodes_per_task;
  for (double t : r.task_returns) r.mean_return += t / double(r.task_returns.size());
  r.termination_rate = decisions > 0 ? terminations / decisions : 0.0;
  r.terminations = terminations;
  r.decisions = decisions;
  return r;
}

EvalResult reduce_evaluation(const ProcessGroup& group, const EvalResult& mine, const TaskRange& tasks) {
  // [task returns..., optimum share, terminations, decisions, task optima...]; every rank's optimum is its envs'
  // mean.
  const int64_t total = tasks.total;
  torch::Tensor buf = torch::zeros({2 * total + 3}, torch::kFloat64);
  auto* v = buf.data_ptr<double>();
  for (int k = 0; k < tasks.count; ++k) {
    v[tasks.first + k] = mine.task_returns[size_t(k)];
    v[total + 3 + tasks.first + k] = mine.task_optimal_returns[size_t(k)];
  }
  v[total] = mine.optimal_return * tasks.count / tasks.total;
  v[total + 1] = mine.terminations;
  v[total + 2] = mine.decisions;
  group.all_reduce(buf, "the evaluation");
  EvalResult r;
  r.task_returns.assign(v, v + total);
  for (double t : r.task_returns) r.mean_return += t / double(r.task_returns.size());
  r.optimal_return = v[total];
  r.terminations = v[total + 1];
  r.decisions = v[total + 2];
  r.task_optimal_returns.assign(v + total + 3, v + 2 * total + 3);
  r.termination_rate = r.decisions > 0 ? r.terminations / r.decisions : 0.0;
  return r;
}

}  // namespace msol::train
