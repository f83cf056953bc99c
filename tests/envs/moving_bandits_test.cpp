// Moving Bandits: start at (200,200), steps of 20 without clipping, reward inside radius 50 of the correct goal
// after the move (strictly), goals re-drawn at every reset, observation / 400, truncation at 50.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "envs/moving_bandits.h"

namespace msol::envs {
namespace {

MovingBanditsEnv make_bandits(int correct_goal = 0, bool plus_action = false) {
  return MovingBanditsEnv(MovingBanditsConfig{correct_goal, plus_action, 50});
}

std::vector<float> obs_of(const MovingBanditsEnv& env) {
  std::vector<float> out(size_t(env.spec().obs_dim));
  env.write_obs(out.data());
  return out;
}

TEST(MovingBandits, SpecHasSixDenseObservationsAndFiveActions) {
  const MovingBanditsEnv env = make_bandits();
  EXPECT_EQ(env.spec().obs_dim, 6);
  EXPECT_EQ(env.spec().obs_active, 0);
  EXPECT_EQ(env.spec().num_actions, 5);
  EXPECT_EQ(env.spec().time_limit, 50);
}

TEST(MovingBandits, ResetPutsTheAgentAt200200) {
  MovingBanditsEnv env = make_bandits();
  Rng rng(1);
  env.reset(rng);
  const std::vector<float> obs = obs_of(env);
  EXPECT_FLOAT_EQ(obs[0], 0.5f);
  EXPECT_FLOAT_EQ(obs[1], 0.5f);
  EXPECT_EQ(env.elapsed_steps(), 0);
}

TEST(MovingBandits, EachActionMovesBy20AndNeverClipsToTheArena) {
  MovingBanditsEnv env = make_bandits();
  Rng rng(1);
  env.reset(rng);
  struct Move {
    int action;
    double dx, dy;
  };
  const Move moves[] = {{0, 0, 0}, {1, 20, 0}, {2, -20, 0}, {3, 0, 20}, {4, 0, -20}};
  for (const Move& m : moves) {
    env.set_positions(200, 200, 0, 0, 400, 400);
    env.step(m.action, rng);
    const std::vector<float> obs = obs_of(env);
    EXPECT_FLOAT_EQ(obs[0] * 400.0f, float(200 + m.dx)) << "action " << m.action;
    EXPECT_FLOAT_EQ(obs[1] * 400.0f, float(200 + m.dy)) << "action " << m.action;
  }
  env.reset(rng);
  for (int t = 0; t < 15; ++t) env.step(2, rng);  // 15 x -20 from 200: -100, outside the arena
  for (int t = 0; t < 20; ++t) env.step(3, rng);  // 20 x +20 from 200: 600
  EXPECT_FLOAT_EQ(obs_of(env)[0], -100.0f / 400.0f);
  EXPECT_FLOAT_EQ(obs_of(env)[1], 600.0f / 400.0f);
}

TEST(MovingBandits, RewardIsOneStrictlyInsideRadius50OfTheCorrectGoal) {
  MovingBanditsEnv env = make_bandits(0);
  Rng rng(1);
  env.reset(rng);
  struct Case {
    double gx, gy;
    float reward;
  };
  const Case cases[] = {
      {200, 200, 1.0f},    // on the goal
      {250, 200, 0.0f},    // squared distance exactly 2500: not inside
      {249.9, 200, 1.0f},  // just inside
      {200, 150, 0.0f},    // exactly 50 along y
      {230, 240, 0.0f},    // 30^2 + 40^2 = 2500
      {229, 240, 1.0f},    // 29^2 + 40^2 = 2441
      {236, 236, 0.0f},    // 36^2 * 2 = 2592
  };
  for (const Case& c : cases) {
    env.set_positions(200, 200, c.gx, c.gy, 0, 0);
    EXPECT_EQ(env.step(0, rng).reward, c.reward) << "goal (" << c.gx << "," << c.gy << ")";
  }
}

TEST(MovingBandits, OptimalReturnCountsTheStepsFromTheFewestMovesIntoTheDiscToTheLimit) {
  MovingBanditsEnv env = make_bandits(0);
  Rng rng(1);
  env.reset(rng);
  struct Case {
    double gx, gy, optimum;
  };
  const Case cases[] = {
      {200, 200, 50},  // already inside: a no-op pays every step
      {200, 260, 50},  // one move (y+20 to 40 away) pays from the first step
      {300, 200, 48},  // three moves: 260 is 40 away; paid on steps 3..50
      {330, 330, 41},  // 5 + 5 moves to (300, 300), 30^2 + 30^2 = 1800; fewer leave 2500 or more
      {200, 900, 18},  // 33 moves to y = 860 (40 away): paid on steps 33..50
  };
  for (const Case& c : cases) {
    env.set_positions(200, 200, c.gx, c.gy, 0, 0);
    EXPECT_EQ(env.optimal_return(), c.optimum) << "goal (" << c.gx << "," << c.gy << ")";
  }
  // Mid-episode: only the remaining steps count.
  env.set_positions(200, 200, 300, 200, 0, 0);
  for (int t = 0; t < 40; ++t) env.step(0, rng);
  EXPECT_EQ(env.optimal_return(), 8.0);  // 10 steps left, 3 moves: paid on the last 8
}

TEST(MovingBandits, OptimalReturnIsWhatTheStraightRouteEarns) {
  // Axis-aligned goals: moving straight at the goal and then waiting is optimal; play it and compare.
  for (double d : {0.0, 45.0, 70.0, 130.0, 199.0}) {
    MovingBanditsEnv env = make_bandits(0);
    Rng rng(2);
    env.reset(rng);
    env.set_positions(200, 200, 200 + d, 200, 0, 0);
    const double oracle = env.optimal_return();
    double earned = 0.0, x = 200.0;
    for (int t = 0; t < 50; ++t) {
      const bool inside = (x - (200 + d)) * (x - (200 + d)) < 2500.0;
      const int action = inside ? 0 : 1;
      if (action == 1) x += 20.0;
      earned += env.step(action, rng).reward;
    }
    EXPECT_EQ(earned, oracle) << "goal at +" << d;
  }
}

TEST(MovingBandits, RewardIsJudgedAfterTheMove) {
  MovingBanditsEnv env = make_bandits(0);
  Rng rng(1);
  env.reset(rng);
  env.set_positions(170, 200, 239, 200, 0, 0);  // 69 away before, 49 after moving +x
  EXPECT_EQ(env.step(1, rng).reward, 1.0f);
  env.set_positions(200, 200, 240, 200, 0, 0);  // 40 away before, 60 after moving -x
  EXPECT_EQ(env.step(2, rng).reward, 0.0f);
}

TEST(MovingBandits, OnlyTheCorrectGoalPays) {
  for (int correct : {0, 1}) {
    MovingBanditsEnv env = make_bandits(correct);
    Rng rng(1);
    env.reset(rng);
    env.set_positions(100, 100, 100, 100, 300, 300);  // on goal 0
    EXPECT_EQ(env.step(0, rng).reward, correct == 0 ? 1.0f : 0.0f);
    env.set_positions(300, 300, 100, 100, 300, 300);  // on goal 1
    EXPECT_EQ(env.step(0, rng).reward, correct == 1 ? 1.0f : 0.0f);
  }
}

TEST(MovingBandits, GoalsAreRedrawnUniformlyInTheArenaAtEveryReset) {
  MovingBanditsEnv env = make_bandits();
  Rng rng(17);
  const int kResets = 10000;
  double sum[4] = {0, 0, 0, 0};
  int low_quarter[4] = {0, 0, 0, 0};
  std::vector<float> prev;
  int repeated = 0;
  for (int i = 0; i < kResets; ++i) {
    env.reset(rng);
    const std::vector<float> obs = obs_of(env);
    for (int k = 0; k < 4; ++k) {
      const double v = double(obs[size_t(2 + k)]) * 400.0;
      ASSERT_GE(v, 0.0);
      ASSERT_LE(v, 400.0);
      sum[k] += v;
      low_quarter[k] += v < 100.0;
    }
    if (!prev.empty() && std::equal(prev.begin() + 2, prev.end(), obs.begin() + 2)) ++repeated;
    prev = obs;
  }
  EXPECT_EQ(repeated, 0);
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(sum[k] / kResets, 200.0, 5.0);  // sd of the mean 1.15
    EXPECT_NEAR(double(low_quarter[k]) / kResets, 0.25, 0.02);
  }
}

TEST(MovingBandits, ObservationIsPositionsDividedBy400) {
  MovingBanditsEnv env = make_bandits();
  env.set_positions(-20, 420, 10, 390, 123.5, 0.25);
  const std::vector<float> obs = obs_of(env);
  const double expected[6] = {-20, 420, 10, 390, 123.5, 0.25};
  for (int i = 0; i < 6; ++i) EXPECT_FLOAT_EQ(obs[size_t(i)], float(expected[i] / 400.0));
}

TEST(MovingBandits, NeverTerminatesAndTruncatesAtStep50) {
  MovingBanditsEnv env = make_bandits(1);
  Rng rng(3);
  env.reset(rng);
  for (int t = 1; t <= 50; ++t) {
    const StepOutcome out = env.step(t % 5, rng);
    EXPECT_FALSE(out.terminated);
    EXPECT_EQ(out.truncated, t == 50) << "step " << t;
  }
  // Standing on the goal for a whole episode earns 1 per step and still only truncates.
  env.reset(rng);
  env.set_positions(200, 200, 0, 0, 200, 200);
  double ret = 0;
  for (int t = 1; t <= 50; ++t) {
    const StepOutcome out = env.step(0, rng);
    ret += out.reward;
    EXPECT_FALSE(out.terminated);
  }
  EXPECT_EQ(ret, 50.0);
}

TEST(MovingBandits, PlusActionAppendsAOneHotOfTheLastAction) {
  MovingBanditsEnv env = make_bandits(0, true);
  EXPECT_EQ(env.spec().obs_dim, 11);
  Rng rng(1);
  env.reset(rng);
  std::vector<float> obs = obs_of(env);
  EXPECT_EQ(std::vector<float>(obs.begin() + 6, obs.end()), (std::vector<float>{1, 0, 0, 0, 0}));
  env.step(3, rng);
  obs = obs_of(env);
  EXPECT_EQ(std::vector<float>(obs.begin() + 6, obs.end()), (std::vector<float>{0, 0, 0, 1, 0}));
}

TEST(MovingBandits, HasNoOneHotIndex) {
  const MovingBanditsEnv env = make_bandits();
  int64_t idx = 0;
  EXPECT_THROW(env.write_obs_index(&idx), std::logic_error);
}

TEST(MovingBandits, RejectsBadActionsAndConfigs) {
  MovingBanditsEnv env = make_bandits();
  Rng rng(1);
  env.reset(rng);
  EXPECT_THROW(env.step(5, rng), std::out_of_range);
  EXPECT_THROW(env.step(-1, rng), std::out_of_range);
  EXPECT_THROW(make_bandits(2), std::invalid_argument);
  EXPECT_THROW(MovingBanditsEnv(MovingBanditsConfig{0, false, 0}), std::invalid_argument);
}

TEST(MovingBandits, SavedStateContinuesIdentically) {
  MovingBanditsEnv a = make_bandits(1, true);
  Rng rng(5);
  a.reset(rng);
  for (int t = 0; t < 10; ++t) a.step(t % 5, rng);
  MovingBanditsEnv b = make_bandits(1, true);
  b.load_state(a.save_state());
  EXPECT_EQ(obs_of(a), obs_of(b));
  for (int t = 0; t < 40; ++t) {
    const StepOutcome oa = a.step((t * 3) % 5, rng), ob = b.step((t * 3) % 5, rng);
    ASSERT_EQ(oa.reward, ob.reward);
    ASSERT_EQ(oa.truncated, ob.truncated);
    ASSERT_EQ(obs_of(a), obs_of(b));
  }
  EXPECT_THROW(b.load_state({1, 2, 3}), std::invalid_argument);
}

TEST(MovingBandits, LoadStateRejectsNonFinitePositionsAndBadCounters) {
  MovingBanditsEnv env = make_bandits();
  env.set_positions(1, 2, 3, 4, 5, 6);
  const std::vector<double> good = env.save_state();
  EXPECT_THROW(env.load_state({NAN, 0, 0, 0, 0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(env.load_state({0, 0, 0, INFINITY, 0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(env.load_state({0, 0, 0, 0, 0, 0, 5, 0}), std::invalid_argument);
  EXPECT_THROW(env.load_state({0, 0, 0, 0, 0, 0, 0, 51}), std::invalid_argument);
  EXPECT_EQ(env.save_state(), good);
  EXPECT_NO_THROW(env.load_state({-300, 900, 0, 400, 12.5, 0, 4, 50}));  // positions are not clipped
}

TEST(MovingBandits, ReadableStateNamesAgentAndGoals) {
  MovingBanditsEnv env = make_bandits(1);
  env.set_positions(1, 2, 3, 4, 5, 6);
  const ReadableState s = env.readable_state();
  const char* names[] = {"x", "y", "g0x", "g0y", "g1x", "g1y"};
  ASSERT_GE(s.size(), 6u);
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(s[i].first, names[i]);
    EXPECT_EQ(s[i].second, double(i + 1));
  }
}

}  // namespace
}  // namespace msol::envs
