// point-bandits: the point mass's episode, reward and scripted controller, and the family (point_bandits.h).
#include "envs/point_bandits.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace msol::envs {

void check_mujoco_settings(const std::string& family, const FamilySettings& s) {
  if (s.shift != 0) throw std::invalid_argument(fmt::format("env.shift applies to taxi families only, not {}; set it to 0", family));
  if (s.split != "all")
    throw std::invalid_argument(fmt::format("env.split applies to taxi families only, not {}; set it to \"all\"", family));
  if (s.scramble != 0.0)
    throw std::invalid_argument(fmt::format("env.scramble applies to taxi-directional only, not {}; set it to 0", family));
  if (s.plus_action)
    throw std::invalid_argument(
        fmt::format("env.plus_action applies to discrete actions only; {} has continuous actions", family));
  if (s.time_limit <= 0) throw std::invalid_argument(fmt::format("env.time_limit = {} must be positive", s.time_limit));
}

PointBanditsEnv::PointBanditsEnv(MjModelPtr model, PointBanditsConfig config)
    : MujocoEnv("point-bandits", std::move(model), config.frame_skip, config.time_limit, kObsDim, 4), config_(config) {
  if (config_.correct_goal != 0 && config_.correct_goal != 1)
    throw std::invalid_argument("point-bandits: correct_goal must be 0 or 1");
}

void PointBanditsEnv::start_episode(Rng& rng) {
  // Same draw order as moving-bandits: goal 0 (x, y), then goal 1.
  std::uniform_real_distribution<double> coord(-kArenaHalf, kArenaHalf);
  for (auto& g : goals_) {
    g[0] = coord(rng);
    g[1] = coord(rng);
  }
}

StepOutcome PointBanditsEnv::score(const std::vector<double>& /*qpos_before*/, const float* /*action*/) {
  const double dx = qpos()[0] - goals_[config_.correct_goal][0], dy = qpos()[1] - goals_[config_.correct_goal][1];
  StepOutcome out;
  out.reward = dx * dx + dy * dy < kRadius * kRadius ? 1.0f : 0.0f;
  return out;
}

void PointBanditsEnv::write_obs(float* out) const {
  const double v[kObsDim] = {qpos()[0],    qpos()[1],    qvel()[0],    qvel()[1],
                             goals_[0][0], goals_[0][1], goals_[1][0], goals_[1][1]};
  for (int i = 0; i < kObsDim; ++i) out[i] = static_cast<float>(v[i]);
}

void PointBanditsEnv::write_task_state(double* out) const {
  write_goals(goals_, out);
}

void PointBanditsEnv::read_task_state(const double* in) {
  for (int i = 0; i < 4; ++i)
    if (!(std::fabs(in[i]) <= kArenaHalf))
      throw std::invalid_argument(fmt::format("point-bandits: state goal coordinate {} is outside [-1, 1]", in[i]));
  read_goals(goals_, in);
}

void PointBanditsEnv::set_goals(double g0x, double g0y, double g1x, double g1y) {
  const double in[4] = {g0x, g0y, g1x, g1y};
  read_goals(goals_, in);
}

void PointBanditsEnv::reference_action(float* out) const {
  // Proportional-derivative gains that bring the 1 kg mass (damping 1) to a goal 1 away in about 15 steps
  // without overshooting the 0.25 disc.
  constexpr double kP = 6.0, kD = 2.0;
  for (int axis = 0; axis < 2; ++axis) {
    const double force = kP * (goals_[config_.correct_goal][axis] - qpos()[axis]) - kD * qvel()[axis];
    out[axis] = static_cast<float>(std::clamp(force, -1.0, 1.0));
  }
}

double PointBanditsEnv::reference_return() const {
  PointBanditsEnv copy(model(), config_);
  copy.load_state(save_state());
  Rng unused(0);
  double total = 0.0;
  for (int t = elapsed_steps(); t < config_.time_limit; ++t) {
    float action[2];
    copy.reference_action(action);
    total += copy.step_continuous(action, unused).reward;
  }
  return total;
}

ReadableState PointBanditsEnv::readable_state() const {
  return {{"x", qpos()[0]},      {"y", qpos()[1]},      {"vx", qvel()[0]},     {"vy", qvel()[1]},
          {"g0x", goals_[0][0]}, {"g0y", goals_[0][1]}, {"g1x", goals_[1][0]}, {"g1y", goals_[1][1]},
          {"correct", config_.correct_goal}};
}

std::string PointBanditsEnv::render() const {
  return fmt::format("point ({:.3f},{:.3f}) velocity ({:.3f},{:.3f})  goal0 ({:.3f},{:.3f})  goal1 ({:.3f},{:.3f})  "
                     "correct {}  step {}/{}\n",
                     qpos()[0], qpos()[1], qvel()[0], qvel()[1], goals_[0][0], goals_[0][1], goals_[1][0],
                     goals_[1][1], config_.correct_goal, elapsed_steps(), config_.time_limit);
}

namespace {

class PointBanditsFamily final : public TaskFamily {
 public:
  explicit PointBanditsFamily(FamilySettings s) : settings_(std::move(s)), model_("point_mass.xml", {2, 2, 2}) {
    check_mujoco_settings(name_, settings_);
    if (settings_.bandit_tasks < 1)
      throw std::invalid_argument(fmt::format("env.bandit_tasks = {} must be at least 1", settings_.bandit_tasks));
    spec_.obs_dim = PointBanditsEnv::kObsDim;
    spec_.time_limit = settings_.time_limit;
    spec_.action_dim = 2;
    spec_.action_low = {-1.0f, -1.0f};
    spec_.action_high = {1.0f, 1.0f};
  }
  const std::string& name() const override { return name_; }
  const EnvSpec& spec() const override { return spec_; }
  std::vector<std::string> tasks(Phase /*phase*/) const override { return bandit_task_names(settings_.bandit_tasks); }
  std::unique_ptr<Env> make_env(int task, Phase /*phase*/) const override {
    const int goal = bandit_task_goal(name_, task, settings_.bandit_tasks);
    return std::make_unique<PointBanditsEnv>(model_.get(), PointBanditsConfig{goal, settings_.time_limit, 5});
  }
  std::string description() const override {
    return "Moving Bandits on a MuJoCo point mass: push it (2-D force) to the unobserved correct one of two goals";
  }
  double optimal_return(const Env& env) const override { return of(env).reference_return(); }
  double floor_return() const override { return 0.0; }
  double goal_radius() const override { return PointBanditsEnv::kRadius; }
  std::vector<std::string> action_names() const override { return {"force x", "force y"}; }
  std::vector<KeyBinding> play_keys() const override { return {}; }
  std::string key_hints() const override { return "continuous actions: --actions 'fx,fy; fx,fy; ...' (each in [-1, 1])"; }
  std::string state_violation(const Env& env, Phase /*phase*/) const override {
    const auto* pb = dynamic_cast<const PointBanditsEnv*>(&env);
    if (pb == nullptr) return "the env is not a point-bandits env";
    // From rest, with force at most 1 and damping 1, each axis's speed stays below 1 m/s: at most 0.1 per step.
    const double reach = 0.1 * env.elapsed_steps() + 1e-9;
    for (int axis = 0; axis < 2; ++axis) {
      if (!(std::fabs(pb->qpos()[axis]) <= reach))
        return fmt::format("point at {} on axis {} after {} steps", pb->qpos()[axis], axis, env.elapsed_steps());
      if (!(std::fabs(pb->qvel()[axis]) < 1.0)) return fmt::format("speed {} on axis {}", pb->qvel()[axis], axis);
      for (int g = 0; g < 2; ++g)
        if (!(std::fabs(pb->goal(g, axis)) <= PointBanditsEnv::kArenaHalf))
          return fmt::format("goal {} outside the arena: {}", g, pb->goal(g, axis));
    }
    return "";
  }
  std::string outcome_violation(const StepOutcome& out) const override {
    if (out.reward != 0.0f && out.reward != 1.0f) return fmt::format("reward {} is neither 0 nor 1", out.reward);
    if (out.terminated) return "point-bandits episodes never terminate";
    return "";
  }
  bool can_terminate() const override { return false; }

 private:
  const PointBanditsEnv& of(const Env& env) const {
    const auto* pb = dynamic_cast<const PointBanditsEnv*>(&env);
    if (pb == nullptr) throw std::invalid_argument("point-bandits: the env is not a point-bandits env");
    return *pb;
  }

  std::string name_ = "point-bandits";
  FamilySettings settings_;
  LazyModel model_;
  EnvSpec spec_;
};

}  // namespace

std::unique_ptr<TaskFamily> make_point_bandits_family(const FamilySettings& settings) {
  return std::make_unique<PointBanditsFamily>(settings);
}

}  // namespace msol::envs
