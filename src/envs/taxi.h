// Taxi and Directional Taxi (docs/ENVIRONMENTS.md): pick the passenger up at one landmark, drop it off at
// another. -0.1 per step; a successful dropoff earns +2 (instead of -0.1) and terminates; truncation at the
// time limit.
//
// Parameters (TaxiConfig)
//   map                  grid map (default: the small 8x8 map)
//   pickup, dropoff      landmarks of the task
//   directional          facing direction and forward/turn actions (default false)
//   passenger_start_prob probability that the passenger starts on board (0.5 training, 0 test)
//   plus_action          append a one-hot of the last action to the observation (default false)
//   scramble_prob        directional only: probability that an action is ignored and rot re-drawn (default 0)
//   time_limit           steps before truncation (default 50)
#pragma once

#include "envs/env.h"
#include "envs/grid_map.h"

namespace msol::envs {

struct TaxiConfig {
  const GridMap* map = nullptr;
  Landmark pickup = Landmark::R;
  Landmark dropoff = Landmark::G;
  bool directional = false;
  double passenger_start_prob = 0.5;
  bool plus_action = false;
  double scramble_prob = 0.0;
  int time_limit = 50;
};

// Actions of the plain Taxi.
enum TaxiAction : int { kNoop = 0, kUp = 1, kDown = 2, kRight = 3, kLeft = 4, kPickDrop = 5 };
// Actions of the Directional Taxi. Turn order is the authors' (rot 0 S, 1 N, 2 E, 3 W).
enum DirTaxiAction : int { kDirNoop = 0, kForward = 1, kTurnNext = 2, kTurnPrev = 3, kDirPickDrop = 4 };

class TaxiEnv final : public Env {
 public:
  explicit TaxiEnv(TaxiConfig config);
  const EnvSpec& spec() const override { return spec_; }
  void reset(Rng& rng) override;
  StepOutcome step(int action, Rng& rng) override;
  void write_obs_index(int64_t* out) const override;
  void write_obs(float* out) const override;
  ReadableState readable_state() const override;
  std::string render() const override;
  std::vector<double> save_state() const override;
  void load_state(const std::vector<double>& state) override;

  // Direct state access for tests and the `play` command.
  void set_state(Cell taxi, bool passenger, int rot = 0);
  Cell taxi() const { return taxi_; }
  bool passenger() const { return passenger_; }
  int rot() const { return rot_; }
  const TaxiConfig& config() const { return config_; }

 private:
  void move(int dx, int dy);
  StepOutcome pick_or_drop();
  int state_index() const;

  TaxiConfig config_;
  EnvSpec spec_;
  Cell taxi_{1, 1};
  bool passenger_ = false;
  int rot_ = 0;
  int last_action_ = 0;
};

}  // namespace msol::envs
