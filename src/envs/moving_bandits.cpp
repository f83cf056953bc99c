// Moving Bandits dynamics (docs/ENVIRONMENTS.md).
#include "envs/moving_bandits.h"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

namespace msol::envs {

MovingBanditsEnv::MovingBanditsEnv(MovingBanditsConfig config) : config_(config) {
  if (config_.correct_goal != 0 && config_.correct_goal != 1)
    throw std::invalid_argument("moving-bandits: correct_goal must be 0 or 1");
  if (config_.time_limit <= 0) throw std::invalid_argument("moving-bandits: time_limit must be positive");
  spec_.num_actions = 5;
  spec_.obs_dim = 6 + (config_.plus_action ? spec_.num_actions : 0);
  spec_.obs_active = 0;
  spec_.time_limit = config_.time_limit;
}

void MovingBanditsEnv::reset(Rng& rng) {
  std::uniform_real_distribution<double> coord(0.0, kArena);
  x_ = kStart;
  y_ = kStart;
  for (auto& g : goals_) {
    g[0] = coord(rng);
    g[1] = coord(rng);
  }
  last_action_ = 0;
  elapsed_ = 0;
}

StepOutcome MovingBanditsEnv::step(int action, Rng& /*rng*/) {
  if (action < 0 || action >= spec_.num_actions)
    throw std::out_of_range(fmt::format("moving-bandits: action {} outside [0, 5)", action));
  switch (action) {
    case 1: x_ += kStepSize; break;
    case 2: x_ -= kStepSize; break;
    case 3: y_ += kStepSize; break;
    case 4: y_ -= kStepSize; break;
    default: break;
  }
  last_action_ = action;
  ++elapsed_;
  const double dx = x_ - goals_[config_.correct_goal][0], dy = y_ - goals_[config_.correct_goal][1];
  StepOutcome out;
  out.reward = dx * dx + dy * dy < kRadiusSquared ? 1.0f : 0.0f;
  out.truncated = elapsed_ >= config_.time_limit;
  return out;
}

double MovingBanditsEnv::optimal_return() const {
  const double gx = goals_[config_.correct_goal][0], gy = goals_[config_.correct_goal][1];
  // Positions after a moves in x and b in y (any order, no-ops fill the rest); the arena is 400 wide, so 40
  // moves per axis cover every goal from any reachable start.
  int fewest = -1;
  for (int a = -40; a <= 40; ++a)
    for (int b = -40; b <= 40; ++b) {
      const int moves = std::abs(a) + std::abs(b);
      if (fewest >= 0 && moves >= fewest) continue;
      const double dx = x_ + a * kStepSize - gx, dy = y_ + b * kStepSize - gy;
      if (dx * dx + dy * dy < kRadiusSquared) fewest = moves;
    }
  const int remaining = config_.time_limit - elapsed_;
  if (fewest < 0 || fewest > remaining) return 0.0;
  return fewest == 0 ? double(remaining) : double(remaining - fewest + 1);
}

void MovingBanditsEnv::write_obs_index(int64_t* /*out*/) const {
  throw std::logic_error("moving-bandits has dense observations; use write_obs");
}

void MovingBanditsEnv::write_obs(float* out) const {
  const double v[6] = {x_, y_, goals_[0][0], goals_[0][1], goals_[1][0], goals_[1][1]};
  for (int i = 0; i < 6; ++i) out[i] = static_cast<float>(v[i] / kArena);
  if (config_.plus_action) {
    for (int a = 0; a < spec_.num_actions; ++a) out[6 + a] = a == last_action_ ? 1.0f : 0.0f;
  }
}

ReadableState MovingBanditsEnv::readable_state() const {
  return {{"x", x_},           {"y", y_},           {"g0x", goals_[0][0]},           {"g0y", goals_[0][1]},
          {"g1x", goals_[1][0]}, {"g1y", goals_[1][1]}, {"correct", config_.correct_goal}};
}

std::vector<double> MovingBanditsEnv::save_state() const {
  return {x_, y_, goals_[0][0], goals_[0][1], goals_[1][0], goals_[1][1], double(last_action_), double(elapsed_)};
}

void MovingBanditsEnv::load_state(const std::vector<double>& s) {
  if (s.size() != 8) throw std::invalid_argument(fmt::format("moving-bandits: state has {} values, expected 8", s.size()));
  for (size_t i = 0; i < 6; ++i)
    if (!std::isfinite(s[i])) throw std::invalid_argument(fmt::format("moving-bandits: state position {} is not finite", i));
  auto integer_in = [&](size_t i, int lo, int hi, const char* what) {
    if (!(s[i] >= lo && s[i] <= hi) || s[i] != static_cast<double>(static_cast<int>(s[i])))
      throw std::invalid_argument(
          fmt::format("moving-bandits: state {} = {} is not an integer in [{}, {}]", what, s[i], lo, hi));
    return static_cast<int>(s[i]);
  };
  const int last_action = integer_in(6, 0, spec_.num_actions - 1, "last action");
  const int elapsed = integer_in(7, 0, config_.time_limit, "elapsed steps");
  set_positions(s[0], s[1], s[2], s[3], s[4], s[5]);
  last_action_ = last_action;
  elapsed_ = elapsed;
}

void MovingBanditsEnv::set_positions(double x, double y, double g0x, double g0y, double g1x, double g1y) {
  x_ = x;
  y_ = y;
  goals_[0][0] = g0x;
  goals_[0][1] = g0y;
  goals_[1][0] = g1x;
  goals_[1][1] = g1y;
}

std::string MovingBanditsEnv::render() const {
  return fmt::format("agent ({:.0f},{:.0f})  goal0 ({:.0f},{:.0f})  goal1 ({:.0f},{:.0f})  correct {}  step {}/{}\n", x_, y_,
                     goals_[0][0], goals_[0][1], goals_[1][0], goals_[1][1], config_.correct_goal, elapsed_,
                     config_.time_limit);
}

}  // namespace msol::envs
