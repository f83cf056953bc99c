// Task families: a named family gives the task list of the training and the test (transfer) phase and builds
// the environment of task k. Variants are settings, not new families.
//
// What a family provides (everything a front end or a learner needs to know about its environments, so that
// nobody outside src/envs/ has to dynamic_cast to a concrete Env):
//   name, spec, tasks(phase), make_env(task, phase), description   what the family is and builds
//   optimal_return(env), optimal_start_return(engine)              oracle return (NaN where there is none)
//   floor_return()                                                 the return of never succeeding (score 0)
//   action_names, play_keys, key_hints                              action meaning and `msol play` keys
//   state_violation(env, phase), outcome_violation(outcome)         invariants, for conformance tests
//   grid_map(phase), place(env, cell, passenger, rot)               grid families: policy pictures per cell
//   goal_radius()                                                  bandit families: the reward disc (pictures)
// Families are listed once, in the registry table of task_family.cpp (family_names() and make_family come
// from it); docs/ENVIRONMENTS.md says how to add one.
//
// Families
//   taxi              Taxi on the small 8x8 map, 12 tasks (pickup-dropoff pairs)
//   taxi-directional  Directional Taxi on the small map
//   taxi-large        Taxi on the large 10x10 map
//   moving-bandits    Moving Bandits; a task is the index of the correct goal
//   point-bandits     Moving Bandits on a MuJoCo point mass, 2-D force actions (point_bandits.h)
//   ant-movement      MuJoCo quadruped, 4 tasks: move along +x, -x, +y, -y; 8 motor actions (ant.h)
//   ant-bandits       MuJoCo quadruped, two goals, one pays; tasks as moving-bandits (ant.h)
//   ant               MuJoCo's standard ant (Gymnasium Ant-v4): run along +x, 1000-step episodes (standard_ant.h)
// The MuJoCo families have continuous actions (EnvSpec::continuous(): action_dim floats within bounds, stepped
// with Env::step_continuous and VecEnv::step(const float*)); their action_names() name the components, they have
// no play keys, and their models are loaded (envs/mujoco_model.h) when the first env is made.
//
// Settings (FamilySettings)
//   shift            0|1|2: landmarks of the test phase moved by that many cells (taxi families)
//   split            "all" (train and test on all 12 tasks) | "gen" (train 8, test the 4 held out)
//   plus_action      one-hot of the last action appended to the observation
//   scramble         directional taxi: probability an action is ignored and rot re-drawn
//   time_limit       episode length limit; 0 (the default): the family's own, 50 (the ant: 1000)
//   bandit_tasks     number of Moving Bandits tasks per phase (default 10, goals alternate 0,1,0,...); also
//                    point-bandits and ant-bandits
// The MuJoCo families refuse shift, split, scramble and plus_action other than their defaults.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "envs/env.h"

namespace msol::envs {

class VecEnv;
class GridMap;
struct Cell;

enum class Phase { Train, Test };
const char* phase_name(Phase p);

// One key of `msol play` and the action it plays (the player's arrow keys arrive as w/s/d/a).
struct KeyBinding {
  char key;
  int action;
};

struct FamilySettings {
  int shift = 0;
  std::string split = "all";
  bool plus_action = false;
  double scramble = 0.0;
  int time_limit = 0;  // 0: default_time_limit(family)
  int bandit_tasks = 10;
};

// The bandit families' tasks (moving-bandits, point-bandits, ant-bandits): "goal0-0", "goal1-1", "goal0-2", ...,
// task k's correct goal being k % 2.
std::vector<std::string> bandit_task_names(int tasks);
// Task `task`'s correct goal; std::out_of_range naming `family` when the task is not in [0, tasks).
int bandit_task_goal(const std::string& family, int task, int tasks);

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

  // The return of an optimal policy from env's current state, env being one this family built (a family with
  // an oracle throws std::invalid_argument for another family's env); quiet NaN when the family has no oracle
  // (Taxi and taxi-large have one, envs/taxi_oracle.h, and Moving Bandits, MovingBanditsEnv::optimal_return;
  // Directional Taxi has none).
  virtual double optimal_return(const Env& env) const = 0;
  // The mean of optimal_return over the engine's envs, summed as sum_i optimal_return(env i) / n in env order
  // (the evaluation's "optimum" column); NaN if the family has no oracle. The engine's envs must be this
  // family's (e.g. VecEnv(family, phase, ...)).
  double optimal_start_return(const VecEnv& engine) const;
  // The return of an episode that never succeeds, to the time limit: the floor of a normalised score (0 at the
  // floor, 1 at the optimum). Taxi families: -0.1 per step over the time limit (-5 at 50 steps); Moving
  // Bandits: 0 (never near the correct goal).
  virtual double floor_return() const = 0;

  // The name of each action, indexed by action number (size spec().num_actions); for continuous actions the
  // name of each component (size spec().action_dim).
  virtual std::vector<std::string> action_names() const = 0;
  // The family's own keys of `msol play`. Digits (action number), '.' (noop) and q (quit) are generic and
  // handled by the command, so no binding uses them; arrows arrive as w (up), s (down), d (right), a (left).
  virtual std::vector<KeyBinding> play_keys() const = 0;
  // One line describing play_keys(), e.g. "w/s/d/a or arrows: up/down/right/left; space or p: pickup/dropoff".
  virtual std::string key_hints() const = 0;

  // What the family guarantees, for conformance tests: an empty string if env's current state (an env of this
  // family in phase `phase`) keeps every invariant, else a description of the first broken one.
  virtual std::string state_violation(const Env& env, Phase phase) const = 0;
  // The same for the outcome of one step (which rewards are possible, which of them terminate).
  virtual std::string outcome_violation(const StepOutcome& out) const = 0;
  // Whether an episode can end by termination, not only by truncation at the time limit.
  virtual bool can_terminate() const = 0;

  // Grid families (the Taxi ones): the map of a phase's tasks (nullptr for a family without a grid), and
  // `place`, which puts an env this family built on `cell`, with or without the passenger, facing `rot`
  // (Directional Taxi), at the start of an episode: what a picture of a policy per cell needs. place throws
  // std::invalid_argument for a family without a grid or a cell that is not walkable.
  virtual const GridMap* grid_map(Phase /*phase*/) const { return nullptr; }
  virtual void place(Env& env, const Cell& cell, bool passenger, int rot) const;
  // Families whose tasks pay within a disc around a goal (the bandit ones, goals in readable_state as g0x, g0y,
  // g1x, g1y): its radius in the positions' units; 0 for the others.
  virtual double goal_radius() const { return 0.0; }
};

// Builds a family by name (one of family_names()); throws std::invalid_argument naming the problem (unknown
// family, with the list of known ones; a setting out of range, with what is allowed).
std::unique_ptr<TaskFamily> make_family(const std::string& name, const FamilySettings& settings = {});
// The names of the registry, in its order.
std::vector<std::string> family_names();
// A family's episode length when env.time_limit is 0 (50; the standard ant 1000); std::invalid_argument for an
// unknown name.
int default_time_limit(const std::string& family);

}  // namespace msol::envs
