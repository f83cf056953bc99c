// What `msol bench` prints (perf/bench.h measures): the report as one JSON object for scripts (threads,
// blas_core, gemm, quick, env_steps_per_s, train_fps and transfer_fps by configuration, phases, peak_rss_mb) or
// as a table, and where the paper configs are found.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "perf/bench.h"

namespace msol::train {

// The paper configs: configs/ beside the executable or up to three levels above it (a build directory inside
// the source tree), else ./configs. Throws io::ConfigError naming --configs-dir.
std::string find_configs_dir();

nlohmann::ordered_json bench_json(const BenchReport& report);
std::string bench_table(const BenchReport& report);

}  // namespace msol::train
