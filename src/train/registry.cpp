// The method registry's lookups (by name, ignored keys, what runs across processes); the table itself, one line
// per method, is methods/registry.cpp.
#include "train/registry.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "train/run_loop.h"

namespace msol::train {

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
// What the run loop reads for every method.
const std::vector<std::string> kLoopKeys = {"seed", "threads", "algo", "phases", "env.", "eval.", "log.",
                                            "train.frames_per_task", "transfer.frames_per_task"};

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
