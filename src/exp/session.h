// One `msol experiment` invocation as a library call: the request as the command line gives it, and what it
// does with it: list the experiments, show a launch's status, print the plan with predicted times, aggregate,
// submit to Slurm, or launch locally and aggregate; output on stdout, failures on stderr.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "exp/slurm.h"

namespace msol::exp {

struct ExperimentRequest {
  std::vector<std::string> names;  // experiments, or `list`, `status NAME...`, `element MANIFEST`
  std::string seeds;               // "1,2" ("" each experiment's own)
  int jobs = 0;                    // parallel runs (0: the number of cores)
  double budget_scale = 1.0;
  std::string out = "runs/experiments";
  std::string experiments_dir;     // "" see find_experiments_dir
  std::string records;             // "" none; else the run records' folder (exp/records.h): read, then written
  bool plan_only = false, quiet = false, aggregate_only = false;
  std::string launcher = "local";  // "local" | "slurm"
  SlurmOptions slurm;
  int index = -1;  // `element`: the array element (-1: $SLURM_ARRAY_TASK_ID)
  // Which of seeds, budget_scale and experiments_dir the command line gave (`status` takes the others from the
  // last launch into `out`).
  bool seeds_given = false, scale_given = false, experiments_given = false;
  std::filesystem::path msol_binary;  // the `msol` the runs execute
  std::filesystem::path source_dir;   // the source tree: its experiments/ and scripts/
};

// Does what the request asks; returns the exit status (1: runs failed or were not run; 128 + signal: stopped).
// Throws std::runtime_error (a usage or planning error, one line).
int run_experiment(ExperimentRequest request);

}  // namespace msol::exp
