// The ant's episode start, rewards and fall, and the ant-movement and ant-bandits families (ant.h).
#include "envs/ant.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "envs/point_bandits.h"  // check_mujoco_settings

namespace msol::envs {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Unit direction of each ant-movement task.
constexpr double kDirections[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
constexpr const char* kDirectionNames[4] = {"+x", "-x", "+y", "-y"};

const char* kind_name(AntKind k) { return k == AntKind::Movement ? "ant-movement" : "ant-bandits"; }

}  // namespace

AntEnv::AntEnv(MjModelPtr model, AntConfig config)
    : MujocoEnv(kind_name(config.kind), std::move(model), config.frame_skip, config.time_limit, obs_dim(config.kind), 4),
      config_(config) {
  const int tasks = config_.kind == AntKind::Movement ? 4 : 2;
  if (config_.task < 0 || config_.task >= tasks)
    throw std::invalid_argument(fmt::format("{}: task {} outside [0, {})", kind_name(config_.kind), config_.task, tasks));
}

void AntEnv::start_episode(Rng& rng) {
  std::uniform_real_distribution<double> noise(-0.1, 0.1);
  double* q = mutable_qpos();
  for (int j = 7; j < kNq; ++j) q[j] += noise(rng);  // the joints; the torso keeps its pose
  double* v = mutable_qvel();
  for (int j = 0; j < kNv; ++j) v[j] = noise(rng);
  if (config_.kind == AntKind::Bandits) {
    std::uniform_real_distribution<double> angle(-kPi, kPi), distance(kGoalNear, kGoalFar);
    for (auto& g : goals_) {
      const double a = angle(rng), r = distance(rng);
      g[0] = r * std::cos(a);
      g[1] = r * std::sin(a);
    }
  }
}

bool AntEnv::fallen() const {
  const double* q = qpos();
  // The torso's z axis in world coordinates has z component 1 - 2 (qx^2 + qy^2) (quaternion w, x, y, z).
  const double up = 1.0 - 2.0 * (q[4] * q[4] + q[5] * q[5]);
  return q[2] < kFallenHeight || up < 0.0;
}

StepOutcome AntEnv::score(const std::vector<double>& before, const float* action) {
  StepOutcome out;
  const double* q = qpos();
  if (config_.kind == AntKind::Movement) {
    const double* d = kDirections[config_.task];
    const double speed = ((q[0] - before[0]) * d[0] + (q[1] - before[1]) * d[1]) / control_dt();
    double cost = 0.0;
    for (int u = 0; u < kNu; ++u) cost += double(action[u]) * double(action[u]);
    out.reward = static_cast<float>(speed - kControlCost * cost);
  } else {
    const double dx = q[0] - goals_[config_.task][0], dy = q[1] - goals_[config_.task][1];
    out.reward = dx * dx + dy * dy < kGoalRadius * kGoalRadius ? 1.0f : 0.0f;
  }
  out.terminated = fallen();
  return out;
}

void AntEnv::write_obs(float* out) const {
  const double* q = qpos();
  const double* v = qvel();
  int k = 0;
  for (int j = config_.kind == AntKind::Movement ? 2 : 0; j < kNq; ++j) out[k++] = static_cast<float>(q[j]);
  for (int j = 0; j < kNv; ++j) out[k++] = static_cast<float>(v[j]);
  if (config_.kind == AntKind::Bandits)
    for (const auto& g : goals_) {
      out[k++] = static_cast<float>(g[0]);
      out[k++] = static_cast<float>(g[1]);
    }
}

void AntEnv::write_task_state(double* out) const {
  write_goals(goals_, out);
}

void AntEnv::read_task_state(const double* in) {
  if (config_.kind == AntKind::Bandits)
    for (int g = 0; g < 2; ++g) {
      const double r = std::hypot(in[2 * g], in[2 * g + 1]);
      if (!(r >= kGoalNear - 1e-9 && r <= kGoalFar + 1e-9))
        throw std::invalid_argument(fmt::format("ant-bandits: state goal {} is {} from the start, outside [{}, {}]", g,
                                                r, kGoalNear, kGoalFar));
    }
  read_goals(goals_, in);
}

void AntEnv::set_goals(double g0x, double g0y, double g1x, double g1y) {
  const double in[4] = {g0x, g0y, g1x, g1y};
  read_goals(goals_, in);
}

ReadableState AntEnv::readable_state() const {
  const double* q = qpos();
  const double* v = qvel();
  ReadableState s = {{"x", q[0]}, {"y", q[1]}, {"z", q[2]}, {"vx", v[0]}, {"vy", v[1]}, {"vz", v[2]}};
  if (config_.kind == AntKind::Bandits) {
    s.insert(s.end(), {{"g0x", goals_[0][0]}, {"g0y", goals_[0][1]}, {"g1x", goals_[1][0]}, {"g1y", goals_[1][1]},
                       {"correct", config_.task}});
  } else {
    s.emplace_back("direction", config_.task);
  }
  return s;
}

std::string AntEnv::render() const {
  const double* q = qpos();
  std::string task = config_.kind == AntKind::Movement
                         ? fmt::format("move {}", kDirectionNames[config_.task])
                         : fmt::format("goal0 ({:.2f},{:.2f})  goal1 ({:.2f},{:.2f})  correct {}", goals_[0][0],
                                       goals_[0][1], goals_[1][0], goals_[1][1], config_.task);
  return fmt::format("torso ({:.3f},{:.3f},{:.3f}){}  {}  step {}/{}\n", q[0], q[1], q[2], fallen() ? " FALLEN" : "",
                     task, elapsed_steps(), config_.time_limit);
}

namespace {

class AntFamily final : public TaskFamily {
 public:
  AntFamily(AntKind kind, FamilySettings s)
      : kind_(kind), name_(kind_name(kind)), settings_(std::move(s)), model_("ant.xml", {AntEnv::kNq, AntEnv::kNv, AntEnv::kNu}) {
    check_mujoco_settings(name_, settings_);
    if (kind_ == AntKind::Bandits && settings_.bandit_tasks < 1)
      throw std::invalid_argument(fmt::format("env.bandit_tasks = {} must be at least 1", settings_.bandit_tasks));
    spec_.obs_dim = AntEnv::obs_dim(kind_);
    spec_.time_limit = settings_.time_limit;
    spec_.action_dim = AntEnv::kNu;
    spec_.action_low.assign(AntEnv::kNu, -1.0f);
    spec_.action_high.assign(AntEnv::kNu, 1.0f);
  }
  const std::string& name() const override { return name_; }
  const EnvSpec& spec() const override { return spec_; }
  double goal_radius() const override { return kind_ == AntKind::Bandits ? AntEnv::kGoalRadius : 0.0; }
  std::vector<std::string> tasks(Phase /*phase*/) const override {
    if (kind_ == AntKind::Movement) return {kDirectionNames, kDirectionNames + 4};
    return bandit_task_names(settings_.bandit_tasks);
  }
  std::unique_ptr<Env> make_env(int task, Phase phase) const override {
    const int count = int(tasks(phase).size());
    if (kind_ == AntKind::Bandits) task = bandit_task_goal(name_, task, count);
    else if (task < 0 || task >= count) throw std::out_of_range(fmt::format("{}: task {} outside [0, {})", name_, task, count));
    return std::make_unique<AntEnv>(model_.get(), AntConfig{kind_, task, settings_.time_limit, 5});
  }
  std::string description() const override {
    return kind_ == AntKind::Movement ? "MuJoCo quadruped: move along +x, -x, +y or -y (speed minus control cost)"
                                      : "MuJoCo quadruped: walk to the unobserved correct one of two goals";
  }
  // No oracle for a walking ant.
  double optimal_return(const Env& env) const override {
    if (dynamic_cast<const AntEnv*>(&env) == nullptr)
      throw std::invalid_argument(fmt::format("{}: the env is not an ant env", name_));
    return std::numeric_limits<double>::quiet_NaN();
  }
  // ant-bandits: never near the correct goal; ant-movement: standing still without effort.
  double floor_return() const override { return 0.0; }
  std::vector<std::string> action_names() const override {
    return {"hip 1", "ankle 1", "hip 2", "ankle 2", "hip 3", "ankle 3", "hip 4", "ankle 4"};
  }
  std::vector<KeyBinding> play_keys() const override { return {}; }
  std::string key_hints() const override { return "continuous actions: --actions 'a1,...,a8; ...' (each in [-1, 1])"; }
  std::string state_violation(const Env& env, Phase /*phase*/) const override {
    const auto* ant = dynamic_cast<const AntEnv*>(&env);
    if (ant == nullptr) return "the env is not an ant env";
    for (int j = 0; j < AntEnv::kNq; ++j)
      if (!std::isfinite(ant->qpos()[j])) return fmt::format("qpos {} is not finite", j);
    for (int j = 0; j < AntEnv::kNv; ++j)
      if (!std::isfinite(ant->qvel()[j])) return fmt::format("qvel {} is not finite", j);
    if (env.elapsed_steps() > 0 && ant->fallen()) return "a fallen ant's episode went on";
    if (kind_ == AntKind::Bandits)
      for (int g = 0; g < 2; ++g) {
        const double r = std::hypot(ant->goal(g, 0), ant->goal(g, 1));
        if (!(r >= AntEnv::kGoalNear && r <= AntEnv::kGoalFar)) return fmt::format("goal {} is {} from the start", g, r);
      }
    return "";
  }
  std::string outcome_violation(const StepOutcome& out) const override {
    if (!std::isfinite(out.reward)) return fmt::format("reward {} is not finite", out.reward);
    if (kind_ == AntKind::Bandits && out.reward != 0.0f && out.reward != 1.0f)
      return fmt::format("reward {} is neither 0 nor 1", out.reward);
    if (kind_ == AntKind::Movement && out.reward < -AntEnv::kControlCost * AntEnv::kNu - 100.0f)
      return fmt::format("reward {} is below any control cost and a plausible speed", out.reward);
    return "";
  }
  bool can_terminate() const override { return true; }

 private:
  AntKind kind_;
  std::string name_;
  FamilySettings settings_;
  LazyModel model_;
  EnvSpec spec_;
};

}  // namespace

std::unique_ptr<TaskFamily> make_ant_movement_family(const FamilySettings& settings) {
  return std::make_unique<AntFamily>(AntKind::Movement, settings);
}

std::unique_ptr<TaskFamily> make_ant_bandits_family(const FamilySettings& settings) {
  return std::make_unique<AntFamily>(AntKind::Bandits, settings);
}

}  // namespace msol::envs
