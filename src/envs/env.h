// The environment interface: a spec, reset, step with terminated/truncated kept apart, a text rendering.
// Environments know nothing of torch or learning; batching lives once in VecEnv (vec_env.h).
#pragma once

#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace msol::envs {

using Rng = std::mt19937_64;

// What a learner needs to know about an environment's observations and actions.
// One-hot environments (obs_active > 0) expose the indices of the hot entries of the observation
// vector, so that models may look up embedding rows instead of multiplying a one-hot.
// Actions are either discrete (num_actions > 0: one integer per step) or continuous (action_dim > 0: that many
// floats per step, component j within [action_low[j], action_high[j]]); never both.
struct EnvSpec {
  int obs_dim = 0;        // length of the dense observation vector
  int obs_active = 0;     // number of hot entries of a one-hot observation; 0 for dense observations
  int num_actions = 0;    // discrete actions; 0 for a continuous action space
  int time_limit = 0;     // steps after which an episode is truncated
  int action_dim = 0;     // floats per continuous action; 0 for a discrete action space
  std::vector<float> action_low, action_high;  // continuous: the bounds of each component (action_dim each)
  bool continuous() const { return action_dim > 0; }
};

// Why a continuous action (spec.action_dim floats) is refused: empty if every component is finite and within
// its bounds, else e.g. "component 1 = nan is not finite" or "component 0 = 1.5 is outside [-1, 1]".
std::string action_violation(const EnvSpec& spec, const float* action);

struct StepOutcome {
  float reward = 0.0f;
  bool terminated = false;  // the MDP ended (e.g. successful dropoff)
  bool truncated = false;   // the time limit was hit; the state is not terminal
};

// Readable state: named numbers for JSON output and tests ("x", "y", "passenger", ...).
using ReadableState = std::vector<std::pair<std::string, double>>;

class Env {
 public:
  virtual ~Env() = default;
  virtual const EnvSpec& spec() const = 0;
  // Starts a new episode; the environment draws its start state from rng.
  virtual void reset(Rng& rng) = 0;
  virtual StepOutcome step(int action, Rng& rng) = 0;
  // One step of a continuous env (spec().continuous()): spec().action_dim floats, which must pass
  // action_violation (std::invalid_argument otherwise, the env unchanged). Discrete envs throw std::logic_error;
  // continuous ones throw it from step(int).
  virtual StepOutcome step_continuous(const float* /*action*/, Rng& /*rng*/) {
    throw std::logic_error("this environment has discrete actions; use step(int)");
  }
  // Writes spec().obs_active indices into out (one-hot environments only).
  virtual void write_obs_index(int64_t* out) const = 0;
  // Writes spec().obs_dim floats into out (every environment).
  virtual void write_obs(float* out) const = 0;
  virtual ReadableState readable_state() const = 0;
  virtual std::string render() const = 0;
  // The full dynamic state (including the step counter), for checkpoints: load_state(save_state())
  // continues the episode exactly. load_state throws std::invalid_argument on a wrong-sized state.
  virtual std::vector<double> save_state() const = 0;
  virtual void load_state(const std::vector<double>& state) = 0;
  int elapsed_steps() const { return elapsed_; }

 protected:
  int elapsed_ = 0;
};

// Derives the seed of environment env_index of a run from the run seed (splitmix64 of both), so that
// neighbouring indices and seeds give unrelated streams.
uint64_t derive_seed(uint64_t run_seed, uint64_t stream);

}  // namespace msol::envs
