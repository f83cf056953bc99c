// The optimal-return oracle: hand-counted paths on the small map, and the paper's averages.
#include <gtest/gtest.h>

#include "envs/taxi_oracle.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"

namespace msol::envs {
namespace {

TEST(TaxiOracle, DistancesGoAroundTheWalls) {
  const GridMap& m = builtin_map("small");
  EXPECT_EQ(taxi_distance(m, Cell{1, 1}, Cell{6, 1}), 9);  // R to G: down two, across, up two
  EXPECT_EQ(taxi_distance(m, Cell{1, 6}, Cell{5, 6}), 8);  // Y to B: up around the two wall stubs
  EXPECT_EQ(taxi_distance(m, Cell{2, 2}, Cell{2, 2}), 0);
}

TEST(TaxiOracle, OptimalReturnCountsMovesPickupAndDropoff) {
  TaxiConfig c;
  c.pickup = Landmark::R;
  c.dropoff = Landmark::G;
  TaxiEnv env(c);
  Rng rng(0);
  env.reset(rng);
  env.set_state(Cell{2, 1}, false);
  EXPECT_NEAR(taxi_optimal_return(env), 2.0 - 0.1 * (1 + 1 + 9), 1e-9);  // move, pickup, 9 moves, delivery
  env.set_state(Cell{6, 2}, true);
  EXPECT_NEAR(taxi_optimal_return(env), 2.0 - 0.1 * 1, 1e-9);
}

// REFERENCE.md: mean optimum about 1.03 on the training tasks and 0.59 on the test tasks.
TEST(TaxiOracle, MeanOptimumOverManyStartsMatchesThePaperFigures) {
  const auto family = make_family("taxi");
  for (const auto& [phase, expected] : {std::pair{Phase::Train, 1.03}, std::pair{Phase::Test, 0.59}}) {
    VecEnv env(*family, phase, 400, 3);
    env.reset();
    double sum = 0.0;
    for (int i = 0; i < env.num_envs(); ++i) sum += taxi_optimal_return(static_cast<const TaxiEnv&>(env.env(i)));
    EXPECT_NEAR(sum / env.num_envs(), expected, 0.03) << phase_name(phase);
  }
}

}  // namespace
}  // namespace msol::envs
