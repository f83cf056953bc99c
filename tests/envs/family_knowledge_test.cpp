// What a family knows about its environments (oracle return, action names, play keys, invariants), checked
// for every registered family, and the engine's dense final observation.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "envs/task_family.h"
#include "envs/taxi.h"
#include "envs/taxi_oracle.h"
#include "envs/vec_env.h"

namespace msol::envs {
namespace {

TEST(FamilyKnowledge, TaxiOptimalReturnIsTheOraclesOnEveryState) {
  for (const std::string name : {"taxi", "taxi-large", "taxi-directional"}) {
    SCOPED_TRACE(name);
    const auto family = make_family(name);
    Rng rng(5);
    for (int task = 0; task < 12; ++task) {
      auto env = family->make_env(task, Phase::Train);
      for (int i = 0; i < 20; ++i) {
        env->reset(rng);
        const double expected = taxi_optimal_return(dynamic_cast<const TaxiEnv&>(*env));
        EXPECT_EQ(family->optimal_return(*env), expected);
        for (int s = 0; s < 3; ++s) env->step(int(rng() % uint64_t(family->spec().num_actions)), rng);
        EXPECT_EQ(family->optimal_return(*env), taxi_optimal_return(dynamic_cast<const TaxiEnv&>(*env)));
      }
    }
  }
}

TEST(FamilyKnowledge, OptimalReturnIsNanWhereThereIsNoOracle) {
  // Scrambled Directional Taxi: actions ignored at random, no exact optimum.
  FamilySettings scrambled;
  scrambled.scramble = 0.1;
  for (const std::string name : {"taxi-directional"}) {
    SCOPED_TRACE(name);
    const auto family = make_family(name, scrambled);
    VecEnv engine(*family, Phase::Train, 2, 9);
    engine.reset();
    EXPECT_TRUE(std::isnan(family->optimal_return(engine.env(0))));
    EXPECT_TRUE(std::isnan(family->optimal_start_return(engine)));
  }
}

TEST(FamilyKnowledge, OptimalStartReturnIsTheMeanSummedInEnvOrderBitForBit) {
  for (Phase phase : {Phase::Train, Phase::Test}) {
    const auto family = make_family("taxi");
    VecEnv engine(*family, phase, 5, 77, 3);
    engine.reset();
    double expected = 0.0;
    const int n = engine.num_envs();
    for (int i = 0; i < n; ++i) expected += taxi_optimal_return(dynamic_cast<const TaxiEnv&>(engine.env(i))) / n;
    EXPECT_EQ(family->optimal_start_return(engine), expected);  // exact: the evaluation's optimum column
  }
}

TEST(FamilyKnowledge, OptimalReturnRejectsAnEnvOfAnotherFamily) {
  const auto bandits = make_family("moving-bandits");
  const auto env = bandits->make_env(0, Phase::Train);
  EXPECT_THROW(make_family("taxi")->optimal_return(*env), std::invalid_argument);
}

TEST(FamilyKnowledge, EveryFamilyNamesEachOfItsActions) {
  for (const std::string& name : family_names()) {
    SCOPED_TRACE(name);
    FamilySettings plus;
    plus.plus_action = true;
    for (const FamilySettings& s : {FamilySettings{}, plus}) {
      // Continuous families have no last action to append; they name each component of the action instead.
      if (make_family(name)->spec().continuous()) {
        if (s.plus_action) {
          EXPECT_THROW(make_family(name, s), std::invalid_argument);
          continue;
        }
        const auto family = make_family(name, s);
        const std::vector<std::string> names = family->action_names();
        EXPECT_EQ(int(names.size()), family->spec().action_dim);
        EXPECT_EQ(std::set<std::string>(names.begin(), names.end()).size(), names.size()) << "names repeat";
        continue;
      }
      const auto family = make_family(name, s);
      const std::vector<std::string> names = family->action_names();
      EXPECT_EQ(int(names.size()), family->spec().num_actions);
      EXPECT_EQ(names[0], "noop");
      EXPECT_EQ(std::set<std::string>(names.begin(), names.end()).size(), names.size()) << "names repeat";
    }
  }
}

TEST(FamilyKnowledge, ActionNamesAreTheDocumentedOnes) {
  EXPECT_EQ(make_family("taxi")->action_names(),
            (std::vector<std::string>{"noop", "up", "down", "right", "left", "pickup/dropoff"}));
  EXPECT_EQ(make_family("taxi-large")->action_names(), make_family("taxi")->action_names());
  EXPECT_EQ(make_family("taxi-directional")->action_names(),
            (std::vector<std::string>{"noop", "forward", "turn rot+1", "turn rot-1", "pickup/dropoff"}));
  EXPECT_EQ(make_family("moving-bandits")->action_names(),
            (std::vector<std::string>{"noop", "x+20", "x-20", "y+20", "y-20"}));
}

TEST(FamilyKnowledge, EveryPlayKeyPlaysAValidActionAndNoKeyIsBoundTwice) {
  for (const std::string& name : family_names()) {
    SCOPED_TRACE(name);
    const auto family = make_family(name);
    const std::vector<KeyBinding> keys = family->play_keys();
    // Continuous families are played from scripted actions only.
    EXPECT_EQ(keys.empty(), family->spec().continuous());
    std::set<char> seen;
    for (const KeyBinding& k : keys) {
      EXPECT_GE(k.action, 0) << "key '" << k.key << "'";
      EXPECT_LT(k.action, family->spec().num_actions) << "key '" << k.key << "'";
      EXPECT_TRUE(seen.insert(k.key).second) << "key '" << k.key << "' bound twice";
      // Digits, '.' and q belong to `msol play` itself and would never reach the family.
      EXPECT_FALSE((k.key >= '0' && k.key <= '9') || k.key == '.' || k.key == 'q' || k.key == 'Q')
          << "key '" << k.key << "' is generic";
    }
    EXPECT_FALSE(family->key_hints().empty());
  }
}

TEST(FamilyKnowledge, PlayKeysAreTodaysBindings) {
  auto bound = [](const std::string& name) {
    std::vector<std::pair<char, int>> out;
    for (const KeyBinding& k : make_family(name)->play_keys()) out.emplace_back(k.key, k.action);
    return out;
  };
  using Keys = std::vector<std::pair<char, int>>;
  EXPECT_EQ(bound("taxi"), (Keys{{'w', kUp}, {'s', kDown}, {'d', kRight}, {'a', kLeft}, {' ', kPickDrop}, {'p', kPickDrop}}));
  EXPECT_EQ(bound("taxi-large"), bound("taxi"));
  EXPECT_EQ(bound("taxi-directional"),
            (Keys{{'w', kForward}, {'d', kTurnNext}, {'a', kTurnPrev}, {' ', kDirPickDrop}, {'p', kDirPickDrop}}));
  EXPECT_EQ(bound("moving-bandits"), (Keys{{'d', 1}, {'a', 2}, {'s', 3}, {'w', 4}}));
}

TEST(FamilyKnowledge, InvariantCheckersCatchBrokenStatesAndOutcomes) {
  const auto taxi = make_family("taxi");
  auto env = taxi->make_env(0, Phase::Test);
  Rng rng(3);
  env->reset(rng);
  EXPECT_EQ(taxi->state_violation(*env, Phase::Test), "");
  dynamic_cast<TaxiEnv&>(*env).set_state(Cell{1, 1}, true);  // a test-phase start never has the passenger
  EXPECT_NE(taxi->state_violation(*env, Phase::Test), "");
  EXPECT_EQ(taxi->outcome_violation(StepOutcome{-0.1f, false, false}), "");
  EXPECT_EQ(taxi->outcome_violation(StepOutcome{2.0f, true, false}), "");
  EXPECT_NE(taxi->outcome_violation(StepOutcome{2.0f, false, false}), "");
  EXPECT_NE(taxi->outcome_violation(StepOutcome{1.0f, false, false}), "");
  EXPECT_TRUE(taxi->can_terminate());

  const auto bandits = make_family("moving-bandits");
  EXPECT_EQ(bandits->outcome_violation(StepOutcome{1.0f, false, true}), "");
  EXPECT_NE(bandits->outcome_violation(StepOutcome{1.0f, true, false}), "");
  EXPECT_FALSE(bandits->can_terminate());
  EXPECT_NE(bandits->state_violation(*env, Phase::Test), "") << "a Taxi env is no Moving Bandits env";
}

// Steps every env with noop for one episode length, so that env 0 (and every env that did not terminate)
// has just been truncated.
void step_until_truncation(VecEnv& v) {
  std::vector<int64_t> noop(size_t(v.num_envs()), 0);
  for (int t = 0; t < v.spec().time_limit; ++t) v.step(noop.data());
  ASSERT_NE(v.truncated()[0], 0);
}

TEST(FamilyKnowledge, DenseFinalObsIsTheOneHotOfTheFinalIndexAfterATruncation) {
  for (const std::string name : {"taxi", "taxi-directional"}) {
    SCOPED_TRACE(name);
    FamilySettings plus;
    plus.plus_action = true;
    for (const FamilySettings& s : {FamilySettings{}, plus}) {
      const auto family = make_family(name, s);
      VecEnv v(*family, Phase::Test, 2, 11);  // test phase: noop never delivers, so every env truncates
      v.reset();
      step_until_truncation(v);
      const int d = v.spec().obs_dim, k = v.spec().obs_active;
      for (int i = 0; i < v.num_envs(); ++i) {
        ASSERT_NE(v.truncated()[i], 0);
        std::vector<float> expected(size_t(d), 0.0f), got(size_t(d), -1.0f);
        for (int h = 0; h < k; ++h) expected[size_t(v.final_obs_index()[i * k + h])] = 1.0f;
        v.write_dense_final_obs(i, got.data());
        EXPECT_EQ(got, expected) << "env " << i;
      }
    }
  }
}

TEST(FamilyKnowledge, DenseFinalObsOfADenseEnvIsACopyOfFinalObs) {
  const auto family = make_family("moving-bandits");
  VecEnv v(*family, Phase::Train, 2, 4);
  v.reset();
  step_until_truncation(v);
  const int d = v.spec().obs_dim;
  for (int i = 0; i < v.num_envs(); ++i) {
    std::vector<float> got(size_t(d), -1.0f);
    v.write_dense_final_obs(i, got.data());
    EXPECT_EQ(got, std::vector<float>(v.final_obs() + i * d, v.final_obs() + (i + 1) * d)) << "env " << i;
  }
}

}  // namespace
}  // namespace msol::envs
