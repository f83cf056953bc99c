// The batched environment engine: N environments for T tasks (contiguous by task), automatic reset,
// per-environment RNG from (run seed, env index), results in preallocated contiguous buffers, and per-task
// statistics of finished episodes.
//
// After step(), obs buffers hold the observation the learner acts on next: for an env whose episode ended
// this step, that is the first observation of its new episode (episode_start() = 1), and the last
// observation of the ended episode is in final_obs*() (used to bootstrap on truncation).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "envs/env.h"
#include "envs/task_family.h"

namespace msol::envs {

// Finished-episode statistics of one task since the last take_stats().
struct TaskEpisodeStats {
  int64_t episodes = 0;
  double return_sum = 0.0;
  double length_sum = 0.0;
  double mean_return() const { return episodes ? return_sum / double(episodes) : 0.0; }
  double mean_length() const { return episodes ? length_sum / double(episodes) : 0.0; }
};

class VecEnv {
 public:
  // `stream` separates independent engines of one run (training, evaluation, ...): env i draws from
  // derive_seed(seed, stream * 2^32 + i). With task_count >= 0, only tasks first_task .. first_task+task_count-1
  // (one rank of a run across processes): env i is then the run's env first_task*envs_per_task + i, seeded so.
  VecEnv(const TaskFamily& family, Phase phase, int envs_per_task, uint64_t seed, uint64_t stream = 0,
         int first_task = 0, int task_count = -1);
  // Builds from explicit environments, one task per env group of envs_per_task.
  VecEnv(std::vector<std::unique_ptr<Env>> envs, int envs_per_task, uint64_t seed, uint64_t stream = 0);

  int num_envs() const { return int(envs_.size()); }
  int num_tasks() const { return num_tasks_; }
  int envs_per_task() const { return envs_per_task_; }
  int task_of(int env) const { return env / envs_per_task_; }
  const EnvSpec& spec() const { return spec_; }
  bool one_hot() const { return spec_.obs_active > 0; }

  bool continuous() const { return spec_.continuous(); }

  void reset();                          // resets every env
  void step(const int64_t* actions);     // discrete: one action per env; auto-resets ended envs
  // Continuous: [num_envs, action_dim] floats, row-major. Every action is checked (action_violation) before any
  // env moves: a bad one throws std::invalid_argument naming the env, the component and the value, and leaves
  // the engine as it was. Same bookkeeping and autoreset as the discrete step. An env that fails while stepping
  // (a MuJoCo instability, std::runtime_error) stops the batch there: the run is meant to stop with it.
  void step(const float* actions);

  // [num_envs, obs_active] for one-hot envs; [num_envs, obs_dim] for dense envs.
  const int64_t* obs_index() const { return obs_index_.data(); }
  const float* obs() const { return obs_.data(); }
  const int64_t* final_obs_index() const { return final_obs_index_.data(); }
  const float* final_obs() const { return final_obs_.data(); }
  const float* rewards() const { return rewards_.data(); }
  const uint8_t* terminated() const { return terminated_.data(); }
  const uint8_t* truncated() const { return truncated_.data(); }
  const uint8_t* episode_start() const { return episode_start_.data(); }
  // Dense observations of every env (also for one-hot envs), [num_envs, obs_dim].
  void write_dense_obs(float* out) const;
  // The dense last observation (obs_dim floats) of env's episode that ended at the last step: the one-hot
  // expansion of final_obs_index() for one-hot envs, else a copy of final_obs(). Stale for an env whose
  // episode did not end at the last step.
  void write_dense_final_obs(int env, float* out) const;

  // Return of the most recent finished episode of each env (NaN before the first).
  const std::vector<double>& last_returns() const { return last_return_; }
  std::vector<TaskEpisodeStats> take_stats();

  Env& env(int i) { return *envs_[size_t(i)]; }
  const Env& env(int i) const { return *envs_[size_t(i)]; }

  // Full engine state (env states, RNG streams, running returns, stats) for checkpoints.
  struct State {
    std::vector<std::vector<double>> env_states;
    std::vector<std::string> rngs;
    std::vector<double> running_return, last_return;
    std::vector<TaskEpisodeStats> stats;
    std::vector<uint8_t> episode_start;
  };
  State save_state() const;
  void load_state(const State& state);  // throws std::invalid_argument on a mismatch

 private:
  void init(uint64_t seed, uint64_t stream, size_t first_env = 0);
  void write_obs(int i);
  void record_outcome(size_t i, const StepOutcome& out);

  std::vector<std::unique_ptr<Env>> envs_;
  std::vector<Rng> rngs_;
  EnvSpec spec_;
  int num_tasks_ = 0, envs_per_task_ = 1;
  std::vector<int64_t> obs_index_, final_obs_index_;
  std::vector<float> obs_, final_obs_, rewards_;
  std::vector<uint8_t> terminated_, truncated_, episode_start_;
  std::vector<double> running_return_, last_return_;
  std::vector<TaskEpisodeStats> stats_;
};

}  // namespace msol::envs
