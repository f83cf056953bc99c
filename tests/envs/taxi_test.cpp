// Taxi (plain, small map): moves, walls, observation index, rewards, pickup/dropoff, time limit and start
// state statistics, each checked against the values of docs/ENVIRONMENTS.md written out independently.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include "envs/taxi.h"

namespace msol::envs {
namespace {

// docs/ENVIRONMENTS.md, written out here rather than read back from the map under test.
const std::set<std::pair<int, int>> kBlocked = {{3, 1}, {3, 2}, {2, 5}, {2, 6}, {4, 5}, {4, 6}};
const std::map<Landmark, Cell> kLandmarks = {
    {Landmark::R, {1, 1}}, {Landmark::G, {6, 1}}, {Landmark::Y, {1, 6}}, {Landmark::B, {5, 6}}};

bool walkable(int x, int y) { return x >= 1 && x <= 6 && y >= 1 && y <= 6 && kBlocked.count({x, y}) == 0; }

bool is_landmark(Cell c) {
  for (const auto& [l, cell] : kLandmarks)
    if (cell == c) return true;
  return false;
}

TaxiEnv make_taxi(Landmark pickup = Landmark::R, Landmark dropoff = Landmark::G, double passenger_prob = 0.5) {
  TaxiConfig c;
  c.pickup = pickup;
  c.dropoff = dropoff;
  c.passenger_start_prob = passenger_prob;
  return TaxiEnv(c);
}

int64_t obs_index_of(const TaxiEnv& env) {
  int64_t idx = -1;
  env.write_obs_index(&idx);
  return idx;
}

TEST(Taxi, SpecHas72ObservationsSixActionsOneHotAndLimit50) {
  const TaxiEnv env = make_taxi();
  EXPECT_EQ(env.spec().obs_dim, 72);
  EXPECT_EQ(env.spec().obs_active, 1);
  EXPECT_EQ(env.spec().num_actions, 6);
  EXPECT_EQ(env.spec().time_limit, 50);
}

TEST(Taxi, EveryMoveFromEveryCellFollowsWallsAndBorders) {
  TaxiEnv env = make_taxi();
  Rng rng(3);
  env.reset(rng);
  struct Move {
    int action, dx, dy;
  };
  const Move moves[] = {{kUp, 0, -1}, {kDown, 0, 1}, {kRight, 1, 0}, {kLeft, -1, 0}};
  int blocked_moves = 0, free_moves = 0;
  for (int y = 1; y <= 6; ++y) {
    for (int x = 1; x <= 6; ++x) {
      if (!walkable(x, y)) continue;
      for (const Move& m : moves) {
        for (bool passenger : {false, true}) {
          env.set_state(Cell{x, y}, passenger);
          const StepOutcome out = env.step(m.action, rng);
          const bool can_move = walkable(x + m.dx, y + m.dy);
          const Cell expected = can_move ? Cell{x + m.dx, y + m.dy} : Cell{x, y};
          EXPECT_EQ(env.taxi().x, expected.x) << "from (" << x << "," << y << ") action " << m.action;
          EXPECT_EQ(env.taxi().y, expected.y) << "from (" << x << "," << y << ") action " << m.action;
          EXPECT_EQ(env.passenger(), passenger);
          EXPECT_FLOAT_EQ(out.reward, -0.1f);
          EXPECT_FALSE(out.terminated);
          (can_move ? free_moves : blocked_moves) += 1;
        }
      }
    }
  }
  // 30 cells x 4 directions x 2 passenger states; the count of bumps pins down the wall layout as a whole.
  EXPECT_EQ(free_moves + blocked_moves, 30 * 4 * 2);
  EXPECT_EQ(blocked_moves, 2 * 36);  // 21 border faces + 15 faces of blocked cells
}

TEST(Taxi, MovingIntoTheBlockedCellsBelowTheTopWallStays) {
  TaxiEnv env = make_taxi();
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{2, 1}, false);
  env.step(kRight, rng);  // (3,1) is blocked
  EXPECT_EQ(env.taxi(), (Cell{2, 1}));
  env.set_state(Cell{3, 3}, false);
  env.step(kUp, rng);  // (3,2) is blocked
  EXPECT_EQ(env.taxi(), (Cell{3, 3}));
  env.set_state(Cell{1, 1}, false);
  env.step(kUp, rng);  // border
  env.step(kLeft, rng);
  EXPECT_EQ(env.taxi(), (Cell{1, 1}));
  env.set_state(Cell{6, 6}, false);
  env.step(kDown, rng);
  env.step(kRight, rng);
  EXPECT_EQ(env.taxi(), (Cell{6, 6}));
}

TEST(Taxi, NoopKeepsTheStateAndCostsPointOne) {
  TaxiEnv env = make_taxi();
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{4, 3}, true);
  const StepOutcome out = env.step(kNoop, rng);
  EXPECT_EQ(env.taxi(), (Cell{4, 3}));
  EXPECT_TRUE(env.passenger());
  EXPECT_FLOAT_EQ(out.reward, -0.1f);
  EXPECT_FALSE(out.terminated);
  EXPECT_FALSE(out.truncated);
}

TEST(Taxi, ObservationIndexIsPassengerTimes36PlusRowMajorCell) {
  TaxiEnv env = make_taxi();
  Rng rng(1);
  env.reset(rng);
  std::set<int64_t> seen;
  std::vector<float> dense(72);
  for (int pas = 0; pas < 2; ++pas) {
    for (int y = 1; y <= 6; ++y) {
      for (int x = 1; x <= 6; ++x) {
        if (!walkable(x, y)) continue;
        env.set_state(Cell{x, y}, pas == 1);
        const int64_t expected = pas * 36 + (y - 1) * 6 + (x - 1);
        EXPECT_EQ(obs_index_of(env), expected);
        env.write_obs(dense.data());
        for (int i = 0; i < 72; ++i) EXPECT_EQ(dense[size_t(i)], i == expected ? 1.0f : 0.0f) << "entry " << i;
        seen.insert(expected);
      }
    }
  }
  EXPECT_EQ(seen.size(), 60u);
}

TEST(Taxi, PickupAtThePickupLandmarkBoardsThePassengerForPointOne) {
  for (const auto& [pickup, cell] : kLandmarks) {
    const Landmark dropoff = pickup == Landmark::R ? Landmark::B : Landmark::R;
    TaxiEnv env = make_taxi(pickup, dropoff);
    Rng rng(2);
    env.reset(rng);
    env.set_state(cell, false);
    const StepOutcome out = env.step(kPickDrop, rng);
    EXPECT_TRUE(env.passenger());
    EXPECT_EQ(env.taxi(), cell);
    EXPECT_FLOAT_EQ(out.reward, -0.1f);
    EXPECT_FALSE(out.terminated);
    EXPECT_EQ(obs_index_of(env), 36 + (cell.y - 1) * 6 + (cell.x - 1));
  }
}

TEST(Taxi, PickupAnywhereElseDoesNothingButCostPointOne) {
  TaxiEnv env = make_taxi(Landmark::Y, Landmark::B);
  Rng rng(2);
  env.reset(rng);
  for (int y = 1; y <= 6; ++y) {
    for (int x = 1; x <= 6; ++x) {
      if (!walkable(x, y) || Cell{x, y} == kLandmarks.at(Landmark::Y)) continue;
      env.set_state(Cell{x, y}, false);
      const StepOutcome out = env.step(kPickDrop, rng);
      EXPECT_FALSE(env.passenger()) << "at (" << x << "," << y << ")";
      EXPECT_EQ(env.taxi(), (Cell{x, y}));
      EXPECT_FLOAT_EQ(out.reward, -0.1f);
      EXPECT_FALSE(out.terminated);
    }
  }
}

TEST(Taxi, PickupWithThePassengerAlreadyOnBoardChangesNothing) {
  TaxiEnv env = make_taxi(Landmark::G, Landmark::Y);
  Rng rng(2);
  env.reset(rng);
  env.set_state(kLandmarks.at(Landmark::G), true);
  const StepOutcome out = env.step(kPickDrop, rng);
  EXPECT_TRUE(env.passenger());
  EXPECT_FLOAT_EQ(out.reward, -0.1f);
  EXPECT_FALSE(out.terminated);
}

TEST(Taxi, DropoffAtTheGoalWithPassengerEndsTheEpisodeWithPlusTwo) {
  for (const auto& [dropoff, cell] : kLandmarks) {
    const Landmark pickup = dropoff == Landmark::G ? Landmark::Y : Landmark::G;
    TaxiEnv env = make_taxi(pickup, dropoff);
    Rng rng(1);
    env.reset(rng);
    env.set_state(cell, true);
    const StepOutcome out = env.step(kPickDrop, rng);
    EXPECT_FLOAT_EQ(out.reward, 2.0f);  // the delivery step earns +2, no step cost
    EXPECT_TRUE(out.terminated);
    EXPECT_FALSE(out.truncated);
  }
}

TEST(Taxi, DropoffWithoutPassengerOrAwayFromTheGoalOnlyCostsPointOne) {
  TaxiEnv env = make_taxi(Landmark::R, Landmark::G);
  Rng rng(1);
  env.reset(rng);
  env.set_state(kLandmarks.at(Landmark::G), false);  // at the goal, passenger not on board
  StepOutcome out = env.step(kPickDrop, rng);
  EXPECT_FLOAT_EQ(out.reward, -0.1f);
  EXPECT_FALSE(out.terminated);
  EXPECT_FALSE(env.passenger());
  for (Landmark other : {Landmark::R, Landmark::Y, Landmark::B}) {  // passenger on board, wrong landmark
    env.set_state(kLandmarks.at(other), true);
    out = env.step(kPickDrop, rng);
    EXPECT_FLOAT_EQ(out.reward, -0.1f);
    EXPECT_FALSE(out.terminated);
    EXPECT_TRUE(env.passenger());
  }
  env.set_state(Cell{4, 4}, true);
  out = env.step(kPickDrop, rng);
  EXPECT_FLOAT_EQ(out.reward, -0.1f);
  EXPECT_FALSE(out.terminated);
}

TEST(Taxi, ShortestRedToGreenEpisodeReturnsOne) {
  TaxiEnv env = make_taxi(Landmark::R, Landmark::G);
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{1, 1}, false);
  const int actions[] = {kPickDrop, kRight, kDown, kDown, kRight, kRight, kRight, kRight, kUp, kUp, kPickDrop};
  double ret = 0.0;
  StepOutcome out;
  for (int a : actions) {
    ASSERT_FALSE(out.terminated);
    out = env.step(a, rng);
    ret += out.reward;
  }
  EXPECT_TRUE(out.terminated);
  EXPECT_EQ(env.elapsed_steps(), 11);
  EXPECT_NEAR(ret, 10 * -0.1 + 2.0, 1e-5);
}

TEST(Taxi, TruncatedButNotTerminatedAtStep50) {
  TaxiEnv env = make_taxi();
  Rng rng(5);
  env.reset(rng);
  for (int t = 1; t <= 50; ++t) {
    const StepOutcome out = env.step(t % 2 ? kUp : kDown, rng);
    EXPECT_EQ(env.elapsed_steps(), t);
    EXPECT_FALSE(out.terminated);
    EXPECT_EQ(out.truncated, t == 50) << "step " << t;
  }
}

TEST(Taxi, DropoffOnTheLastStepTerminatesInsteadOfTruncating) {
  TaxiEnv env = make_taxi(Landmark::R, Landmark::G);
  Rng rng(5);
  env.reset(rng);
  env.set_state(kLandmarks.at(Landmark::G), true);
  for (int t = 1; t < 50; ++t) ASSERT_FALSE(env.step(kNoop, rng).truncated);
  const StepOutcome out = env.step(kPickDrop, rng);
  EXPECT_TRUE(out.terminated);
  EXPECT_FALSE(out.truncated);
}

TEST(Taxi, TimeLimitIsASetting) {
  TaxiConfig c;
  c.time_limit = 7;
  TaxiEnv env(c);
  Rng rng(5);
  env.reset(rng);
  EXPECT_EQ(env.spec().time_limit, 7);
  for (int t = 1; t <= 7; ++t) EXPECT_EQ(env.step(kNoop, rng).truncated, t == 7);
}

TEST(Taxi, ResetStartsUniformlyOnThe26WalkableNonLandmarkCells) {
  TaxiEnv env = make_taxi();
  Rng rng(11);
  std::map<std::pair<int, int>, int> counts;
  const int kResets = 26 * 1000;
  for (int i = 0; i < kResets; ++i) {
    env.reset(rng);
    EXPECT_EQ(env.elapsed_steps(), 0);
    ++counts[{env.taxi().x, env.taxi().y}];
  }
  std::set<std::pair<int, int>> expected_cells;
  for (int y = 1; y <= 6; ++y)
    for (int x = 1; x <= 6; ++x)
      if (walkable(x, y) && !is_landmark(Cell{x, y})) expected_cells.insert({x, y});
  ASSERT_EQ(expected_cells.size(), 26u);
  std::set<std::pair<int, int>> seen_cells;
  for (const auto& [cell, n] : counts) seen_cells.insert(cell);
  EXPECT_EQ(seen_cells, expected_cells);
  // Pearson chi-square with 25 degrees of freedom: mean 25, sd ~7; P(chi2 > 60) < 1e-4 for a uniform start.
  // Leaving out one cell, or giving one cell double weight, pushes it well past 60.
  const double expected = double(kResets) / 26.0;
  double chi2 = 0.0;
  for (const auto& cell : expected_cells) {
    const double d = counts[cell] - expected;
    chi2 += d * d / expected;
  }
  EXPECT_LT(chi2, 60.0);
}

TEST(Taxi, PassengerStartsOnBoardHalfTheTimeWhenTheProbabilityIsHalf) {
  TaxiEnv env = make_taxi(Landmark::R, Landmark::G, 0.5);
  Rng rng(12);
  const int kResets = 20000;
  int on_board = 0;
  for (int i = 0; i < kResets; ++i) {
    env.reset(rng);
    on_board += env.passenger();
  }
  // sd of the fraction is 0.0035: +-0.02 is more than 5 sd.
  EXPECT_NEAR(double(on_board) / kResets, 0.5, 0.02);
}

TEST(Taxi, PassengerNeverStartsOnBoardWhenTheProbabilityIsZero) {
  TaxiEnv env = make_taxi(Landmark::R, Landmark::G, 0.0);
  Rng rng(13);
  for (int i = 0; i < 5000; ++i) {
    env.reset(rng);
    ASSERT_FALSE(env.passenger());
  }
}

TEST(Taxi, PlusActionAppendsAOneHotOfTheLastActionZeroAtReset) {
  TaxiConfig c;
  c.plus_action = true;
  TaxiEnv env(c);
  EXPECT_EQ(env.spec().obs_dim, 78);
  EXPECT_EQ(env.spec().obs_active, 2);
  Rng rng(4);
  env.reset(rng);
  env.set_state(Cell{4, 4}, false);
  int64_t idx[2];
  env.write_obs_index(idx);
  EXPECT_EQ(idx[0], 3 * 6 + 3);
  EXPECT_EQ(idx[1], 72);
  std::vector<float> dense(78);
  for (int a = 0; a < 6; ++a) {
    env.step(a, rng);
    env.write_obs_index(idx);
    EXPECT_EQ(idx[0], (env.passenger() ? 36 : 0) + (env.taxi().y - 1) * 6 + (env.taxi().x - 1));
    EXPECT_EQ(idx[1], 72 + a);
    env.write_obs(dense.data());
    EXPECT_EQ(std::count(dense.begin(), dense.end(), 1.0f), 2);
    EXPECT_EQ(std::count(dense.begin(), dense.end(), 0.0f), 76);
    EXPECT_EQ(dense[size_t(72 + a)], 1.0f);
  }
  env.reset(rng);
  env.write_obs_index(idx);
  EXPECT_EQ(idx[1], 72);
}

TEST(Taxi, ActionOutsideTheSixIsRejected) {
  TaxiEnv env = make_taxi();
  Rng rng(1);
  env.reset(rng);
  EXPECT_THROW(env.step(6, rng), std::out_of_range);
  EXPECT_THROW(env.step(-1, rng), std::out_of_range);
}

TEST(Taxi, SamePickupAndDropoffIsRejected) {
  EXPECT_THROW(make_taxi(Landmark::Y, Landmark::Y), std::invalid_argument);
}

TEST(Taxi, SetStateRejectsBlockedAndOutsideCells) {
  TaxiEnv env = make_taxi();
  EXPECT_THROW(env.set_state(Cell{3, 1}, false), std::invalid_argument);
  EXPECT_THROW(env.set_state(Cell{0, 3}, false), std::invalid_argument);
  EXPECT_THROW(env.set_state(Cell{7, 3}, false), std::invalid_argument);
  EXPECT_NO_THROW(env.set_state(Cell{6, 6}, true));
}

TEST(Taxi, SavedStateContinuesTheEpisodeIdentically) {
  TaxiEnv a = make_taxi(Landmark::B, Landmark::R);
  Rng rng(21);
  a.reset(rng);
  for (int t = 0; t < 13; ++t) a.step((t * 7) % 6, rng);
  TaxiEnv b = make_taxi(Landmark::B, Landmark::R);
  b.load_state(a.save_state());
  EXPECT_EQ(b.save_state(), a.save_state());
  for (int t = 0; t < 40; ++t) {
    const int action = (t * 5 + 1) % 6;
    const StepOutcome oa = a.step(action, rng), ob = b.step(action, rng);
    ASSERT_EQ(oa.reward, ob.reward);
    ASSERT_EQ(oa.terminated, ob.terminated);
    ASSERT_EQ(oa.truncated, ob.truncated);
    ASSERT_EQ(obs_index_of(a), obs_index_of(b));
    ASSERT_EQ(a.elapsed_steps(), b.elapsed_steps());
    if (oa.terminated || oa.truncated) break;
  }
}

TEST(Taxi, LoadStateRejectsAWrongSizedState) {
  TaxiEnv env = make_taxi();
  EXPECT_THROW(env.load_state({1.0, 2.0}), std::invalid_argument);
}

TEST(Taxi, LoadStateRejectsValuesNoEpisodeCanReachAndKeepsTheOldState) {
  TaxiEnv env = make_taxi();
  env.set_state(Cell{4, 4}, true);
  const std::vector<double> good = env.save_state();
  const std::vector<std::vector<double>> bad = {
      {3, 1, 0, 0, 0, 0},    // blocked cell
      {0, 2, 0, 0, 0, 0},    // border
      {7, 2, 0, 0, 0, 0},    // outside
      {2, 2, 2, 0, 0, 0},    // passenger not 0/1
      {2, 2, 0, 1, 0, 0},    // rot on a plain taxi
      {2, 2, 0, 0, 6, 0},    // last action out of range
      {2, 2, 0, 0, 0, 51},   // past the time limit
      {2, 2, 0, 0, 0, -1},   // negative step count
      {2.5, 2, 0, 0, 0, 0},  // not an integer
  };
  for (const auto& s : bad) {
    EXPECT_THROW(env.load_state(s), std::invalid_argument) << s[0] << "," << s[1] << "," << s[2] << "," << s[3];
    EXPECT_EQ(env.save_state(), good);
  }
  TaxiConfig c;
  c.directional = true;
  TaxiEnv directional(c);
  EXPECT_NO_THROW(directional.load_state({2, 2, 0, 3, 4, 50}));
  EXPECT_THROW(directional.load_state({2, 2, 0, 4, 0, 0}), std::invalid_argument);
  EXPECT_THROW(directional.load_state({2, 2, 0, 0, 5, 0}), std::invalid_argument);
}

TEST(Taxi, ReadableStateNamesPositionAndPassenger) {
  TaxiEnv env = make_taxi();
  env.set_state(Cell{5, 3}, true);
  const ReadableState s = env.readable_state();
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s[0], (std::pair<std::string, double>{"x", 5.0}));
  EXPECT_EQ(s[1], (std::pair<std::string, double>{"y", 3.0}));
  EXPECT_EQ(s[2], (std::pair<std::string, double>{"passenger", 1.0}));
}

TEST(Taxi, RenderDrawsTheTaxiOnTheMapPicture) {
  TaxiEnv env = make_taxi();
  env.set_state(Cell{4, 2}, false);
  const std::string picture = env.render();
  const std::string row2 = picture.substr(2 * 9, 8);  // 8 characters + newline per row
  EXPECT_EQ(row2, "#..#t..#");
  env.set_state(Cell{4, 2}, true);
  EXPECT_EQ(env.render().substr(2 * 9, 8), "#..#T..#");
  EXPECT_EQ(env.render().substr(0, 9), "########\n");
}

}  // namespace
}  // namespace msol::envs
