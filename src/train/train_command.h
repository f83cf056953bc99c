// `msol train` as a library call: the request as the command line gives it (a config, --set overrides, --from,
// --out, --resume), the config assembled and checked before anything is written, the run (one process, or one
// rank of a run across processes from torchrun's or Slurm's variables), and its outcome printed.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace msol::train {

struct TrainRequest {
  std::string config_path;        // "" the defaults (the paper's Taxi MSOL settings)
  std::vector<std::string> sets;  // section.key=value
  std::string out;                // "" runs/<config stem>-seed<seed>
  std::string from;               // a trained run directory or checkpoint
  std::string resume;             // a run directory to continue
  int64_t stop_after_updates = -1;
  bool quiet = false;
};

// Runs the request; prints the run directory and each phase's final evaluation, or one line on stderr. Returns
// the exit status: 0, 2 (usage, config or checkpoint error), 1 (the run stopped: divergence, a failed write, a
// lost rank), 128 + signal (interrupted; a checkpoint was written).
int train_command(const TrainRequest& request);

}  // namespace msol::train
