// The rollout's state tables across rollouts: an encoder is re-tabulated only when one of its parameters changed
// since its last table (their version counters), so a frozen encoder (the prior's at transfer) is encoded once
// per phase instead of once per rollout. The tables are the ones tabulate_states computes, bit for bit.
//
// With more states than a rollout has rows (Directional Taxi: 288 states, 180 rows) tabulating all of them
// costs more than it saves; the lazy tables then hold the states the rollout has reached so far, each encoded
// once per rollout when first seen (frozen encoders keep their whole table).
//
// Trained encoders' tables also keep their state layers' activations (StateLayers): the update that follows the
// rollout reads them (current()) instead of running the layers again, since the parameters have not moved.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "models/hierarchical_policy.h"

namespace msol::models {

class StateTableCache {
 public:
  // Every encoder's table under the policy's current parameters (valid until they change).
  const StateTables& tabulate(HierarchicalPolicyImpl& policy);
  // A rollout's lazy tables under the current parameters: the trained encoders' rows start unset.
  void start_lazy(HierarchicalPolicyImpl& policy);
  // Encodes the states of obs (int64 [B, 1] state indices) not yet in the lazy tables; returns the tables, whose
  // rows are valid for every state covered since start_lazy().
  const StateTables& cover(const torch::Tensor& obs);
  // The tables if every encoder's parameters are still those they were computed with, else null.
  const StateTables* current(HierarchicalPolicyImpl& policy) const;

 private:
  struct Stamp {
    std::vector<torch::Tensor> params;
    std::vector<const void*> data;  // storage (a checkpoint load may swap it)
    std::vector<int64_t> versions;
  };
  static Stamp stamp_of(EncoderImpl& encoder);
  static bool unchanged(const Stamp& before, const Stamp& now);
  size_t fit(const HierarchicalPolicyImpl& policy);  // one entry per encoder; returns their number
  // Brings encoder e's whole table up to date unless it is current (false: it was current).
  bool refresh(HierarchicalPolicyImpl& policy, size_t e);
  StateTables tables_;
  std::vector<Stamp> stamps_;
  std::vector<bool> partial_;   // the encoder's table is a lazy one (not a whole table)
  HierarchicalPolicyImpl* lazy_policy_ = nullptr;
};

}  // namespace msol::models
