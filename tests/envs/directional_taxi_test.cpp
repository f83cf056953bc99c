// Directional Taxi: the authors' turn order (rot 0 S, 1 N, 2 E, 3 W), forward moves, the 288-entry
// observation index, pickup/dropoff on action 4, the uniform start direction and the scramble variant.
#include <gtest/gtest.h>

#include <array>

#include "envs/taxi.h"

namespace msol::envs {
namespace {

TaxiEnv make_directional(double scramble = 0.0, Landmark pickup = Landmark::R, Landmark dropoff = Landmark::G) {
  TaxiConfig c;
  c.directional = true;
  c.scramble_prob = scramble;
  c.pickup = pickup;
  c.dropoff = dropoff;
  return TaxiEnv(c);
}

int64_t obs_index_of(const TaxiEnv& env) {
  int64_t idx = -1;
  env.write_obs_index(&idx);
  return idx;
}

TEST(DirectionalTaxi, SpecHas288ObservationsAndFiveActions) {
  const TaxiEnv env = make_directional();
  EXPECT_EQ(env.spec().obs_dim, 288);
  EXPECT_EQ(env.spec().obs_active, 1);
  EXPECT_EQ(env.spec().num_actions, 5);
  EXPECT_EQ(env.spec().time_limit, 50);
}

TEST(DirectionalTaxi, ActionTwoTurnsSouthNorthEastWestInThatOrder) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{4, 3}, false, 0);
  const int expected[] = {1, 2, 3, 0, 1};
  for (int want : expected) {
    const StepOutcome out = env.step(kTurnNext, rng);
    EXPECT_EQ(env.rot(), want);
    EXPECT_EQ(env.taxi(), (Cell{4, 3}));  // turning does not move
    EXPECT_FLOAT_EQ(out.reward, -0.1f);
  }
}

TEST(DirectionalTaxi, ActionThreeTurnsTheOtherWayAround) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{4, 3}, false, 0);
  const int expected[] = {3, 2, 1, 0, 3};
  for (int want : expected) {
    env.step(kTurnPrev, rng);
    EXPECT_EQ(env.rot(), want);
    EXPECT_EQ(env.taxi(), (Cell{4, 3}));
  }
}

TEST(DirectionalTaxi, ForwardMovesSouthNorthEastWestByRot) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  // (4,3) has four walkable neighbours.
  const std::array<Cell, 4> expected = {Cell{4, 4}, Cell{4, 2}, Cell{5, 3}, Cell{3, 3}};
  for (int rot = 0; rot < 4; ++rot) {
    env.set_state(Cell{4, 3}, true, rot);
    const StepOutcome out = env.step(kForward, rng);
    EXPECT_EQ(env.taxi(), expected[size_t(rot)]) << "rot " << rot;
    EXPECT_EQ(env.rot(), rot);  // moving does not turn
    EXPECT_TRUE(env.passenger());
    EXPECT_FLOAT_EQ(out.reward, -0.1f);
  }
}

TEST(DirectionalTaxi, ForwardIntoAWallOrBorderStays) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  struct Case {
    Cell from;
    int rot;
  };
  const Case cases[] = {{{1, 1}, 1}, {{1, 1}, 3}, {{6, 6}, 0}, {{6, 6}, 2}, {{2, 4}, 0}, {{2, 1}, 2}, {{4, 2}, 3}};
  for (const Case& c : cases) {
    env.set_state(c.from, false, c.rot);
    env.step(kForward, rng);
    EXPECT_EQ(env.taxi(), c.from) << "(" << c.from.x << "," << c.from.y << ") rot " << c.rot;
  }
}

TEST(DirectionalTaxi, NoopChangesNeitherPositionNorDirection) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{2, 3}, false, 2);
  env.step(kDirNoop, rng);
  EXPECT_EQ(env.taxi(), (Cell{2, 3}));
  EXPECT_EQ(env.rot(), 2);
}

TEST(DirectionalTaxi, ObservationIndexIsRotTimes72PlusPassengerTimes36PlusCell) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  std::vector<float> dense(288);
  for (int rot = 0; rot < 4; ++rot) {
    for (int pas = 0; pas < 2; ++pas) {
      for (Cell c : {Cell{1, 1}, Cell{6, 1}, Cell{4, 3}, Cell{1, 6}, Cell{6, 6}, Cell{3, 6}}) {
        env.set_state(c, pas == 1, rot);
        const int64_t expected = rot * 72 + pas * 36 + (c.y - 1) * 6 + (c.x - 1);
        EXPECT_EQ(obs_index_of(env), expected);
        env.write_obs(dense.data());
        for (int i = 0; i < 288; ++i) ASSERT_EQ(dense[size_t(i)], i == expected ? 1.0f : 0.0f);
      }
    }
  }
}

TEST(DirectionalTaxi, ActionFourPicksUpAndDropsOff) {
  TaxiEnv env = make_directional(0.0, Landmark::Y, Landmark::B);
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{1, 6}, false, 1);
  StepOutcome out = env.step(kDirPickDrop, rng);
  EXPECT_TRUE(env.passenger());
  EXPECT_FLOAT_EQ(out.reward, -0.1f);
  EXPECT_FALSE(out.terminated);
  env.set_state(Cell{5, 6}, true, 3);
  out = env.step(kDirPickDrop, rng);
  EXPECT_FLOAT_EQ(out.reward, 2.0f);
  EXPECT_TRUE(out.terminated);
}

TEST(DirectionalTaxi, ActionFiveIsOutOfRange) {
  TaxiEnv env = make_directional();
  Rng rng(1);
  env.reset(rng);
  EXPECT_THROW(env.step(5, rng), std::out_of_range);
}

TEST(DirectionalTaxi, StartDirectionIsUniform) {
  TaxiEnv env = make_directional();
  Rng rng(7);
  std::array<int, 4> counts{};
  const int kResets = 8000;
  for (int i = 0; i < kResets; ++i) {
    env.reset(rng);
    ++counts[size_t(env.rot())];
  }
  double chi2 = 0.0;
  for (int n : counts) chi2 += (n - kResets / 4.0) * (n - kResets / 4.0) / (kResets / 4.0);
  EXPECT_LT(chi2, 21.0);  // 3 degrees of freedom: P(chi2 > 21) < 1e-4
}

TEST(DirectionalTaxi, ScrambleIgnoresTheActionWithItsProbabilityAndRedrawsRot) {
  TaxiEnv env = make_directional(0.3);
  Rng rng(9);
  env.reset(rng);
  const int kTrials = 20000;
  int ignored = 0;
  std::array<int, 4> rot_after_ignore{};
  for (int i = 0; i < kTrials; ++i) {
    env.set_state(Cell{4, 3}, false, 0);
    const StepOutcome out = env.step(kForward, rng);  // unscrambled, this always reaches (4,4)
    EXPECT_FLOAT_EQ(out.reward, -0.1f);
    if (env.taxi() == Cell{4, 3}) {
      ++ignored;
      ++rot_after_ignore[size_t(env.rot())];
    } else {
      ASSERT_EQ(env.taxi(), (Cell{4, 4}));
      ASSERT_EQ(env.rot(), 0);
    }
  }
  EXPECT_NEAR(double(ignored) / kTrials, 0.3, 0.015);  // sd 0.0032
  for (int n : rot_after_ignore) EXPECT_NEAR(double(n) / ignored, 0.25, 0.03);
}

TEST(DirectionalTaxi, WithoutScrambleEveryForwardMoveHappens) {
  TaxiEnv env = make_directional(0.0);
  Rng rng(9);
  env.reset(rng);
  for (int i = 0; i < 1000; ++i) {
    env.set_state(Cell{4, 3}, false, 0);
    env.step(kForward, rng);
    ASSERT_EQ(env.taxi(), (Cell{4, 4}));
  }
}

TEST(DirectionalTaxi, ReadableStateIncludesRot) {
  TaxiEnv env = make_directional();
  env.set_state(Cell{2, 2}, false, 3);
  const ReadableState s = env.readable_state();
  ASSERT_EQ(s.size(), 4u);
  EXPECT_EQ(s[3], (std::pair<std::string, double>{"rot", 3.0}));
}

TEST(DirectionalTaxi, RenderDrawsAnArrowForTheDirection) {
  TaxiEnv env = make_directional();
  const char arrows[4] = {'v', '^', '>', '<'};
  for (int rot = 0; rot < 4; ++rot) {
    env.set_state(Cell{2, 3}, false, rot);
    EXPECT_EQ(env.render()[3 * 9 + 2], arrows[rot]);
  }
}

TEST(DirectionalTaxi, SavedStateKeepsTheDirection) {
  TaxiEnv a = make_directional();
  Rng rng(3);
  a.reset(rng);
  a.set_state(Cell{5, 2}, true, 2);
  TaxiEnv b = make_directional();
  b.load_state(a.save_state());
  EXPECT_EQ(b.rot(), 2);
  EXPECT_EQ(b.taxi(), (Cell{5, 2}));
  EXPECT_TRUE(b.passenger());
  EXPECT_EQ(obs_index_of(b), obs_index_of(a));
}

}  // namespace
}  // namespace msol::envs
