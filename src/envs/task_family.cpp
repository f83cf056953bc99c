// The family registry: Taxi variants and Moving Bandits, with their task lists per phase.
#include "envs/task_family.h"

#include <fmt/format.h>

#include <stdexcept>

#include "envs/grid_map.h"
#include "envs/moving_bandits.h"
#include "envs/taxi.h"

namespace msol::envs {

const char* phase_name(Phase p) { return p == Phase::Train ? "train" : "test"; }

namespace {

struct TaxiTask {
  Landmark pickup, dropoff;
};

// REFERENCE.md section 1, in this order.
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

 private:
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
  std::vector<std::string> tasks(Phase /*phase*/) const override {
    std::vector<std::string> out;
    for (int k = 0; k < settings_.bandit_tasks; ++k) out.push_back(fmt::format("goal{}-{}", k % 2, k));
    return out;
  }
  std::unique_ptr<Env> make_env(int task, Phase /*phase*/) const override {
    if (task < 0 || task >= settings_.bandit_tasks)
      throw std::out_of_range(fmt::format("moving-bandits: task {} outside [0, {})", task, settings_.bandit_tasks));
    return std::make_unique<MovingBanditsEnv>(MovingBanditsConfig{task % 2, settings_.plus_action, settings_.time_limit});
  }
  std::string description() const override { return "Moving Bandits: reach the unobserved correct one of two goals"; }

 private:
  std::string name_ = "moving-bandits";
  FamilySettings settings_;
  EnvSpec spec_;
};

}  // namespace

std::vector<std::string> family_names() { return {"taxi", "taxi-directional", "taxi-large", "moving-bandits"}; }

std::unique_ptr<TaskFamily> make_family(const std::string& name, const FamilySettings& settings) {
  if (name == "taxi") return std::make_unique<TaxiFamily>(name, "small", false, settings);
  if (name == "taxi-directional") return std::make_unique<TaxiFamily>(name, "small", true, settings);
  if (name == "taxi-large") return std::make_unique<TaxiFamily>(name, "large", false, settings);
  if (name == "moving-bandits") return std::make_unique<MovingBanditsFamily>(settings);
  throw std::invalid_argument(
      fmt::format("unknown environment family '{}'; known families: {}", name, fmt::join(family_names(), ", ")));
}

}  // namespace msol::envs
