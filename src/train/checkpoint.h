// The one checkpoint payload of every method: the networks ("model"), the sampling RNG, named optimisers, named
// tensors and the engine state in one codec, with JSON metadata (method, phase, update, network structure,
// loop position, earlier phases' summaries, config), inside the io/checkpoint_file.h envelope.
#pragma once

#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "envs/vec_env.h"

namespace msol::train {

// The envelope's kind; earlier layouts ("msol-run", "msol-mlsh", "msol-option-critic") are refused by name.
inline constexpr const char* kCheckpointKind = "msol-checkpoint";
inline constexpr int kCheckpointLayout = 2;

// What a checkpoint holds besides its metadata, gathered by the loop and the learner before a write.
class CheckpointWriter {
 public:
  explicit CheckpointWriter(nlohmann::json meta) : meta_(std::move(meta)) {}
  void model(torch::nn::Module& module);
  void rng(const at::Generator& gen);
  void optimizer(const std::string& name, torch::optim::Optimizer& optimizer);
  void tensor(const std::string& name, const torch::Tensor& tensor);
  void engine(const envs::VecEnv& engine);
  void engine_state(const envs::VecEnv::State& state);  // every rank's engines of a run across processes
  nlohmann::json& meta() { return meta_; }
  // Writes atomically (a crash leaves the previous file); throws io::CheckpointError naming the path.
  void write(const std::string& path);

 private:
  nlohmann::json meta_;
  torch::serialize::OutputArchive model_, optimizers_, tensors_, engine_;
  std::optional<torch::Tensor> rng_;
  std::vector<std::string> optimizer_names_, tensor_names_;
  bool has_model_ = false, has_engine_ = false;
};

// A checkpoint read back. Every accessor throws std::runtime_error naming the file and what does not fit.
class Checkpoint {
 public:
  // Throws io::CheckpointError for a file that is not a readable checkpoint, and std::runtime_error for one of
  // an earlier layout (naming the layout and what to do).
  static Checkpoint read(const std::string& path);

  const std::string& path() const { return path_; }
  const nlohmann::json& meta() const { return meta_; }
  std::string method() const { return meta_.at("method"); }
  std::string phase() const { return meta_.at("phase"); }
  int64_t update() const { return meta_.at("update"); }
  const nlohmann::json& structure() const { return meta_.at("structure"); }

  void load_model(torch::nn::Module& module) const;
  bool has_rng() const { return meta_.value("has_rng", false); }
  void load_rng(at::Generator& gen) const;
  void load_optimizer(const std::string& name, torch::optim::Optimizer& optimizer) const;
  // Copies the saved tensor into `tensor` (same shape and dtype).
  void load_tensor(const std::string& name, torch::Tensor& tensor) const;
  void load_engine(envs::VecEnv& engine) const;
  envs::VecEnv::State engine_state() const;

 private:
  torch::serialize::InputArchive archive(const char* section) const;
  std::string path_;
  nlohmann::json meta_;
  std::string payload_;
};

// --from: a checkpoint file, or a run directory holding checkpoints/train-final.ckpt.
std::string resolve_from(const std::string& from);

}  // namespace msol::train
