// Task families: a named family gives the task list of the training and the test (transfer) phase and builds
// the environment of task k. Variants are settings, not new families.
//
// Families
//   taxi              Taxi on the small 8x8 map, 12 tasks (pickup-dropoff pairs)
//   taxi-directional  Directional Taxi on the small map
//   taxi-large        Taxi on the large 10x10 map
//   moving-bandits    Moving Bandits; a task is the index of the correct goal
//
// Settings (FamilySettings)
//   shift            0|1|2: landmarks of the test phase moved by that many cells (taxi families)
//   split            "all" (train and test on all 12 tasks) | "gen" (train 8, test the 4 held out)
//   plus_action      one-hot of the last action appended to the observation
//   scramble         directional taxi: probability an action is ignored and rot re-drawn
//   time_limit       episode length limit (default 50)
//   bandit_tasks     number of Moving Bandits tasks per phase (default 10, goals alternate 0,1,0,...)
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "envs/env.h"

namespace msol::envs {

enum class Phase { Train, Test };
const char* phase_name(Phase p);

struct FamilySettings {
  int shift = 0;
  std::string split = "all";
  bool plus_action = false;
  double scramble = 0.0;
  int time_limit = 50;
  int bandit_tasks = 10;
};

class TaskFamily {
 public:
  virtual ~TaskFamily() = default;
  virtual const std::string& name() const = 0;
  virtual const EnvSpec& spec() const = 0;
  virtual std::vector<std::string> tasks(Phase phase) const = 0;
  // Builds the environment of task `task` (an index into tasks(phase)).
  virtual std::unique_ptr<Env> make_env(int task, Phase phase) const = 0;
  // A one-line description for `msol envs`.
  virtual std::string description() const = 0;
};

// Builds a family by name; throws std::invalid_argument naming the problem (unknown family, with the list of
// known ones; a setting out of range, with what is allowed).
std::unique_ptr<TaskFamily> make_family(const std::string& name, const FamilySettings& settings = {});
std::vector<std::string> family_names();

}  // namespace msol::envs
