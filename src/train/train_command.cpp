// `msol train`'s steps: the config from --resume's run directory, the file and --set; the run directory's name;
// the process group of a run across processes; the run; and each outcome as an exit status and one line.
#include "train/train_command.h"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>

#include "diag/option_stats.h"
#include "dist/distributed.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "io/metrics.h"
#include "train/registry.h"
#include "train/run.h"
#include "train/run_config.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

// A usage mistake of the command line: one line, exit status 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// One warning line per --set key that the config's algo does not read (a typo of intent, e.g. mlsh.* on MSOL).
void warn_ignored_sets(const io::Config& config, const std::vector<std::string>& sets) {
  std::vector<std::string> keys;
  for (const std::string& s : sets) {
    std::string key = s.substr(0, s.find('='));
    key.erase(0, key.find_first_not_of(" \t"));
    key.erase(key.find_last_not_of(" \t") + 1);
    keys.push_back(key);
  }
  for (const std::string& reason : ignored_key_reasons(config.get_string("algo"), keys))
    std::fprintf(stderr, "msol: warning: --set %s; the run goes on without it\n", reason.c_str());
}

// The config the run uses, checked (cross-key, and what cannot run across `world` processes) before anything is
// written. Throws UsageError or io::ConfigError.
io::Config read_config(const TrainRequest& r, const std::optional<DistributedSetup>& dist) {
  io::Config config(run_config_schema());
  if (!r.resume.empty() && (!r.config_path.empty() || !r.sets.empty() || !r.from.empty() || !r.out.empty()))
    throw UsageError("--resume RUN_DIR continues a run with its own config.toml; drop CONFIG, --set, --from and --out");
  if (!r.resume.empty()) {
    if (!fs::exists(fs::path(r.resume) / "config.toml"))
      throw UsageError(fmt::format("--resume {}: not a run directory (no config.toml)", r.resume));
    config.merge_file((fs::path(r.resume) / "config.toml").string());
  }
  if (!r.config_path.empty()) config.merge_file(r.config_path);
  for (const auto& s : r.sets) config.set(s);
  if (dist) check_distributed_config(config, dist->world);  // first: it names what cannot be distributed
  resolve_run_config(config);                               // cross-key checks before anything is written
  warn_ignored_sets(config, r.sets);
  return config;
}

RunOptions options_of(const TrainRequest& r, const io::Config& config) {
  RunOptions options;
  options.quiet = r.quiet;
  options.from_checkpoint = r.from;
  options.resume = !r.resume.empty();
  options.stop_after_updates = r.stop_after_updates;
  if (options.resume) {
    options.out_dir = r.resume;
  } else if (r.out.empty()) {
    const std::string stem = r.config_path.empty() ? std::string("default") : fs::path(r.config_path).stem().string();
    options.out_dir = fmt::format("runs/{}-seed{}", stem, config.get_int("seed"));
  } else {
    options.out_dir = r.out;
  }
  return options;
}

void print_summary(const RunOptions& options, const RunSummary& s) {
  std::printf("run directory: %s\n", options.out_dir.c_str());
  for (const auto& [name, phase] : {std::pair{"train", &s.train}, std::pair{"transfer", &s.transfer}})
    if (*phase)
      std::printf("%s: eval return %.3f over %lld frames per task (%.0f frames/s)\n", name, (*phase)->final_eval_return,
                  static_cast<long long>((*phase)->frames_per_task), (*phase)->fps);
  const std::filesystem::path summary = std::filesystem::path(options.out_dir) / "summary.json";
  for (const std::string& alarm : option_alarm_lines(io::read_json_file(summary.string())))
    std::printf("option alarm: %s\n", alarm.c_str());
}

// The run itself, with the process group when this process is one rank of several.
int run_with(const io::Config& config, RunOptions options, const std::optional<DistributedSetup>& dist) {
  std::unique_ptr<ProcessGroup> group;
  try {
    if (dist) {
      group = std::make_unique<ProcessGroup>(*dist);
      options.group = group.get();
      options.quiet = options.quiet || !group->writes();
    }
    const RunSummary s = run(config, options);
    if (!group || group->writes()) print_summary(options, s);
  } catch (const DistributedError& e) {
    // A peer is gone: tearing the process group down could wait on it, so exit now.
    std::string what = e.what();
    if (const size_t at = what.find("RUN_DIR"); at != std::string::npos) what.replace(at, 7, options.out_dir);
    std::fprintf(stderr, "msol: error: %s\n", what.c_str());
    std::fflush(nullptr);
    std::_Exit(1);
  }
  return 0;
}

}  // namespace

int train_command(const TrainRequest& request) {
  try {
    std::optional<DistributedSetup> dist;
    try {
      dist = distributed_setup_from_env();
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    const io::Config config = read_config(request, dist);
    return run_with(config, options_of(request, config), dist);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "msol: error: %s\n", e.what());
    return 2;
  } catch (const io::ConfigError& e) {
    std::fprintf(stderr, "msol: config error: %s\n", e.what());
    return 2;
  } catch (const io::CheckpointError& e) {
    std::fprintf(stderr, "msol: checkpoint error: %s\n", e.what());
    return 2;
  } catch (const Interrupted& e) {
    std::fprintf(stderr, "msol: %s\n", e.what());
    return 128 + e.signal;
  } catch (const RunStopped& e) {
    std::fprintf(stderr, "msol: error: %s\n", e.what());
    return 1;
  }
}

}  // namespace msol::train
