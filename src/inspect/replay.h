// Replays episodes of a trained MSOL, Distral or flat run step by step (what `msol watch` shows): the policy of
// the run's checkpoint of one phase, greedy or sampled, on one task, with the active option, the moments the
// previous option terminates and the master chooses, and the reward so far. Runs on a continuous family (MuJoCo)
// replay their Gaussian policies: each step's action is then a vector of floats within the family's bounds.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "envs/env.h"

namespace msol::train {

struct ReplayOptions {
  std::string run_dir;
  std::string task;   // a task name of the phase; empty: its first task
  std::string phase;  // "train" (the training tasks) | "test" (transfer tasks) | "": train if the run has it
  uint64_t seed = 1;  // start states (and samples with `sampled`)
  bool sampled = false;  // sample b, z and a instead of argmax (the evaluation's choice)
};

// One step of the watched episode: the decision taken on the state before it, and what followed.
struct ReplayStep {
  int t = 0;  // from 1
  int action = 0;                  // discrete actions
  std::vector<float> force;        // continuous actions: the action vector (action_dim floats); empty otherwise
  double reward = 0.0, return_so_far = 0.0;
  int option = 0;                  // the active option's index (>= options: a primitive action, see `primitive`)
  bool primitive = false;          // hard options + primitives: the master chose a primitive action for one step
  bool terminated_option = false;  // the previous option of this episode terminated at this step
  bool master_chose = false;       // the master chose at this step (after a termination, and at the first step)
  bool terminated = false, truncated = false;  // the episode ended with this step
  std::string frame;               // the environment's rendering after the step
  envs::ReadableState state;       // its readable state after the step
};

class Replay {
 public:
  // Throws std::invalid_argument or std::runtime_error with one line: a missing run directory or checkpoint, an
  // unknown task or phase, a run of another method.
  explicit Replay(const ReplayOptions& options);
  ~Replay();
  Replay(const Replay&) = delete;
  Replay& operator=(const Replay&) = delete;

  const std::string& algo() const;
  const std::string& family() const;
  const std::string& task() const;
  const std::string& phase() const;       // "train" | "test"
  const std::string& checkpoint() const;  // the file replayed
  int options() const;                    // 1 for Distral and flat
  bool hierarchical() const;
  bool continuous() const;                // actions are float vectors (ReplayStep::force)
  const std::vector<std::string>& action_names() const;  // discrete actions' names; empty for continuous ones
  // The letter of an option ('A', 'B', ...), or the action name of a primitive.
  std::string option_label(int option) const;

  // The watched env at the start of its current episode: its rendering and readable state.
  std::string frame() const;
  envs::ReadableState state() const;
  // One step of the watched episode (after one that ended the episode, the next step starts a new one).
  ReplayStep step();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace msol::train
