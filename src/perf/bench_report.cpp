// `msol bench`'s report as one JSON object and as a table, and where the paper configs are.
#include "perf/bench_report.h"

#include "envs/mujoco_model.h"  // folders_near_executable: the one lookup of the project's folders

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <sstream>

namespace msol::train {
namespace fs = std::filesystem;
namespace {

nlohmann::ordered_json spread_json(const Spread& s) {
  return {{"median", s.median}, {"min", s.min}, {"max", s.max}};
}

// NaN (a count the analytic model does not cover) as null.
nlohmann::ordered_json number_or_null(double v) { return std::isfinite(v) ? nlohmann::ordered_json(v) : nullptr; }

}  // namespace

std::string find_configs_dir() {
  for (const std::string& c : envs::folders_near_executable("configs"))
    if (fs::exists(fs::path(c) / "taxi-msol.toml")) return c;
  throw io::ConfigError("cannot find the paper configs (configs/taxi-msol.toml) near the executable or in the "
                        "current directory; pass --configs-dir DIR");
}

nlohmann::ordered_json bench_json(const BenchReport& r) {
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

std::string bench_table(const BenchReport& r) {
  std::ostringstream out;
  out << fmt::format("msol bench: {} thread{}, OpenBLAS kernels {}, state-layer products on {}{}\n\n", r.threads,
                     r.threads == 1 ? "" : "s", r.blas_core, r.gemm, r.quick ? " (quick: too short to be accurate)" : "");
  out << fmt::format("{:<22} {:>6} {:>14}\n", "engine (random actions)", "envs", "env steps/s");
  for (const auto& e : r.envs) out << fmt::format("{:<22} {:>6} {:>14.0f}\n", e.family, e.envs, e.steps_per_s);
  out << fmt::format("\n{:<30} {:>8} {:>17} {:>9} {:>9} {:>8} {:>6}   {}\n", "configuration, phase", "frames/s",
                     "(min-max)", "MFLOP/fr", "paper", "GFLOP/s", "effic.",
                     "ms per update: env rollout forward backward optimiser other");
  for (const auto& p : r.phases) {
    const std::string paper = std::isfinite(p.paper_flops_per_frame) ? fmt::format("{:.3f}", p.paper_flops_per_frame / 1e6) : "-";
    const auto& ms = p.stage_ms;
    using algos::Stage;
    auto at = [&](Stage s) { return ms[size_t(s)]; };
    out << fmt::format("{:<30} {:>8.0f} {:>17} {:>9.3f} {:>9} {:>8.2f} {:>6.2f}   {:.2f} {:.2f} {:.2f} {:.2f} {:.2f} {:.2f}\n",
                       p.config + " " + p.phase, p.fps.median, fmt::format("({:.0f}-{:.0f})", p.fps.min, p.fps.max),
                       p.executed_flops_per_frame / 1e6, paper, p.gemm.gflops(), p.flop_efficiency,
                       at(Stage::Env), at(Stage::Rollout), at(Stage::Forward), at(Stage::Backward),
                       at(Stage::Optimizer), at(Stage::Other));
  }
  out << fmt::format("\npeak memory: {:.1f} MiB\n", r.peak_rss_mb);
  out << "frames/s: env frames of all tasks together, rollout and update, median (range) of the repetitions; "
         "MFLOP/fr: matrix-product MFLOP per frame the implementation executed (counted); paper: the analytic "
         "per-row count of the paper's architecture (A2C MSOL/Distral training only); GFLOP/s: GEMM rate of "
         "the executed shapes; effic.: MFLOP/fr x frames/s / GFLOP/s; rollout: inference and sampling "
         "without the engine's steps.\n";
  return out.str();
}

}  // namespace msol::train
