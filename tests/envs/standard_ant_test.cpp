// The standard ant (assets/ant_v4.xml, envs/standard_ant.h) against Gymnasium Ant-v4's published numbers, each
// expectation derived by hand here: the bodies' masses from density 5 and the capsules' and sphere's volumes, the
// model's sizes, ranges, armature, damping, gears and integrator; a free fall of the centre of mass over one step;
// one motor's torque; and the episode's reward, health rule, observation and reset noise.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "envs/mujoco_model.h"
#include "envs/standard_ant.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"

namespace msol::envs {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDensity = 5.0, kRadius = 0.08;

double sphere_mass(double r) { return kDensity * 4.0 / 3.0 * kPi * r * r * r; }
// A capsule of radius 0.08 whose segment is `length` long: a cylinder and two half spheres.
double capsule_mass(double length) { return kDensity * (kPi * kRadius * kRadius * length) + sphere_mass(kRadius); }

const double kShort = std::sqrt(0.2 * 0.2 + 0.2 * 0.2), kLong = std::sqrt(0.4 * 0.4 + 0.4 * 0.4);

MjModelPtr ant_model() {
  return load_model(find_asset("ant_v4.xml"), {StandardAntEnv::kNq, StandardAntEnv::kNv, StandardAntEnv::kNu});
}

double body_mass(const mjModel* m, const char* name) { return m->body_mass[mj_name2id(m, mjOBJ_BODY, name)]; }

TEST(StandardAntModel, MassesAreDensityFiveTimesTheGeomsVolumes) {
  const MjModelPtr model = ant_model();
  const mjModel* m = model.get();
  EXPECT_NEAR(body_mass(m, "torso"), sphere_mass(0.25), 1e-9);  // 0.327 kg
  double total = 0.0;
  for (int b = 0; b < m->nbody; ++b) total += m->body_mass[b];
  for (int leg = 1; leg <= 4; ++leg) {
    const std::string n = std::to_string(leg);
    EXPECT_NEAR(body_mass(m, ("leg" + n).c_str()), capsule_mass(kShort), 1e-9);    // the hip segment, 0.039 kg
    EXPECT_NEAR(body_mass(m, ("thigh" + n).c_str()), capsule_mass(kShort), 1e-9);  // 0.039 kg
    EXPECT_NEAR(body_mass(m, ("shin" + n).c_str()), capsule_mass(kLong), 1e-9);    // 0.068 kg
  }
  const double leg = 2 * capsule_mass(kShort) + capsule_mass(kLong);
  EXPECT_NEAR(leg, 0.146, 0.001) << "the published figure: about 0.15 kg a leg";
  EXPECT_NEAR(total, sphere_mass(0.25) + 4 * leg, 1e-9);
  EXPECT_NEAR(total, 0.911, 0.001) << "the published figure: about 0.91 kg";
}

TEST(StandardAntModel, SizesRangesJointsGearsAndIntegratorAreThePublishedOnes) {
  const MjModelPtr model = ant_model();
  const mjModel* m = model.get();
  EXPECT_EQ(m->opt.integrator, mjINT_RK4);
  EXPECT_DOUBLE_EQ(m->opt.timestep, 0.01);
  EXPECT_DOUBLE_EQ(m->qpos0[2], 0.75) << "the torso starts at height 0.75";
  const int torso = mj_name2id(m, mjOBJ_GEOM, "torso_geom");
  EXPECT_EQ(m->geom_type[torso], mjGEOM_SPHERE);
  EXPECT_DOUBLE_EQ(m->geom_size[3 * torso], 0.25);
  for (int leg = 1; leg <= 4; ++leg) {
    const std::string n = std::to_string(leg);
    for (const auto& [geom, length] : {std::pair{"hip" + n + "_geom", kShort}, std::pair{"thigh" + n + "_geom", kShort},
                                       std::pair{"shin" + n + "_geom", kLong}}) {
      const int g = mj_name2id(m, mjOBJ_GEOM, geom.c_str());
      ASSERT_GE(g, 0) << geom;
      EXPECT_EQ(m->geom_type[g], mjGEOM_CAPSULE);
      EXPECT_NEAR(m->geom_size[3 * g], 0.08, 1e-12);
      EXPECT_NEAR(m->geom_size[3 * g + 1], length / 2, 1e-12) << geom << ": half the segment";
      EXPECT_EQ(m->geom_conaffinity[g], 0) << "legs do not collide with each other";
      EXPECT_NEAR(m->geom_margin[g], 0.01, 1e-12);
      EXPECT_NEAR(m->geom_friction[3 * g], 1.0, 1e-12);
    }
    const int hip = mj_name2id(m, mjOBJ_JOINT, ("hip_" + n).c_str());
    const int ankle = mj_name2id(m, mjOBJ_JOINT, ("ankle_" + n).c_str());
    ASSERT_GE(hip, 0);
    ASSERT_GE(ankle, 0);
    const double deg = kPi / 180.0;
    EXPECT_NEAR(m->jnt_range[2 * hip], -30 * deg, 1e-12);
    EXPECT_NEAR(m->jnt_range[2 * hip + 1], 30 * deg, 1e-12);
    const bool positive = leg == 1 || leg == 4;  // ankles 1 and 4 bend over 30..70, 2 and 3 over -70..-30
    EXPECT_NEAR(m->jnt_range[2 * ankle], (positive ? 30 : -70) * deg, 1e-12);
    EXPECT_NEAR(m->jnt_range[2 * ankle + 1], (positive ? 70 : -30) * deg, 1e-12);
    for (const int j : {hip, ankle}) {
      EXPECT_DOUBLE_EQ(m->dof_armature[m->jnt_dofadr[j]], 1.0);
      EXPECT_DOUBLE_EQ(m->dof_damping[m->jnt_dofadr[j]], 1.0);
    }
    // The hinges' qpos follow the free joint's 7 in leg order, hip then ankle.
    EXPECT_EQ(m->jnt_qposadr[hip], 7 + 2 * (leg - 1));
    EXPECT_EQ(m->jnt_qposadr[ankle], 8 + 2 * (leg - 1));
  }
  // The published actuator order: leg 4 first, then legs 1-3; each gear 150.
  const char* order[8] = {"hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"};
  for (int u = 0; u < 8; ++u) {
    EXPECT_EQ(m->actuator_trnid[2 * u], mj_name2id(m, mjOBJ_JOINT, order[u])) << "actuator " << u;
    EXPECT_DOUBLE_EQ(m->actuator_gear[6 * u], 150.0);
  }
}

// One 0.05 s step from rest in the air with every joint inside its range: only gravity acts, the body falls as
// one rigid piece, and RK4 integrates the constant acceleration exactly: z drops g t^2 / 2 and no joint moves.
TEST(StandardAntModel, TheBodyFallsFreelyAsOnePieceBeforeAFootTouches) {
  const MjModelPtr model = ant_model();
  const mjModel* m = model.get();
  std::unique_ptr<mjData, void (*)(mjData*)> d(mj_makeData(m), mj_deleteData);
  d->qpos[2] = 2.0;  // far above the floor
  const double ankle = 50.0 * kPi / 180.0;
  const double ankles[4] = {ankle, -ankle, -ankle, ankle};  // inside 30..70 and -70..-30
  for (int leg = 0; leg < 4; ++leg) d->qpos[8 + 2 * leg] = ankles[leg];
  mj_forward(m, d.get());
  const std::vector<double> q0(d->qpos, d->qpos + m->nq);
  for (int k = 0; k < 5; ++k) mj_step(m, d.get());
  const double t = 0.05, g = -m->opt.gravity[2];
  EXPECT_DOUBLE_EQ(g, 9.81);
  EXPECT_NEAR(d->qpos[2], 2.0 - 0.5 * g * t * t, 1e-12);
  EXPECT_NEAR(d->qvel[2], -g * t, 1e-12);
  for (int j = 0; j < m->nq; ++j)
    if (j != 2) {
      EXPECT_NEAR(d->qpos[j], q0[size_t(j)], 1e-12) << "qpos " << j;
    }
  EXPECT_EQ(d->ncon, 0);
}

// A motor's generalised force is gear x control on its own joint and nothing on the others: 150 N m at ctrl 1.
TEST(StandardAntModel, OneMotorAtFullControlPuts150NewtonMetresOnItsJointAlone) {
  const MjModelPtr model = ant_model();
  const mjModel* m = model.get();
  std::unique_ptr<mjData, void (*)(mjData*)> d(mj_makeData(m), mj_deleteData);
  d->qpos[2] = 2.0;
  d->ctrl[2] = 1.0;  // hip_1
  mj_forward(m, d.get());
  const int dof = m->jnt_dofadr[mj_name2id(m, mjOBJ_JOINT, "hip_1")];
  for (int v = 0; v < m->nv; ++v) EXPECT_NEAR(d->qfrc_actuator[v], v == dof ? 150.0 : 0.0, 1e-12) << "dof " << v;
  d->ctrl[2] = -0.4;
  mj_forward(m, d.get());
  EXPECT_NEAR(d->qfrc_actuator[dof], -60.0, 1e-12);
}

TEST(StandardAnt, FamilyIsOneTaskOfThousandStepEpisodesWithTwentySevenObservations) {
  const auto family = make_family("ant");
  EXPECT_EQ(family->tasks(Phase::Train), std::vector<std::string>{"+x"});
  EXPECT_EQ(family->tasks(Phase::Test), std::vector<std::string>{"+x"});
  EXPECT_EQ(family->spec().time_limit, 1000);
  EXPECT_EQ(family->spec().obs_dim, 27);
  EXPECT_EQ(family->spec().action_dim, 8);
  FamilySettings short_episodes;
  short_episodes.time_limit = 30;
  EXPECT_EQ(make_family("ant", short_episodes)->spec().time_limit, 30);
  EXPECT_EQ(default_time_limit("ant"), 1000);
  EXPECT_EQ(default_time_limit("taxi"), 50);
}

TEST(StandardAnt, RewardIsForwardSpeedPlusOneMinusHalfTheSquaredControl) {
  const auto family = make_family("ant");
  auto env = family->make_env(0, Phase::Train);
  Rng rng(4);
  env->reset(rng);
  auto& ant = dynamic_cast<StandardAntEnv&>(*env);
  std::vector<double> q(ant.qpos(), ant.qpos() + 15), v(14, 0.0);
  v[0] = 1.0;  // sliding forwards
  ant.set_physics(q, v);
  const double x0 = ant.qpos()[0];
  std::vector<float> a = {0.5f, -0.5f, 0.25f, 0.0f, 1.0f, -1.0f, 0.0f, 0.1f};
  double cost = 0.0;
  for (const float u : a) cost += double(u) * double(u);
  const StepOutcome out = env->step_continuous(a.data(), rng);
  EXPECT_NEAR(out.reward, (ant.qpos()[0] - x0) / 0.05 + 1.0 - 0.5 * cost, 1e-5);
  EXPECT_FALSE(out.terminated);
  // The observation is qpos without x and y, then qvel.
  std::vector<float> obs(27);
  ant.write_obs(obs.data());
  for (int j = 0; j < 13; ++j) EXPECT_EQ(obs[size_t(j)], float(ant.qpos()[j + 2]));
  for (int j = 0; j < 14; ++j) EXPECT_EQ(obs[size_t(13 + j)], float(ant.qvel()[j]));
}

TEST(StandardAnt, TheEpisodeEndsWhenTheTorsoLeavesHeightsPointTwoToOne) {
  const auto family = make_family("ant");
  auto env = family->make_env(0, Phase::Train);
  Rng rng(2);
  env->reset(rng);
  auto& ant = dynamic_cast<StandardAntEnv&>(*env);
  const std::vector<double> start(ant.qpos(), ant.qpos() + 15), rest(14, 0.0);
  for (const auto& [z, healthy] : {std::pair{0.19, false}, std::pair{0.21, true}, std::pair{0.99, true},
                                   std::pair{1.01, false}}) {
    std::vector<double> q = start;
    q[2] = z;
    ant.set_physics(q, rest);
    EXPECT_EQ(ant.healthy(), healthy) << "z " << z;
  }
  // A step that ends above 1.0 terminates, and still pays the healthy reward (Ant-v4 with terminate_when_unhealthy).
  std::vector<double> q = start;
  q[2] = 1.2;
  ant.set_physics(q, rest);
  const double x0 = ant.qpos()[0];
  std::vector<float> zero(8, 0.0f);
  const StepOutcome out = env->step_continuous(zero.data(), rng);
  EXPECT_GT(ant.qpos()[2], 1.0);
  EXPECT_TRUE(out.terminated);
  EXPECT_FALSE(out.truncated);
  EXPECT_NEAR(out.reward, (ant.qpos()[0] - x0) / 0.05 + 1.0, 1e-5);
}

TEST(StandardAnt, ResetNoiseIsUniformOnPositionsAndNormalOnVelocities) {
  const auto family = make_family("ant");
  auto env = family->make_env(0, Phase::Train);
  auto& ant = dynamic_cast<StandardAntEnv&>(*env);
  const MjModelPtr model = ant.model();
  Rng rng(9);
  const int episodes = 2000;
  double max_dq = 0.0, sum_v = 0.0, sum_v2 = 0.0;
  for (int e = 0; e < episodes; ++e) {
    env->reset(rng);
    // The orientation quaternion (qpos 3-6) gets the noise too and is then normalised by mj_forward, as in
    // Gymnasium's set_state; the other 11 values keep it as drawn.
    for (int j = 0; j < 15; ++j)
      if (j < 3 || j > 6) max_dq = std::max(max_dq, std::abs(ant.qpos()[j] - model->qpos0[j]));
    const double* quat = ant.qpos() + 3;
    EXPECT_NEAR(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3], 1.0, 1e-12);
    EXPECT_GT(quat[0], 0.98);
    for (int j = 0; j < 14; ++j) {
      sum_v += ant.qvel()[j];
      sum_v2 += ant.qvel()[j] * ant.qvel()[j];
    }
  }
  EXPECT_LE(max_dq, 0.1);
  EXPECT_GT(max_dq, 0.099) << "every qpos value gets noise up to 0.1";
  const double n = episodes * 14.0, mean = sum_v / n, sd = std::sqrt(sum_v2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.005);
  EXPECT_NEAR(sd, 0.1, 0.003);
}

TEST(AntDirections, TrainingTasksAreTheFourDirectionsAndTestTasksTheDiagonalsAndTwoGoals) {
  const auto family = make_family("ant-directions");
  EXPECT_EQ(family->tasks(Phase::Train), (std::vector<std::string>{"+x", "-x", "+y", "-y"}));
  EXPECT_EQ(family->tasks(Phase::Test), (std::vector<std::string>{"+x+y", "-x+y", "-x-y", "+x-y", "goal0", "goal1"}));
  EXPECT_EQ(family->spec().obs_dim, 33);
  EXPECT_EQ(family->spec().action_dim, 8);
  EXPECT_EQ(default_time_limit("ant-directions"), 1000);
  EXPECT_THROW(family->make_env(4, Phase::Train), std::out_of_range);
  EXPECT_THROW(family->make_env(6, Phase::Test), std::out_of_range);
}

// The reward of each task from one sliding step: the torso's displacement along the task's unit direction, or the
// fall of its distance to the task's goal, per second, + 1 - half the squared control.
TEST(AntDirections, EachTaskPaysTheSpeedAlongItsDirectionOrTowardsItsGoal) {
  const auto family = make_family("ant-directions");
  const double r = 0.70710678118654752440;
  const struct {
    Phase phase;
    int task;
    double dx, dy;
    int goal;
  } cases[] = {{Phase::Train, 0, 1, 0, -1}, {Phase::Train, 1, -1, 0, -1}, {Phase::Train, 2, 0, 1, -1},
               {Phase::Train, 3, 0, -1, -1}, {Phase::Test, 0, r, r, -1},   {Phase::Test, 1, -r, r, -1},
               {Phase::Test, 2, -r, -r, -1}, {Phase::Test, 3, r, -r, -1},  {Phase::Test, 4, 0, 0, 0},
               {Phase::Test, 5, 0, 0, 1}};
  for (const auto& c : cases) {
    auto env = family->make_env(c.task, c.phase);
    Rng rng(4);
    env->reset(rng);
    auto& ant = dynamic_cast<StandardAntEnv&>(*env);
    ant.set_goals(3.0, -1.0, -2.0, 2.5);
    std::vector<double> q(ant.qpos(), ant.qpos() + 15), v(14, 0.0);
    v[0] = 0.8;  // sliding along +x and -y
    v[1] = -0.6;
    ant.set_physics(q, v);
    const double x0 = ant.qpos()[0], y0 = ant.qpos()[1];
    std::vector<float> a = {0.5f, -0.5f, 0.25f, 0.0f, 1.0f, -1.0f, 0.0f, 0.1f};
    const StepOutcome out = env->step_continuous(a.data(), rng);
    const double x1 = ant.qpos()[0], y1 = ant.qpos()[1];
    double speed = ((x1 - x0) * c.dx + (y1 - y0) * c.dy) / 0.05;
    if (c.goal == 0) speed = (std::hypot(x0 - 3.0, y0 + 1.0) - std::hypot(x1 - 3.0, y1 + 1.0)) / 0.05;
    if (c.goal == 1) speed = (std::hypot(x0 + 2.0, y0 - 2.5) - std::hypot(x1 + 2.0, y1 - 2.5)) / 0.05;
    EXPECT_GT(std::abs(speed), 0.1) << "the step moved the torso";
    double cost = 0.0;
    for (const float u : a) cost += double(u) * double(u);
    EXPECT_NEAR(out.reward, speed + 1.0 - 0.5 * cost, 1e-5) << phase_name(c.phase) << " task " << c.task;
  }
}

TEST(AntDirections, GoalsAreFourMetresOutAQuarterToThreeQuartersOfATurnApartAndObserved) {
  const auto family = make_family("ant-directions");
  auto env = family->make_env(4, Phase::Test);
  auto& ant = dynamic_cast<StandardAntEnv&>(*env);
  Rng rng(12);
  double min_apart = 10.0, max_apart = 0.0, sum_x = 0.0;
  const int episodes = 2000;
  std::vector<float> obs(33);
  for (int e = 0; e < episodes; ++e) {
    env->reset(rng);
    double angle[2];
    for (int g = 0; g < 2; ++g) {
      EXPECT_NEAR(std::hypot(ant.goal(g, 0), ant.goal(g, 1)), 4.0, 1e-9);
      angle[g] = std::atan2(ant.goal(g, 1), ant.goal(g, 0));
    }
    double apart = std::abs(angle[1] - angle[0]);
    apart = std::min(apart, 2 * kPi - apart);  // 0..pi
    min_apart = std::min(min_apart, apart);
    max_apart = std::max(max_apart, apart);
    sum_x += ant.goal(0, 0);
    // The observation: the ant's 27 numbers, then the torso's x, y and both goals.
    ant.write_obs(obs.data());
    for (int j = 0; j < 13; ++j) ASSERT_EQ(obs[size_t(j)], float(ant.qpos()[j + 2]));
    ASSERT_EQ(obs[27], float(ant.qpos()[0]));
    ASSERT_EQ(obs[28], float(ant.qpos()[1]));
    ASSERT_EQ(obs[29], float(ant.goal(0, 0)));
    ASSERT_EQ(obs[30], float(ant.goal(0, 1)));
    ASSERT_EQ(obs[31], float(ant.goal(1, 0)));
    ASSERT_EQ(obs[32], float(ant.goal(1, 1)));
  }
  EXPECT_GE(min_apart, kPi / 2 - 1e-9);
  EXPECT_LT(min_apart, kPi / 2 + 0.01) << "as close as a quarter turn";
  EXPECT_GT(max_apart, kPi - 0.01) << "as far as opposite";
  EXPECT_NEAR(sum_x / episodes, 0.0, 0.2) << "goal 0 at a uniform angle";
}

TEST(AntDirections, TheGoalsTravelWithTheSavedStateAndABrokenGoalIsRefusedUnchanged) {
  const auto family = make_family("ant-directions");
  auto env = family->make_env(5, Phase::Test);
  auto& ant = dynamic_cast<StandardAntEnv&>(*env);
  Rng rng(3);
  env->reset(rng);
  const std::vector<double> state = env->save_state();
  auto other = family->make_env(5, Phase::Test);
  Rng other_rng(99);
  other->reset(other_rng);
  other->load_state(state);
  auto& copy = dynamic_cast<StandardAntEnv&>(*other);
  for (int g = 0; g < 2; ++g)
    for (int axis = 0; axis < 2; ++axis) EXPECT_EQ(copy.goal(g, axis), ant.goal(g, axis));
  std::vector<double> broken = state;
  broken.back() = 9.0;  // goal 1's y, beyond 4 m
  const double before = copy.goal(1, 1);
  EXPECT_THROW(other->load_state(broken), std::invalid_argument);
  EXPECT_EQ(copy.goal(1, 1), before);
  // The plain ant keeps no goals: its state has no task part.
  auto plain = make_family("ant")->make_env(0, Phase::Train);
  plain->reset(rng);
  EXPECT_EQ(plain->save_state().size() + 4, state.size());
}

// The body picture's points: each foot is the far end of its shin, 0.4 sqrt(2) from the knee.
TEST(StandardAnt, ReadableStateNamesEveryLegsHipKneeAndFoot) {
  const auto family = make_family("ant");
  auto env = family->make_env(0, Phase::Train);
  Rng rng(1);
  env->reset(rng);
  auto& ant = dynamic_cast<StandardAntEnv&>(*env);
  for (int leg = 1; leg <= 4; ++leg) {
    const auto knee = ant.body_position(("shin" + std::to_string(leg)).c_str());
    const auto foot = ant.foot_position(leg);
    const double dist = std::sqrt((foot[0] - knee[0]) * (foot[0] - knee[0]) + (foot[1] - knee[1]) * (foot[1] - knee[1]) +
                                  (foot[2] - knee[2]) * (foot[2] - knee[2]));
    EXPECT_NEAR(dist, kLong, 1e-9) << "leg " << leg;
  }
  const ReadableState s = ant.readable_state();
  EXPECT_EQ(s.size(), 6u + 4u * 6u);
  EXPECT_EQ(s[6].first, "hip1_x");
  EXPECT_EQ(s.back().first, "foot4_y");
}

// Random torques for many episodes stay within the model's constraint buffers (an overflow is an error).
TEST(StandardAnt, RandomTorquesRunWholeEpisodesWithinTheBuffers) {
  const auto family = make_family("ant");
  VecEnv v(*family, Phase::Train, 4, 3);
  v.reset();
  Rng rng(5);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> a(4 * 8);
  int ended = 0;
  for (int s = 0; s < 3000; ++s) {
    for (float& x : a) x = u(rng);
    v.step(a.data());
    for (int e = 0; e < 4; ++e) ended += v.terminated()[size_t(e)] || v.truncated()[size_t(e)];
  }
  EXPECT_GT(ended, 0) << "episodes end (falls or the time limit)";
}

}  // namespace
}  // namespace msol::envs
