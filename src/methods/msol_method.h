// MSOL, Distral and flat A2C as one method of the run loop: the hierarchical policy across phases (fresh,
// resumed, or from a trained run; transfer surgery between the phases) and the phase learner (rollout: sample
// b, z, a, step the engine, regularised reward; then the A2C or PPO update strategy of algos/msol_update.h),
// with task resets, metrics window, evaluation and checkpoint state.
#pragma once

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "diag/option_stats.h"
#include "io/config.h"
#include "models/hierarchical_policy.h"
#include "diag/policy_probes.h"  // prior_option_distances, dead_feature_share (callers of this header used them here)
#include "train/registry.h"

namespace msol::train {

enum class MsolVariant { Msol, Distral, Flat };

// The policy's shapes and transfer surgery, as checkpoints record them.
struct PolicyStructure {
  models::PolicyConfig config;
  bool transfer_prepared = false;
  models::HierarchicalPolicyImpl::TransferSetup transfer;
};
nlohmann::json structure_to_json(const PolicyStructure& s);
PolicyStructure structure_from_json(const nlohmann::json& j);  // throws std::runtime_error on a bad layout
models::HierarchicalPolicy build_policy(const PolicyStructure& s);

// The policy of an MSOL, Distral or flat checkpoint, for inspection and tests.
struct MsolCheckpoint {
  PolicyStructure structure;
  models::HierarchicalPolicy policy{nullptr};
  std::string phase;
  int64_t update = 0;
};
MsolCheckpoint load_msol_checkpoint(const std::string& path);


void add_msol_keys(io::ConfigSchema& schema);
void check_msol(const io::Config& config, const RunConfig& rc);
std::function<std::unique_ptr<Method>(const MethodContext&)> make_msol_method(MsolVariant variant);

}  // namespace msol::train
