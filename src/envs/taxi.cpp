// Taxi and Directional Taxi dynamics, exactly as docs/ENVIRONMENTS.md.
#include "envs/taxi.h"

#include <fmt/format.h>

#include <algorithm>
#include <stdexcept>

namespace msol::envs {
namespace {

constexpr float kStepReward = -0.1f;
constexpr float kDropoffReward = 2.0f;
// Directional moves by rot: 0 south, 1 north, 2 east, 3 west (the authors' order).
constexpr int kMoveDx[4] = {0, 0, 1, -1};
constexpr int kMoveDy[4] = {1, -1, 0, 0};

}  // namespace

TaxiEnv::TaxiEnv(TaxiConfig config) : config_(config) {
  if (config_.map == nullptr) config_.map = &builtin_map("small");
  if (config_.pickup == config_.dropoff) throw std::invalid_argument("taxi: pickup and dropoff must differ");
  if (config_.time_limit <= 0) throw std::invalid_argument("taxi: time_limit must be positive");
  const int cells = config_.map->num_cells();
  spec_.num_actions = config_.directional ? 5 : 6;
  spec_.obs_dim = (config_.directional ? 4 : 1) * 2 * cells + (config_.plus_action ? spec_.num_actions : 0);
  spec_.obs_active = config_.plus_action ? 2 : 1;
  spec_.time_limit = config_.time_limit;
}

void TaxiEnv::reset(Rng& rng) {
  const auto& starts = config_.map->start_cells();
  std::uniform_int_distribution<size_t> cell(0, starts.size() - 1);
  taxi_ = starts[cell(rng)];
  passenger_ = std::uniform_real_distribution<double>(0.0, 1.0)(rng) < config_.passenger_start_prob;
  rot_ = config_.directional ? std::uniform_int_distribution<int>(0, 3)(rng) : 0;
  last_action_ = 0;
  elapsed_ = 0;
}

void TaxiEnv::move(int dx, int dy) {
  const int nx = taxi_.x + dx, ny = taxi_.y + dy;
  if (!config_.map->blocked(nx, ny)) taxi_ = Cell{nx, ny};
}

StepOutcome TaxiEnv::pick_or_drop() {
  StepOutcome out;
  out.reward = kStepReward;
  if (!passenger_ && taxi_ == config_.map->landmark(config_.pickup)) {
    passenger_ = true;
  } else if (passenger_ && taxi_ == config_.map->landmark(config_.dropoff)) {
    // The delivery step earns +2 instead of the step cost: this is what makes the mean optimum 1.03 on the
    // training tasks and 0.59 on the test tasks (docs/ENVIRONMENTS.md); +1.9 would give 0.94 and 0.49.
    out.reward = kDropoffReward;
    out.terminated = true;
  }
  return out;
}

StepOutcome TaxiEnv::step(int action, Rng& rng) {
  if (action < 0 || action >= spec_.num_actions)
    throw std::out_of_range(fmt::format("taxi: action {} outside [0, {})", action, spec_.num_actions));
  last_action_ = action;
  ++elapsed_;
  StepOutcome out;
  out.reward = kStepReward;
  if (config_.directional) {
    if (config_.scramble_prob > 0.0 && std::uniform_real_distribution<double>(0.0, 1.0)(rng) < config_.scramble_prob) {
      rot_ = std::uniform_int_distribution<int>(0, 3)(rng);
    } else {
      switch (action) {
        case kForward: move(kMoveDx[rot_], kMoveDy[rot_]); break;
        case kTurnNext: rot_ = (rot_ + 1) % 4; break;
        case kTurnPrev: rot_ = (rot_ + 3) % 4; break;
        case kDirPickDrop: out = pick_or_drop(); break;
        default: break;
      }
    }
  } else {
    switch (action) {
      case kUp: move(0, -1); break;
      case kDown: move(0, 1); break;
      case kRight: move(1, 0); break;
      case kLeft: move(-1, 0); break;
      case kPickDrop: out = pick_or_drop(); break;
      default: break;
    }
  }
  out.truncated = !out.terminated && elapsed_ >= config_.time_limit;
  return out;
}

int TaxiEnv::state_index() const {
  const GridMap& m = *config_.map;
  return rot_ * 2 * m.num_cells() + (passenger_ ? 1 : 0) * m.num_cells() + (taxi_.y - 1) * m.width() + (taxi_.x - 1);
}

void TaxiEnv::write_obs_index(int64_t* out) const {
  out[0] = state_index();
  if (config_.plus_action) out[1] = spec_.obs_dim - spec_.num_actions + last_action_;
}

void TaxiEnv::write_obs(float* out) const {
  std::fill(out, out + spec_.obs_dim, 0.0f);
  int64_t idx[2];
  write_obs_index(idx);
  for (int k = 0; k < spec_.obs_active; ++k) out[idx[k]] = 1.0f;
}

ReadableState TaxiEnv::readable_state() const {
  ReadableState s = {{"x", taxi_.x}, {"y", taxi_.y}, {"passenger", passenger_ ? 1.0 : 0.0}};
  if (config_.directional) s.emplace_back("rot", rot_);
  return s;
}

std::vector<double> TaxiEnv::save_state() const {
  return {double(taxi_.x), double(taxi_.y), passenger_ ? 1.0 : 0.0, double(rot_), double(last_action_), double(elapsed_)};
}

void TaxiEnv::load_state(const std::vector<double>& s) {
  if (s.size() != 6) throw std::invalid_argument(fmt::format("taxi: state has {} values, expected 6", s.size()));
  // A corrupt state would index outside the observation and the rendering: reject it whole.
  auto integer_in = [&](size_t i, int lo, int hi, const char* what) {
    if (!(s[i] >= lo && s[i] <= hi) || s[i] != static_cast<double>(static_cast<int>(s[i])))
      throw std::invalid_argument(fmt::format("taxi: state {} = {} is not an integer in [{}, {}]", what, s[i], lo, hi));
    return static_cast<int>(s[i]);
  };
  const Cell cell{integer_in(0, 1, config_.map->width(), "x"), integer_in(1, 1, config_.map->height(), "y")};
  if (config_.map->blocked(cell.x, cell.y))
    throw std::invalid_argument(fmt::format("taxi: state cell ({},{}) is blocked", cell.x, cell.y));
  const bool passenger = integer_in(2, 0, 1, "passenger") == 1;
  const int rot = integer_in(3, 0, config_.directional ? 3 : 0, "rot");
  const int last_action = integer_in(4, 0, spec_.num_actions - 1, "last action");
  const int elapsed = integer_in(5, 0, config_.time_limit, "elapsed steps");
  taxi_ = cell;
  passenger_ = passenger;
  rot_ = rot;
  last_action_ = last_action;
  elapsed_ = elapsed;
}

void TaxiEnv::set_state(Cell taxi, bool passenger, int rot) {
  if (taxi.x < 1 || taxi.y < 1 || taxi.x > config_.map->width() || taxi.y > config_.map->height() ||
      config_.map->blocked(taxi.x, taxi.y))
    throw std::invalid_argument(fmt::format("taxi: ({},{}) is not a walkable cell", taxi.x, taxi.y));
  taxi_ = taxi;
  passenger_ = passenger;
  rot_ = rot & 3;
}

std::string TaxiEnv::render() const {
  static constexpr char kArrows[4] = {'v', '^', '>', '<'};
  std::string grid = config_.map->ascii();
  const int stride = config_.map->width() + 3;  // + newline
  grid[static_cast<size_t>(taxi_.y * stride + taxi_.x)] = config_.directional ? kArrows[rot_] : (passenger_ ? 'T' : 't');
  return grid + fmt::format("task {}->{}  passenger {}  step {}/{}\n", kLandmarkLetters[size_t(config_.pickup)],
                            kLandmarkLetters[size_t(config_.dropoff)], passenger_ ? "on board" : "waiting", elapsed_,
                            config_.time_limit);
}

}  // namespace msol::envs
