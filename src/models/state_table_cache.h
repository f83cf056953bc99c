// The rollout's state tables across rollouts: an encoder is re-tabulated only when one of its parameters changed
// since its last table (their version counters), so a frozen encoder (the prior's at transfer) is encoded once
// per phase instead of once per rollout. The tables are the ones tabulate_states computes, bit for bit.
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

 private:
  struct Stamp {
    std::vector<torch::Tensor> params;
    std::vector<const void*> data;  // storage (a checkpoint load may swap it)
    std::vector<int64_t> versions;
  };
  static Stamp stamp_of(EncoderImpl& encoder);
  static bool unchanged(const Stamp& before, const Stamp& now);
  StateTables tables_;
  std::vector<Stamp> stamps_;
};

}  // namespace msol::models
