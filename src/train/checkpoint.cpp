// The checkpoint payload: metadata as JSON in the envelope, everything else in one torch archive with the
// sections "model", "rng", "optimizers", "tensors" and "engine".
#include "train/checkpoint.h"

#include <fmt/format.h>

#include <cstring>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "io/checkpoint_file.h"

namespace msol::train {
namespace {

torch::Tensor doubles_tensor(const std::vector<double>& v) {
  torch::Tensor t = torch::empty({int64_t(v.size())}, torch::kFloat64);
  if (!v.empty()) std::memcpy(t.data_ptr<double>(), v.data(), v.size() * sizeof(double));
  return t;
}

std::vector<double> tensor_doubles(const torch::Tensor& t) {
  const torch::Tensor c = t.to(torch::kFloat64).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

std::vector<int64_t> tensor_ints(const torch::Tensor& t) {
  const torch::Tensor c = t.to(torch::kInt64).contiguous();
  return std::vector<int64_t>(c.data_ptr<int64_t>(), c.data_ptr<int64_t>() + c.numel());
}

// The engine's state as exact tensors (NaN-safe: running returns are NaN before a first episode), its RNG
// streams as text.
void write_engine(torch::serialize::OutputArchive& ar, const envs::VecEnv::State& s) {
  std::vector<double> values, return_sums, length_sums;
  std::vector<int64_t> sizes, episodes;
  for (const auto& e : s.env_states) {
    values.insert(values.end(), e.begin(), e.end());
    sizes.push_back(int64_t(e.size()));
  }
  for (const envs::TaskEpisodeStats& t : s.stats) {
    episodes.push_back(t.episodes);
    return_sums.push_back(t.return_sum);
    length_sums.push_back(t.length_sum);
  }
  ar.write("env_values", doubles_tensor(values));
  ar.write("env_sizes", torch::tensor(sizes, torch::kInt64));
  ar.write("rngs", c10::IValue(c10::List<std::string>(s.rngs)));
  ar.write("running_return", doubles_tensor(s.running_return));
  ar.write("last_return", doubles_tensor(s.last_return));
  ar.write("episodes", torch::tensor(episodes, torch::kInt64));
  ar.write("return_sums", doubles_tensor(return_sums));
  ar.write("length_sums", doubles_tensor(length_sums));
  ar.write("episode_start",
           torch::tensor(std::vector<int64_t>(s.episode_start.begin(), s.episode_start.end()), torch::kInt64));
}

envs::VecEnv::State read_engine(torch::serialize::InputArchive& ar) {
  auto read = [&ar](const char* key) {
    torch::Tensor t;
    ar.read(key, t);
    return t;
  };
  envs::VecEnv::State s;
  const std::vector<double> values = tensor_doubles(read("env_values"));
  size_t at = 0;
  for (int64_t size : tensor_ints(read("env_sizes"))) {
    if (size < 0 || at + size_t(size) > values.size()) throw std::runtime_error("engine state: env sizes exceed the values");
    s.env_states.emplace_back(values.begin() + int64_t(at), values.begin() + int64_t(at + size_t(size)));
    at += size_t(size);
  }
  c10::IValue rngs;
  ar.read("rngs", rngs);
  for (const c10::IValue& r : rngs.toListRef()) s.rngs.push_back(r.toStringRef());
  s.running_return = tensor_doubles(read("running_return"));
  s.last_return = tensor_doubles(read("last_return"));
  const std::vector<int64_t> episodes = tensor_ints(read("episodes"));
  const std::vector<double> return_sums = tensor_doubles(read("return_sums"));
  const std::vector<double> length_sums = tensor_doubles(read("length_sums"));
  if (return_sums.size() != episodes.size() || length_sums.size() != episodes.size())
    throw std::runtime_error("engine state: episode statistics of different lengths");
  for (size_t k = 0; k < episodes.size(); ++k) s.stats.push_back({episodes[k], return_sums[k], length_sums[k]});
  for (int64_t v : tensor_ints(read("episode_start"))) s.episode_start.push_back(uint8_t(v));
  return s;
}

}  // namespace

void CheckpointWriter::model(torch::nn::Module& module) {
  module.save(model_);
  has_model_ = true;
}

void CheckpointWriter::rng(const at::Generator& gen) { rng_ = gen.get_state(); }

void CheckpointWriter::optimizer(const std::string& name, torch::optim::Optimizer& optimizer) {
  torch::serialize::OutputArchive one;
  optimizer.save(one);
  optimizers_.write(name, one);
  optimizer_names_.push_back(name);
}

void CheckpointWriter::tensor(const std::string& name, const torch::Tensor& tensor) {
  tensors_.write(name, tensor);
  tensor_names_.push_back(name);
}

void CheckpointWriter::engine(const envs::VecEnv& engine) { engine_state(engine.save_state()); }

void CheckpointWriter::engine_state(const envs::VecEnv::State& state) {
  write_engine(engine_, state);
  has_engine_ = true;
}

void CheckpointWriter::write(const std::string& path) {
  torch::serialize::OutputArchive ar;
  if (has_model_) ar.write("model", model_);
  if (rng_) ar.write("rng", *rng_);
  ar.write("optimizers", optimizers_);
  ar.write("tensors", tensors_);
  if (has_engine_) ar.write("engine", engine_);
  std::ostringstream os;
  ar.save_to(os);
  io::CheckpointBlob blob;
  blob.kind = kCheckpointKind;
  blob.meta = meta_;
  blob.meta["layout"] = kCheckpointLayout;
  blob.meta["has_rng"] = rng_.has_value();
  blob.meta["has_engine"] = has_engine_;
  blob.meta["optimizers"] = optimizer_names_;
  blob.meta["tensors"] = tensor_names_;
  blob.payload = os.str();
  io::write_checkpoint_atomic(path, blob);
}

Checkpoint Checkpoint::read(const std::string& path) {
  io::CheckpointBlob blob = io::read_checkpoint(path);
  if (blob.kind == "msol-run" || blob.kind == "msol-mlsh" || blob.kind == "msol-option-critic")
    throw std::runtime_error(fmt::format("checkpoint '{}' has layout 1 ('{}', written before msol 0.2); this build "
                                         "reads layout {}: train it again with this build", path, blob.kind,
                                         kCheckpointLayout));
  if (blob.kind != kCheckpointKind)
    throw std::runtime_error(fmt::format("checkpoint '{}' holds '{}', not a msol run checkpoint", path, blob.kind));
  if (blob.meta.value("layout", 0) != kCheckpointLayout)
    throw std::runtime_error(fmt::format("checkpoint '{}' has layout {}; this build reads layout {}", path,
                                         blob.meta.value("layout", 0), kCheckpointLayout));
  for (const char* key : {"method", "phase", "update", "structure"})
    if (!blob.meta.contains(key))
      throw std::runtime_error(fmt::format("checkpoint '{}' lacks its '{}' entry", path, key));
  Checkpoint c;
  c.path_ = path;
  c.meta_ = std::move(blob.meta);
  c.payload_ = std::move(blob.payload);
  try {  // fails here, naming the file, if the payload is not a readable archive
    torch::serialize::InputArchive root;
    std::istringstream is(c.payload_);
    root.load_from(is);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}': its payload is unreadable: {}", path, e.what()));
  }
  return c;
}

torch::serialize::InputArchive Checkpoint::archive(const char* section) const {
  try {
    torch::serialize::InputArchive root, child;
    std::istringstream is(payload_);
    root.load_from(is);
    root.read(section, child);
    return child;
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}': its {} section is unreadable: {}", path_, section, e.what()));
  }
}

void Checkpoint::load_model(torch::nn::Module& module) const {
  torch::serialize::InputArchive ar = archive("model");
  try {
    module.load(ar);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}': its networks do not fit this run: {}", path_, e.what()));
  }
}

void Checkpoint::load_rng(at::Generator& gen) const {
  if (!has_rng()) throw std::runtime_error(fmt::format("checkpoint '{}' holds no sampling RNG; it cannot resume a run", path_));
  try {
    torch::serialize::InputArchive root;
    std::istringstream is(payload_);
    root.load_from(is);
    torch::Tensor t;
    root.read("rng", t);
    gen.set_state(t);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}': its RNG state is unreadable: {}", path_, e.what()));
  }
}

void Checkpoint::load_optimizer(const std::string& name, torch::optim::Optimizer& optimizer) const {
  torch::serialize::InputArchive all = archive("optimizers");
  try {
    torch::serialize::InputArchive one;
    all.read(name, one);
    optimizer.load(one);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}': optimiser '{}' does not fit this run: {}", path_, name, e.what()));
  }
}

void Checkpoint::load_tensor(const std::string& name, torch::Tensor& tensor) const {
  torch::serialize::InputArchive all = archive("tensors");
  torch::Tensor saved;
  try {
    all.read(name, saved);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' holds no tensor '{}': {}", path_, name, e.what()));
  }
  if (saved.sizes() != tensor.sizes() || saved.scalar_type() != tensor.scalar_type())
    throw std::runtime_error(fmt::format("checkpoint '{}': '{}' is {} {} where this run has {} {}", path_, name,
                                         c10::toString(saved.scalar_type()), c10::str(saved.sizes()),
                                         c10::toString(tensor.scalar_type()), c10::str(tensor.sizes())));
  torch::NoGradGuard no_grad;
  tensor.copy_(saved);
}

envs::VecEnv::State Checkpoint::engine_state() const {
  if (!meta_.value("has_engine", false))
    throw std::runtime_error(fmt::format("checkpoint '{}' holds no engine state; it cannot resume a run", path_));
  torch::serialize::InputArchive ar = archive("engine");
  return read_engine(ar);
}

void Checkpoint::load_engine(envs::VecEnv& engine) const {
  const envs::VecEnv::State state = engine_state();
  try {
    engine.load_state(state);
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}': its engine state does not fit this run: {}", path_, e.what()));
  }
}

std::string resolve_from(const std::string& from) {
  namespace fs = std::filesystem;
  const fs::path p(from);
  if (fs::is_directory(p)) {
    const fs::path f = p / "checkpoints" / "train-final.ckpt";
    if (!fs::exists(f))
      throw std::runtime_error(fmt::format("--from {}: no checkpoints/train-final.ckpt in this run directory; "
                                           "pass a checkpoint file or a finished training run", from));
    return f.string();
  }
  return from;
}

}  // namespace msol::train
