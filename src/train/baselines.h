// The paper's hierarchical baselines with their own training loops (MLSH, Option-Critic), writing the same run
// directory as MSOL: config.toml, metrics.csv, checkpoints/, summary.json.
#pragma once

#include "io/config.h"
#include "train/trainer.h"

namespace msol::train {

// Keys of the baselines' own sections (e.g. mlsh.*, oc.*), added to the one run-config schema.
void add_baseline_keys(io::ConfigSchema& schema);

RunSummary run_mlsh(const io::Config& config, const RunOptions& options);
RunSummary run_option_critic(const io::Config& config, const RunOptions& options);

}  // namespace msol::train
