// Checkpoint (de)serialisation: structure and bookkeeping as JSON metadata, tensors as a torch archive.
#include "train/checkpoint.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "io/checkpoint_file.h"

namespace msol::train {
namespace {

constexpr const char* kKind = "msol-run";

nlohmann::json nan_safe(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(std::isnan(x) ? nlohmann::json(nullptr) : nlohmann::json(x));
  return a;
}

std::vector<double> nan_safe_read(const nlohmann::json& a) {
  std::vector<double> v;
  for (const auto& x : a) v.push_back(x.is_null() ? std::numeric_limits<double>::quiet_NaN() : x.get<double>());
  return v;
}

nlohmann::json engine_to_json(const envs::VecEnv::State& s) {
  nlohmann::json stats = nlohmann::json::array();
  for (const auto& t : s.stats) stats.push_back({t.episodes, t.return_sum, t.length_sum});
  return {{"env_states", s.env_states}, {"rngs", s.rngs}, {"running_return", nan_safe(s.running_return)},
          {"last_return", nan_safe(s.last_return)}, {"stats", stats}, {"episode_start", s.episode_start}};
}

envs::VecEnv::State engine_from_json(const nlohmann::json& j) {
  envs::VecEnv::State s;
  s.env_states = j.at("env_states").get<std::vector<std::vector<double>>>();
  s.rngs = j.at("rngs").get<std::vector<std::string>>();
  s.running_return = nan_safe_read(j.at("running_return"));
  s.last_return = nan_safe_read(j.at("last_return"));
  for (const auto& t : j.at("stats")) s.stats.push_back({t.at(0).get<int64_t>(), t.at(1).get<double>(), t.at(2).get<double>()});
  s.episode_start = j.at("episode_start").get<std::vector<uint8_t>>();
  return s;
}

std::string archive_bytes(torch::serialize::OutputArchive& ar) {
  std::ostringstream os;
  ar.save_to(os);
  return os.str();
}

}  // namespace

nlohmann::json structure_to_json(const PolicyStructure& s) {
  const auto& c = s.config;
  return {{"obs_dim", c.obs_dim}, {"obs_active", c.obs_active}, {"num_actions", c.num_actions},
          {"num_options", c.num_options}, {"num_tasks", c.num_tasks}, {"hidden", c.hidden}, {"hidden2", c.hidden2},
          {"option_embed", c.option_embed}, {"features", c.features}, {"transfer_prepared", s.transfer_prepared},
          {"transfer", {{"num_tasks", s.transfer.num_tasks}, {"split_encoders", s.transfer.split_encoders},
                        {"reinit_master_encoder", s.transfer.reinit_master_encoder},
                        {"tie_posteriors", s.transfer.tie_posteriors}, {"primitives", s.transfer.primitives}}}};
}

PolicyStructure structure_from_json(const nlohmann::json& j) {
  PolicyStructure s;
  auto& c = s.config;
  c.obs_dim = j.at("obs_dim");
  c.obs_active = j.at("obs_active");
  c.num_actions = j.at("num_actions");
  c.num_options = j.at("num_options");
  c.num_tasks = j.at("num_tasks");
  c.hidden = j.at("hidden");
  c.hidden2 = j.at("hidden2");
  c.option_embed = j.at("option_embed");
  c.features = j.at("features");
  s.transfer_prepared = j.at("transfer_prepared");
  const auto& t = j.at("transfer");
  s.transfer.num_tasks = t.at("num_tasks");
  s.transfer.split_encoders = t.at("split_encoders");
  s.transfer.reinit_master_encoder = t.at("reinit_master_encoder");
  s.transfer.tie_posteriors = t.at("tie_posteriors");
  s.transfer.primitives = t.value("primitives", false);  // absent in checkpoints written before primitives existed
  return s;
}

models::HierarchicalPolicy build_policy(const PolicyStructure& s) {
  models::HierarchicalPolicy p(s.config);
  if (s.transfer_prepared) p->prepare_transfer(s.transfer);
  return p;
}

void save_checkpoint(const std::string& path, const PolicyStructure& structure, models::HierarchicalPolicyImpl& policy,
                     const TrainingState& state, const nlohmann::json& config, torch::optim::Optimizer* optimizer,
                     at::Generator* gen, const envs::VecEnv* engine, const torch::Tensor* z_prev) {
  torch::serialize::OutputArchive ar, policy_ar;
  policy.save(policy_ar);
  ar.write("policy", policy_ar);
  if (gen) ar.write("rng", gen->get_state());
  if (z_prev) ar.write("z_prev", *z_prev);
  io::CheckpointBlob blob;
  blob.kind = kKind;
  blob.meta = {{"structure", structure_to_json(structure)}, {"phase", state.phase}, {"update", state.update},
               {"extra", state.extra}, {"config", config}, {"has_rng", gen != nullptr}, {"has_z_prev", z_prev != nullptr}};
  if (engine) blob.meta["engine"] = engine_to_json(engine->save_state());
  if (optimizer) {
    torch::serialize::OutputArchive opt_ar;
    optimizer->save(opt_ar);
    blob.meta["optimizer_bytes"] = true;
    // The optimiser archive is a second torch archive appended after the model archive's length.
    const std::string model = archive_bytes(ar);
    const std::string opt = archive_bytes(opt_ar);
    blob.meta["model_bytes"] = model.size();
    blob.payload = model + opt;
  } else {
    blob.payload = archive_bytes(ar);
    blob.meta["model_bytes"] = blob.payload.size();
  }
  io::write_checkpoint_atomic(path, blob);
}

CheckpointContents load_checkpoint(const std::string& path) {
  const io::CheckpointBlob blob = io::read_checkpoint(path);
  if (blob.kind != kKind)
    throw std::runtime_error(fmt::format("checkpoint '{}' holds '{}', not a msol run checkpoint", path, blob.kind));
  CheckpointContents c;
  try {
    c.structure = structure_from_json(blob.meta.at("structure"));
    c.state.phase = blob.meta.at("phase");
    c.state.update = blob.meta.at("update");
    c.state.extra = blob.meta.at("extra");
    c.config = blob.meta.at("config");
    const size_t model_bytes = blob.meta.at("model_bytes");
    if (model_bytes > blob.payload.size()) throw std::runtime_error("model archive length exceeds the payload");
    c.policy = build_policy(c.structure);
    torch::serialize::InputArchive ar, policy_ar;
    std::istringstream is(blob.payload.substr(0, model_bytes));
    ar.load_from(is);
    ar.read("policy", policy_ar);
    c.policy->load(policy_ar);
    if (blob.meta.at("has_rng")) {
      torch::Tensor t;
      ar.read("rng", t);
      c.rng_state = t;
    }
    if (blob.meta.at("has_z_prev")) {
      torch::Tensor t;
      ar.read("z_prev", t);
      c.z_prev = t;
    }
    c.optimizer = blob.payload.substr(model_bytes);
    if (blob.meta.contains("engine")) c.engine = engine_from_json(blob.meta.at("engine"));
  } catch (const io::CheckpointError&) {
    throw;
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("checkpoint '{}' does not match this build's model layout: {}", path, e.what()));
  }
  return c;
}

void load_optimizer(torch::optim::Optimizer& optimizer, const std::string& archive) {
  torch::serialize::InputArchive ar;
  std::istringstream is(archive);
  ar.load_from(is);
  optimizer.load(ar);
}

}  // namespace msol::train
