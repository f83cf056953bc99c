// `msol bench [--json] [--threads N] [--quick] [--only NAME] [--updates N] [--configs-dir DIR]`: engine
// throughput, training frames/s of the paper configurations, their FLOPs per frame against the GEMM rate of
// the same shapes, and peak memory, in one process; a table, or one JSON object for scripts.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "io/config.h"
#include "train/bench.h"

namespace msol::apps {
namespace {
namespace fs = std::filesystem;

struct BenchArgs {
  bool json = false;
  int threads = 1;
  bool quick = false;
  std::string only;
  int64_t updates = 0;
  std::string configs_dir;
};

// The paper configs: configs/ beside the executable or up to three levels above it (a build directory inside
// the source tree), else ./configs.
std::string find_configs_dir() {
  std::vector<fs::path> candidates;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    fs::path dir = exe.parent_path();
    for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
      candidates.push_back(dir / "configs");
      if (dir == dir.root_path()) break;
    }
  }
  candidates.push_back(fs::current_path() / "configs");
  for (const fs::path& c : candidates)
    if (fs::exists(c / "taxi-msol.toml")) return c.string();
  throw io::ConfigError("cannot find the paper configs (configs/taxi-msol.toml) near the executable or in the "
                        "current directory; pass --configs-dir DIR");
}

nlohmann::ordered_json report_json(const train::BenchReport& r) {
  nlohmann::ordered_json env_rate, train_fps, gemm_by_config, flops, efficiency, updates;
  for (const auto& e : r.envs) env_rate[e.family] = e.steps_per_s;
  for (const auto& c : r.configs) {
    train_fps[c.name] = c.train_fps;
    gemm_by_config[c.name] = c.gemm.gflops();
    flops[c.name] = c.flops_per_frame;
    efficiency[c.name] = c.flop_efficiency;
    updates[c.name] = {
        {"warmup", c.warmup_updates}, {"measured", c.updates}, {"frames_per_update", c.frames_per_update}};
  }
  nlohmann::ordered_json j;
  j["threads"] = r.threads;
  j["quick"] = r.quick;
  j["env_steps_per_s"] = env_rate;
  j["train_fps"] = train_fps;
  j["gemm_gflops"] = r.gemm.gflops();  // all configurations' products together
  j["gemm_gflops_by_config"] = gemm_by_config;
  j["flops_per_frame"] = flops;
  j["flop_efficiency"] = efficiency;  // against each configuration's own GEMM rate
  j["peak_rss_mb"] = r.peak_rss_mb;
  j["updates"] = updates;
  return j;
}

void print_table(const train::BenchReport& r) {
  std::cout << fmt::format("msol bench: {} thread{}{}\n\n", r.threads, r.threads == 1 ? "" : "s",
                           r.quick ? " (quick: too short to be accurate)" : "");
  std::cout << fmt::format("{:<22} {:>6} {:>14}\n", "engine (random actions)", "envs", "env steps/s");
  for (const auto& e : r.envs) std::cout << fmt::format("{:<22} {:>6} {:>14.0f}\n", e.family, e.envs, e.steps_per_s);
  std::cout << fmt::format("\n{:<22} {:>9} {:>11} {:>13} {:>13} {:>10}\n", "training", "updates", "frames/s",
                           "MFLOP/frame", "GEMM GFLOP/s", "efficiency");
  for (const auto& c : r.configs)
    std::cout << fmt::format("{:<22} {:>9} {:>11.0f} {:>13.3f} {:>13.2f} {:>10.3f}\n", c.name, c.updates, c.train_fps,
                             c.flops_per_frame / 1e6, c.gemm.gflops(), c.flop_efficiency);
  std::cout << fmt::format("\nGEMM rate over every configuration's products: {:.2f} GFLOP/s\n", r.gemm.gflops());
  std::cout << fmt::format("peak memory: {:.1f} MiB\n", r.peak_rss_mb);
  std::cout << "frames/s: env frames of all tasks together, rollout and update, after a warm-up; efficiency: "
               "MFLOP/frame x frames/s / GEMM rate of the same shapes.\n";
}

int run_bench(const BenchArgs& args) {
  train::BenchOptions options;
  options.threads = args.threads;
  options.quick = args.quick;
  options.only = args.only;
  options.updates = args.updates;
  try {
    options.configs_dir = args.configs_dir.empty() ? find_configs_dir() : args.configs_dir;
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
    std::cout << report_json(report).dump() << "\n";
  else
    print_table(report);
  return 0;
}

}  // namespace

void register_bench(CLI::App& app) {
  auto* sub = app.add_subcommand("bench", "Measure engine and training throughput, FLOP efficiency and memory");
  auto args = std::make_shared<BenchArgs>();
  sub->add_flag("--json", args->json,
                "Print one JSON object: threads, env_steps_per_s, train_fps, gemm_gflops, gemm_gflops_by_config, "
                "flops_per_frame, flop_efficiency, peak_rss_mb, updates");
  sub->add_option("--threads", args->threads, "Intra-op threads (LibTorch, OpenMP, OpenBLAS)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  sub->add_flag("--quick", args->quick, "A few updates and steps only (seconds; for tests, not for numbers)");
  sub->add_option("--only", args->only, "Measure one configuration and its family's engine")
      ->check(CLI::IsMember(train::bench_config_names()));
  sub->add_option("--updates", args->updates, "Measured updates per configuration (default: 300, bandits 1000)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--configs-dir", args->configs_dir,
                  "Directory of the paper configs (default: configs/ beside the executable or up to 3 levels above)");
  sub->callback([args] { select_command([args] { return run_bench(*args); }); });
}

}  // namespace msol::apps
