// The family registry: Taxi variants and Moving Bandits (here), the MuJoCo families (point_bandits, ant), with their task lists per phase, oracles, action
// names, play keys and invariants.
#include "envs/task_family.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "envs/ant.h"
#include "envs/standard_ant.h"
#include "envs/grid_map.h"
#include "envs/moving_bandits.h"
#include "envs/point_bandits.h"
#include "envs/taxi.h"
#include "envs/taxi_oracle.h"
#include "envs/vec_env.h"

namespace msol::envs {

const char* phase_name(Phase p) { return p == Phase::Train ? "train" : "test"; }

double TaskFamily::optimal_start_return(const VecEnv& engine) const {
  // Summed as the evaluation always did (each term divided by n, in env order), so results stay bitwise.
  double optimum = 0.0;
  const int n = engine.num_envs();
  for (int i = 0; i < n; ++i) {
    const double r = optimal_return(engine.env(i));
    if (std::isnan(r)) return std::numeric_limits<double>::quiet_NaN();
    optimum += r / n;
  }
  return optimum;
}

namespace {

struct TaxiTask {
  Landmark pickup, dropoff;
};

// docs/ENVIRONMENTS.md, in this order.
constexpr TaxiTask kTaxiTasks[12] = {
    {Landmark::R, Landmark::G}, {Landmark::R, Landmark::Y}, {Landmark::R, Landmark::B}, {Landmark::G, Landmark::R},
    {Landmark::G, Landmark::Y}, {Landmark::G, Landmark::B}, {Landmark::B, Landmark::Y}, {Landmark::B, Landmark::R},
    {Landmark::B, Landmark::G}, {Landmark::Y, Landmark::R}, {Landmark::Y, Landmark::G}, {Landmark::Y, Landmark::B}};
// Generalisation split (paper Fig. 4a): held out for the test phase.
constexpr int kHeldOut[4] = {2, 4, 8, 9};  // R-B, G-Y, B-G, Y-R

std::string taxi_task_name(const TaxiTask& t) {
  return fmt::format("{}-{}", kLandmarkLetters[size_t(t.pickup)], kLandmarkLetters[size_t(t.dropoff)]);
}

class TaxiFamily final : public TaskFamily {
 public:
  TaxiFamily(std::string name, std::string base_map, bool directional, FamilySettings s)
      : name_(std::move(name)), base_map_(std::move(base_map)), directional_(directional), settings_(std::move(s)) {
    if (settings_.shift < 0 || settings_.shift > 2)
      throw std::invalid_argument(fmt::format("env.shift = {} is out of range; allowed: 0, 1, 2", settings_.shift));
    if (settings_.split != "all" && settings_.split != "gen")
      throw std::invalid_argument(fmt::format("env.split = \"{}\" is unknown; allowed: \"all\", \"gen\"", settings_.split));
    if (settings_.scramble < 0.0 || settings_.scramble >= 1.0)
      throw std::invalid_argument(fmt::format("env.scramble = {} is out of range; allowed: [0, 1)", settings_.scramble));
    if (settings_.scramble > 0.0 && !directional_)
      throw std::invalid_argument("env.scramble applies to taxi-directional only; set it to 0");
    if (settings_.time_limit <= 0)
      throw std::invalid_argument(fmt::format("env.time_limit = {} must be positive", settings_.time_limit));
    for (int k = 0; k < 12; ++k) {
      bool held = false;
      for (int h : kHeldOut) held |= (h == k);
      if (settings_.split == "all" || !held) train_.push_back(k);
      if (settings_.split == "all" || held) test_.push_back(k);
    }
    spec_ = make_env(0, Phase::Train)->spec();
  }
  const std::string& name() const override { return name_; }
  const EnvSpec& spec() const override { return spec_; }
  std::vector<std::string> tasks(Phase phase) const override {
    std::vector<std::string> out;
    for (int k : phase == Phase::Train ? train_ : test_) out.push_back(taxi_task_name(kTaxiTasks[k]));
    return out;
  }
  std::unique_ptr<Env> make_env(int task, Phase phase) const override {
    const auto& list = phase == Phase::Train ? train_ : test_;
    if (task < 0 || task >= int(list.size()))
      throw std::out_of_range(fmt::format("{}: task {} outside [0, {})", name_, task, list.size()));
    TaxiConfig c;
    const bool shifted = phase == Phase::Test && settings_.shift > 0;
    c.map = &builtin_map(shifted ? fmt::format("{}-shift{}", base_map_, settings_.shift) : base_map_);
    c.pickup = kTaxiTasks[list[size_t(task)]].pickup;
    c.dropoff = kTaxiTasks[list[size_t(task)]].dropoff;
    c.directional = directional_;
    c.passenger_start_prob = phase == Phase::Train ? 0.5 : 0.0;
    c.plus_action = settings_.plus_action;
    c.scramble_prob = settings_.scramble;
    c.time_limit = settings_.time_limit;
    return std::make_unique<TaxiEnv>(c);
  }
  std::string description() const override {
    return fmt::format("{} on the {} map{}", directional_ ? "Directional Taxi" : "Taxi", base_map_,
                       settings_.shift ? fmt::format(", test landmarks shifted by {}", settings_.shift) : "");
  }

  double optimal_return(const Env& env) const override {
    // Scrambled actions make Directional Taxi a gamble with no exact oracle here.
    if (directional_ && settings_.scramble > 0.0) return std::numeric_limits<double>::quiet_NaN();
    return taxi_optimal_return(taxi_of(env));
  }
  std::vector<std::string> action_names() const override {
    if (directional_) return {"noop", "forward", "turn rot+1", "turn rot-1", "pickup/dropoff"};
    return {"noop", "up", "down", "right", "left", "pickup/dropoff"};
  }
  std::vector<KeyBinding> play_keys() const override {
    if (directional_)
      return {{'w', kForward}, {'d', kTurnNext}, {'a', kTurnPrev}, {' ', kDirPickDrop}, {'p', kDirPickDrop}};
    return {{'w', kUp}, {'s', kDown}, {'d', kRight}, {'a', kLeft}, {' ', kPickDrop}, {'p', kPickDrop}};
  }
  std::string key_hints() const override {
    if (directional_) return "w or up-arrow: forward; d: turn rot+1; a: turn rot-1; space or p: pickup/dropoff";
    return "w/s/d/a or arrows: up/down/right/left; space or p: pickup/dropoff";
  }
  std::string state_violation(const Env& env, Phase phase) const override {
    const TaxiEnv& taxi = taxi_of(env);
    const Cell c = taxi.taxi();
    if (taxi.config().map->blocked(c.x, c.y)) return fmt::format("taxi on the blocked cell ({},{})", c.x, c.y);
    if (taxi.rot() < 0 || taxi.rot() > 3) return fmt::format("rot {} outside 0..3", taxi.rot());
    if (phase == Phase::Test && env.elapsed_steps() == 0 && taxi.passenger())
      return "passenger on board at the start of a test-phase episode";
    return "";
  }
  std::string outcome_violation(const StepOutcome& out) const override {
    // -0.1 per step, +2 instead on the dropoff, which is the only way to terminate.
    if (out.reward != -0.1f && out.reward != 2.0f) return fmt::format("reward {} is neither -0.1 nor 2", out.reward);
    if (out.terminated != (out.reward == 2.0f))
      return fmt::format("terminated = {} with reward {}", out.terminated, out.reward);
    return "";
  }
  bool can_terminate() const override { return true; }
  double floor_return() const override { return -0.1 * settings_.time_limit; }

  const GridMap* grid_map(Phase phase) const override {
    const bool shifted = phase == Phase::Test && settings_.shift > 0;
    return &builtin_map(shifted ? fmt::format("{}-shift{}", base_map_, settings_.shift) : base_map_);
  }
  void place(Env& env, const Cell& cell, bool passenger, int rot) const override {
    auto* taxi = dynamic_cast<TaxiEnv*>(&env);
    if (taxi == nullptr) throw std::invalid_argument(fmt::format("{}: the env is not a Taxi env", name_));
    taxi->set_state(cell, passenger, directional_ ? rot : 0);
  }

 private:
  const TaxiEnv& taxi_of(const Env& env) const {
    const auto* taxi = dynamic_cast<const TaxiEnv*>(&env);
    if (taxi == nullptr) throw std::invalid_argument(fmt::format("{}: the env is not a Taxi env", name_));
    return *taxi;
  }

  std::string name_, base_map_;
  bool directional_;
  FamilySettings settings_;
  EnvSpec spec_;
  std::vector<int> train_, test_;
};

class MovingBanditsFamily final : public TaskFamily {
 public:
  explicit MovingBanditsFamily(FamilySettings s) : settings_(std::move(s)) {
    if (settings_.shift != 0) throw std::invalid_argument("env.shift applies to taxi families only; set it to 0");
    if (settings_.split != "all") throw std::invalid_argument("env.split applies to taxi families only; set it to \"all\"");
    if (settings_.scramble != 0.0) throw std::invalid_argument("env.scramble applies to taxi-directional only; set it to 0");
    if (settings_.bandit_tasks < 1)
      throw std::invalid_argument(fmt::format("env.bandit_tasks = {} must be at least 1", settings_.bandit_tasks));
    if (settings_.time_limit <= 0)
      throw std::invalid_argument(fmt::format("env.time_limit = {} must be positive", settings_.time_limit));
    spec_ = make_env(0, Phase::Train)->spec();
  }
  const std::string& name() const override { return name_; }
  const EnvSpec& spec() const override { return spec_; }
  std::vector<std::string> tasks(Phase /*phase*/) const override { return bandit_task_names(settings_.bandit_tasks); }
  std::unique_ptr<Env> make_env(int task, Phase /*phase*/) const override {
    const int goal = bandit_task_goal(name_, task, settings_.bandit_tasks);
    return std::make_unique<MovingBanditsEnv>(MovingBanditsConfig{goal, settings_.plus_action, settings_.time_limit});
  }
  std::string description() const override { return "Moving Bandits: reach the unobserved correct one of two goals"; }

  double optimal_return(const Env& env) const override {
    const auto* mb = dynamic_cast<const MovingBanditsEnv*>(&env);
    if (mb == nullptr) throw std::invalid_argument("moving-bandits: the env is not a Moving Bandits env");
    return mb->optimal_return();
  }
  std::vector<std::string> action_names() const override { return {"noop", "x+20", "x-20", "y+20", "y-20"}; }
  std::vector<KeyBinding> play_keys() const override { return {{'d', 1}, {'a', 2}, {'s', 3}, {'w', 4}}; }
  std::string key_hints() const override { return "d/a: x+20/x-20; s/w: y+20/y-20 (arrows too)"; }
  std::string state_violation(const Env& env, Phase /*phase*/) const override {
    const auto* mb = dynamic_cast<const MovingBanditsEnv*>(&env);
    if (mb == nullptr) return "the env is not a Moving Bandits env";
    // The agent starts at (200,200) and moves exactly 20 along one axis per step, without clipping.
    const double reach = MovingBanditsEnv::kStepSize * env.elapsed_steps();
    const double dx = std::fabs(mb->x() - MovingBanditsEnv::kStart), dy = std::fabs(mb->y() - MovingBanditsEnv::kStart);
    if (!(dx <= reach) || !(dy <= reach))
      return fmt::format("agent at ({},{}) after {} steps", mb->x(), mb->y(), env.elapsed_steps());
    for (int g = 0; g < 2; ++g)
      for (int axis = 0; axis < 2; ++axis) {
        const double v = mb->goal(g, axis);
        if (!(v >= 0.0 && v <= MovingBanditsEnv::kArena)) return fmt::format("goal {} outside the arena: {}", g, v);
      }
    return "";
  }
  std::string outcome_violation(const StepOutcome& out) const override {
    if (out.reward != 0.0f && out.reward != 1.0f) return fmt::format("reward {} is neither 0 nor 1", out.reward);
    if (out.terminated) return "Moving Bandits episodes never terminate";
    return "";
  }
  bool can_terminate() const override { return false; }
  double floor_return() const override { return 0.0; }
  double goal_radius() const override { return std::sqrt(MovingBanditsEnv::kRadiusSquared); }

 private:
  std::string name_ = "moving-bandits";
  FamilySettings settings_;
  EnvSpec spec_;
};

}  // namespace

void TaskFamily::place(Env& /*env*/, const Cell& /*cell*/, bool /*passenger*/, int /*rot*/) const {
  throw std::invalid_argument(fmt::format("{}: has no grid to place the agent on", name()));
}

namespace {

// The one list of families: adding a family adds one line here.
struct Registration {
  const char* name;
  std::unique_ptr<TaskFamily> (*make)(const std::string& name, const FamilySettings& settings);
  int default_time_limit = 50;  // the episode length when env.time_limit is 0
};

const Registration kRegistry[] = {
    {"taxi",
     [](const std::string& n, const FamilySettings& s) -> std::unique_ptr<TaskFamily> {
       return std::make_unique<TaxiFamily>(n, "small", false, s);
     }},
    {"taxi-directional",
     [](const std::string& n, const FamilySettings& s) -> std::unique_ptr<TaskFamily> {
       return std::make_unique<TaxiFamily>(n, "small", true, s);
     }},
    {"taxi-large",
     [](const std::string& n, const FamilySettings& s) -> std::unique_ptr<TaskFamily> {
       return std::make_unique<TaxiFamily>(n, "large", false, s);
     }},
    {"moving-bandits",
     [](const std::string& /*n*/, const FamilySettings& s) -> std::unique_ptr<TaskFamily> {
       return std::make_unique<MovingBanditsFamily>(s);
     }},
    {"point-bandits", [](const std::string& /*n*/, const FamilySettings& s) { return make_point_bandits_family(s); }},
    {"ant-movement", [](const std::string& /*n*/, const FamilySettings& s) { return make_ant_movement_family(s); }},
    {"ant-bandits", [](const std::string& /*n*/, const FamilySettings& s) { return make_ant_bandits_family(s); }},
    {"ant", [](const std::string& /*n*/, const FamilySettings& s) { return make_standard_ant_family(s); },
     StandardAntEnv::kDefaultTimeLimit},
    {"ant-directions", [](const std::string& /*n*/, const FamilySettings& s) { return make_ant_directions_family(s); },
     StandardAntEnv::kDefaultTimeLimit},
};

const Registration& registration(const std::string& name) {
  for (const Registration& r : kRegistry)
    if (name == r.name) return r;
  throw std::invalid_argument(
      fmt::format("unknown environment family '{}'; known families: {}", name, fmt::join(family_names(), ", ")));
}

}  // namespace

std::vector<std::string> family_names() {
  std::vector<std::string> out;
  for (const Registration& r : kRegistry) out.emplace_back(r.name);
  return out;
}

int default_time_limit(const std::string& family) { return registration(family).default_time_limit; }

std::unique_ptr<TaskFamily> make_family(const std::string& name, const FamilySettings& settings) {
  const Registration& r = registration(name);
  FamilySettings s = settings;
  if (s.time_limit == 0) s.time_limit = r.default_time_limit;
  return r.make(name, s);
}

std::vector<std::string> bandit_task_names(int tasks) {
  std::vector<std::string> out;
  for (int k = 0; k < tasks; ++k) out.push_back(fmt::format("goal{}-{}", k % 2, k));
  return out;
}

int bandit_task_goal(const std::string& family, int task, int tasks) {
  if (task < 0 || task >= tasks) throw std::out_of_range(fmt::format("{}: task {} outside [0, {})", family, task, tasks));
  return task % 2;
}

}  // namespace msol::envs
