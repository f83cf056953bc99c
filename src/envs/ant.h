// The ant families on the project's quadruped (assets/ant.xml: a ball torso on a free joint, four legs of hip and
// ankle hinges, eight motors), after MLSH's AntMovement and AntBandits:
//   ant-movement  4 tasks (+x, -x, +y, -y): reward the torso's speed along the task's direction minus a control
//                 cost of 0.5 x |action|^2 (Gym's Ant convention, which MLSH's Ant tasks used)
//   ant-bandits   two goals drawn anew every episode, each at a uniform angle and a distance in [0.75, 1.5] from
//                 the start; reward 1 for each step that ends with the torso within 0.5 of the correct goal (the
//                 task, not observed); tasks as moving-bandits
// Both terminate when the ant falls: the torso's centre below 0.22 (its radius is 0.2) or its up axis pointing
// down. The episode starts at the model's pose with joint angles and all velocities perturbed by U(-0.1, 0.1).
//
// Parameters (AntConfig)
//   kind          Movement or Bandits
//   task          Movement: 0 +x, 1 -x, 2 +y, 3 -y; Bandits: the correct goal, 0 or 1
//   time_limit    steps per episode (FamilySettings, default 50 = 2.5 s: raise it for ant-bandits, whose goals
//                 are up to 1.5 away)
//   frame_skip    physics steps per step (5 x 0.01 s = 0.05 s)
// Observation: ant-movement 27 floats: qpos without the torso's x, y (z, orientation quaternion, 8 joint
//   angles), then qvel (torso linear and angular velocity, 8 joint speeds); ant-bandits 33: the whole qpos (15),
//   qvel (14), goal 0 x, y and goal 1 x, y.
// Action (8 floats in [-1, 1]): the motors' controls, per leg (at 45, 135, 225, 315 degrees) hip then ankle.
#pragma once

#include <memory>

#include "envs/mujoco_env.h"
#include "envs/task_family.h"

namespace msol::envs {

enum class AntKind { Movement, Bandits };

struct AntConfig {
  AntKind kind = AntKind::Movement;
  int task = 0;
  int time_limit = 50;
  int frame_skip = 5;
};

class AntEnv final : public MujocoEnv {
 public:
  static constexpr int kNq = 15, kNv = 14, kNu = 8;
  static constexpr double kControlCost = 0.5;
  static constexpr double kFallenHeight = 0.22;
  static constexpr double kGoalRadius = 0.5;
  static constexpr double kGoalNear = 0.75, kGoalFar = 1.5;

  AntEnv(MjModelPtr model, AntConfig config);
  static int obs_dim(AntKind kind) { return kind == AntKind::Movement ? kNq - 2 + kNv : kNq + kNv + 4; }
  void write_obs(float* out) const override;
  ReadableState readable_state() const override;
  std::string render() const override;

  const AntConfig& config() const { return config_; }
  double goal(int g, int axis) const { return goals_[g][axis]; }
  void set_goals(double g0x, double g0y, double g1x, double g1y);
  bool fallen() const;

 private:
  void start_episode(Rng& rng) override;
  StepOutcome score(const std::vector<double>& qpos_before, const float* action) override;
  void write_task_state(double* out) const override;
  void read_task_state(const double* in) override;

  AntConfig config_;
  double goals_[2][2] = {{0, 0}, {0, 0}};
};

std::unique_ptr<TaskFamily> make_ant_movement_family(const FamilySettings& settings);
std::unique_ptr<TaskFamily> make_ant_bandits_family(const FamilySettings& settings);

}  // namespace msol::envs
