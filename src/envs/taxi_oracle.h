// The best achievable return of a Taxi or Directional Taxi episode from a given state (breadth-first search),
// to tell how close a learned policy is to optimal.
#pragma once

#include "envs/taxi.h"

namespace msol::envs {

// Shortest number of moves between two walkable cells (plain Taxi moves); -1 if unreachable.
int taxi_distance(const GridMap& map, Cell from, Cell to);

// Return of an optimal policy from the env's current state (-0.1 per step, +2 on dropoff), ignoring the time
// limit unless the optimum would exceed it. Plain Taxi by grid distances; Directional Taxi by a search over
// cell, heading and passenger (throws std::invalid_argument with scrambled actions, which make it a gamble).
double taxi_optimal_return(const TaxiEnv& env);

}  // namespace msol::envs
