// Breadth-first search distances on grid maps and the optimal Taxi return.
#include "envs/taxi_oracle.h"

#include <deque>
#include <stdexcept>
#include <vector>

namespace msol::envs {

int taxi_distance(const GridMap& map, Cell from, Cell to) {
  const int w = map.width() + 2, h = map.height() + 2;
  std::vector<int> dist(size_t(w * h), -1);
  std::deque<Cell> queue{from};
  dist[size_t(from.y * w + from.x)] = 0;
  constexpr int dx[4] = {0, 0, 1, -1}, dy[4] = {-1, 1, 0, 0};
  while (!queue.empty()) {
    const Cell c = queue.front();
    queue.pop_front();
    if (c == to) return dist[size_t(c.y * w + c.x)];
    for (int k = 0; k < 4; ++k) {
      const Cell n{c.x + dx[k], c.y + dy[k]};
      if (map.blocked(n.x, n.y) || dist[size_t(n.y * w + n.x)] >= 0) continue;
      dist[size_t(n.y * w + n.x)] = dist[size_t(c.y * w + c.x)] + 1;
      queue.push_back(n);
    }
  }
  return -1;
}

namespace {

// Directional Taxi: the fewest steps (forward moves, turns, the pickup) from the env's state to the dropoff
// landmark with the passenger on board, by breadth-first search over (cell, rot, passenger); -1 if unreachable.
// Forward moves along kMove[rot] = south, north, east, west (the authors' turn order); a wall keeps the cell.
int directional_steps_to_dropoff(const TaxiEnv& env) {
  const TaxiConfig& c = env.config();
  const GridMap& m = *c.map;
  constexpr int kMoveDx[4] = {0, 0, 1, -1}, kMoveDy[4] = {1, -1, 0, 0};
  const int w = m.width() + 2, h = m.height() + 2;
  const auto index = [w, h](Cell cell, int rot, bool pas) {
    return size_t(((int(pas) * 4 + rot) * h + cell.y) * w + cell.x);
  };
  struct State {
    Cell cell;
    int rot;
    bool pas;
  };
  const Cell pickup = m.landmark(c.pickup), dropoff = m.landmark(c.dropoff);
  std::vector<int> dist(size_t(2 * 4 * w * h), -1);
  std::deque<State> queue{{env.taxi(), env.rot(), env.passenger()}};
  dist[index(env.taxi(), env.rot(), env.passenger())] = 0;
  while (!queue.empty()) {
    const State s = queue.front();
    queue.pop_front();
    const int d = dist[index(s.cell, s.rot, s.pas)];
    if (s.pas && s.cell == dropoff) return d;
    const auto visit = [&](State n) {
      int& nd = dist[index(n.cell, n.rot, n.pas)];
      if (nd >= 0) return;
      nd = d + 1;
      queue.push_back(n);
    };
    const Cell ahead{s.cell.x + kMoveDx[s.rot], s.cell.y + kMoveDy[s.rot]};
    visit({m.blocked(ahead.x, ahead.y) ? s.cell : ahead, s.rot, s.pas});
    visit({s.cell, (s.rot + 1) % 4, s.pas});
    visit({s.cell, (s.rot + 3) % 4, s.pas});
    if (!s.pas && s.cell == pickup) visit({s.cell, s.rot, true});
  }
  return -1;
}

}  // namespace

double taxi_optimal_return(const TaxiEnv& env) {
  const TaxiConfig& c = env.config();
  if (c.directional && c.scramble_prob > 0.0)
    throw std::invalid_argument("taxi_optimal_return: no oracle for Directional Taxi with scrambled actions");
  const GridMap& m = *c.map;
  const Cell pickup = m.landmark(c.pickup), dropoff = m.landmark(c.dropoff);
  int steps = 0;
  if (c.directional)
    steps = directional_steps_to_dropoff(env) + 1;
  else
    steps = env.passenger() ? taxi_distance(m, env.taxi(), dropoff) + 1
                            : taxi_distance(m, env.taxi(), pickup) + 1 + taxi_distance(m, pickup, dropoff) + 1;
  const int left = c.time_limit - env.elapsed_steps();
  if (steps > left) return -0.1 * left;
  return -0.1 * (steps - 1) + 2.0;  // the delivery step earns +2 instead of -0.1
}

}  // namespace msol::envs
