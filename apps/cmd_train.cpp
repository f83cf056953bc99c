// `msol train [CONFIG.toml] [--set section.key=value ...] [--out DIR] [--from CHECKPOINT]`: runs the phases the
// config names and writes the run directory; with WORLD_SIZE (torchrun) or in a Slurm step of several tasks, as
// one rank of a run across processes (dist/distributed.h).
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "apps/commands.h"
#include "dist/distributed.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "train/registry.h"
#include "train/run.h"
#include "train/run_config.h"

namespace msol::apps {
namespace {

struct TrainArgs {
  std::string config_path;
  std::vector<std::string> sets;
  std::string out;
  std::string from;
  std::string resume;
  int64_t stop_after_updates = -1;
  bool quiet = false;
};

int run_train(const TrainArgs& args) {
  std::optional<train::DistributedSetup> dist;
  try {
    dist = train::distributed_setup_from_env();
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "msol: error: %s\n", e.what());
    return 2;
  }
  io::Config config(train::run_config_schema());
  if (!args.resume.empty() && (!args.config_path.empty() || !args.sets.empty() || !args.from.empty() || !args.out.empty())) {
    std::fprintf(stderr, "msol: error: --resume RUN_DIR continues a run with its own config.toml; drop CONFIG, --set, "
                         "--from and --out\n");
    return 2;
  }
  try {
    if (!args.resume.empty()) {
      if (!std::filesystem::exists(std::filesystem::path(args.resume) / "config.toml")) {
        std::fprintf(stderr, "msol: error: --resume %s: not a run directory (no config.toml)\n", args.resume.c_str());
        return 2;
      }
      config.merge_file((std::filesystem::path(args.resume) / "config.toml").string());
    }
    if (!args.config_path.empty()) config.merge_file(args.config_path);
    for (const auto& s : args.sets) config.set(s);
    if (dist) train::check_distributed_config(config, dist->world);  // first: it names what cannot be distributed
    train::resolve_run_config(config);  // cross-key checks before anything is written
  } catch (const io::ConfigError& e) {
    std::fprintf(stderr, "msol: config error: %s\n", e.what());
    return 2;
  }
  train::RunOptions options;
  options.quiet = args.quiet;
  options.from_checkpoint = args.from;
  options.resume = !args.resume.empty();
  options.stop_after_updates = args.stop_after_updates;
  if (options.resume) {
    options.out_dir = args.resume;
  } else if (args.out.empty()) {
    const std::string stem =
        args.config_path.empty() ? std::string("default") : std::filesystem::path(args.config_path).stem().string();
    options.out_dir = fmt::format("runs/{}-seed{}", stem, config.get_int("seed"));
  } else {
    options.out_dir = args.out;
  }
  std::unique_ptr<train::ProcessGroup> group;
  try {
    if (dist) {
      group = std::make_unique<train::ProcessGroup>(*dist);
      options.group = group.get();
      options.quiet = options.quiet || !group->writes();
    }
    const train::RunSummary s = train::run(config, options);
    if (group && !group->writes()) return 0;
    std::printf("run directory: %s\n", options.out_dir.c_str());
    if (s.train) std::printf("train: eval return %.3f over %lld frames per task (%.0f frames/s)\n", s.train->final_eval_return,
                             static_cast<long long>(s.train->frames_per_task), s.train->fps);
    if (s.transfer)
      std::printf("transfer: eval return %.3f over %lld frames per task (%.0f frames/s)\n", s.transfer->final_eval_return,
                  static_cast<long long>(s.transfer->frames_per_task), s.transfer->fps);
  } catch (const io::ConfigError& e) {
    std::fprintf(stderr, "msol: config error: %s\n", e.what());
    return 2;
  } catch (const io::CheckpointError& e) {
    std::fprintf(stderr, "msol: checkpoint error: %s\n", e.what());
    return 2;
  } catch (const train::Interrupted& e) {
    std::fprintf(stderr, "msol: %s\n", e.what());
    return 128 + e.signal;
  } catch (const train::RunStopped& e) {
    std::fprintf(stderr, "msol: error: %s\n", e.what());
    return 1;
  } catch (const train::DistributedError& e) {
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

void register_train(CLI::App& app) {
  auto* sub = app.add_subcommand("train", "Train options on the training tasks, then transfer to the test tasks");
  auto args = std::make_shared<TrainArgs>();
  sub->add_option("config", args->config_path, "TOML config (default: the paper's Taxi MSOL settings)");
  sub->add_option("--set", args->sets, "Override a config key: section.key=value (repeatable)")->take_all();
  sub->add_option("--out", args->out, "Run directory (default runs/<config>-seed<seed>; must not exist)");
  sub->add_option("--from", args->from, "Trained run directory or checkpoint to start the transfer from");
  sub->add_option("--resume", args->resume, "Continue the run in this directory from its last checkpoint");
  sub->add_flag("--quiet", args->quiet, "No progress output");
  sub->add_option("--stop-after-updates", args->stop_after_updates, "Testing: stop as on SIGTERM after N updates")
      ->group("");
  sub->callback([args] { select_command([args] { return run_train(*args); }); });
}

}  // namespace msol::apps
