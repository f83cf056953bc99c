// The batched engine's stepping loop, bookkeeping and state save/restore.
#include "envs/vec_env.h"

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace msol::envs {

uint64_t derive_seed(uint64_t run_seed, uint64_t stream) {
  auto splitmix = [](uint64_t z) {
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  return splitmix(splitmix(run_seed) ^ (stream * 0xd1342543de82ef95ULL + 1));
}

std::string action_violation(const EnvSpec& spec, const float* action) {
  for (int j = 0; j < spec.action_dim; ++j) {
    const float a = action[j];
    if (!std::isfinite(a)) return fmt::format("component {} = {} is not finite", j, a);
    const float lo = spec.action_low[size_t(j)], hi = spec.action_high[size_t(j)];
    if (!(a >= lo && a <= hi)) return fmt::format("component {} = {} is outside [{}, {}]", j, a, lo, hi);
  }
  return "";
}

VecEnv::VecEnv(const TaskFamily& family, Phase phase, int envs_per_task, uint64_t seed, uint64_t stream,
               int first_task, int task_count) {
  if (envs_per_task < 1) throw std::invalid_argument("envs_per_task must be at least 1");
  const int tasks = int(family.tasks(phase).size());
  const int end = task_count < 0 ? tasks : first_task + task_count;
  if (first_task < 0 || end > tasks || end <= first_task)
    throw std::invalid_argument(fmt::format("VecEnv: tasks {}..{} are not a range of the {} tasks", first_task, end - 1, tasks));
  for (int t = first_task; t < end; ++t)
    for (int e = 0; e < envs_per_task; ++e) envs_.push_back(family.make_env(t, phase));
  envs_per_task_ = envs_per_task;
  init(seed, stream, size_t(first_task) * size_t(envs_per_task));
}

VecEnv::VecEnv(std::vector<std::unique_ptr<Env>> envs, int envs_per_task, uint64_t seed, uint64_t stream)
    : envs_(std::move(envs)), envs_per_task_(envs_per_task) {
  if (envs_per_task < 1 || envs_.empty() || envs_.size() % size_t(envs_per_task) != 0)
    throw std::invalid_argument("VecEnv: number of envs must be a positive multiple of envs_per_task");
  init(seed, stream);
}

void VecEnv::init(uint64_t seed, uint64_t stream, size_t first_env) {
  spec_ = envs_[0]->spec();
  for (const auto& e : envs_) {
    const EnvSpec& s = e->spec();
    if (s.obs_dim != spec_.obs_dim || s.obs_active != spec_.obs_active || s.num_actions != spec_.num_actions ||
        s.action_dim != spec_.action_dim || s.action_low != spec_.action_low || s.action_high != spec_.action_high)
      throw std::invalid_argument("VecEnv: all environments must share one spec");
  }
  const size_t n = envs_.size();
  num_tasks_ = int(n) / envs_per_task_;
  for (size_t i = 0; i < n; ++i) rngs_.emplace_back(derive_seed(seed, (stream << 32) + first_env + i));
  if (one_hot()) {
    obs_index_.assign(n * size_t(spec_.obs_active), 0);
    final_obs_index_.assign(n * size_t(spec_.obs_active), 0);
  } else {
    obs_.assign(n * size_t(spec_.obs_dim), 0.0f);
    final_obs_.assign(n * size_t(spec_.obs_dim), 0.0f);
  }
  rewards_.assign(n, 0.0f);
  terminated_.assign(n, 0);
  truncated_.assign(n, 0);
  episode_start_.assign(n, 1);
  running_return_.assign(n, 0.0);
  last_return_.assign(n, std::numeric_limits<double>::quiet_NaN());
  stats_.assign(size_t(num_tasks_), TaskEpisodeStats{});
}

void VecEnv::write_obs(int i) {
  if (one_hot())
    envs_[size_t(i)]->write_obs_index(&obs_index_[size_t(i) * size_t(spec_.obs_active)]);
  else
    envs_[size_t(i)]->write_obs(&obs_[size_t(i) * size_t(spec_.obs_dim)]);
}

void VecEnv::reset() {
  for (int i = 0; i < num_envs(); ++i) {
    envs_[size_t(i)]->reset(rngs_[size_t(i)]);
    write_obs(i);
    episode_start_[size_t(i)] = 1;
    running_return_[size_t(i)] = 0.0;
  }
}

void VecEnv::step(const int64_t* actions) {
  if (continuous())
    throw std::logic_error(fmt::format("VecEnv: these envs take {} floats per action; step with float actions",
                                       spec_.action_dim));
  for (size_t i = 0; i < envs_.size(); ++i) record_outcome(i, envs_[i]->step(int(actions[i]), rngs_[i]));
}

void VecEnv::step(const float* actions) {
  if (!continuous())
    throw std::logic_error(fmt::format("VecEnv: these envs take one of {} discrete actions; step with int64 actions",
                                       spec_.num_actions));
  const size_t d = size_t(spec_.action_dim);
  for (size_t i = 0; i < envs_.size(); ++i) {
    const std::string why = action_violation(spec_, actions + i * d);
    if (!why.empty()) throw std::invalid_argument(fmt::format("action of env {}: {}", i, why));
  }
  for (size_t i = 0; i < envs_.size(); ++i) record_outcome(i, envs_[i]->step_continuous(actions + i * d, rngs_[i]));
}

// The bookkeeping of one env's step: results, episode statistics, autoreset, the next observation.
inline void VecEnv::record_outcome(size_t i, const StepOutcome& out) {
  const size_t k = size_t(one_hot() ? spec_.obs_active : spec_.obs_dim);
  Env& e = *envs_[i];
  rewards_[i] = out.reward;
  terminated_[i] = out.terminated;
  truncated_[i] = out.truncated;
  running_return_[i] += out.reward;
  const bool done = out.terminated || out.truncated;
  episode_start_[i] = done;
  if (done) {
    if (one_hot())
      e.write_obs_index(&final_obs_index_[i * k]);
    else
      e.write_obs(&final_obs_[i * k]);
    TaskEpisodeStats& s = stats_[i / size_t(envs_per_task_)];
    ++s.episodes;
    s.return_sum += running_return_[i];
    s.length_sum += e.elapsed_steps();
    last_return_[i] = running_return_[i];
    running_return_[i] = 0.0;
    e.reset(rngs_[i]);
  }
  if (one_hot())
    e.write_obs_index(&obs_index_[i * k]);
  else
    e.write_obs(&obs_[i * k]);
}

void VecEnv::write_dense_obs(float* out) const {
  for (size_t i = 0; i < envs_.size(); ++i) envs_[i]->write_obs(out + i * size_t(spec_.obs_dim));
}

void VecEnv::write_dense_final_obs(int env, float* out) const {
  const size_t d = size_t(spec_.obs_dim), i = size_t(env);
  if (!one_hot()) {
    std::memcpy(out, &final_obs_[i * d], d * sizeof(float));
    return;
  }
  std::memset(out, 0, d * sizeof(float));
  const size_t k = size_t(spec_.obs_active);
  for (size_t h = 0; h < k; ++h) out[size_t(final_obs_index_[i * k + h])] = 1.0f;
}

std::vector<TaskEpisodeStats> VecEnv::take_stats() {
  std::vector<TaskEpisodeStats> out(static_cast<size_t>(num_tasks_));
  out.swap(stats_);
  return out;
}

VecEnv::State VecEnv::save_state() const {
  State s;
  for (size_t i = 0; i < envs_.size(); ++i) {
    s.env_states.push_back(envs_[i]->save_state());
    std::ostringstream os;
    os << rngs_[i];
    s.rngs.push_back(os.str());
  }
  s.running_return = running_return_;
  s.last_return = last_return_;
  s.stats = stats_;
  s.episode_start = episode_start_;
  return s;
}

void VecEnv::load_state(const State& s) {
  const size_t n = envs_.size();
  if (s.env_states.size() != n || s.rngs.size() != n || s.running_return.size() != n || s.last_return.size() != n ||
      s.stats.size() != size_t(num_tasks_) || s.episode_start.size() != n)
    throw std::invalid_argument(fmt::format("engine state is for {} envs, this engine has {}", s.env_states.size(), n));
  // All or nothing: a bad entry leaves the engine as it was.
  std::vector<Rng> rngs(n);
  for (size_t i = 0; i < n; ++i) {
    std::istringstream is(s.rngs[i]);
    is >> rngs[i];
    if (!is) throw std::invalid_argument(fmt::format("engine state: RNG of env {} is unreadable", i));
  }
  std::vector<std::vector<double>> previous;
  for (const auto& e : envs_) previous.push_back(e->save_state());
  size_t loaded = 0;
  try {
    for (; loaded < n; ++loaded) envs_[loaded]->load_state(s.env_states[loaded]);
  } catch (const std::invalid_argument& e) {
    for (size_t i = 0; i < loaded; ++i) envs_[i]->load_state(previous[i]);
    throw std::invalid_argument(fmt::format("engine state of env {}: {}", loaded, e.what()));
  }
  rngs_ = std::move(rngs);
  for (size_t i = 0; i < n; ++i) write_obs(int(i));
  running_return_ = s.running_return;
  last_return_ = s.last_return;
  stats_ = s.stats;
  episode_start_ = s.episode_start;
}

}  // namespace msol::envs
