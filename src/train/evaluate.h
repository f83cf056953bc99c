// The one deterministic evaluation of every method: one episode per env on fresh environments, each method's
// greedy policy behind a small actor interface, per-task mean returns and the optimum of the same starts.
#pragma once

#include <cstdint>
#include <vector>

#include "envs/task_family.h"
#include "envs/vec_env.h"

namespace msol::train {

struct EvalResult {
  double mean_return = 0.0;
  std::vector<double> task_returns;  // mean over the task's episodes
  // Of the steps where the policy could have kept its option, the fraction where it ended (or the master chose).
  double termination_rate = 0.0;
  double terminations = 0.0, decisions = 0.0;  // its numerator and denominator
  // The mean optimal return from the same start states (the family's oracle); NaN where it has none.
  double optimal_return = 0.0;
  std::vector<double> task_optimal_returns;  // per task, over the task's episodes (NaN: no oracle)
};

// One greedy step of a method's policy for every env of an engine.
class EvalActor {
 public:
  virtual ~EvalActor() = default;
  // Writes one action per env. decision[i] = 1 where env i could have kept its option at this step, and
  // ended[i] = 1 where it did not (its option terminated, or its master chose again).
  virtual void act(const envs::VecEnv& env, int64_t* actions, float* decision, float* ended) = 0;
  // The same for a continuous family: spec().action_dim floats per env, row-major. The default refuses (a
  // method that picks discrete actions only).
  virtual void act_continuous(const envs::VecEnv& env, float* actions, float* decision, float* ended);
};

// Runs episodes_per_task episodes per task on fresh environments seeded from (seed, stream). With
// task_count >= 0, only tasks first_task .. first_task+task_count-1 (one rank of a run across processes; the
// result is then that rank's part, dist/distributed.h sums the parts).
EvalResult evaluate(EvalActor& actor, const envs::TaskFamily& family, envs::Phase phase, int episodes_per_task,
                    uint64_t seed, uint64_t stream, int first_task = 0, int task_count = -1);

class ProcessGroup;
struct TaskRange;
// One run across processes: the evaluation of all tasks from each rank's part `mine` (its tasks' returns, the
// rest summed over the ranks; dist/distributed.h).
EvalResult reduce_evaluation(const ProcessGroup& group, const EvalResult& mine, const TaskRange& tasks);

}  // namespace msol::train
