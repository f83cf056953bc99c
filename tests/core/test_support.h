// Shared test helpers: scratch run directories, configs from the shipped files with overrides, metrics rows.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "io/checkpoint_file.h"
#include "io/config.h"
#include "models/hierarchical_policy.h"
#include "train/checkpoint.h"
#include "train/run_config.h"

namespace msol::testing {

// An empty path under the temp directory, unique per test process.
inline std::filesystem::path fresh_dir(const std::string& name) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("msol_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  return p;
}

// A small policy: 7 one-hot states (or 4 dense inputs), 3 actions, layers 6-5 and 4 features, option embedding 3.
inline models::PolicyConfig tiny_policy_config(int obs_active = 1, int tasks = 3, int options = 2) {
  models::PolicyConfig c;
  c.obs_dim = obs_active > 0 ? 7 : 4;
  c.obs_active = obs_active;
  c.num_actions = 3;
  c.num_options = options;
  c.num_tasks = tasks;
  c.hidden = 6;
  c.hidden2 = 5;
  c.option_embed = 3;
  c.features = 4;
  return c;
}

// A policy whose every parameter is scale * N(0, 1): far from the initialisation, so all heads differ.
inline models::HierarchicalPolicy random_policy(const models::PolicyConfig& c, uint64_t seed, double scale = 1.0) {
  torch::manual_seed(seed);
  models::HierarchicalPolicy p(c);
  torch::NoGradGuard g;
  for (auto& t : p->parameters()) t.copy_(scale * torch::randn_like(t));
  return p;
}

// configs/<file> with `section.key=value` overrides applied in order.
inline io::Config config_from(const std::string& file, const std::vector<std::string>& sets) {
  io::Config c(train::run_config_schema());
  c.merge_file(std::string(MSOL_SOURCE_DIR) + "/configs/" + file);
  for (const auto& s : sets) c.set(s);
  return c;
}

// metrics.csv rows as column -> text (the files hold no quoted commas).
inline std::vector<std::map<std::string, std::string>> read_csv(const std::filesystem::path& p) {
  std::ifstream f(p);
  std::string line;
  std::getline(f, line);
  std::vector<std::string> header;
  std::stringstream hs(line);
  for (std::string cell; std::getline(hs, cell, ',');) header.push_back(cell);
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(f, line)) {
    std::stringstream ls(line);
    std::map<std::string, std::string> row;
    size_t i = 0;
    for (std::string cell; std::getline(ls, cell, ',');) row[header.at(i++)] = cell;
    rows.push_back(row);
  }
  return rows;
}

// Every tensor of a checkpoint's networks by name ("encoder0/first_weight"), whatever the method.
inline std::map<std::string, torch::Tensor> network_tensors(const std::filesystem::path& checkpoint) {
  struct Walk {
    static void into(torch::serialize::InputArchive& ar, const std::string& prefix,
                     std::map<std::string, torch::Tensor>& out) {
      for (const std::string& key : ar.keys()) {
        torch::Tensor t;
        if (ar.try_read(key, t) || ar.try_read(key, t, true)) {
          out[prefix + key] = t;
          continue;
        }
        torch::serialize::InputArchive child;
        if (ar.try_read(key, child)) into(child, prefix + key + "/", out);
      }
    }
  };
  train::Checkpoint::read(checkpoint.string());  // the layout and checksum are checked first
  std::map<std::string, torch::Tensor> out;
  std::string bytes = msol::io::read_checkpoint(checkpoint.string()).payload;
  torch::serialize::InputArchive root, model;
  std::istringstream is(bytes);
  root.load_from(is);
  root.read("model", model);
  Walk::into(model, "", out);
  return out;
}

// The two checkpoints hold bitwise equal networks.
inline bool same_networks(const std::filesystem::path& a, const std::filesystem::path& b) {
  const auto na = network_tensors(a), nb = network_tensors(b);
  if (na.size() != nb.size() || na.empty()) return false;
  for (const auto& [name, t] : na) {
    const auto it = nb.find(name);
    if (it == nb.end() || !torch::equal(t, it->second)) return false;
  }
  return true;
}

// metrics.csv without the columns that measure time (fps, elapsed_s), which no two runs share.
inline std::string metrics_without_timing(const std::filesystem::path& csv) {
  std::ifstream f(csv);
  std::string line, out;
  std::vector<bool> keep;
  while (std::getline(f, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string cell; std::getline(ls, cell, ',');) cells.push_back(cell);
    if (keep.empty())
      for (const auto& c : cells) keep.push_back(c != "fps" && c != "elapsed_s");
    std::string row;
    for (size_t i = 0; i < cells.size(); ++i)
      if (i >= keep.size() || keep[i]) row += (row.empty() ? "" : ",") + cells[i];
    out += row + "\n";
  }
  return out;
}

}  // namespace msol::testing
