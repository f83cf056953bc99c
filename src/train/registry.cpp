// The method registry: one line per method.
#include "train/registry.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "train/gaussian_flat_method.h"
#include "train/gaussian_msol_method.h"
#include "train/mlsh_method.h"
#include "train/msol_method.h"
#include "train/option_critic_method.h"
#include "train/run_loop.h"

namespace msol::train {

// Methods written on train/rollout_method.h: the factory in their one file.
std::unique_ptr<Method> make_random_method(const MethodContext& ctx);

// `flat`: the MSOL network with one option, or on a continuous family the Gaussian actor-critic.
std::unique_ptr<Method> make_flat_method(const MethodContext& ctx) {
  static const auto discrete = make_msol_method(MsolVariant::Flat);
  return ctx.family.spec().continuous() ? make_gaussian_flat_method(ctx) : discrete(ctx);
}

namespace {
// MSOL and Distral: the hierarchical policy of models/, or on a continuous family the Gaussian options.
std::function<std::unique_ptr<Method>(const MethodContext&)> options_method(MsolVariant variant) {
  const auto discrete = make_msol_method(variant);
  return [discrete, variant](const MethodContext& ctx) {
    return ctx.family.spec().continuous() ? make_gaussian_msol_method(ctx, variant == MsolVariant::Msol) : discrete(ctx);
  };
}

// What the run loop reads for every method.
const std::vector<std::string> kLoopKeys = {"seed", "threads", "algo", "phases", "env.", "eval.", "log.",
                                            "train.frames_per_task", "transfer.frames_per_task"};
const std::vector<std::string> kOptionCriticReads = {
    "model.options",     "model.hidden",  "model.hidden2",    "optim.n_steps",     "optim.gamma",
    "optim.rms_alpha",   "optim.rms_eps", "optim.max_grad_norm", "optim.value_coef", "optim.truncation_bootstrap",
    "train.lr",          "transfer.lr"};
}  // namespace

const std::vector<MethodInfo>& methods() {
  static const std::vector<MethodInfo> table = {
      {"msol", "MSOL: hierarchical soft options", add_msol_keys, check_msol, options_method(MsolVariant::Msol),
       true, {"taxi-msol", "taxi-msol-ppo", "taxi-directional-msol", "moving-bandits-msol", "point-bandits-msol",
        "point-bandits-msol-ppo", "ant-movement-msol"},
       {"*"}, true},
      {"distral", "Distral: one option, no hierarchy", nullptr, check_msol, options_method(MsolVariant::Distral),
       true, {"taxi-distral", "moving-bandits-distral-action", "point-bandits-distral"}, {"*"}, true},
      {"mlsh", "MLSH: shared hard sub-policies of a fixed duration", add_mlsh_keys, check_mlsh, make_mlsh_method,
       false, {"taxi-mlsh", "moving-bandits-mlsh", "point-bandits-mlsh", "ant-movement-mlsh"},
       {"model.options", "optim.truncation_bootstrap"}, true},
      {"option-critic", "Option-Critic with the task id as input", add_option_critic_keys, check_option_critic,
       make_option_critic_method, false, {"taxi-option-critic"}, kOptionCriticReads},
      {"flat", "A2C on the transfer tasks alone", nullptr, check_msol, make_flat_method, true,
       {"taxi-flat", "point-bandits-flat", "point-bandits-flat-ppo", "ant-movement-flat"}, {"*"}, true},
      {"random", "uniformly random actions, nothing learnt: the floor of every curve", nullptr, nullptr,
       make_random_method, false, {"taxi-random", "moving-bandits-random", "point-bandits-random"}, {"optim.n_steps"},
       true},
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

namespace {
bool matches(const std::string& pattern, const std::string& key) {
  if (pattern.empty() || pattern.back() != '.') return pattern == key;
  return key.rfind(pattern, 0) == 0;
}
std::string section_of(const std::string& key) {
  const size_t dot = key.find('.');
  return dot == std::string::npos ? std::string() : key.substr(0, dot);
}
// The method whose own section (add_keys) holds `section`, or null.
const MethodInfo* owner_of(const std::string& section) {
  if (section.empty()) return nullptr;
  for (const MethodInfo& m : methods()) {
    if (!m.add_keys) continue;
    io::ConfigSchema own;
    m.add_keys(own);
    if (own.has_section(section)) return &m;
  }
  return nullptr;
}
}  // namespace

std::vector<std::string> ignored_key_reasons(const std::string& algo, const std::vector<std::string>& keys) {
  const MethodInfo& m = method_info(algo);
  std::vector<std::string> out;
  for (const std::string& key : keys) {
    const MethodInfo* owner = owner_of(section_of(key));
    if (owner && owner->name != algo) {
      out.push_back(fmt::format("{}: only algo = \"{}\" reads it", key, owner->name));
      continue;
    }
    if (owner) continue;
    bool read = false;
    for (const auto* list : {&kLoopKeys, &m.reads})
      for (const std::string& pattern : *list) read = read || pattern == "*" || matches(pattern, key);
    if (!read) out.push_back(fmt::format("{}: algo = \"{}\" does not read it", key, algo));
  }
  return out;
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
  if (family->spec().continuous())
    throw io::ConfigError(fmt::format("env.family = \"{}\" (continuous actions) cannot run across processes "
                                      "(WORLD_SIZE={}) yet: run it in one process, without WORLD_SIZE",
                                      rc.env.family, world));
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
