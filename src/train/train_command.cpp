// `msol train`'s steps: the config from --resume's run directory, the file and --set; the run directory's name;
// the process group of a run across processes; the run; and each outcome as an exit status and one line.
#include "train/train_command.h"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>

#include "diag/option_stats.h"
#include "dist/distributed.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "io/metrics.h"
#include "train/checkpoint.h"
#include "train/registry.h"
#include "train/run.h"
#include "train/run_config.h"
#include "train/run_phases.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

std::string first_line_of(const std::string& text) { return text.substr(0, text.find('\n')); }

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
  resolve_family_defaults(config);  // config.toml says the episode length that ran
  if (dist) check_distributed_config(config, dist->world);  // first: it names what cannot be distributed
  resolve_run_config(config);                               // cross-key checks before anything is written
  if (!dist || dist->rank == 0) warn_ignored_sets(config, r.sets);  // once for a run across processes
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

// FNV-1a of a file's bytes (hex), "" if it cannot be read: the parameters a rank starts from.
std::string file_hash(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return {};
  uint64_t h = 1469598103934665603ULL;
  char buf[1 << 16];
  while (f.read(buf, sizeof buf) || f.gcount() > 0)
    for (std::streamsize i = 0; i < f.gcount(); ++i) h = (h ^ uint8_t(buf[i])) * 1099511628211ULL;
  return fmt::format("{:016x}", h);
}

// Where this rank starts: its resolved config, and the checkpoint it resumes or transfers from with its bytes.
nlohmann::json start_point(const io::Config& config, const RunOptions& options) {
  std::string checkpoint;
  try {
    if (options.resume) {
      const loop::ResumePoint r = loop::find_resume_point(options.out_dir, resolve_run_config(config));
      if (r.checkpoint) checkpoint = r.checkpoint->path();
    } else if (!options.from_checkpoint.empty()) {
      checkpoint = resolve_from(options.from_checkpoint);
    }
  } catch (const std::exception& e) {
    checkpoint = std::string("(none: ") + e.what() + ")";  // the run reports it; the ranks must still agree
  }
  return {{"config", config.to_toml()}, {"checkpoint", checkpoint}, {"bytes", file_hash(checkpoint)}};
}

// Every rank starts alike (the same resolved config, resume point and starting parameters) or every rank stops
// with one line naming the first difference.
void agree_on_start(const ProcessGroup& group, const io::Config& config, const RunOptions& options) {
  const nlohmann::json mine = start_point(config, options);
  const std::vector<std::string> all = group.all_gather("msol/start", mine.dump());
  for (int r = 1; r < int(all.size()); ++r) {
    const nlohmann::json zero = nlohmann::json::parse(all[0]), other = nlohmann::json::parse(all[size_t(r)]);
    std::string what;
    if (zero["config"] != other["config"]) {
      io::Config a(run_config_schema()), b(run_config_schema());
      a.merge_string(zero["config"].get<std::string>(), "rank 0's config");
      b.merge_string(other["config"].get<std::string>(), fmt::format("rank {}'s config", r));
      for (const auto& spec : a.schema().keys())
        if (a.get(spec.key) != b.get(spec.key)) {
          const auto text = [](const io::Value& v) { return std::visit([](const auto& x) { return fmt::format("{}", x); }, v); };
          what = fmt::format("rank {} has {} = {}, rank 0 {} = {}", r, spec.key, text(b.get(spec.key)), spec.key,
                             text(a.get(spec.key)));
          break;
        }
    } else if (zero["checkpoint"] != other["checkpoint"] || zero["bytes"] != other["bytes"]) {
      what = fmt::format("rank {} starts from {} ({}), rank 0 from {} ({})", r, other["checkpoint"].dump(),
                         other["bytes"].dump(), zero["checkpoint"].dump(), zero["bytes"].dump());
    }
    if (!what.empty())
      throw DistributedError(fmt::format("rank {} of {}: the ranks do not start alike: {}; start every rank with the "
                                         "same config, overrides and run directory (no per-rank --set)",
                                         group.rank(), group.world(), what));
  }
}

// The run itself, with the process group when this process is one rank of several.
int run_with(const io::Config& config, RunOptions options, const std::optional<DistributedSetup>& dist) {
  std::unique_ptr<ProcessGroup> group;
  try {
    if (dist) {
      group = std::make_unique<ProcessGroup>(*dist);
      options.group = group.get();
      options.quiet = options.quiet || !group->writes();
      agree_on_start(*group, config, options);
    }
    RunSummary s;
    try {
      s = run(config, options);
    } catch (const DistributedError&) {
      throw;
    } catch (const Interrupted&) {
      throw;  // every rank stops after the same update
    } catch (const std::exception& e) {
      // An error of this rank alone (rank 0's non-empty --out or failed write): the others print it too.
      if (group) group->abandon(first_line_of(e.what()));
      throw;
    }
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
