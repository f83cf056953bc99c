// The method registry: one line per method.
#include "train/registry.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "train/mlsh_method.h"
#include "train/msol_method.h"
#include "train/option_critic_method.h"
#include "train/run_loop.h"

namespace msol::train {

const std::vector<MethodInfo>& methods() {
  static const std::vector<MethodInfo> table = {
      {"msol", "MSOL: hierarchical soft options", add_msol_keys, check_msol, make_msol_method(MsolVariant::Msol),
       true},
      {"distral", "Distral: one option, no hierarchy", nullptr, check_msol, make_msol_method(MsolVariant::Distral),
       true},
      {"mlsh", "MLSH: shared hard sub-policies of a fixed duration", add_mlsh_keys, check_mlsh, make_mlsh_method},
      {"option-critic", "Option-Critic with the task id as input", add_option_critic_keys, check_option_critic,
       make_option_critic_method},
      {"flat", "A2C on the transfer tasks alone", nullptr, check_msol, make_msol_method(MsolVariant::Flat), true},
  };
  return table;
}

std::vector<std::string> method_names() {
  std::vector<std::string> names;
  for (const MethodInfo& m : methods()) names.push_back(m.name);
  return names;
}

const MethodInfo& method_info(const std::string& name) {
  for (const MethodInfo& m : methods())
    if (m.name == name) return m;
  throw io::ConfigError(fmt::format("algo = \"{}\" is not a method; known: {}", name, fmt::join(method_names(), ", ")));
}

void check_distributed_config(const io::Config& config, int world) {
  const std::string algo = config.get_string("algo");
  if (!method_info(algo).across_processes) {
    std::vector<std::string> can;
    for (const MethodInfo& m : methods())
      if (m.across_processes) can.push_back(m.name);
    throw io::ConfigError(fmt::format("algo = \"{}\" cannot run across processes (WORLD_SIZE={}): only {} can; run it "
                                      "in one process, without WORLD_SIZE",
                                      algo, world, fmt::join(can, ", ")));
  }
  const RunConfig rc = resolve_run_config(config);
  if (rc.ppo.enabled)
    throw io::ConfigError(fmt::format("optim.method = \"ppo\" cannot run across processes (WORLD_SIZE={}) yet: use "
                                      "optim.method = \"a2c\", or run it in one process, without WORLD_SIZE",
                                      world));
  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  for (const auto& [on, phase] : {std::pair{rc.run_train, envs::Phase::Train}, std::pair{rc.run_transfer, envs::Phase::Test}}) {
    const int tasks = int(family->tasks(phase).size());
    if (on && tasks < world)
      throw io::ConfigError(fmt::format("WORLD_SIZE={} is more ranks than the {} {} tasks of env.family = \"{}\"; run at "
                                        "most {} ranks", world, tasks, envs::phase_name(phase), rc.env.family, tasks));
  }
}

void require_trained_for_transfer(const RunConfig& rc, bool has_from) {
  if (!rc.run_train && !has_from)
    throw io::ConfigError("phases = \"transfer\" needs a trained checkpoint: pass --from RUN_DIR_OR_CHECKPOINT");
}

}  // namespace msol::train
