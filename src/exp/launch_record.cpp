// The launch record's JSON, the re-planning arguments, the --seeds list and where the experiments are.
#include "exp/launch_record.h"

#include <fmt/format.h>

#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "io/fs.h"

namespace msol::exp {
namespace fs = std::filesystem;

void save_launch(const LaunchRecord& record, const fs::path& out) {
  nlohmann::json j = {{"names", record.names}, {"budget_scale", record.budget_scale},
                      {"experiments", fs::absolute(record.experiments).string()}};
  if (!record.seeds.empty()) j["seeds"] = record.seeds;
  fs::create_directories(out);
  io::write_file_atomic((out / "launch.json").string(), j.dump(2) + "\n");
}

std::optional<LaunchRecord> read_launch(const fs::path& out) {
  const fs::path file = fs::absolute(out) / "launch.json";
  if (!fs::exists(file)) return std::nullopt;
  try {
    const nlohmann::json j = nlohmann::json::parse(io::read_file(file.string(), "the launch record"));
    LaunchRecord r;
    r.names = j.value("names", std::vector<std::string>());
    r.budget_scale = j.value("budget_scale", 1.0);
    r.seeds = j.value("seeds", std::string());
    r.experiments = j.value("experiments", std::string());
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(fmt::format("{}: unreadable ({}); pass --seeds and --budget-scale of the launch",
                                         file.string(), e.what()));
  }
}

std::vector<std::string> replan_args(const LaunchRecord& record, const fs::path& out) {
  std::vector<std::string> a = {"experiment"};
  a.insert(a.end(), record.names.begin(), record.names.end());
  a.insert(a.end(), {"--out", out.string(), "--experiments", fs::absolute(record.experiments).string(),
                     "--budget-scale", fmt::format("{}", record.budget_scale), "--aggregate-only"});
  if (!record.seeds.empty()) a.insert(a.end(), {"--seeds", record.seeds});
  return a;
}

std::vector<int> parse_seeds(const std::string& text) {
  std::vector<int> seeds;
  if (text.empty()) return seeds;
  std::string item;
  std::stringstream ss(text);
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v < 0)
      throw std::runtime_error(fmt::format("--seeds {}: expected integers >= 0 separated by commas (1,2,3)", text));
    seeds.push_back(int(v));
  }
  return seeds;
}

fs::path find_experiments_dir(const std::string& given, const fs::path& source_dir) {
  if (!given.empty()) return given;
  if (const char* env = std::getenv("MSOL_EXPERIMENTS"); env && *env) return env;
  if (fs::exists("experiments/runs.toml")) return "experiments";
  return source_dir / "experiments";
}

}  // namespace msol::exp
