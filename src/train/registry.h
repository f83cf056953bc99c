// The methods by name: each declares its name, what it is, its own config keys and cross-key checks, and how
// to make it for a run, in one line of the table in methods/registry.cpp (the lookups are train/registry.cpp).
// The `algo` key's choices and the run loop's dispatch come from this table.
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
  // The configs/ files that run it (stems, its example first): `msol bench` measures each; the tests check that
  // each loads with this algo and that the README names the method.
  std::vector<std::string> configs;
  // The shared keys it reads besides the loop's own (seed, threads, algo, phases, env.*, eval.*, log.*, each
  // phase's frames_per_task): keys, sections as "model.", or "*" for every shared key. Its own section (add_keys)
  // is read. A --set key it does not read gets a warning (ignored_key_reasons).
  std::vector<std::string> reads;
  // Whether it trains the continuous-action families (MuJoCo): its policy returns float actions.
  bool continuous = false;
};

// Every method, in the order `msol train --help` and the schema list them.
const std::vector<MethodInfo>& methods();
// Throws io::ConfigError listing the known names.
const MethodInfo& method_info(const std::string& name);
std::vector<std::string> method_names();

// For each of `keys` (run-config keys, e.g. those of --set) that `algo` does not read, one line saying why, e.g.
// "mlsh.duration: only algo = \"mlsh\" reads it"; read keys give nothing.
std::vector<std::string> ignored_key_reasons(const std::string& algo, const std::vector<std::string>& keys);

// Refuses (io::ConfigError, one line) what cannot run across `world` processes: a method whose registry line
// does not say `across_processes`, PPO, or fewer tasks in a phase than ranks. Checked before any rendezvous.
void check_distributed_config(const io::Config& config, int world);

// Where a method has a training phase, a transfer-only run starts from a trained checkpoint.
void require_trained_for_transfer(const RunConfig& rc, bool has_from);

}  // namespace msol::train
