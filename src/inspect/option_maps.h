// What each option of a trained run does where (paper Fig. 3): on a grid family, for every walkable cell, with
// and without the passenger, the option's most likely action and its probability, and the probability that the
// option terminates there; on Moving Bandits, where each option's policy leads from the start. The priors (the
// shared options) by default, or one task's posteriors.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace msol::train {

struct OptionMapRequest {
  std::string run_dir;
  std::string phase = "train";  // "train": the trained options (train-final); "transfer": transfer-final
  int task = -1;                // -1: the priors p^L, p^T; else this task's posteriors q^L, q^T
};

struct OptionCell {
  int option = 0;
  bool passenger = false;
  int x = 0, y = 0;
  int action = 0;            // argmax_a of the option's action distribution
  double action_prob = 0.0;  // its probability
  double termination = 0.0;  // probability of b = 1 when this option was the previous one
};

// One start of a family without a grid (Moving Bandits, the MuJoCo bodies): the goals (bandit families) and, per
// option, the positions visited following its most likely action; with continuous actions also one episode of the
// whole greedy policy of a task (master, terminations, options) and the option it ran at each step.
struct OptionPathLayout {
  bool has_goals = true;
  std::pair<double, double> goals[2];
  std::vector<std::vector<std::pair<double, double>>> paths;  // [option][step]
  std::vector<std::pair<double, double>> master_path;         // [step]; empty for discrete families
  std::vector<int> master_options;                            // the option of each step of master_path after the first
};

struct OptionMaps {
  std::string family, policy;  // policy: "priors" or "task <name> posteriors"
  std::string checkpoint;
  int num_options = 0;
  std::vector<std::string> action_names;
  // Grid families: the map (rows of '#', '.', landmark letters, border included) and one cell per option,
  // passenger and walkable cell.
  std::vector<std::string> map_rows;
  std::vector<OptionCell> cells;
  // Moving Bandits and the MuJoCo families.
  std::vector<OptionPathLayout> layouts;
  std::string master_task;  // the task whose master ran master_path
  double goal_radius = 0.0;  // the reward disc around a goal, in the positions' units
};

// Throws std::runtime_error naming the problem (no such run, not an MSOL/Distral run, a task out of range).
OptionMaps option_maps(const OptionMapRequest& request);

// Writes option-maps.csv (or option-paths.csv) and option-maps.json into dir.
void write_option_maps(const OptionMaps& maps, const std::string& dir);

}  // namespace msol::train
