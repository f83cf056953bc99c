// `msol bench [--json] [--threads N] [--quick] [--only NAME] [--phase P] [--repeats N] [--repeat-seconds S]
// [--configs-dir DIR]`: engine throughput and, per phase of the paper configurations, frames/s, the time per
// update by stage, executed FLOPs against the GEMM rate of the same shapes, and peak memory, in one process;
// a table, or one JSON object for scripts.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "io/config.h"
#include "perf/bench.h"

namespace msol::apps {
namespace {
namespace fs = std::filesystem;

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

nlohmann::ordered_json spread_json(const train::Spread& s) {
  return {{"median", s.median}, {"min", s.min}, {"max", s.max}};
}

// NaN (a count the analytic model does not cover) as null.
nlohmann::ordered_json number_or_null(double v) { return std::isfinite(v) ? nlohmann::ordered_json(v) : nullptr; }

nlohmann::ordered_json report_json(const train::BenchReport& r) {
  nlohmann::ordered_json env_rate, phases = nlohmann::ordered_json::array(), train_fps, transfer_fps;
  for (const auto& e : r.envs) env_rate[e.family] = e.steps_per_s;
  for (const auto& p : r.phases) {
    nlohmann::ordered_json stages;
    for (size_t s = 0; s < algos::kStageCount; ++s) stages[algos::kStageNames[s]] = p.stage_ms[s];
    phases.push_back({{"config", p.config},
                      {"phase", p.phase},
                      {"fps", spread_json(p.fps)},
                      {"ms_per_update", stages},
                      {"executed_flops_per_frame", p.executed_flops_per_frame},
                      {"paper_flops_per_frame", number_or_null(p.paper_flops_per_frame)},
                      {"gemm_gflops", p.gemm.gflops()},
                      {"flop_efficiency", p.flop_efficiency},
                      {"frames_per_update", p.frames_per_update},
                      {"updates", {{"warmup", p.warmup_updates},
                                   {"per_repeat", p.updates_per_repeat},
                                   {"repeats", p.repeats},
                                   {"counted", p.counted_updates}}}});
    (p.phase == "train" ? train_fps : transfer_fps)[p.config] = p.fps.median;
  }
  nlohmann::ordered_json j;
  j["threads"] = r.threads;
  j["blas_core"] = r.blas_core;
  j["gemm"] = r.gemm;
  j["quick"] = r.quick;
  j["env_steps_per_s"] = env_rate;
  j["train_fps"] = train_fps;        // medians, by configuration (also in phases)
  j["transfer_fps"] = transfer_fps;
  j["phases"] = phases;
  j["peak_rss_mb"] = r.peak_rss_mb;
  return j;
}

void print_table(const train::BenchReport& r) {
  std::cout << fmt::format("msol bench: {} thread{}, OpenBLAS kernels {}, state-layer products on {}{}\n\n", r.threads,
                           r.threads == 1 ? "" : "s", r.blas_core, r.gemm, r.quick ? " (quick: too short to be accurate)" : "");
  std::cout << fmt::format("{:<22} {:>6} {:>14}\n", "engine (random actions)", "envs", "env steps/s");
  for (const auto& e : r.envs) std::cout << fmt::format("{:<22} {:>6} {:>14.0f}\n", e.family, e.envs, e.steps_per_s);
  std::cout << fmt::format("\n{:<30} {:>8} {:>17} {:>9} {:>9} {:>8} {:>6}   {}\n", "configuration, phase", "frames/s",
                           "(min-max)", "MFLOP/fr", "paper", "GFLOP/s", "effic.",
                           "ms per update: env rollout forward backward optimiser other");
  for (const auto& p : r.phases) {
    const std::string paper = std::isfinite(p.paper_flops_per_frame) ? fmt::format("{:.3f}", p.paper_flops_per_frame / 1e6) : "-";
    const auto& ms = p.stage_ms;
    using algos::Stage;
    auto at = [&](Stage s) { return ms[size_t(s)]; };
    std::cout << fmt::format("{:<30} {:>8.0f} {:>17} {:>9.3f} {:>9} {:>8.2f} {:>6.2f}   {:.2f} {:.2f} {:.2f} {:.2f} {:.2f} {:.2f}\n",
                             p.config + " " + p.phase, p.fps.median, fmt::format("({:.0f}-{:.0f})", p.fps.min, p.fps.max),
                             p.executed_flops_per_frame / 1e6, paper, p.gemm.gflops(), p.flop_efficiency,
                             at(Stage::Env), at(Stage::Rollout), at(Stage::Forward), at(Stage::Backward),
                             at(Stage::Optimizer), at(Stage::Other));
  }
  std::cout << fmt::format("\npeak memory: {:.1f} MiB\n", r.peak_rss_mb);
  std::cout << "frames/s: env frames of all tasks together, rollout and update, median (range) of the repetitions; "
               "MFLOP/fr: matrix-product MFLOP per frame the implementation executed (counted); paper: the analytic "
               "per-row count of the paper's architecture (A2C MSOL/Distral training only); GFLOP/s: GEMM rate of "
               "the executed shapes; effic.: MFLOP/fr x frames/s / GFLOP/s; rollout: inference and sampling "
               "without the engine's steps.\n";
}

int run_bench(const BenchArgs& args) {
  train::BenchOptions options;
  options.threads = args.threads;
  options.quick = args.quick;
  options.only = args.only;
  options.phase = args.phase;
  options.repeats = args.repeats;
  options.repeat_seconds = args.repeat_seconds;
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
