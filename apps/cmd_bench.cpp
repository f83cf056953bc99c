// `msol bench [--json] [--threads N] [--quick] [--only NAME] [--phase P] [--repeats N] [--repeat-seconds S]
// [--configs-dir DIR]`: engine throughput and, per phase of the paper configurations, frames/s, the time per
// update by stage, executed FLOPs against the GEMM rate of the same shapes, and peak memory, in one process;
// a table, or one JSON object for scripts.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "io/config.h"
#include "perf/bench.h"
#include "perf/bench_report.h"

namespace msol::apps {
namespace {

struct BenchArgs {
  bool json = false;
  int threads = 1;
  bool quick = false;
  std::string only;
  std::string phase;
  int repeats = 0;
  double repeat_seconds = 0.0;
  std::string configs_dir;
};

int run_bench(const BenchArgs& args) {
  train::BenchOptions options;
  options.threads = args.threads;
  options.quick = args.quick;
  options.only = args.only;
  options.phase = args.phase;
  options.repeats = args.repeats;
  options.repeat_seconds = args.repeat_seconds;
  try {
    options.configs_dir = args.configs_dir.empty() ? train::find_configs_dir() : args.configs_dir;
  } catch (const io::ConfigError& e) {
    std::fprintf(stderr, "msol: %s\n", e.what());
    return 2;
  }
  if (!args.json)
    options.on_progress = [](const std::string& what) { std::fprintf(stderr, "measuring %s\n", what.c_str()); };
  train::BenchReport report;
  try {
    report = train::run_bench(options);
  } catch (const io::ConfigError& e) {
    std::fprintf(stderr, "msol: config error: %s\n", e.what());
    return 2;
  }
  if (args.json)
    std::cout << train::bench_json(report).dump() << "\n";
  else
    std::cout << train::bench_table(report);
  return 0;
}

}  // namespace

void register_bench(CLI::App& app) {
  auto* sub = app.add_subcommand("bench", "Measure engine and training throughput, FLOP efficiency and memory");
  auto args = std::make_shared<BenchArgs>();
  sub->add_flag("--json", args->json,
                "Print one JSON object: threads, blas_core, gemm, quick, env_steps_per_s, train_fps and transfer_fps (medians by "
                "configuration), phases (per phase: fps, ms_per_update, executed_flops_per_frame, "
                "paper_flops_per_frame, gemm_gflops, flop_efficiency, updates), peak_rss_mb");
  sub->add_option("--threads", args->threads, "Intra-op threads (LibTorch, OpenMP, OpenBLAS)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  sub->add_flag("--quick", args->quick, "A few updates and steps only (seconds; for tests, not for numbers)");
  sub->add_option("--only", args->only, "Measure one configuration and its family's engine")
      ->check(CLI::IsMember(train::bench_config_names()));
  sub->add_option("--phase", args->phase, "Measure this phase only (default: every phase the config runs)")
      ->check(CLI::IsMember({"train", "transfer"}));
  sub->add_option("--repeats", args->repeats, "Timed repetitions per phase (default: 5; quick 2)")
      ->check(CLI::Range(1, 100));
  sub->add_option("--repeat-seconds", args->repeat_seconds, "Wall time of one repetition (default: 0.6)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--configs-dir", args->configs_dir,
                  "Directory of the paper configs (default: configs/ beside the executable or up to 3 levels above)");
  sub->callback([args] { select_command([args] { return run_bench(*args); }); });
}

}  // namespace msol::apps
