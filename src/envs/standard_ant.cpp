// The standard ant's episode start, reward and health rule, and the `ant` family (standard_ant.h).
#include "envs/standard_ant.h"

#include <fmt/format.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "envs/point_bandits.h"  // check_mujoco_settings

namespace msol::envs {
namespace {

// Each shin capsule's far end in its body's frame (the model's fromto), legs 1-4.
constexpr double kShinTip[4][2] = {{0.4, 0.4}, {-0.4, 0.4}, {-0.4, -0.4}, {0.4, -0.4}};

int body_id(const mjModel* m, const char* name) {
  const int id = mj_name2id(m, mjOBJ_BODY, name);
  if (id < 0) throw std::invalid_argument(fmt::format("ant: the model has no body '{}'", name));
  return id;
}

}  // namespace

StandardAntEnv::StandardAntEnv(MjModelPtr model, StandardAntConfig config)
    : MujocoEnv(config.observe_goals ? "ant-directions" : "ant", std::move(model), config.frame_skip, config.time_limit,
                config.observe_goals ? kGoalObsDim : kObsDim, config.observe_goals ? 4 : 0),
      config_(config) {
  const double norm = std::hypot(config_.direction[0], config_.direction[1]);
  if (std::abs(norm - 1.0) > 1e-9)
    throw std::invalid_argument(fmt::format("ant: direction ({}, {}) is not a unit vector", config_.direction[0],
                                            config_.direction[1]));
  if (config_.correct_goal < -1 || config_.correct_goal > 1 || (config_.correct_goal >= 0 && !config_.observe_goals))
    throw std::invalid_argument(fmt::format("ant: correct_goal {} needs observe_goals and must be -1, 0 or 1",
                                            config_.correct_goal));
}

void StandardAntEnv::set_goals(double g0x, double g0y, double g1x, double g1y) {
  const double in[4] = {g0x, g0y, g1x, g1y};
  read_goals(goals_, in);
}

void StandardAntEnv::write_task_state(double* out) const {
  if (config_.observe_goals) write_goals(goals_, out);
}

void StandardAntEnv::read_task_state(const double* in) {
  if (!config_.observe_goals) return;
  for (int k = 0; k < 4; ++k)
    if (!(std::fabs(in[k]) <= kGoalDistance + 1e-9))
      throw std::invalid_argument(fmt::format("ant-directions: state goal coordinate {} is beyond {} m", in[k],
                                              kGoalDistance));
  read_goals(goals_, in);
}

void StandardAntEnv::start_episode(Rng& rng) {
  // Gymnasium's order: every qpos value, then every qvel value.
  std::uniform_real_distribution<double> position(-kPositionNoise, kPositionNoise);
  std::normal_distribution<double> velocity(0.0, 1.0);
  double* q = mutable_qpos();
  for (int j = 0; j < kNq; ++j) q[j] += position(rng);
  double* v = mutable_qvel();
  for (int j = 0; j < kNv; ++j) v[j] += kVelocityNoise * velocity(rng);
  if (!config_.observe_goals) return;
  // After the body's noise, so that the ant's draws match `ant`'s: goal 0 at a uniform angle, goal 1 a quarter
  // to three quarters of a turn away, both kGoalDistance from the origin.
  constexpr double kTwoPi = 6.283185307179586;
  std::uniform_real_distribution<double> angle(0.0, kTwoPi), apart(0.25 * kTwoPi, 0.75 * kTwoPi);
  const double a0 = angle(rng), a1 = a0 + apart(rng);
  set_goals(kGoalDistance * std::cos(a0), kGoalDistance * std::sin(a0), kGoalDistance * std::cos(a1),
            kGoalDistance * std::sin(a1));
}

bool StandardAntEnv::healthy() const {
  const double* q = qpos();
  const double* v = qvel();
  for (int j = 0; j < kNq; ++j)
    if (!std::isfinite(q[j])) return false;
  for (int j = 0; j < kNv; ++j)
    if (!std::isfinite(v[j])) return false;
  return q[2] >= kHealthyZLow && q[2] <= kHealthyZHigh;
}

StepOutcome StandardAntEnv::score(const std::vector<double>& before, const float* action) {
  const double* q = qpos();
  const double* d = config_.direction;
  const double* g = config_.correct_goal >= 0 ? goals_[config_.correct_goal] : nullptr;
  // Along the direction, or the fall of the distance to the correct goal, per second.
  const double speed = (g ? std::hypot(before[0] - g[0], before[1] - g[1]) - std::hypot(q[0] - g[0], q[1] - g[1])
                          : (q[0] - before[0]) * d[0] + (q[1] - before[1]) * d[1]) /
                       control_dt();
  double cost = 0.0;
  for (int u = 0; u < kNu; ++u) cost += double(action[u]) * double(action[u]);
  StepOutcome out;
  // Ant-v4 pays the healthy reward on every step when unhealthy states end the episode, the last one too.
  out.reward = static_cast<float>(speed + kHealthyReward - kControlCost * cost);
  out.terminated = !healthy();
  return out;
}

void StandardAntEnv::write_obs(float* out) const {
  const double* q = qpos();
  const double* v = qvel();
  int k = 0;
  for (int j = 2; j < kNq; ++j) out[k++] = static_cast<float>(q[j]);
  for (int j = 0; j < kNv; ++j) out[k++] = static_cast<float>(v[j]);
  if (!config_.observe_goals) return;
  for (const double value : {q[0], q[1], goals_[0][0], goals_[0][1], goals_[1][0], goals_[1][1]})
    out[k++] = static_cast<float>(value);
}

std::array<double, 3> StandardAntEnv::body_position(const char* name) const {
  const mjModel* m = model().get();
  const int id = body_id(m, name);
  const double* p = data()->xpos + 3 * id;
  return {p[0], p[1], p[2]};
}

std::array<double, 3> StandardAntEnv::foot_position(int leg) const {
  if (leg < 1 || leg > 4) throw std::out_of_range(fmt::format("ant: leg {} outside 1-4", leg));
  const mjModel* m = model().get();
  const int id = body_id(m, fmt::format("shin{}", leg).c_str());
  const double* p = data()->xpos + 3 * id;
  const double* r = data()->xmat + 9 * id;  // row-major: world = R * local
  const double lx = kShinTip[leg - 1][0], ly = kShinTip[leg - 1][1];
  return {p[0] + r[0] * lx + r[1] * ly, p[1] + r[3] * lx + r[4] * ly, p[2] + r[6] * lx + r[7] * ly};
}

ReadableState StandardAntEnv::readable_state() const {
  const double* q = qpos();
  const double* v = qvel();
  ReadableState s = {{"x", q[0]}, {"y", q[1]}, {"z", q[2]}, {"vx", v[0]}, {"vy", v[1]}, {"vz", v[2]}};
  if (config_.observe_goals)
    for (const auto& [key, value] : {std::pair{"g0x", goals_[0][0]}, {"g0y", goals_[0][1]}, {"g1x", goals_[1][0]},
                                     {"g1y", goals_[1][1]}, {"correct", double(config_.correct_goal)}})
      s.emplace_back(key, value);
  for (int leg = 1; leg <= 4; ++leg) {
    const auto hip = body_position(fmt::format("thigh{}", leg).c_str());
    const auto knee = body_position(fmt::format("shin{}", leg).c_str());
    const auto foot = foot_position(leg);
    for (const auto& [part, p] : {std::pair{"hip", hip}, std::pair{"knee", knee}, std::pair{"foot", foot}}) {
      s.emplace_back(fmt::format("{}{}_x", part, leg), p[0]);
      s.emplace_back(fmt::format("{}{}_y", part, leg), p[1]);
    }
  }
  return s;
}

std::string StandardAntEnv::render() const {
  const double* q = qpos();
  return fmt::format("torso ({:.3f},{:.3f},{:.3f}){}  step {}/{}\n", q[0], q[1], q[2], healthy() ? "" : " UNHEALTHY",
                     elapsed_steps(), config_.time_limit);
}

namespace {

// A task of either family: the direction its speed is measured along, or the goal that pays.
struct AntTask {
  const char* name;
  double dx, dy;
  int goal;
};

constexpr double kDiagonal = 0.70710678118654752440;  // 1 / sqrt(2)
const std::vector<AntTask> kForward = {{"+x", 1, 0, -1}};
const std::vector<AntTask> kDirections = {{"+x", 1, 0, -1}, {"-x", -1, 0, -1}, {"+y", 0, 1, -1}, {"-y", 0, -1, -1}};
const std::vector<AntTask> kDirectionTests = {{"+x+y", kDiagonal, kDiagonal, -1},  {"-x+y", -kDiagonal, kDiagonal, -1},
                                              {"-x-y", -kDiagonal, -kDiagonal, -1}, {"+x-y", kDiagonal, -kDiagonal, -1},
                                              {"goal0", 1, 0, 0},                     {"goal1", 1, 0, 1}};

class StandardAntFamily final : public TaskFamily {
 public:
  StandardAntFamily(FamilySettings s, bool directions)
      : name_(directions ? "ant-directions" : "ant"), directions_(directions), settings_(std::move(s)),
        model_("ant_v4.xml", {StandardAntEnv::kNq, StandardAntEnv::kNv, StandardAntEnv::kNu}) {
    check_mujoco_settings(name_, settings_);
    spec_.obs_dim = directions ? StandardAntEnv::kGoalObsDim : StandardAntEnv::kObsDim;
    spec_.time_limit = settings_.time_limit;
    spec_.action_dim = StandardAntEnv::kNu;
    spec_.action_low.assign(StandardAntEnv::kNu, -1.0f);
    spec_.action_high.assign(StandardAntEnv::kNu, 1.0f);
  }
  const std::string& name() const override { return name_; }
  const EnvSpec& spec() const override { return spec_; }
  std::vector<std::string> tasks(Phase phase) const override {
    std::vector<std::string> out;
    for (const AntTask& t : task_list(phase)) out.emplace_back(t.name);
    return out;
  }
  std::unique_ptr<Env> make_env(int task, Phase phase) const override {
    const std::vector<AntTask>& list = task_list(phase);
    if (task < 0 || task >= int(list.size()))
      throw std::out_of_range(fmt::format("{}: task {} outside [0, {})", name_, task, list.size()));
    StandardAntConfig c;
    c.direction[0] = list[size_t(task)].dx;
    c.direction[1] = list[size_t(task)].dy;
    c.time_limit = settings_.time_limit;
    c.observe_goals = directions_;
    c.correct_goal = list[size_t(task)].goal;
    return std::make_unique<StandardAntEnv>(model_.get(), c);
  }
  std::string description() const override {
    return directions_ ? "MuJoCo's standard ant: run along +x, -x, +y, -y (training), the diagonals or to the "
                         "unobserved correct one of two goals (test)"
                       : "MuJoCo's standard ant (Gymnasium Ant-v4): run along +x (speed + 1 while healthy - control "
                         "cost)";
  }
  double optimal_return(const Env& env) const override {
    if (dynamic_cast<const StandardAntEnv*>(&env) == nullptr)
      throw std::invalid_argument(fmt::format("{}: the env is not a standard ant env", name_));
    return std::numeric_limits<double>::quiet_NaN();
  }
  // Falling at once: about one step's healthy reward.
  double floor_return() const override { return 0.0; }
  std::vector<std::string> action_names() const override {
    return {"hip 4", "ankle 4", "hip 1", "ankle 1", "hip 2", "ankle 2", "hip 3", "ankle 3"};
  }
  std::vector<KeyBinding> play_keys() const override { return {}; }
  std::string key_hints() const override { return "continuous actions: --actions 'a1,...,a8; ...' (each in [-1, 1])"; }
  std::string state_violation(const Env& env, Phase /*phase*/) const override {
    const auto* ant = dynamic_cast<const StandardAntEnv*>(&env);
    if (ant == nullptr) return "the env is not a standard ant env";
    for (int j = 0; j < StandardAntEnv::kNq; ++j)
      if (!std::isfinite(ant->qpos()[j])) return fmt::format("qpos {} is not finite", j);
    for (int j = 0; j < StandardAntEnv::kNv; ++j)
      if (!std::isfinite(ant->qvel()[j])) return fmt::format("qvel {} is not finite", j);
    if (env.elapsed_steps() > 0 && !ant->healthy()) return "an unhealthy ant's episode went on";
    return "";
  }
  std::string outcome_violation(const StepOutcome& out) const override {
    if (!std::isfinite(out.reward)) return fmt::format("reward {} is not finite", out.reward);
    // The control cost is at most 0.5 x 8 = 4; a torso faster than 100 m/s is a broken simulation.
    if (out.reward < -StandardAntEnv::kControlCost * StandardAntEnv::kNu - 100.0f || out.reward > 101.0f)
      return fmt::format("reward {} is outside any plausible speed and control cost", out.reward);
    return "";
  }
  bool can_terminate() const override { return true; }

 private:
  const std::vector<AntTask>& task_list(Phase phase) const {
    if (!directions_) return kForward;
    return phase == Phase::Train ? kDirections : kDirectionTests;
  }

  std::string name_;
  bool directions_;
  FamilySettings settings_;
  LazyModel model_;
  EnvSpec spec_;
};

}  // namespace

std::unique_ptr<TaskFamily> make_standard_ant_family(const FamilySettings& settings) {
  return std::make_unique<StandardAntFamily>(settings, false);
}

std::unique_ptr<TaskFamily> make_ant_directions_family(const FamilySettings& settings) {
  return std::make_unique<StandardAntFamily>(settings, true);
}

}  // namespace msol::envs
