// Deterministic evaluation: fresh environments, one episode each, argmax for b, z and a.
#pragma once

#include <cstdint>
#include <vector>

#include "envs/task_family.h"
#include "models/hierarchical_policy.h"
#include "train/act.h"

namespace msol::train {

struct EvalResult {
  double mean_return = 0.0;
  std::vector<double> task_returns;  // mean over the task's episodes
  double termination_rate = 0.0;     // fraction of non-initial steps with b = 1
  // Plain Taxi: the mean optimal return from the same start states (envs/taxi_oracle.h); NaN otherwise.
  double optimal_return = 0.0;
};

// Runs episodes_per_task episodes per task on fresh environments seeded from (seed, stream).
EvalResult evaluate(models::HierarchicalPolicyImpl& policy, const envs::TaskFamily& family, envs::Phase phase,
                    int episodes_per_task, uint64_t seed, uint64_t stream, ActOptions options);


}  // namespace msol::train
