// Grid maps: the built-in small, large and shifted maps match docs/ENVIRONMENTS.md cell by cell, and the
// parser rejects malformed pictures with a reason.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "envs/grid_map.h"
#include "envs/taxi.h"

namespace msol::envs {
namespace {

using CellSet = std::set<std::pair<int, int>>;

struct MapFacts {
  std::string name;
  int size;
  CellSet blocked;
  Cell r, g, y, b;
};

// docs/ENVIRONMENTS.md, written out.
const CellSet kSmallBlocked = {{3, 1}, {3, 2}, {2, 5}, {2, 6}, {4, 5}, {4, 6}};
const CellSet kLargeBlocked = {{4, 1}, {4, 2}, {2, 7}, {2, 8}, {5, 7}, {5, 8}};

const std::vector<MapFacts>& all_map_facts() {
  static const std::vector<MapFacts> facts = {
      {"small", 6, kSmallBlocked, {1, 1}, {6, 1}, {1, 6}, {5, 6}},
      {"small-shift1", 6, kSmallBlocked, {1, 2}, {6, 2}, {1, 5}, {5, 5}},
      {"small-shift2", 6, kSmallBlocked, {1, 3}, {6, 3}, {1, 4}, {5, 4}},
      {"large", 8, kLargeBlocked, {1, 1}, {8, 1}, {1, 8}, {6, 8}},
      {"large-shift1", 8, kLargeBlocked, {1, 2}, {8, 2}, {1, 7}, {6, 7}},
      {"large-shift2", 8, kLargeBlocked, {1, 3}, {8, 3}, {1, 6}, {6, 6}},
  };
  return facts;
}

CellSet blocked_interior(const GridMap& m) {
  CellSet out;
  for (int y = 1; y <= m.height(); ++y)
    for (int x = 1; x <= m.width(); ++x)
      if (m.blocked(x, y)) out.insert({x, y});
  return out;
}

TEST(Maps, EveryBuiltinMapHasTheReferenceSizeBlockedCellsAndLandmarks) {
  for (const MapFacts& f : all_map_facts()) {
    SCOPED_TRACE(f.name);
    const GridMap& m = builtin_map(f.name);
    EXPECT_EQ(m.name(), f.name);
    EXPECT_EQ(m.width(), f.size);
    EXPECT_EQ(m.height(), f.size);
    EXPECT_EQ(m.num_cells(), f.size * f.size);
    EXPECT_EQ(blocked_interior(m), f.blocked);
    EXPECT_EQ(m.landmark(Landmark::R), f.r);
    EXPECT_EQ(m.landmark(Landmark::G), f.g);
    EXPECT_EQ(m.landmark(Landmark::Y), f.y);
    EXPECT_EQ(m.landmark(Landmark::B), f.b);
    EXPECT_EQ(m.walkable_count(), f.size * f.size - 6);
  }
}

TEST(Maps, TheBorderRingIsBlockedOnEveryMap) {
  for (const MapFacts& f : all_map_facts()) {
    const GridMap& m = builtin_map(f.name);
    for (int i = 0; i <= f.size + 1; ++i) {
      EXPECT_TRUE(m.blocked(i, 0)) << f.name;
      EXPECT_TRUE(m.blocked(i, f.size + 1)) << f.name;
      EXPECT_TRUE(m.blocked(0, i)) << f.name;
      EXPECT_TRUE(m.blocked(f.size + 1, i)) << f.name;
    }
  }
}

TEST(Maps, StartCellsAreTheWalkableNonLandmarkCellsRowByRow) {
  for (const MapFacts& f : all_map_facts()) {
    SCOPED_TRACE(f.name);
    const GridMap& m = builtin_map(f.name);
    std::vector<Cell> expected;
    for (int y = 1; y <= f.size; ++y) {
      for (int x = 1; x <= f.size; ++x) {
        const Cell c{x, y};
        if (f.blocked.count({x, y}) || c == f.r || c == f.g || c == f.y || c == f.b) continue;
        expected.push_back(c);
      }
    }
    EXPECT_EQ(m.start_cells(), expected);
    EXPECT_EQ(m.start_cells().size(), size_t(f.size * f.size - 10));
  }
}

TEST(Maps, SmallMapPictureIsTheReferencePicture) {
  EXPECT_EQ(builtin_map("small").ascii(),
            "########\n"
            "#R.#..G#\n"
            "#..#...#\n"
            "#......#\n"
            "#......#\n"
            "#.#.#..#\n"
            "#Y#.#B.#\n"
            "########\n");
}

TEST(Maps, LargeMapPictureIsTheReferencePicture) {
  EXPECT_EQ(builtin_map("large").ascii(),
            "##########\n"
            "#R..#...G#\n"
            "#...#....#\n"
            "#........#\n"
            "#........#\n"
            "#........#\n"
            "#........#\n"
            "#.#..#...#\n"
            "#Y#..#B..#\n"
            "##########\n");
}

TEST(Maps, ShiftedMapsMoveEveryLandmarkTowardsTheMiddleRowByTheShift) {
  for (const std::string base : {"small", "large"}) {
    const GridMap& m0 = builtin_map(base);
    for (int shift : {1, 2}) {
      const GridMap& m = builtin_map(base + "-shift" + std::to_string(shift));
      for (Landmark l : {Landmark::R, Landmark::G}) {
        EXPECT_EQ(m.landmark(l).x, m0.landmark(l).x);
        EXPECT_EQ(m.landmark(l).y, m0.landmark(l).y + shift);
      }
      for (Landmark l : {Landmark::Y, Landmark::B}) {
        EXPECT_EQ(m.landmark(l).x, m0.landmark(l).x);
        EXPECT_EQ(m.landmark(l).y, m0.landmark(l).y - shift);
      }
    }
  }
}

TEST(Maps, BuiltinMapNamesListsTheSixMaps) {
  std::vector<std::string> names = builtin_map_names();
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"large", "large-shift1", "large-shift2", "small", "small-shift1",
                                             "small-shift2"}));
}

TEST(Maps, UnknownMapNameIsRejectedWithTheKnownNames) {
  try {
    builtin_map("medium");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("medium"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("small-shift1"), std::string::npos);
  }
}

TEST(Maps, ParseReadsACustomMap) {
  const GridMap m = GridMap::parse("#####\n#RG.#\n#.#.#\n#YB.#\n#####\n", "tiny");
  EXPECT_EQ(m.width(), 3);
  EXPECT_EQ(m.height(), 3);
  EXPECT_TRUE(m.blocked(2, 2));
  EXPECT_EQ(m.landmark(Landmark::G), (Cell{2, 1}));
  EXPECT_EQ(m.landmark(Landmark::B), (Cell{2, 3}));
  EXPECT_EQ(m.walkable_count(), 8);
  EXPECT_EQ(m.start_cells(), (std::vector<Cell>{{3, 1}, {1, 2}, {3, 2}, {3, 3}}));
}

void expect_parse_error(const std::string& ascii, const std::string& fragment) {
  try {
    GridMap::parse(ascii, "bad");
    FAIL() << "expected std::invalid_argument for:\n" << ascii;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(Maps, ParseRejectsMalformedPicturesNamingTheProblem) {
  expect_parse_error("#####\n#RG.#\n#.#.\n#YB.#\n#####\n", "columns");
  expect_parse_error("#####\n#RG..\n#...#\n#YB.#\n#####\n", "border");
  expect_parse_error("#####\n#RG.#\n#...#\n#Y..#\n#####\n", "missing");
  expect_parse_error("#####\n#RGR#\n#...#\n#YB.#\n#####\n", "twice");
  expect_parse_error("#####\n#RGx#\n#...#\n#YB.#\n#####\n", "unknown character");
  expect_parse_error("###\n###\n", "rows");
}

TEST(Maps, TaxiOnTheLargeMapHas128ObservationsWithEightWideRows) {
  TaxiConfig c;
  c.map = &builtin_map("large");
  c.pickup = Landmark::B;
  c.dropoff = Landmark::Y;
  TaxiEnv env(c);
  EXPECT_EQ(env.spec().obs_dim, 128);
  EXPECT_EQ(env.spec().num_actions, 6);
  Rng rng(1);
  env.reset(rng);
  for (Cell cell : {Cell{1, 1}, Cell{8, 1}, Cell{3, 8}, Cell{8, 8}, Cell{5, 4}}) {
    for (bool pas : {false, true}) {
      env.set_state(cell, pas);
      int64_t idx = -1;
      env.write_obs_index(&idx);
      EXPECT_EQ(idx, (pas ? 64 : 0) + (cell.y - 1) * 8 + (cell.x - 1));
    }
  }
  // Walls of the large map: (4,1) blocks the top row, (5,7)/(5,8) the bottom.
  env.set_state(Cell{3, 1}, false);
  env.step(kRight, rng);
  EXPECT_EQ(env.taxi(), (Cell{3, 1}));
  env.set_state(Cell{6, 8}, true);
  env.step(kLeft, rng);
  EXPECT_EQ(env.taxi(), (Cell{6, 8}));
  env.set_state(Cell{1, 8}, true);
  const StepOutcome out = env.step(kPickDrop, rng);
  EXPECT_TRUE(out.terminated);
  EXPECT_FLOAT_EQ(out.reward, 2.0f);
}

TEST(Maps, TaxiOnTheLargeMapStartsOnIts54StartCells) {
  TaxiConfig c;
  c.map = &builtin_map("large");
  TaxiEnv env(c);
  Rng rng(2);
  std::set<std::pair<int, int>> seen;
  for (int i = 0; i < 20000; ++i) {
    env.reset(rng);
    seen.insert({env.taxi().x, env.taxi().y});
    ASSERT_FALSE(kLargeBlocked.count({env.taxi().x, env.taxi().y}));
  }
  EXPECT_EQ(seen.size(), 54u);
  EXPECT_FALSE(seen.count({1, 1}));
  EXPECT_FALSE(seen.count({6, 8}));
}

}  // namespace
}  // namespace msol::envs
