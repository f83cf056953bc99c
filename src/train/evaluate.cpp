// Deterministic evaluation on fresh environments.
#include "train/evaluate.h"

#include <limits>

#include "envs/vec_env.h"
#include "train/baseline_run.h"
#include "train/obs.h"

namespace msol::train {

EvalResult evaluate(models::HierarchicalPolicyImpl& policy, const envs::TaskFamily& family, envs::Phase phase,
                    int episodes_per_task, uint64_t seed, uint64_t stream, ActOptions options) {
  torch::NoGradGuard no_grad;
  options.greedy = true;
  envs::VecEnv env(family, phase, episodes_per_task, seed, stream);
  env.reset();
  const int n = env.num_envs();
  const double optimum = baseline::optimal_start_return(env);
  const int m = policy.config().num_options;
  std::vector<double> returns(size_t(n), 0.0);
  std::vector<char> finished(size_t(n), 0);
  torch::Tensor z_prev = torch::full({n}, m, torch::kInt64);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(seed);  // unused when greedy, kept for the API
  double terminations = 0.0, decisions = 0.0;
  int remaining = n;
  while (remaining > 0) {
    const torch::Tensor start = flags_view(env.episode_start(), n);
    z_prev = torch::where(start > 0.5, torch::full_like(z_prev, m), z_prev);
    models::PolicyPass pass(policy, obs_view(env));
    const Decision d = decide(pass, z_prev, start, options, gen);
    const torch::Tensor a = d.a.contiguous();
    const auto* b = d.b.contiguous().data_ptr<float>();
    const auto* mask = d.mask.contiguous().data_ptr<float>();
    for (int i = 0; i < n; ++i) {
      if (finished[size_t(i)] || mask[i] == 0.0f) continue;
      terminations += b[i];
      decisions += 1.0;
    }
    env.step(a.data_ptr<int64_t>());
    for (int i = 0; i < n; ++i) {
      if (finished[size_t(i)]) continue;
      returns[size_t(i)] += env.rewards()[i];
      if (env.terminated()[i] || env.truncated()[i]) {
        finished[size_t(i)] = 1;
        --remaining;
      }
    }
    z_prev = d.z;
  }
  EvalResult r;
  r.task_returns.assign(size_t(env.num_tasks()), 0.0);
  for (int i = 0; i < n; ++i) r.task_returns[size_t(env.task_of(i))] += returns[size_t(i)] / episodes_per_task;
  for (double t : r.task_returns) r.mean_return += t / double(r.task_returns.size());
  r.termination_rate = decisions > 0 ? terminations / decisions : 0.0;
  r.optimal_return = optimum;
  return r;
}

}  // namespace msol::train
