// The rollout's state tables across rollouts: an encoder is re-tabulated only when one of its parameters changed
// since its last table (their version counters), so a frozen encoder (the prior's at transfer) is encoded once
// per phase instead of once per rollout. The tables are the ones tabulate_states computes, bit for bit.
//
// With more states than a rollout has rows (Directional Taxi: 288 states, 180 rows) tabulating all of them
// costs more than it saves; the lazy tables then hold the states the rollout has reached so far, each encoded
// once per rollout when first seen (frozen encoders keep their whole table). Observations with several hot
// entries ((state, last action) for Distral(+action)) have no whole table: keyed lazy tables hold those the
// rollout has reached, in every encoder.
//
// Trained encoders' tables also keep their state layers' activations (StateLayers): the update that follows the
// rollout reads them (current()) instead of running the layers again, since the parameters have not moved.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "models/hierarchical_policy.h"
#include "models/parameter_stamp.h"

namespace msol::models {

class StateTableCache {
 public:
  // Every encoder's table under the policy's current parameters (valid until they change).
  const StateTables& tabulate(HierarchicalPolicyImpl& policy);
  // A rollout's lazy tables under the current parameters: the trained encoders' rows start unset.
  void start_lazy(HierarchicalPolicyImpl& policy);
  // Encodes the observations of obs (int64 [B, k] hot indices) not yet in the lazy tables; returns the tables,
  // whose rows are valid for every observation covered since start_lazy(). With several hot entries (keyed
  // tables: StateTables::key_radix) every encoder's table is a lazy one.
  const StateTables& cover(const torch::Tensor& obs);
  // The tables if every encoder's parameters are still those they were computed with, else null.
  const StateTables* current(HierarchicalPolicyImpl& policy) const;

 private:
  size_t fit(const HierarchicalPolicyImpl& policy);  // one entry per encoder; returns their number
  // Brings encoder e's whole table up to date unless it is current (false: it was current).
  bool refresh(HierarchicalPolicyImpl& policy, size_t e);
  void grow(int64_t rows);  // keyed tables: room for this many rows, keeping those set
  static constexpr int64_t kFirstKeyedRows = 16;
  int64_t keyed_rows_ = kFirstKeyedRows;  // the keyed tables' size so far (a rollout starts with the last one's)
  StateTables tables_;
  std::vector<ParameterStamp> stamps_;  // per encoder: its parameters when its table was computed
  std::vector<bool> partial_;   // the encoder's table is a lazy one (not a whole table)
  HierarchicalPolicyImpl* lazy_policy_ = nullptr;
};

}  // namespace msol::models
