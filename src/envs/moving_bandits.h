// Moving Bandits (MLSH; docs/ENVIRONMENTS.md): two goals drawn anew every episode, reward 1 for each step
// within 50 units of the correct one. Which goal is correct (the task) is not observed.
//
// Parameters (MovingBanditsConfig)
//   correct_goal  0 or 1: the task
//   plus_action   append a one-hot of the last action (default false)
//   time_limit    steps per episode (default 50); the episode never terminates
#pragma once

#include "envs/env.h"

namespace msol::envs {

struct MovingBanditsConfig {
  int correct_goal = 0;
  bool plus_action = false;
  int time_limit = 50;
};

class MovingBanditsEnv final : public Env {
 public:
  static constexpr double kArena = 400.0;
  static constexpr double kStart = 200.0;
  static constexpr double kStepSize = 20.0;
  static constexpr double kRadiusSquared = 2500.0;

  explicit MovingBanditsEnv(MovingBanditsConfig config);
  const EnvSpec& spec() const override { return spec_; }
  void reset(Rng& rng) override;
  StepOutcome step(int action, Rng& rng) override;
  void write_obs_index(int64_t* out) const override;
  void write_obs(float* out) const override;
  ReadableState readable_state() const override;
  std::string render() const override;
  std::vector<double> save_state() const override;
  void load_state(const std::vector<double>& state) override;

  void set_positions(double x, double y, double g0x, double g0y, double g1x, double g1y);
  double x() const { return x_; }
  double y() const { return y_; }
  // Coordinate `axis` (0 x, 1 y) of goal g.
  double goal(int g, int axis) const { return goals_[g][axis]; }
  // The best return from here to the time limit: reach the correct goal's disc in the fewest moves k (each moves
  // 20 along one axis), then stay (no-op): a reward on every remaining step from the k-th move on.
  double optimal_return() const;

 private:
  MovingBanditsConfig config_;
  EnvSpec spec_;
  double x_ = kStart, y_ = kStart;
  double goals_[2][2] = {{0, 0}, {0, 0}};
  int last_action_ = 0;
};

}  // namespace msol::envs
