// The standard MuJoCo ant (assets/ant_v4.xml), with Gymnasium Ant-v4's episode, reward, health rule and reset
// noise: the model that PPO, SAC and the RL Zoo report on, so that a return here can be read against theirs.
//   ant   1 task, "+x" in both phases: reward = the torso's x velocity + 1 per step (healthy reward)
//         - 0.5 x |action|^2 (control cost); no contact cost (Ant-v4's default)
// The episode ends (terminated) when the torso's height leaves [0.2, 1.0] or the state is not finite (MuJoCo's
// instability is an error here, as for every MuJoCo family); it is truncated after env.time_limit steps (the
// family's own default: 1000). Each step holds the action for 5 physics steps of 0.01 s (RK4): 0.05 s.
// Reset: the model's reference pose (torso at height 0.75, joints at 0) + U(-0.1, 0.1) on all 15 qpos values,
// and 0.1 x N(0, 1) on all 14 qvel values.
//
// Parameters (StandardAntConfig)
//   direction    unit vector in the floor plane the speed is measured along (+x: 1, 0)
//   time_limit   steps per episode (1000)
//   frame_skip   physics steps per step (5)
// Observation (27 floats): qpos without the torso's x, y (z, orientation quaternion w x y z, 8 joint angles
//   hip, ankle for legs 1-4), then qvel (torso linear and angular velocity, 8 joint speeds).
// Action (8 floats in [-1, 1]): the motors in the published order: hip 4, ankle 4, hip 1, ankle 1, hip 2,
//   ankle 2, hip 3, ankle 3.
// readable_state() adds the floor-plane position of every leg's hip, knee and foot (`msol watch --json`: the
//   body drawings of scripts/plot_ant_body.py).
//
//   ant-directions   the same ant on locomotion tasks for options (Gymnasium Ant-v4's model, health rule and
//         reset unchanged). Training tasks +x, -x, +y, -y: reward = speed along the direction + 1 - control
//         cost, as `ant`. Test tasks: the four diagonals +x+y, -x+y, -x-y, +x-y (the same reward along the unit
//         diagonal), and goal0, goal1: two goals drawn every episode kGoalDistance from the start, at a uniform
//         angle and the second 90-270 degrees from the first; reward = the speed towards the correct goal (the
//         task, not observed: the rate at which the torso's distance to it falls) + 1 - control cost.
//         Observation 33 for every task (one network serves both phases): the 27 above, then the torso's x, y,
//         goal 0's x, y and goal 1's x, y (goals are drawn for the direction tasks too and mean nothing there).
#pragma once

#include <array>
#include <memory>

#include "envs/mujoco_env.h"
#include "envs/task_family.h"

namespace msol::envs {

struct StandardAntConfig {
  double direction[2] = {1.0, 0.0};
  int time_limit = 1000;
  int frame_skip = 5;
  bool observe_goals = false;  // ant-directions: the 33 observations, goals drawn every episode
  int correct_goal = -1;       // -1: the reward is the speed along `direction`; 0 or 1: towards that goal
};

class StandardAntEnv final : public MujocoEnv {
 public:
  static constexpr int kNq = 15, kNv = 14, kNu = 8, kObsDim = 27, kGoalObsDim = 33;
  static constexpr double kGoalDistance = 4.0;
  static constexpr double kHealthyReward = 1.0, kControlCost = 0.5;
  static constexpr double kHealthyZLow = 0.2, kHealthyZHigh = 1.0;
  static constexpr double kPositionNoise = 0.1, kVelocityNoise = 0.1;
  static constexpr int kDefaultTimeLimit = 1000;

  StandardAntEnv(MjModelPtr model, StandardAntConfig config);
  void write_obs(float* out) const override;
  ReadableState readable_state() const override;
  std::string render() const override;
  bool healthy() const;
  // World position (x, y, z) of body `name` ("torso", "thigh1", "shin1", ...): MuJoCo's xpos.
  std::array<double, 3> body_position(const char* name) const;
  // World position of leg `leg`'s foot (1-4): the far end of its shin capsule.
  std::array<double, 3> foot_position(int leg) const;
  double goal(int g, int axis) const { return goals_[g][axis]; }
  void set_goals(double g0x, double g0y, double g1x, double g1y);

 private:
  void start_episode(Rng& rng) override;
  StepOutcome score(const std::vector<double>& qpos_before, const float* action) override;
  void write_task_state(double* out) const override;
  void read_task_state(const double* in) override;

  StandardAntConfig config_;
  double goals_[2][2] = {{0, 0}, {0, 0}};
};

std::unique_ptr<TaskFamily> make_standard_ant_family(const FamilySettings& settings);
std::unique_ptr<TaskFamily> make_ant_directions_family(const FamilySettings& settings);

}  // namespace msol::envs
