// Task families: the registry, task lists and splits, phase-dependent start states and maps, settings
// validation, and one generic "random play keeps every invariant" test run over every family and phase.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "envs/moving_bandits.h"
#include "envs/task_family.h"
#include "envs/taxi.h"
#include "envs/vec_env.h"

namespace msol::envs {
namespace {

const std::vector<std::string> kAllTwelve = {"R-G", "R-Y", "R-B", "G-R", "G-Y", "G-B",
                                             "B-Y", "B-R", "B-G", "Y-R", "Y-G", "Y-B"};

std::string task_name_of(const TaxiEnv& e) {
  return {kLandmarkLetters[size_t(e.config().pickup)], '-', kLandmarkLetters[size_t(e.config().dropoff)]};
}

TEST(Families, FamilyNamesAreTheRegistryInItsOrderAndEachNameBuildsItsFamily) {
  // The registry table's order (task_family.cpp); `msol envs` and `msol play --help` list families in it.
  const std::vector<std::string> names = family_names();
  EXPECT_EQ(names, (std::vector<std::string>{"taxi", "taxi-directional", "taxi-large", "moving-bandits", "point-bandits",
                                             "ant-movement", "ant-bandits", "ant", "ant-directions"}));
  EXPECT_EQ(std::set<std::string>(names.begin(), names.end()).size(), names.size()) << "a name is registered twice";
  for (const std::string& name : names) EXPECT_EQ(make_family(name)->name(), name);
}

TEST(Families, UnknownFamilyIsRejectedListingTheKnownOnes) {
  try {
    make_family("cartpole");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("cartpole"), std::string::npos);
    EXPECT_NE(msg.find("taxi-directional"), std::string::npos);
    EXPECT_NE(msg.find("moving-bandits"), std::string::npos);
  }
}

TEST(Families, SpecsMatchTheReference) {
  struct Expect {
    std::string family;
    int obs_dim, obs_active, num_actions, plus_obs_dim, plus_active;
  };
  const Expect cases[] = {{"taxi", 72, 1, 6, 78, 2},
                          {"taxi-directional", 288, 1, 5, 293, 2},
                          {"taxi-large", 128, 1, 6, 134, 2},
                          {"moving-bandits", 6, 0, 5, 11, 0}};
  for (const Expect& c : cases) {
    SCOPED_TRACE(c.family);
    const EnvSpec s = make_family(c.family)->spec();
    EXPECT_EQ(s.obs_dim, c.obs_dim);
    EXPECT_EQ(s.obs_active, c.obs_active);
    EXPECT_EQ(s.num_actions, c.num_actions);
    EXPECT_EQ(s.time_limit, 50);
    FamilySettings plus;
    plus.plus_action = true;
    const EnvSpec p = make_family(c.family, plus)->spec();
    EXPECT_EQ(p.obs_dim, c.plus_obs_dim);
    EXPECT_EQ(p.obs_active, c.plus_active);
  }
}

TEST(Families, TaxiFamiliesTrainAndTestOnTheTwelvePairsInReferenceOrder) {
  for (const std::string family : {"taxi", "taxi-directional", "taxi-large"}) {
    SCOPED_TRACE(family);
    const auto f = make_family(family);
    for (Phase phase : {Phase::Train, Phase::Test}) {
      const std::vector<std::string> names = f->tasks(phase);
      EXPECT_EQ(names, kAllTwelve);
      for (int k = 0; k < 12; ++k) {
        const auto env = f->make_env(k, phase);
        EXPECT_EQ(task_name_of(dynamic_cast<const TaxiEnv&>(*env)), names[size_t(k)]);
      }
    }
  }
}

TEST(Families, GeneralisationSplitTrainsOnEightAndHoldsOutRbGyBgYr) {
  FamilySettings s;
  s.split = "gen";
  const auto f = make_family("taxi", s);
  EXPECT_EQ(f->tasks(Phase::Train), (std::vector<std::string>{"R-G", "R-Y", "G-R", "G-B", "B-Y", "B-R", "Y-G", "Y-B"}));
  const std::vector<std::string> test = f->tasks(Phase::Test);
  EXPECT_EQ(test, (std::vector<std::string>{"R-B", "G-Y", "B-G", "Y-R"}));
  std::multiset<char> pickups, dropoffs;
  for (int k = 0; k < 4; ++k) {
    const auto env = f->make_env(k, Phase::Test);
    const std::string name = task_name_of(dynamic_cast<const TaxiEnv&>(*env));
    EXPECT_EQ(name, test[size_t(k)]);
    pickups.insert(name[0]);
    dropoffs.insert(name[2]);
  }
  // Each landmark once as pickup and once as dropoff.
  EXPECT_EQ(pickups, (std::multiset<char>{'B', 'G', 'R', 'Y'}));
  EXPECT_EQ(dropoffs, (std::multiset<char>{'B', 'G', 'R', 'Y'}));
  EXPECT_THROW(f->make_env(4, Phase::Test), std::out_of_range);
  EXPECT_THROW(f->make_env(8, Phase::Train), std::out_of_range);
}

TEST(Families, TrainPhaseStartsWithPassengerHalfTheTimeAndTestPhaseNever) {
  for (const std::string family : {"taxi", "taxi-directional", "taxi-large"}) {
    SCOPED_TRACE(family);
    const auto f = make_family(family);
    Rng rng(41);
    int on_board = 0, resets = 0;
    for (int k = 0; k < 12; ++k) {
      auto train = f->make_env(k, Phase::Train);
      auto test = f->make_env(k, Phase::Test);
      for (int i = 0; i < 1000; ++i) {
        train->reset(rng);
        on_board += dynamic_cast<TaxiEnv&>(*train).passenger();
        ++resets;
        test->reset(rng);
        ASSERT_FALSE(dynamic_cast<TaxiEnv&>(*test).passenger());
      }
    }
    EXPECT_NEAR(double(on_board) / resets, 0.5, 0.015);  // sd 0.0046
  }
}

TEST(Families, ShiftOneTestPhaseUsesTheShiftedMapWhileTrainingUsesTheUnshifted) {
  FamilySettings s;
  s.shift = 1;
  const auto f = make_family("taxi", s);
  const auto train = f->make_env(0, Phase::Train);  // R-G
  const auto test = f->make_env(0, Phase::Test);
  const auto& tr = dynamic_cast<const TaxiEnv&>(*train);
  const auto& te = dynamic_cast<const TaxiEnv&>(*test);
  EXPECT_EQ(tr.config().map->name(), "small");
  EXPECT_EQ(te.config().map->name(), "small-shift1");
  EXPECT_EQ(tr.config().map->landmark(Landmark::R), (Cell{1, 1}));
  EXPECT_EQ(te.config().map->landmark(Landmark::R), (Cell{1, 2}));
  // Behaviour, not just the name: in the test phase the pickup works at (1,2) and not at (1,1).
  Rng rng(1);
  auto env = f->make_env(0, Phase::Test);
  auto& taxi = dynamic_cast<TaxiEnv&>(*env);
  taxi.reset(rng);
  taxi.set_state(Cell{1, 1}, false);
  taxi.step(kPickDrop, rng);
  EXPECT_FALSE(taxi.passenger());
  taxi.set_state(Cell{1, 2}, false);
  taxi.step(kPickDrop, rng);
  EXPECT_TRUE(taxi.passenger());
  taxi.set_state(Cell{6, 2}, true);
  EXPECT_TRUE(taxi.step(kPickDrop, rng).terminated);
  // And the shifted start cells exclude the shifted landmarks but include the old ones.
  std::set<std::pair<int, int>> starts;
  for (int i = 0; i < 5000; ++i) {
    taxi.reset(rng);
    starts.insert({taxi.taxi().x, taxi.taxi().y});
  }
  EXPECT_EQ(starts.size(), 26u);
  EXPECT_TRUE(starts.count({1, 1}));
  EXPECT_FALSE(starts.count({1, 2}));
}

TEST(Families, EveryShiftedPhaseUsesTheMapOfItsShift) {
  struct Case {
    std::string family;
    int shift;
    std::string train_map, test_map;
    Cell test_b;
  };
  const Case cases[] = {{"taxi", 0, "small", "small", {5, 6}},
                        {"taxi", 2, "small", "small-shift2", {5, 4}},
                        {"taxi-directional", 1, "small", "small-shift1", {5, 5}},
                        {"taxi-large", 1, "large", "large-shift1", {6, 7}},
                        {"taxi-large", 2, "large", "large-shift2", {6, 6}}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.family + " shift " + std::to_string(c.shift));
    FamilySettings s;
    s.shift = c.shift;
    const auto f = make_family(c.family, s);
    for (int k = 0; k < 12; ++k) {
      const auto train = f->make_env(k, Phase::Train);
      const auto test = f->make_env(k, Phase::Test);
      EXPECT_EQ(dynamic_cast<const TaxiEnv&>(*train).config().map->name(), c.train_map);
      EXPECT_EQ(dynamic_cast<const TaxiEnv&>(*test).config().map->name(), c.test_map);
      EXPECT_EQ(dynamic_cast<const TaxiEnv&>(*test).config().map->landmark(Landmark::B), c.test_b);
    }
    EXPECT_EQ(f->spec().obs_dim, make_family(c.family)->spec().obs_dim);
  }
}

TEST(Families, ShiftedDescriptionSaysSo) {
  FamilySettings s;
  s.shift = 2;
  EXPECT_NE(make_family("taxi", s)->description().find("shifted by 2"), std::string::npos);
  for (const std::string& name : family_names()) EXPECT_FALSE(make_family(name)->description().empty());
}

TEST(Families, SettingsOutOfRangeAreRejected) {
  auto with = [](auto change) {
    FamilySettings s;
    change(s);
    return s;
  };
  EXPECT_THROW(make_family("taxi", with([](FamilySettings& s) { s.shift = 3; })), std::invalid_argument);
  EXPECT_THROW(make_family("taxi", with([](FamilySettings& s) { s.shift = -1; })), std::invalid_argument);
  EXPECT_THROW(make_family("taxi", with([](FamilySettings& s) { s.split = "half"; })), std::invalid_argument);
  EXPECT_THROW(make_family("taxi", with([](FamilySettings& s) { s.scramble = 0.1; })), std::invalid_argument);
  EXPECT_THROW(make_family("taxi-directional", with([](FamilySettings& s) { s.scramble = 1.0; })),
               std::invalid_argument);
  EXPECT_THROW(make_family("taxi-large", with([](FamilySettings& s) { s.time_limit = -1; })), std::invalid_argument);
  // 0 is the family's own episode length.
  EXPECT_EQ(make_family("taxi-large", with([](FamilySettings& s) { s.time_limit = 0; }))->spec().time_limit, 50);
  EXPECT_THROW(make_family("moving-bandits", with([](FamilySettings& s) { s.shift = 1; })), std::invalid_argument);
  EXPECT_THROW(make_family("moving-bandits", with([](FamilySettings& s) { s.split = "gen"; })), std::invalid_argument);
  EXPECT_THROW(make_family("moving-bandits", with([](FamilySettings& s) { s.bandit_tasks = 0; })),
               std::invalid_argument);
  EXPECT_NO_THROW(make_family("taxi-directional", with([](FamilySettings& s) { s.scramble = 0.5; })));
}

TEST(Families, TimeLimitAndScrambleSettingsReachTheEnvs) {
  FamilySettings s;
  s.time_limit = 20;
  s.scramble = 0.25;
  const auto f = make_family("taxi-directional", s);
  EXPECT_EQ(f->spec().time_limit, 20);
  const auto env = f->make_env(3, Phase::Test);
  EXPECT_EQ(dynamic_cast<const TaxiEnv&>(*env).config().scramble_prob, 0.25);
  EXPECT_EQ(env->spec().time_limit, 20);
}

TEST(Families, MovingBanditsHasTenTasksAlternatingTheCorrectGoal) {
  const auto f = make_family("moving-bandits");
  for (Phase phase : {Phase::Train, Phase::Test}) {
    const std::vector<std::string> names = f->tasks(phase);
    ASSERT_EQ(names.size(), 10u);
    Rng rng(1);
    for (int k = 0; k < 10; ++k) {
      EXPECT_EQ(names[size_t(k)], "goal" + std::to_string(k % 2) + "-" + std::to_string(k));
      auto env = f->make_env(k, phase);
      auto& mb = dynamic_cast<MovingBanditsEnv&>(*env);
      mb.reset(rng);
      mb.set_positions(100, 100, 100, 100, 300, 300);  // on goal 0
      EXPECT_EQ(mb.step(0, rng).reward, k % 2 == 0 ? 1.0f : 0.0f) << "task " << k;
    }
  }
  FamilySettings s;
  s.bandit_tasks = 4;
  EXPECT_EQ(make_family("moving-bandits", s)->tasks(Phase::Train).size(), 4u);
  EXPECT_THROW(f->make_env(10, Phase::Train), std::out_of_range);
}

// ---- Generic conformance: random play over every family, setting and phase keeps every invariant. ----

struct PlayCase {
  std::string label, family;
  FamilySettings settings;
  Phase phase;
};

std::ostream& operator<<(std::ostream& os, const PlayCase& c) { return os << c.label; }

std::vector<PlayCase> play_cases() {
  std::vector<PlayCase> cases;
  auto add = [&](std::string label, std::string family, FamilySettings s) {
    cases.push_back({label + "_train", family, s, Phase::Train});
    cases.push_back({label + "_test", family, s, Phase::Test});
  };
  FamilySettings plain, gen, shift1, shift2, plus, scramble, short_limit;
  gen.split = "gen";
  shift1.shift = 1;
  shift2.shift = 2;
  plus.plus_action = true;
  scramble.scramble = 0.2;
  short_limit.time_limit = 9;
  add("taxi", "taxi", plain);
  add("taxi_gen", "taxi", gen);
  add("taxi_shift1", "taxi", shift1);
  add("taxi_shift2", "taxi", shift2);
  add("taxi_plus", "taxi", plus);
  add("taxi_limit9", "taxi", short_limit);
  add("directional", "taxi-directional", plain);
  add("directional_scramble", "taxi-directional", scramble);
  add("directional_plus", "taxi-directional", plus);
  add("directional_shift1", "taxi-directional", shift1);
  add("large", "taxi-large", plain);
  add("large_shift1", "taxi-large", shift1);
  add("large_shift2", "taxi-large", shift2);
  add("large_plus", "taxi-large", plus);
  add("bandits", "moving-bandits", plain);
  add("bandits_plus", "moving-bandits", plus);
  add("bandits_limit9", "moving-bandits", short_limit);
  add("point_bandits", "point-bandits", plain);
  add("point_bandits_limit9", "point-bandits", short_limit);
  add("ant_movement", "ant-movement", plain);
  add("ant_bandits", "ant-bandits", plain);
  // The ant's own 1000-step episodes are longer than this test plays: its time limits here are 100 and 9.
  FamilySettings ant_limit = plain;
  ant_limit.time_limit = 100;
  add("ant_limit100", "ant", ant_limit);
  add("ant_limit9", "ant", short_limit);
  add("ant_directions_limit100", "ant-directions", ant_limit);
  return cases;
}

class RandomPlay : public ::testing::TestWithParam<PlayCase> {};

TEST_P(RandomPlay, KeepsEveryInvariant) {
  const PlayCase& c = GetParam();
  // Family-specific rules come from the family itself (state_violation, outcome_violation, can_terminate).
  const auto family = make_family(c.family, c.settings);
  VecEnv v(*family, c.phase, 3, 1234);
  v.reset();
  const EnvSpec spec = v.spec();
  const int n = v.num_envs(), d = spec.obs_dim, k = spec.obs_active;
  ASSERT_EQ(n, int(family->tasks(c.phase).size()) * 3);
  ASSERT_EQ(v.one_hot(), k > 0);
  if (v.one_hot()) {
    ASSERT_EQ(k, c.settings.plus_action ? 2 : 1);  // the state's index, then the last action's
  }

  std::vector<int> length(size_t(n), 0);
  std::vector<double> ret(size_t(n), 0.0);
  std::vector<int64_t> episodes(size_t(v.num_tasks()), 0);
  std::vector<double> return_sum(size_t(v.num_tasks()), 0.0);
  std::vector<float> dense(size_t(n * d));
  std::vector<int64_t> actions(static_cast<size_t>(n));
  std::vector<float> floats(size_t(n) * size_t(spec.action_dim));  // continuous families
  uint64_t x = 88172645463325252ULL;
  int terminations = 0, truncations = 0;

  auto check_observation = [&](int i) {
    ASSERT_EQ(family->state_violation(v.env(i), c.phase), "") << "env " << i;
    if (v.one_hot()) {
      const int64_t* idx = v.obs_index() + i * k;
      const int state_dim = d - (c.settings.plus_action ? spec.num_actions : 0);
      ASSERT_GE(idx[0], 0);
      ASSERT_LT(idx[0], state_dim);
      if (k == 2) {
        ASSERT_GE(idx[1], state_dim);
        ASSERT_LT(idx[1], d);
      }
      int hot = 0;
      for (int j = 0; j < d; ++j) {
        const float f = dense[size_t(i * d + j)];
        ASSERT_TRUE(f == 0.0f || f == 1.0f);
        hot += f == 1.0f;
      }
      ASSERT_EQ(hot, k);
      for (int h = 0; h < k; ++h) ASSERT_EQ(dense[size_t(i * d + idx[h])], 1.0f);
    } else {
      const float* o = v.obs() + i * d;
      for (int j = 0; j < d; ++j) ASSERT_TRUE(std::isfinite(o[j]));
      for (int j = 0; j < d; ++j) ASSERT_EQ(o[j], dense[size_t(i * d + j)]);
    }
  };

  v.write_dense_obs(dense.data());
  for (int i = 0; i < n; ++i) check_observation(i);
  auto next = [&x] {
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    return x;
  };
  // MuJoCo steps cost microseconds: fewer of them, still several episodes per env.
  const int kSteps = spec.continuous() ? 300 : 1500;
  for (int t = 0; t < kSteps; ++t) {
    if (spec.continuous()) {
      for (size_t j = 0; j < floats.size(); ++j) {
        const size_t comp = j % size_t(spec.action_dim);
        const double u = double(next() >> 11) / double(uint64_t(1) << 53);
        floats[j] = float(spec.action_low[comp] + u * (spec.action_high[comp] - spec.action_low[comp]));
      }
      v.step(floats.data());
    } else {
      for (auto& a : actions) a = int64_t(next() % uint64_t(spec.num_actions));
      v.step(actions.data());
    }
    v.write_dense_obs(dense.data());
    for (int i = 0; i < n; ++i) {
      const float r = v.rewards()[i];
      const bool term = v.terminated()[i] != 0, trunc = v.truncated()[i] != 0;
      ASSERT_EQ(family->outcome_violation(StepOutcome{r, term, trunc}), "") << "env " << i;
      if (!family->can_terminate()) {
        ASSERT_FALSE(term);
      }
      ASSERT_FALSE(term && trunc);
      ++length[size_t(i)];
      ret[size_t(i)] += r;
      ASSERT_LE(length[size_t(i)], spec.time_limit);
      ASSERT_EQ(trunc, !term && length[size_t(i)] == spec.time_limit);
      ASSERT_EQ(v.episode_start()[i] != 0, term || trunc);
      if (term || trunc) {
        ASSERT_NEAR(v.last_returns()[size_t(i)], ret[size_t(i)], 1e-9);
        ++episodes[size_t(v.task_of(i))];
        return_sum[size_t(v.task_of(i))] += ret[size_t(i)];
        terminations += term;
        truncations += trunc;
        length[size_t(i)] = 0;
        ret[size_t(i)] = 0.0;
      }
      ASSERT_EQ(v.env(i).elapsed_steps(), length[size_t(i)]);
      check_observation(i);
    }
  }
  const std::vector<TaskEpisodeStats> stats = v.take_stats();
  for (size_t task = 0; task < stats.size(); ++task) {
    EXPECT_EQ(stats[task].episodes, episodes[task]);
    EXPECT_NEAR(stats[task].return_sum, return_sum[task], 1e-6);
  }
  EXPECT_GT(truncations, 0);
  // Training starts (e.g. Taxi's passenger on board half the time) make random play end some episodes. Random
  // motor noise does not topple the ant (its fall is tested in mujoco_envs_test.cpp).
  if (family->can_terminate() && c.phase == Phase::Train && !spec.continuous()) {
    EXPECT_GT(terminations, 0) << "random play should end some episodes by termination";
  }
}

INSTANTIATE_TEST_SUITE_P(EveryFamilyAndPhase, RandomPlay, ::testing::ValuesIn(play_cases()),
                         [](const ::testing::TestParamInfo<PlayCase>& p) { return p.param.label; });

}  // namespace
}  // namespace msol::envs
