// The batched engine: contiguous task layout, automatic reset with final observations, per-task episode
// bookkeeping, seeding per env, and a checkpoint round trip that continues bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "envs/moving_bandits.h"
#include "envs/task_family.h"
#include "envs/taxi.h"
#include "envs/vec_env.h"

namespace msol::envs {
namespace {

TaxiEnv& taxi_at(VecEnv& v, int i) { return dynamic_cast<TaxiEnv&>(v.env(i)); }

std::vector<int64_t> index_of_env(const Env& e) {
  std::vector<int64_t> out(size_t(e.spec().obs_active));
  e.write_obs_index(out.data());
  return out;
}

std::vector<int64_t> engine_index(const VecEnv& v, int i) {
  const int k = v.spec().obs_active;
  return std::vector<int64_t>(v.obs_index() + i * k, v.obs_index() + (i + 1) * k);
}

std::vector<int64_t> engine_final_index(const VecEnv& v, int i) {
  const int k = v.spec().obs_active;
  return std::vector<int64_t>(v.final_obs_index() + i * k, v.final_obs_index() + (i + 1) * k);
}

// Cheap deterministic action stream for tests.
struct ActionStream {
  uint64_t s = 0x9e3779b97f4a7c15ULL;
  int next(int n) {
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    return int(s % uint64_t(n));
  }
  void fill(std::vector<int64_t>& a, int n) {
    for (auto& x : a) x = next(n);
  }
};

// Everything an engine exposes after a step, compared bit for bit.
struct Snapshot {
  std::vector<int64_t> obs_index, final_obs_index;
  std::vector<float> obs, final_obs, rewards;
  std::vector<uint8_t> terminated, truncated, episode_start;
  explicit Snapshot(const VecEnv& v) {
    const size_t n = size_t(v.num_envs());
    const size_t k = size_t(v.one_hot() ? v.spec().obs_active : v.spec().obs_dim);
    // final_obs is defined only for envs whose episode ended this step; elsewhere it is stale.
    for (size_t i = 0; i < n; ++i) {
      const bool ended = v.episode_start()[i] != 0;
      for (size_t j = i * k; j < (i + 1) * k; ++j) {
        if (v.one_hot()) {
          obs_index.push_back(v.obs_index()[j]);
          final_obs_index.push_back(ended ? v.final_obs_index()[j] : -1);
        } else {
          obs.push_back(v.obs()[j]);
          final_obs.push_back(ended ? v.final_obs()[j] : -1.0f);
        }
      }
    }
    rewards.assign(v.rewards(), v.rewards() + n);
    terminated.assign(v.terminated(), v.terminated() + n);
    truncated.assign(v.truncated(), v.truncated() + n);
    episode_start.assign(v.episode_start(), v.episode_start() + n);
  }
  bool operator==(const Snapshot& o) const {
    auto same_bits = [](const std::vector<float>& a, const std::vector<float>& b) {
      return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
    };
    return obs_index == o.obs_index && final_obs_index == o.final_obs_index && same_bits(obs, o.obs) &&
           same_bits(final_obs, o.final_obs) && same_bits(rewards, o.rewards) && terminated == o.terminated &&
           truncated == o.truncated && episode_start == o.episode_start;
  }
};

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

TEST(VecEnv, TaxiEnginePlacesThreeEnvsPerTaskContiguouslyInTaskOrder) {
  const auto family = make_family("taxi");
  VecEnv v(*family, Phase::Train, 3, 1);
  ASSERT_EQ(v.num_envs(), 36);
  EXPECT_EQ(v.num_tasks(), 12);
  EXPECT_EQ(v.envs_per_task(), 3);
  const std::vector<std::string> names = family->tasks(Phase::Train);
  for (int i = 0; i < 36; ++i) {
    EXPECT_EQ(v.task_of(i), i / 3);
    const TaxiConfig& c = taxi_at(v, i).config();
    const std::string name = {kLandmarkLetters[size_t(c.pickup)], '-', kLandmarkLetters[size_t(c.dropoff)]};
    EXPECT_EQ(name, names[size_t(i / 3)]) << "env " << i;
  }
}

// One rank of a run across processes builds the engine of its tasks alone: the same envs, seeded the same.
TEST(VecEnv, ATaskRangeEngineStepsExactlyAsThoseTasksOfTheWholeEngine) {
  const auto family = make_family("taxi");
  VecEnv whole(*family, Phase::Train, 3, 7, 2), part(*family, Phase::Train, 3, 7, 2, 4, 5);
  ASSERT_EQ(part.num_envs(), 15);
  EXPECT_EQ(part.num_tasks(), 5);
  whole.reset();
  part.reset();
  std::vector<int64_t> actions(36);
  for (int t = 0; t < 120; ++t) {
    for (int i = 0; i < 36; ++i) actions[size_t(i)] = (i * 7 + t * 3) % 6;
    whole.step(actions.data());
    part.step(actions.data() + 12);
    for (int i = 0; i < 15; ++i) {
      ASSERT_EQ(part.obs_index()[i], whole.obs_index()[i + 12]) << "step " << t << " env " << i;
      ASSERT_EQ(part.rewards()[i], whole.rewards()[i + 12]);
    }
  }
  const std::vector<TaskEpisodeStats> ws = whole.take_stats(), ps = part.take_stats();
  for (int k = 0; k < 5; ++k) EXPECT_EQ(ps[size_t(k)].episodes, ws[size_t(k + 4)].episodes);
  EXPECT_THROW(VecEnv(*family, Phase::Train, 3, 7, 2, 10, 3), std::invalid_argument);
}

TEST(VecEnv, ResetMarksEveryEnvAsEpisodeStartAndWritesItsObservation) {
  const auto family = make_family("taxi");
  VecEnv v(*family, Phase::Train, 3, 2);
  v.reset();
  for (int i = 0; i < v.num_envs(); ++i) {
    EXPECT_EQ(v.episode_start()[i], 1);
    EXPECT_EQ(engine_index(v, i), index_of_env(v.env(i)));
    EXPECT_EQ(v.env(i).elapsed_steps(), 0);
  }
}

TEST(VecEnv, StepWritesRewardsFlagsAndTheNextObservation) {
  const auto family = make_family("taxi");
  VecEnv v(*family, Phase::Train, 3, 2);
  v.reset();
  std::vector<int64_t> actions(36);
  ActionStream as;
  for (int t = 0; t < 10; ++t) {
    as.fill(actions, 5);  // moves and no-ops only: no episode can end within 10 steps
    v.step(actions.data());
    for (int i = 0; i < 36; ++i) {
      EXPECT_FLOAT_EQ(v.rewards()[i], -0.1f);
      EXPECT_EQ(v.terminated()[i], 0);
      EXPECT_EQ(v.truncated()[i], 0);
      EXPECT_EQ(v.episode_start()[i], 0);
      EXPECT_EQ(engine_index(v, i), index_of_env(v.env(i)));
      EXPECT_EQ(v.env(i).elapsed_steps(), t + 1);
    }
  }
}

TEST(VecEnv, TerminatedEnvResetsAndKeepsItsLastObservationInFinalObs) {
  const auto family = make_family("taxi");
  VecEnv v(*family, Phase::Train, 3, 3);
  v.reset();
  // Env 4 is task 1 (R-Y): put it on Y with the passenger, then drop off.
  TaxiEnv& e = taxi_at(v, 4);
  e.set_state(Cell{1, 6}, true);
  std::vector<int64_t> actions(36, kNoop);
  actions[4] = kPickDrop;
  v.step(actions.data());
  EXPECT_EQ(v.terminated()[4], 1);
  EXPECT_EQ(v.truncated()[4], 0);
  EXPECT_FLOAT_EQ(v.rewards()[4], 2.0f);
  EXPECT_EQ(v.episode_start()[4], 1);
  EXPECT_EQ(engine_final_index(v, 4), (std::vector<int64_t>{36 + 5 * 6 + 0}));
  EXPECT_EQ(engine_index(v, 4), index_of_env(e));  // the new episode's first observation
  EXPECT_EQ(e.elapsed_steps(), 0);
  for (int i = 0; i < 36; ++i)
    if (i != 4) {
      EXPECT_EQ(v.episode_start()[i], 0);
    }
  EXPECT_FLOAT_EQ(float(v.last_returns()[4]), 2.0f);
  EXPECT_TRUE(std::isnan(v.last_returns()[3]));
  const std::vector<TaskEpisodeStats> stats = v.take_stats();
  ASSERT_EQ(stats.size(), 12u);
  EXPECT_EQ(stats[1].episodes, 1);
  EXPECT_NEAR(stats[1].return_sum, 2.0, 1e-6);
  EXPECT_EQ(stats[1].length_sum, 1.0);
  for (size_t t = 0; t < 12; ++t)
    if (t != 1) {
      EXPECT_EQ(stats[t].episodes, 0);
    }
}

TEST(VecEnv, EveryEnvTruncatesAtStep50AndStatsCountEpisodesPerTask) {
  const auto family = make_family("taxi");
  VecEnv v(*family, Phase::Train, 3, 4);
  v.reset();
  std::vector<int64_t> noop(36, kNoop);
  std::vector<std::vector<int64_t>> before(36);
  for (int t = 1; t <= 50; ++t) {
    for (int i = 0; i < 36; ++i) before[size_t(i)] = engine_index(v, i);
    v.step(noop.data());
    for (int i = 0; i < 36; ++i) {
      ASSERT_EQ(v.truncated()[i], t == 50 ? 1 : 0);
      ASSERT_EQ(v.terminated()[i], 0);
      ASSERT_EQ(v.episode_start()[i], t == 50 ? 1 : 0);
    }
  }
  for (int i = 0; i < 36; ++i) {
    EXPECT_EQ(engine_final_index(v, i), before[size_t(i)]);  // a no-op keeps the state
    EXPECT_NEAR(v.last_returns()[size_t(i)], -5.0, 1e-5);
  }
  const std::vector<TaskEpisodeStats> stats = v.take_stats();
  for (const TaskEpisodeStats& s : stats) {
    EXPECT_EQ(s.episodes, 3);
    EXPECT_NEAR(s.mean_return(), -5.0, 1e-5);
    EXPECT_EQ(s.mean_length(), 50.0);
  }
  // take_stats starts afresh.
  for (const TaskEpisodeStats& s : v.take_stats()) {
    EXPECT_EQ(s.episodes, 0);
    EXPECT_EQ(s.return_sum, 0.0);
    EXPECT_EQ(s.mean_return(), 0.0);
  }
}

TEST(VecEnv, DenseEngineKeepsTheEndedEpisodesObservationInFinalObs) {
  const auto family = make_family("moving-bandits");
  VecEnv v(*family, Phase::Train, 3, 5);
  v.reset();
  ASSERT_EQ(v.num_envs(), 30);
  std::vector<int64_t> right(30, 1);
  for (int t = 1; t <= 50; ++t) v.step(right.data());
  for (int i = 0; i < 30; ++i) {
    const float* fin = v.final_obs() + i * 6;
    const float* now = v.obs() + i * 6;
    EXPECT_FLOAT_EQ(fin[0], (200.0f + 50 * 20.0f) / 400.0f);  // 50 steps of +20
    EXPECT_FLOAT_EQ(fin[1], 0.5f);
    EXPECT_FLOAT_EQ(now[0], 0.5f);  // new episode at (200,200)
    EXPECT_FLOAT_EQ(now[1], 0.5f);
    EXPECT_NE(fin[2], now[2]);  // goals re-drawn
    EXPECT_EQ(v.episode_start()[i], 1);
    EXPECT_EQ(v.truncated()[i], 1);
  }
}

TEST(VecEnv, EnvIUsesTheSeedDerivedFromRunSeedAndIndex) {
  const auto family = make_family("taxi");
  const uint64_t seed = 77;
  VecEnv v(*family, Phase::Train, 3, seed);
  v.reset();
  for (int i : {0, 1, 5, 35}) {
    std::unique_ptr<Env> solo = family->make_env(i / 3, Phase::Train);
    Rng rng(derive_seed(seed, uint64_t(i)));
    solo->reset(rng);
    EXPECT_EQ(solo->save_state(), v.env(i).save_state()) << "env " << i;
  }
}

TEST(VecEnv, SameSeedGivesTheSameTrajectories) {
  const auto family = make_family("taxi-directional");
  VecEnv a(*family, Phase::Train, 3, 9), b(*family, Phase::Train, 3, 9);
  a.reset();
  b.reset();
  ASSERT_TRUE(Snapshot(a) == Snapshot(b));
  std::vector<int64_t> actions(36);
  ActionStream as;
  for (int t = 0; t < 500; ++t) {
    as.fill(actions, 5);
    a.step(actions.data());
    b.step(actions.data());
    ASSERT_TRUE(Snapshot(a) == Snapshot(b)) << "step " << t;
  }
}

// Start states of `resets` consecutive episodes of env i, driven by no-ops to the time limit.
std::vector<std::vector<double>> start_states(VecEnv& v, int env, int resets) {
  std::vector<std::vector<double>> out;
  std::vector<int64_t> noop(size_t(v.num_envs()), 0);
  v.reset();
  for (int r = 0; r < resets; ++r) {
    out.push_back(v.env(env).save_state());
    for (int t = 0; t < v.spec().time_limit; ++t) v.step(noop.data());
  }
  return out;
}

TEST(VecEnv, DifferentSeedsStreamsOrEnvIndicesGiveDifferentStarts) {
  const auto family = make_family("taxi");
  VecEnv a(*family, Phase::Train, 3, 1), b(*family, Phase::Train, 3, 2), c(*family, Phase::Train, 3, 1, 1);
  const auto sa0 = start_states(a, 0, 20), sb0 = start_states(b, 0, 20), sc0 = start_states(c, 0, 20);
  const auto sa1 = start_states(a, 1, 20);  // same task as env 0
  EXPECT_NE(sa0, sb0);
  EXPECT_NE(sa0, sc0);
  EXPECT_NE(sa0, sa1);
  // Same seed repeats.
  VecEnv a2(*family, Phase::Train, 3, 1);
  EXPECT_EQ(start_states(a2, 0, 20), sa0);
}

TEST(VecEnv, DifferentEnvIndicesGiveDifferentMovingBanditsGoals) {
  const auto family = make_family("moving-bandits");
  VecEnv v(*family, Phase::Train, 3, 1);
  v.reset();
  for (int i = 1; i < v.num_envs(); ++i) EXPECT_NE(v.obs()[i * 6 + 2], v.obs()[2]) << "env " << i;
}

void expect_round_trip_continues_identically(const std::string& family_name) {
  SCOPED_TRACE(family_name);
  const auto family = make_family(family_name);
  VecEnv a(*family, Phase::Train, 3, 31);
  a.reset();
  const int n = a.num_envs(), na = a.spec().num_actions;
  std::vector<int64_t> actions(static_cast<size_t>(n));
  ActionStream as;
  for (int t = 0; t < 137; ++t) {
    as.fill(actions, na);
    a.step(actions.data());
  }
  const VecEnv::State saved = a.save_state();
  VecEnv b(*family, Phase::Train, 3, 999);  // a different seed: everything must come from the state
  b.load_state(saved);
  for (int t = 0; t < 300; ++t) {
    as.fill(actions, na);
    a.step(actions.data());
    b.step(actions.data());
    ASSERT_TRUE(Snapshot(a) == Snapshot(b)) << "step " << t;
  }
  ASSERT_TRUE(same_bits(a.last_returns(), b.last_returns()));
  const auto sa = a.take_stats(), sb = b.take_stats();
  ASSERT_EQ(sa.size(), sb.size());
  for (size_t t = 0; t < sa.size(); ++t) {
    EXPECT_EQ(sa[t].episodes, sb[t].episodes);
    EXPECT_EQ(sa[t].return_sum, sb[t].return_sum);
    EXPECT_EQ(sa[t].length_sum, sb[t].length_sum);
  }
  EXPECT_GT(sa[0].episodes, 0);  // the continuation crossed episode boundaries
}

TEST(VecEnv, SavedStateContinuesBitwiseIdenticallyForTaxi) { expect_round_trip_continues_identically("taxi"); }
TEST(VecEnv, SavedStateContinuesBitwiseIdenticallyForDirectionalTaxi) {
  expect_round_trip_continues_identically("taxi-directional");
}
TEST(VecEnv, SavedStateContinuesBitwiseIdenticallyForMovingBandits) {
  expect_round_trip_continues_identically("moving-bandits");
}

TEST(VecEnv, LoadStateRestoresTheObservationBuffers) {
  const auto family = make_family("taxi");
  VecEnv a(*family, Phase::Train, 3, 31), b(*family, Phase::Train, 3, 32);
  a.reset();
  b.reset();
  b.load_state(a.save_state());
  for (int i = 0; i < 36; ++i) EXPECT_EQ(engine_index(b, i), engine_index(a, i));
  EXPECT_EQ(std::vector<uint8_t>(b.episode_start(), b.episode_start() + 36),
            std::vector<uint8_t>(a.episode_start(), a.episode_start() + 36));
}

TEST(VecEnv, LoadStateRejectsAStateOfAnotherSize) {
  const auto taxi = make_family("taxi");
  const auto bandits = make_family("moving-bandits");
  VecEnv a(*taxi, Phase::Train, 3, 1), b(*bandits, Phase::Train, 3, 1), c(*taxi, Phase::Train, 2, 1);
  EXPECT_THROW(a.load_state(b.save_state()), std::invalid_argument);
  EXPECT_THROW(a.load_state(c.save_state()), std::invalid_argument);
  VecEnv::State bad = a.save_state();
  bad.rngs[3] = "not a random engine";
  EXPECT_THROW(a.load_state(bad), std::invalid_argument);
}

TEST(VecEnv, LoadStateWithOneCorruptEnvChangesNothing) {
  const auto family = make_family("taxi");
  VecEnv a(*family, Phase::Train, 3, 1), b(*family, Phase::Train, 3, 2);
  a.reset();
  b.reset();
  const VecEnv::State before = b.save_state();
  VecEnv::State bad = a.save_state();
  bad.env_states[20] = {3, 1, 0, 0, 0, 0};  // a blocked cell
  EXPECT_THROW(b.load_state(bad), std::invalid_argument);
  const VecEnv::State after = b.save_state();
  EXPECT_EQ(after.env_states, before.env_states);
  EXPECT_EQ(after.rngs, before.rngs);
}

TEST(VecEnv, DenseObservationsOfAOneHotEngineMatchItsIndices) {
  FamilySettings s;
  s.plus_action = true;
  const auto family = make_family("taxi", s);
  VecEnv v(*family, Phase::Train, 3, 8);
  v.reset();
  std::vector<int64_t> actions(36);
  ActionStream as;
  for (int t = 0; t < 30; ++t) {
    as.fill(actions, 6);
    v.step(actions.data());
  }
  const int d = v.spec().obs_dim;
  ASSERT_EQ(d, 78);
  std::vector<float> dense(size_t(36 * d));
  v.write_dense_obs(dense.data());
  for (int i = 0; i < 36; ++i) {
    const std::vector<int64_t> idx = engine_index(v, i);
    ASSERT_EQ(idx.size(), 2u);
    EXPECT_EQ(idx[1], v.episode_start()[i] ? 72 : 72 + actions[size_t(i)]);
    int hot = 0;
    for (int j = 0; j < d; ++j) hot += dense[size_t(i * d + j)] != 0.0f;
    EXPECT_EQ(hot, 2);
    EXPECT_EQ(dense[size_t(i * d + idx[0])], 1.0f);
    EXPECT_EQ(dense[size_t(i * d + idx[1])], 1.0f);
  }
}

TEST(VecEnv, ExplicitEnvListsMustDivideIntoTasksAndShareOneSpec) {
  std::vector<std::unique_ptr<Env>> five;
  for (int i = 0; i < 5; ++i) five.push_back(std::make_unique<TaxiEnv>(TaxiConfig{}));
  EXPECT_THROW(VecEnv(std::move(five), 3, 1), std::invalid_argument);
  std::vector<std::unique_ptr<Env>> mixed;
  mixed.push_back(std::make_unique<TaxiEnv>(TaxiConfig{}));
  mixed.push_back(std::make_unique<MovingBanditsEnv>(MovingBanditsConfig{}));
  EXPECT_THROW(VecEnv(std::move(mixed), 1, 1), std::invalid_argument);
  std::vector<std::unique_ptr<Env>> four;
  for (int i = 0; i < 4; ++i) four.push_back(std::make_unique<TaxiEnv>(TaxiConfig{}));
  VecEnv v(std::move(four), 2, 1);
  EXPECT_EQ(v.num_tasks(), 2);
  EXPECT_EQ(v.task_of(3), 1);
  const auto family = make_family("taxi");
  EXPECT_THROW(VecEnv(*family, Phase::Train, 0, 1), std::invalid_argument);
}

}  // namespace
}  // namespace msol::envs
