// Checkpoints of a run: policy (with its structure), optimiser, sampling RNG, engine state and position in
// the phase, in one msol checkpoint file (io/checkpoint_file.h: format version and checksum).
#pragma once

#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "envs/vec_env.h"
#include "models/hierarchical_policy.h"

namespace msol::train {

struct PolicyStructure {
  models::PolicyConfig config;
  bool transfer_prepared = false;
  models::HierarchicalPolicyImpl::TransferSetup transfer;
};

nlohmann::json structure_to_json(const PolicyStructure& s);
PolicyStructure structure_from_json(const nlohmann::json& j);  // throws std::runtime_error on a bad layout
models::HierarchicalPolicy build_policy(const PolicyStructure& s);

struct TrainingState {
  std::string phase;          // "train" or "transfer"
  int64_t update = 0;         // updates done in this phase
  nlohmann::json extra;       // trainer bookkeeping (schedules, counters, metrics windows)
};

struct CheckpointContents {
  PolicyStructure structure;
  models::HierarchicalPolicy policy{nullptr};
  TrainingState state;
  nlohmann::json config;      // the resolved run config
  std::string optimizer;      // serialized optimiser archive (empty if none)
  std::optional<torch::Tensor> rng_state;
  std::optional<envs::VecEnv::State> engine;
  std::optional<torch::Tensor> z_prev;
};

void save_checkpoint(const std::string& path, const PolicyStructure& structure, models::HierarchicalPolicyImpl& policy,
                     const TrainingState& state, const nlohmann::json& config, torch::optim::Optimizer* optimizer,
                     at::Generator* gen, const envs::VecEnv* engine, const torch::Tensor* z_prev);
// Throws std::runtime_error with a one-line message naming the file and the problem.
CheckpointContents load_checkpoint(const std::string& path);
void load_optimizer(torch::optim::Optimizer& optimizer, const std::string& archive);

}  // namespace msol::train
