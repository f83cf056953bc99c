// The MuJoCo families and the engine's continuous actions: model loading and its one-line errors, determinism,
// resets and autoreset, terminated/truncated, save/restore mid-episode, action checks, each family's rewards, and
// point-bandits' scripted reference against random actions.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "envs/ant.h"
#include "envs/mujoco_model.h"
#include "envs/point_bandits.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"

namespace msol::envs {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kMujocoFamilies = {"point-bandits", "ant-movement", "ant-bandits"};

// Uniform actions within the spec's bounds, from a fixed stream.
std::vector<float> random_actions(const EnvSpec& spec, int envs, Rng& rng) {
  std::vector<float> a(size_t(envs * spec.action_dim));
  for (size_t i = 0; i < a.size(); ++i) {
    const size_t j = i % size_t(spec.action_dim);
    a[i] = std::uniform_real_distribution<float>(spec.action_low[j], spec.action_high[j])(rng);
  }
  return a;
}

// Everything the engine hands out after each of `steps` steps, as bytes.
struct Trajectory {
  std::vector<float> obs, final_obs, rewards;
  std::vector<uint8_t> flags;
  bool operator==(const Trajectory& o) const {
    return obs == o.obs && final_obs == o.final_obs && rewards == o.rewards && flags == o.flags;
  }
};

void record(const VecEnv& v, Trajectory& t) {
  const size_t n = size_t(v.num_envs()), d = size_t(v.spec().obs_dim);
  t.obs.insert(t.obs.end(), v.obs(), v.obs() + n * d);
  t.final_obs.insert(t.final_obs.end(), v.final_obs(), v.final_obs() + n * d);
  t.rewards.insert(t.rewards.end(), v.rewards(), v.rewards() + n);
  t.flags.insert(t.flags.end(), v.terminated(), v.terminated() + n);
  t.flags.insert(t.flags.end(), v.truncated(), v.truncated() + n);
  t.flags.insert(t.flags.end(), v.episode_start(), v.episode_start() + n);
}

Trajectory run(const std::string& family_name, uint64_t seed, int steps, uint64_t action_seed = 7) {
  const auto family = make_family(family_name);
  VecEnv v(*family, Phase::Train, 2, seed);
  v.reset();
  Rng rng(action_seed);
  Trajectory t;
  record(v, t);
  for (int s = 0; s < steps; ++s) {
    const std::vector<float> a = random_actions(v.spec(), v.num_envs(), rng);
    v.step(a.data());
    record(v, t);
  }
  return t;
}

class MujocoFamily : public ::testing::TestWithParam<std::string> {};

TEST_P(MujocoFamily, SameSeedGivesBitwiseTheSameTrajectoriesAndAnotherSeedDiffers) {
  // 60 steps cross the 50-step time limit: autoreset is part of the comparison.
  const Trajectory a = run(GetParam(), 11, 60), b = run(GetParam(), 11, 60), c = run(GetParam(), 12, 60);
  EXPECT_TRUE(a == b);
  EXPECT_NE(a.obs, c.obs);
}

TEST_P(MujocoFamily, SpecIsContinuousWithUnitBoundsAndNamesEachComponent) {
  const auto family = make_family(GetParam());
  const EnvSpec& s = family->spec();
  EXPECT_TRUE(s.continuous());
  EXPECT_EQ(s.num_actions, 0);
  EXPECT_EQ(int(s.action_low.size()), s.action_dim);
  EXPECT_EQ(int(family->action_names().size()), s.action_dim);
  for (int j = 0; j < s.action_dim; ++j) {
    EXPECT_EQ(s.action_low[size_t(j)], -1.0f);
    EXPECT_EQ(s.action_high[size_t(j)], 1.0f);
  }
  // The env built from the loaded model agrees with the family's static spec.
  const auto env = family->make_env(0, Phase::Train);
  EXPECT_EQ(env->spec().obs_dim, s.obs_dim);
  EXPECT_EQ(env->spec().action_dim, s.action_dim);
  EXPECT_EQ(env->spec().action_low, s.action_low);
  EXPECT_EQ(env->spec().action_high, s.action_high);
}

TEST_P(MujocoFamily, SaveRestoreMidEpisodeContinuesBitwise) {
  const auto family = make_family(GetParam());
  VecEnv a(*family, Phase::Train, 2, 5);
  a.reset();
  Rng rng(3);
  for (int s = 0; s < 17; ++s) a.step(random_actions(a.spec(), a.num_envs(), rng).data());
  const VecEnv::State saved = a.save_state();
  // A fresh engine of another seed, restored, must follow the first one exactly, through the autoreset at 50.
  VecEnv b(*family, Phase::Train, 2, 99);
  b.reset();
  b.load_state(saved);
  Trajectory ta, tb;
  for (int s = 0; s < 40; ++s) {
    const std::vector<float> act = random_actions(a.spec(), a.num_envs(), rng);
    a.step(act.data());
    b.step(act.data());
    record(a, ta);
    record(b, tb);
  }
  EXPECT_TRUE(ta == tb);
  EXPECT_EQ(a.save_state().env_states, b.save_state().env_states);
}

TEST_P(MujocoFamily, LoadStateRefusesABrokenStateAndKeepsTheEnv) {
  const auto family = make_family(GetParam());
  auto env = family->make_env(0, Phase::Train);
  Rng rng(1);
  env->reset(rng);
  const std::vector<double> good = env->save_state();
  std::vector<double> shorter(good.begin(), good.end() - 1);
  EXPECT_THROW(env->load_state(shorter), std::invalid_argument);
  std::vector<double> nan = good;
  nan[5] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(env->load_state(nan), std::invalid_argument);
  std::vector<double> late = good;
  late[0] = env->spec().time_limit + 1;
  EXPECT_THROW(env->load_state(late), std::invalid_argument);
  EXPECT_EQ(env->save_state(), good);
}

TEST_P(MujocoFamily, EpisodesAreTruncatedAtTheTimeLimitAndResetInTheSameStep) {
  FamilySettings s;
  s.time_limit = 7;
  const auto family = make_family(GetParam(), s);
  VecEnv v(*family, Phase::Train, 1, 2);
  v.reset();
  const int n = v.num_envs(), d = v.spec().obs_dim;
  std::vector<float> zero(size_t(n * v.spec().action_dim), 0.0f);
  for (int t = 1; t <= 7; ++t) {
    std::vector<float> before(v.obs(), v.obs() + n * d);
    v.step(zero.data());
    for (int i = 0; i < n; ++i) {
      ASSERT_FALSE(v.terminated()[i]) << "a resting body does not fall";
      ASSERT_EQ(v.truncated()[i] != 0, t == 7) << "step " << t;
      ASSERT_EQ(v.episode_start()[i] != 0, t == 7);
      ASSERT_EQ(v.env(i).elapsed_steps(), t == 7 ? 0 : t);
    }
  }
  // The new episode's first observation differs from the final one (new goals or new start noise).
  EXPECT_NE(std::vector<float>(v.obs(), v.obs() + d), std::vector<float>(v.final_obs(), v.final_obs() + d));
  const auto stats = v.take_stats();
  for (const auto& st : stats) EXPECT_EQ(st.episodes, 1);
}

TEST_P(MujocoFamily, BadActionsAreRefusedNamingTheEnvAndComponentAndNothingMoves) {
  const auto family = make_family(GetParam());
  VecEnv v(*family, Phase::Train, 1, 4);
  v.reset();
  const int n = v.num_envs(), dim = v.spec().action_dim;
  const VecEnv::State before = v.save_state();
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(), 1.5f, -1.0001f}) {
    std::vector<float> a(size_t(n * dim), 0.25f);
    a[size_t((n - 1) * dim + 1)] = bad;  // the last env's second component: earlier envs must not have moved
    try {
      v.step(a.data());
      FAIL() << "accepted " << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fmt::format("action of env {}: component 1", n - 1)), std::string::npos)
          << e.what();
    }
    EXPECT_EQ(v.save_state().env_states, before.env_states);
  }
  // Integer actions are refused on a continuous engine, float actions straight into an env too.
  std::vector<int64_t> ints(size_t(n), 0);
  EXPECT_THROW(v.step(ints.data()), std::logic_error);
  Rng rng(1);
  EXPECT_THROW(v.env(0).step(0, rng), std::logic_error);
  std::vector<float> one(size_t(dim), 0.0f);
  one[0] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(v.env(0).step_continuous(one.data(), rng), std::invalid_argument);
  one[0] = 1.0f;  // bounds are inclusive
  EXPECT_NO_THROW(v.env(0).step_continuous(one.data(), rng));
}

INSTANTIATE_TEST_SUITE_P(Each, MujocoFamily, ::testing::ValuesIn(kMujocoFamilies),
                         [](const ::testing::TestParamInfo<std::string>& p) {
                           std::string s = p.param;
                           for (char& c : s)
                             if (c == '-') c = '_';
                           return s;
                         });

TEST(MujocoEngine, DiscreteFamiliesRefuseFloatActions) {
  const auto family = make_family("moving-bandits");
  VecEnv v(*family, Phase::Train, 1, 1);
  v.reset();
  std::vector<float> a(size_t(v.num_envs() * 2), 0.0f);
  EXPECT_THROW(v.step(a.data()), std::logic_error);
  Rng rng(1);
  EXPECT_THROW(v.env(0).step_continuous(a.data(), rng), std::logic_error);
}

TEST(MujocoEngine, ActionViolationNamesTheComponentAndTheBounds) {
  EnvSpec s;
  s.action_dim = 2;
  s.action_low = {-1.0f, 0.0f};
  s.action_high = {1.0f, 2.0f};
  const float ok[2] = {-1.0f, 2.0f}, low[2] = {0.0f, -0.5f}, nan[2] = {std::nanf(""), 0.0f};
  EXPECT_EQ(action_violation(s, ok), "");
  EXPECT_EQ(action_violation(s, low), "component 1 = -0.5 is outside [0, 2]");
  EXPECT_EQ(action_violation(s, nan), "component 0 = nan is not finite");
}

// A temporary assets directory for MSOL_ASSETS_DIR, restored afterwards.
class AssetsDir {
 public:
  AssetsDir() : path_(fs::temp_directory_path() / fmt::format("msol-assets-{}", ::getpid())) {
    fs::create_directories(path_);
    ::setenv("MSOL_ASSETS_DIR", path_.c_str(), 1);
  }
  ~AssetsDir() {
    ::unsetenv("MSOL_ASSETS_DIR");
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  AssetsDir(const AssetsDir&) = delete;
  AssetsDir& operator=(const AssetsDir&) = delete;
  const fs::path& path() const { return path_; }
  void write(const std::string& file, const std::string& text) const { std::ofstream(path_ / file) << text; }

 private:
  fs::path path_;
};

std::string load_error(const std::string& family) {
  try {
    make_family(family)->make_env(0, Phase::Train);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(MujocoModels, TheProjectsModelsLoadWithTheSizesTheFamiliesNeed) {
  const MjModelPtr point = load_model(find_asset("point_mass.xml"), {2, 2, 2});
  const MjModelPtr ant = load_model(find_asset("ant.xml"), {AntEnv::kNq, AntEnv::kNv, AntEnv::kNu});
  EXPECT_TRUE(point && ant);
  // Every env of a family shares the family's one compiled model.
  const auto family = make_family("ant-movement");
  const auto a = family->make_env(0, Phase::Train), b = family->make_env(3, Phase::Train);
  EXPECT_EQ(dynamic_cast<const MujocoEnv&>(*a).model().get(), dynamic_cast<const MujocoEnv&>(*b).model().get());
}

TEST(MujocoModels, AMissingModelFileGivesOneLineNamingIt) {
  const AssetsDir dir;
  const std::string msg = load_error("point-bandits");
  EXPECT_NE(msg.find((dir.path() / "point_mass.xml").string()), std::string::npos) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  EXPECT_NE(msg.find("model file"), std::string::npos) << msg;
}

TEST(MujocoModels, ABrokenModelFileGivesOneLineWithMujocosMessage) {
  const AssetsDir dir;
  dir.write("ant.xml", "<mujoco model=\"broken\">\n  <worldbody>\n    <body><geom type=\"sphere\"/>\n</mujoco>\n");
  const std::string msg = load_error("ant-bandits");
  EXPECT_EQ(msg.rfind(fmt::format("model file {}: ", (dir.path() / "ant.xml").string()), 0), 0u) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  EXPECT_GT(msg.size(), (dir.path() / "ant.xml").string().size() + 20) << "MuJoCo's own text follows: " << msg;
}

TEST(MujocoModels, AModelOfTheWrongShapeIsRefused) {
  const AssetsDir dir;
  dir.write("ant.xml",
            "<mujoco><worldbody><body><joint type=\"slide\"/><geom type=\"sphere\" size=\"0.1\"/></body></worldbody>"
            "<actuator><motor joint=\"\" ctrllimited=\"true\" ctrlrange=\"-1 1\"/></actuator></mujoco>");
  EXPECT_NE(load_error("ant-movement").find("model file"), std::string::npos);
  dir.write("point_mass.xml",
            "<mujoco><worldbody><body><joint name=\"x\" type=\"slide\"/><joint name=\"y\" type=\"slide\" axis=\"0 1 0\"/>"
            "<geom type=\"sphere\" size=\"0.1\"/></body></worldbody><actuator><motor joint=\"x\"/><motor joint=\"y\"/>"
            "</actuator></mujoco>");
  EXPECT_NE(load_error("point-bandits").find("not limited to ctrlrange"), std::string::npos) << load_error("point-bandits");
}

// MuJoCo drops the constraints that do not fit its buffers and only counts a warning: the engine stops instead.
TEST(MujocoModels, AStepThatOverflowsTheConstraintBuffersIsAnErrorNamingTheSizes) {
  std::ifstream in(find_asset("ant.xml"));
  std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string sizes = "<size njmax=\"200\" nconmax=\"50\"/>";
  ASSERT_NE(xml.find(sizes), std::string::npos);
  xml.replace(xml.find(sizes), sizes.size(), "<size njmax=\"2\" nconmax=\"50\"/>");  // a standing ant needs more
  const AssetsDir dir;
  dir.write("ant.xml", xml);
  const auto family = make_family("ant-movement");
  auto env = family->make_env(0, Phase::Train);
  Rng rng(1);
  env->reset(rng);
  const std::vector<float> zero(AntEnv::kNu, 0.0f);
  std::string msg;
  try {
    for (int t = 0; t < 50 && msg.empty(); ++t) env->step_continuous(zero.data(), rng);
  } catch (const std::runtime_error& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("njmax = 2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("<size>"), std::string::npos) << msg;
  // The project's own ant stands and walks within its buffers (the families' tests step it).
}

TEST(MujocoModels, FamiliesAreBuiltWithoutTouchingTheirModelFiles) {
  const AssetsDir dir;  // empty: every load would fail
  for (const std::string& name : kMujocoFamilies) {
    const auto family = make_family(name);
    EXPECT_GT(family->spec().obs_dim, 0);
    EXPECT_FALSE(family->tasks(Phase::Train).empty());
  }
}

TEST(PointBandits, ObservationIsPositionVelocityAndBothGoals) {
  const auto family = make_family("point-bandits");
  auto env = family->make_env(1, Phase::Train);
  Rng rng(8);
  env->reset(rng);
  auto& pb = dynamic_cast<PointBanditsEnv&>(*env);
  EXPECT_EQ(pb.config().correct_goal, 1);
  pb.set_goals(0.5, -0.5, -0.25, 0.75);
  pb.set_physics({0.1, 0.2}, {0.3, -0.4});
  std::vector<float> obs(8);
  pb.write_obs(obs.data());
  EXPECT_EQ(obs, (std::vector<float>{0.1f, 0.2f, 0.3f, -0.4f, 0.5f, -0.5f, -0.25f, 0.75f}));
}

TEST(PointBandits, RewardOnlyWithinTheRadiusOfTheTasksGoal) {
  const auto family = make_family("point-bandits");
  for (int task : {0, 1}) {
    auto env = family->make_env(task, Phase::Train);
    Rng rng(2);
    env->reset(rng);
    auto& pb = dynamic_cast<PointBanditsEnv&>(*env);
    pb.set_goals(0.0, 0.0, 0.9, 0.9);  // the point rests at the origin, on goal 0
    const float zero[2] = {0.0f, 0.0f};
    EXPECT_EQ(env->step_continuous(zero, rng).reward, task == 0 ? 1.0f : 0.0f);
    pb.set_physics({0.9 - 0.26, 0.9}, {0.0, 0.0});  // just outside goal 1's disc
    EXPECT_EQ(env->step_continuous(zero, rng).reward, 0.0f);
    pb.set_physics({0.9 - 0.24, 0.9}, {0.0, 0.0});
    EXPECT_EQ(env->step_continuous(zero, rng).reward, task == 1 ? 1.0f : 0.0f);
  }
}

TEST(PointBandits, ForcePushesThePointAlongItsAxisAtUnderATenthPerStep) {
  const auto family = make_family("point-bandits");
  auto env = family->make_env(0, Phase::Train);
  Rng rng(2);
  env->reset(rng);
  const auto& pb = dynamic_cast<const PointBanditsEnv&>(*env);
  const float push[2] = {1.0f, -1.0f};
  double x = 0.0;
  for (int t = 0; t < 20; ++t) {
    env->step_continuous(push, rng);
    EXPECT_GT(pb.qpos()[0], x);
    EXPECT_LT(pb.qpos()[0] - x, 0.1);
    x = pb.qpos()[0];
  }
  EXPECT_NEAR(pb.qpos()[1], -pb.qpos()[0], 1e-12);
  EXPECT_GT(x, 1.0) << "twenty steps of full force cover the arena's half width";
}

TEST(PointBandits, TheScriptedReferenceBeatsRandomActionsByFar) {
  const auto family = make_family("point-bandits");
  VecEnv v(*family, Phase::Train, 10, 21);  // 100 episodes
  v.reset();
  const double reference = family->optimal_start_return(v);
  // The reference really is the return of its controller, played in the engine.
  double played = 0.0, random_return = 0.0;
  {
    VecEnv w(*family, Phase::Train, 10, 21);
    w.reset();
    const int n = w.num_envs();
    std::vector<float> a(size_t(n * 2));
    for (int t = 0; t < w.spec().time_limit; ++t) {
      for (int i = 0; i < n; ++i) dynamic_cast<const PointBanditsEnv&>(w.env(i)).reference_action(&a[size_t(2 * i)]);
      w.step(a.data());
      for (int i = 0; i < n; ++i) played += w.rewards()[i];
    }
    played /= n;
  }
  EXPECT_NEAR(played, reference, 1e-9);
  Rng rng(4);
  const int n = v.num_envs();
  for (int t = 0; t < v.spec().time_limit; ++t) {
    v.step(random_actions(v.spec(), n, rng).data());
    for (int i = 0; i < n; ++i) random_return += v.rewards()[i];
  }
  random_return /= n;
  EXPECT_GT(reference, 30.0) << "the controller reaches the goal in well under 20 of 50 steps";
  EXPECT_GT(reference, random_return + 20.0) << "random " << random_return;
}

TEST(AntMovement, RewardIsTheSpeedAlongTheTasksDirectionMinusTheControlCost) {
  const auto family = make_family("ant-movement");
  EXPECT_EQ(family->tasks(Phase::Train), (std::vector<std::string>{"+x", "-x", "+y", "-y"}));
  for (int task = 0; task < 4; ++task) {
    auto env = family->make_env(task, Phase::Train);
    Rng rng(6);
    env->reset(rng);
    auto& ant = dynamic_cast<AntEnv&>(*env);
    // Slide the whole ant at 1 m/s along +x (plus a little +y): the first step's reward is mostly that speed.
    std::vector<double> q(ant.qpos(), ant.qpos() + AntEnv::kNq), v(AntEnv::kNv, 0.0);
    q[2] += 0.05;  // just above the floor, so that friction barely acts in 0.05 s
    v[0] = 1.0;
    v[1] = 0.25;
    ant.set_physics(q, v);
    const double x0 = ant.qpos()[0], y0 = ant.qpos()[1];
    std::vector<float> a(AntEnv::kNu, 0.5f);
    const float reward = env->step_continuous(a.data(), rng).reward;
    const double dx = ant.qpos()[0] - x0, dy = ant.qpos()[1] - y0;
    const double along[4] = {dx, -dx, dy, -dy};
    EXPECT_NEAR(reward, along[task] / ant.control_dt() - 0.5 * 8 * 0.25, 1e-5) << "task " << task;
    EXPECT_GT(dx, 0.03);
  }
}

TEST(AntMovement, AFlippedAntTerminatesTheEpisodeAndTheEngineResetsIt) {
  const auto family = make_family("ant-movement");
  VecEnv v(*family, Phase::Train, 1, 3);
  v.reset();
  auto& ant = dynamic_cast<AntEnv&>(v.env(2));
  std::vector<double> q(ant.qpos(), ant.qpos() + AntEnv::kNq), vel(AntEnv::kNv, 0.0);
  q[2] = 0.4;
  q[3] = 0.0;  // quaternion (0, 1, 0, 0): upside down
  q[4] = 1.0;
  q[5] = q[6] = 0.0;
  ant.set_physics(q, vel);
  EXPECT_TRUE(ant.fallen());
  std::vector<float> zero(size_t(v.num_envs() * AntEnv::kNu), 0.0f);
  v.step(zero.data());
  EXPECT_TRUE(v.terminated()[2]);
  EXPECT_FALSE(v.truncated()[2]);
  EXPECT_TRUE(v.episode_start()[2]);
  EXPECT_FALSE(v.terminated()[0]);
  EXPECT_FALSE(ant.fallen()) << "reset in the same step";
  EXPECT_EQ(ant.elapsed_steps(), 0);
  // Observation 2 is the quaternion's x: about 1 upside down (the final observation), 0 at the new start.
  EXPECT_GT(v.final_obs()[2 * 27 + 2], 0.9f);
  EXPECT_EQ(v.obs()[2 * 27 + 2], 0.0f);
}

TEST(AntBandits, GoalsAreDrawnInTheRingAndOnlyTheCorrectOnePays) {
  const auto family = make_family("ant-bandits");
  EXPECT_EQ(family->spec().obs_dim, 33);
  for (int task : {0, 1}) {
    auto env = family->make_env(task, Phase::Train);
    Rng rng(10);
    env->reset(rng);
    auto& ant = dynamic_cast<AntEnv&>(*env);
    for (int g = 0; g < 2; ++g) {
      const double r = std::hypot(ant.goal(g, 0), ant.goal(g, 1));
      EXPECT_GE(r, AntEnv::kGoalNear);
      EXPECT_LE(r, AntEnv::kGoalFar);
    }
    ant.set_goals(0.0, 0.0, 1.0, 1.0);  // the ant stands on goal 0
    std::vector<float> zero(AntEnv::kNu, 0.0f);
    EXPECT_EQ(env->step_continuous(zero.data(), rng).reward, task == 0 ? 1.0f : 0.0f);
    std::vector<float> obs(33);
    env->write_obs(obs.data());
    EXPECT_EQ(std::vector<float>(obs.end() - 4, obs.end()), (std::vector<float>{0.0f, 0.0f, 1.0f, 1.0f}));
  }
}

TEST(AntBandits, OtherSettingsThanTheirOwnAreRefused) {
  FamilySettings plus;
  plus.plus_action = true;
  EXPECT_THROW(make_family("ant-bandits", plus), std::invalid_argument);
  FamilySettings shift;
  shift.shift = 1;
  EXPECT_THROW(make_family("point-bandits", shift), std::invalid_argument);
  FamilySettings tasks;
  tasks.bandit_tasks = 4;
  EXPECT_EQ(make_family("ant-bandits", tasks)->tasks(Phase::Test),
            (std::vector<std::string>{"goal0-0", "goal1-1", "goal0-2", "goal1-3"}));
}

}  // namespace
}  // namespace msol::envs

namespace msol::envs {
namespace {

std::vector<std::string>& warnings_seen() {
  static std::vector<std::string> seen;
  return seen;
}
void record_warning(const char* message) { warnings_seen().emplace_back(message); }

// MuJoCo's default handlers append to MUJOCO_LOG.TXT in the current directory and end the process on an error;
// msol's send warnings to its sink and turn errors into exceptions, writing no file.
TEST(MujocoMessages, WarningsGoToMsolsSinkErrorsThrowAndNoLogFileIsWritten) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("msol_mujoco_log_{}", ::getpid());
  fs::create_directories(dir);
  const fs::path before = fs::current_path();
  fs::current_path(dir);
  install_mujoco_handlers();
  const MujocoWarningSink previous = set_mujoco_warning_sink(record_warning);
  warnings_seen().clear();
  mju_warning("a test warning");
  EXPECT_EQ(warnings_seen(), std::vector<std::string>{"a test warning"});
  try {
    mju_error("a test error\nwith a second line");
    ADD_FAILURE() << "mju_error returned";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "MuJoCo error: a test error with a second line");
  }
  // A model load installs them too, and stepping the ant after them still works.
  const auto family = make_family("ant");
  VecEnv v(*family, Phase::Train, 1, 1);
  v.reset();
  std::vector<float> zero(8, 0.0f);
  v.step(zero.data());
  set_mujoco_warning_sink(previous);
  EXPECT_FALSE(fs::exists(dir / "MUJOCO_LOG.TXT"));
  fs::current_path(before);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol::envs
