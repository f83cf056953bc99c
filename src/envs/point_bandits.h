// point-bandits: Moving Bandits (moving_bandits.h) on a MuJoCo point mass (assets/point_mass.xml). Two goals are
// drawn anew every episode, uniformly in the square [-1, 1]^2; the mass starts at rest at the origin; reward 1 for
// each step that ends within 0.25 of the correct goal (the task, not observed). The arena, radius and top speed
// are the discrete family's scaled by 1/200 (400 -> 2, 50 -> 0.25, 20 per step -> about 0.1 per step).
//
// Parameters (PointBanditsConfig)
//   correct_goal  0 or 1: the task
//   time_limit    steps per episode (default 50); the episode never terminates
//   frame_skip    physics steps per step (5 x 0.02 s = 0.1 s)
// Observation (8 floats): position x, y; velocity vx, vy; goal 0 x, y; goal 1 x, y.
// Action (2 floats in [-1, 1]): the force along x and y, in newtons.
// Reference: reference_return(), the return of a scripted controller (reference_action) from the current state.
#pragma once

#include <memory>

#include "envs/mujoco_env.h"
#include "envs/task_family.h"

namespace msol::envs {

struct PointBanditsConfig {
  int correct_goal = 0;
  int time_limit = 50;
  int frame_skip = 5;
};

class PointBanditsEnv final : public MujocoEnv {
 public:
  static constexpr double kArenaHalf = 1.0;
  static constexpr double kRadius = 0.25;
  static constexpr int kObsDim = 8;

  PointBanditsEnv(MjModelPtr model, PointBanditsConfig config);
  void write_obs(float* out) const override;
  ReadableState readable_state() const override;
  std::string render() const override;

  const PointBanditsConfig& config() const { return config_; }
  // Coordinate `axis` (0 x, 1 y) of goal g.
  double goal(int g, int axis) const { return goals_[g][axis]; }
  void set_goals(double g0x, double g0y, double g1x, double g1y);
  // The scripted controller: a force towards the correct goal, damped by the velocity, clipped to [-1, 1].
  void reference_action(float* out) const;
  // The return of the scripted controller from here to the time limit (simulated on a copy of this env).
  double reference_return() const;

 private:
  void start_episode(Rng& rng) override;
  StepOutcome score(const std::vector<double>& qpos_before, const float* action) override;
  void write_task_state(double* out) const override;
  void read_task_state(const double* in) override;

  PointBanditsConfig config_;
  double goals_[2][2] = {{0, 0}, {0, 0}};
};

// The family: FamilySettings time_limit and bandit_tasks (tasks goal0-0, goal1-1, goal0-2, ... as moving-bandits).
std::unique_ptr<TaskFamily> make_point_bandits_family(const FamilySettings& settings);

// Settings a MuJoCo family does not read must stay at their defaults (shift, split, plus_action, scramble):
// std::invalid_argument naming the first one that is not.
void check_mujoco_settings(const std::string& family, const FamilySettings& settings);

}  // namespace msol::envs
