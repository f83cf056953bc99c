// The optimal-return oracle: hand-counted paths on the small map, the paper's averages, and Directional Taxi's
// search checked against the environment's own steps (following it delivers with exactly its return).
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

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

TEST(TaxiOracle, DirectionalReturnCountsTurnsForwardMovesPickupAndDropoff) {
  TaxiConfig c;
  c.directional = true;
  c.pickup = Landmark::G;
  c.dropoff = Landmark::Y;
  TaxiEnv env(c);
  Rng rng(0);
  env.reset(rng);
  // Passenger on board at R (1,1), Y (1,6) straight south: facing south (rot 0), five forward moves and the
  // dropoff; facing north (rot 1), one turn first (rot-1 = south); facing east (rot 2), two turns.
  env.set_state(Cell{1, 1}, true, 0);
  EXPECT_NEAR(taxi_optimal_return(env), 2.0 - 0.1 * 5, 1e-9);
  env.set_state(Cell{1, 1}, true, 1);
  EXPECT_NEAR(taxi_optimal_return(env), 2.0 - 0.1 * 6, 1e-9);
  env.set_state(Cell{1, 1}, true, 2);
  EXPECT_NEAR(taxi_optimal_return(env), 2.0 - 0.1 * 7, 1e-9);
  // At G (6,1) facing south without the passenger: pickup, two forward to (6,3), turn west (rot-1 = 3), five
  // forward to (1,3), turn south (rot+1 = 0), three forward to Y: 13 steps before the dropoff, two more than
  // plain Taxi's 1 + 10 (the two turns).
  env.set_state(Cell{6, 1}, false, 0);
  EXPECT_NEAR(taxi_optimal_return(env), 2.0 - 0.1 * 13, 1e-9);
  c.scramble_prob = 0.1;
  EXPECT_THROW(taxi_optimal_return(TaxiEnv(c)), std::invalid_argument);
}

TEST(TaxiOracle, FollowingTheDirectionalOracleDeliversWithExactlyItsReturn) {
  const auto family = make_family("taxi-directional");
  Rng rng(3);
  for (int task = 0; task < 12; ++task) {
    for (int episode = 0; episode < 5; ++episode) {
      auto made = family->make_env(task, Phase::Test);
      TaxiEnv& env = dynamic_cast<TaxiEnv&>(*made);
      env.reset(rng);
      const double predicted = taxi_optimal_return(env);
      double ret = 0.0;
      StepOutcome out;
      while (!out.terminated && !out.truncated) {
        // A step is on an optimal path when its reward plus the oracle after it equals the oracle before it.
        const double now = taxi_optimal_return(env);
        int chosen = -1;
        for (int a = 0; a < family->spec().num_actions && chosen < 0; ++a) {
          TaxiEnv next = env;
          const StepOutcome o = next.step(a, rng);
          const double after = o.terminated ? 0.0 : taxi_optimal_return(next);
          if (std::abs(o.reward + after - now) < 1e-6) chosen = a;
        }
        ASSERT_GE(chosen, 0) << "no action keeps the oracle's promise at step " << env.elapsed_steps();
        out = env.step(chosen, rng);
        ret += out.reward;
      }
      EXPECT_TRUE(out.terminated);
      EXPECT_NEAR(ret, predicted, 1e-5);
    }
  }
}

// docs/ENVIRONMENTS.md: mean optimum about 1.03 on the training tasks and 0.59 on the test tasks.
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
