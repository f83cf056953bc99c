// What one launch of `msol experiment` asked for, kept in OUT/launch.json so that `status` and the Slurm
// aggregation job plan the same runs again; the seeds list and the experiments folder as a launch names them.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace msol::exp {

struct LaunchRecord {
  std::vector<std::string> names;    // the experiments, as given ("all" included)
  std::string seeds;                 // "1,2,3" as given; "" each experiment's own
  double budget_scale = 1.0;
  std::filesystem::path experiments;  // absolute
};

// Writes OUT/launch.json (atomically), creating OUT.
void save_launch(const LaunchRecord& record, const std::filesystem::path& out);
// The record of the last launch into `out`; nullopt if there is none. Throws std::runtime_error (one line naming
// the file and what to pass instead) when it cannot be read.
std::optional<LaunchRecord> read_launch(const std::filesystem::path& out);
// The `msol` arguments that plan the same runs again and aggregate their results without running any (the
// Slurm aggregation job).
std::vector<std::string> replan_args(const LaunchRecord& record, const std::filesystem::path& out);

// "1,2,3" -> {1, 2, 3}; "" -> {} (each experiment's own). Throws std::runtime_error naming --seeds.
std::vector<int> parse_seeds(const std::string& text);
// The experiments folder: `given` (--experiments), else $MSOL_EXPERIMENTS, else ./experiments if it holds a
// runs.toml, else the source tree's.
std::filesystem::path find_experiments_dir(const std::string& given, const std::filesystem::path& source_dir);

}  // namespace msol::exp
