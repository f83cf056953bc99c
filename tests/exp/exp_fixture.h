// A tiny experiments folder for the experiment tests: small Taxi networks and budgets (a run takes about a
// second), one option-learning run shared by a soft and a hard transfer, and a flat baseline.
#pragma once

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "../common/tiny_networks.h"
#include "../io/temp_dir.h"
#include "exp/experiment.h"

namespace msol::exp::testing {

inline void write(const std::filesystem::path& file, const std::string& text) {
  std::filesystem::create_directories(file.parent_path());
  std::ofstream(file) << text;
}

inline std::string slurp(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// root/configs/{tiny,tiny-flat}.toml and root/experiments/{runs,tiny,tiny-train}.toml.
inline std::filesystem::path write_tiny_experiments(const std::filesystem::path& root) {
  const std::string src = MSOL_SOURCE_DIR;
  const std::string small = std::string(msol::testing::kTinyNetworks) + R"x(
[train]
frames_per_task = 600
task_reset_interval = 10

[transfer]
frames_per_task = 300

[eval]
interval_frames = 150
episodes_per_task = 2

[log]
interval_frames = 60
checkpoint_interval_frames = 150
)x";
  write(root / "configs/tiny.toml", "base = \"" + src + "/configs/taxi-msol.toml\"\n" + small);
  write(root / "configs/tiny-flat.toml", "base = \"" + src + "/configs/taxi-flat.toml\"\n" + small);
  write(root / "experiments/runs.toml", R"x(
[runs.train]
config = "configs/tiny.toml"
set = ["phases=train"]

[runs.soft]
config = "configs/tiny.toml"
set = ["phases=transfer"]
from = "train"

[runs.hard]
config = "configs/tiny.toml"
set = ["phases=transfer", "transfer.mode=frozen"]
from = "train"

[runs.flat]
config = "configs/tiny-flat.toml"
)x");
  write(root / "experiments/tiny.toml", R"x(
name = "tiny"
title = "Tiny transfer"
claim = "Soft beats hard."
seeds = [1, 2]

[[panel]]
title = "Taxi"
phase = "transfer"
curve = [
  { label = "soft", run = "soft" },
  { label = "hard", run = "hard" },
  { label = "flat", run = "flat" },
]
)x");
  write(root / "experiments/tiny-train.toml", R"x(
name = "tiny-train"
title = "Tiny training"
claim = "It trains."
seeds = [1, 2]

[[panel]]
title = "Taxi (training)"
phase = "train"
curve = [{ label = "MSOL", run = "train" }]
)x");
  return root / "experiments";
}

// The tiny experiments in a temporary folder, planned into its out/.
struct Planned {
  io::testing::TempDir tmp;
  Catalogue catalogue;
  Planned() : catalogue(Catalogue::load(write_tiny_experiments(tmp.path()))) {}
  Plan plan(std::vector<std::string> names, PlanOptions o = {}) {
    if (o.out.empty()) o.out = tmp.path() / "out";
    return make_plan(catalogue, names, o);
  }
};

}  // namespace msol::exp::testing
