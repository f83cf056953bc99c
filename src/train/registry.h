// The methods by name: each declares its name, what it is, its own config keys and cross-key checks, and how
// to make it for a run, in one line of registry.cpp. The `algo` key's choices and the run loop's dispatch come
// from this table.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "envs/task_family.h"
#include "io/config.h"
#include "train/run_config.h"

namespace msol::train {

class Method;
class ProcessGroup;

// What a method is made from.
struct MethodContext {
  const io::Config& config;
  const RunConfig& rc;
  const envs::TaskFamily& family;
  const ProcessGroup* group = nullptr;  // one rank of a run across processes (dist/distributed.h)
};

struct MethodInfo {
  std::string name;  // the `algo` value
  std::string description;
  // Adds the method's own section (e.g. mlsh.*) to the run-config schema; may be empty.
  std::function<void(io::ConfigSchema&)> add_keys;
  // Cross-key checks of a resolved config for this method; throws io::ConfigError naming the key. May be empty.
  std::function<void(const io::Config&, const RunConfig&)> check;
  std::function<std::unique_ptr<Method>(const MethodContext&)> make;
  // Whether one run of it may span processes (dist/distributed.h: its learner makes the collectives).
  bool across_processes = false;
};

// Every method, in the order `msol train --help` and the schema list them.
const std::vector<MethodInfo>& methods();
// Throws io::ConfigError listing the known names.
const MethodInfo& method_info(const std::string& name);
std::vector<std::string> method_names();

// Refuses (io::ConfigError, one line) what cannot run across `world` processes: a method whose registry line
// does not say `across_processes`, PPO, or fewer tasks in a phase than ranks. Checked before any rendezvous.
void check_distributed_config(const io::Config& config, int world);

// Where a method has a training phase, a transfer-only run starts from a trained checkpoint.
void require_trained_for_transfer(const RunConfig& rc, bool has_from);

}  // namespace msol::train
