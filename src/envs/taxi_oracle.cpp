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

double taxi_optimal_return(const TaxiEnv& env) {
  const TaxiConfig& c = env.config();
  if (c.directional) throw std::invalid_argument("taxi_optimal_return: plain Taxi only");
  const GridMap& m = *c.map;
  const Cell pickup = m.landmark(c.pickup), dropoff = m.landmark(c.dropoff);
  const int steps = env.passenger() ? taxi_distance(m, env.taxi(), dropoff) + 1
                                    : taxi_distance(m, env.taxi(), pickup) + 1 + taxi_distance(m, pickup, dropoff) + 1;
  const int left = c.time_limit - env.elapsed_steps();
  if (steps > left) return -0.1 * left;
  return -0.1 * (steps - 1) + 2.0;  // the delivery step earns +2 instead of -0.1
}

}  // namespace msol::envs
