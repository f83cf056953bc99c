// Taxi: the behaviours REFERENCE.md section 1 specifies.
#include <gtest/gtest.h>

#include "envs/taxi.h"

namespace msol::envs {
namespace {

TEST(Taxi, DropoffAtTheGoalWithPassengerEndsTheEpisodeWithPlusTwo) {
  TaxiConfig c;
  c.pickup = Landmark::R;
  c.dropoff = Landmark::G;
  TaxiEnv env(c);
  Rng rng(1);
  env.reset(rng);
  env.set_state(Cell{6, 1}, true);
  const StepOutcome out = env.step(kPickDrop, rng);
  EXPECT_FLOAT_EQ(out.reward, 1.9f);
  EXPECT_TRUE(out.terminated);
  EXPECT_FALSE(out.truncated);
}

}  // namespace
}  // namespace msol::envs
