// Experiments on a Slurm cluster: the planned runs that are not finished go to `sbatch` as job arrays, one run
// per array element and one CPU each, one array per dependency level (the option-learning runs, then the
// transfers that start from them, with --dependency=afterany), and an aggregation job after the last array.
// Every element runs `msol experiment element MANIFEST`, which resumes a run whose directory exists (a
// preempted, cancelled or timed-out element continues from its last checkpoint when submitted again) and
// records its status under OUT/status/ like the local launcher. Run directories, logs and configs are the local
// launcher's: OUT on the cluster's shared filesystem.
#pragma once

#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "exp/experiment.h"

namespace msol::exp {

struct SlurmOptions {
  std::string partition;                  // --partition ("" the cluster's default)
  std::string time;                       // --time of each element ("" the partition's default)
  std::vector<std::string> sbatch_args;   // further arguments of every sbatch, e.g. "--account=rl"
  std::filesystem::path msol_binary;      // the `msol` the elements run (on the shared filesystem)
  std::vector<std::string> aggregate_args;  // `msol` arguments of the aggregation job
  std::string sbatch = "sbatch", scontrol = "scontrol", scancel = "scancel";
  std::FILE* out = stdout;
};

struct SlurmSubmission {
  std::filesystem::path dir;             // OUT/slurm/<n>: scripts and manifests of this submission
  std::vector<std::string> array_jobs;   // per level
  std::vector<int> array_sizes;
  std::string aggregate_job;             // "" if nothing was submitted
  int submitted = 0, finished = 0;       // runs sent to Slurm, runs already finished
};

// Submits the plan's unfinished runs and the aggregation job, and returns (does not wait). Refuses (a
// std::runtime_error naming the runs and jobs) while runs of the plan are still queued or running, on Slurm or
// by a local launch, and when sbatch fails (its message).
SlurmSubmission submit_slurm(Plan& plan, const SlurmOptions& options);

// One array element: runs entry `index` of a submission's manifest (index -1: $SLURM_ARRAY_TASK_ID). Returns
// the exit status (the run's).
int run_element(const std::filesystem::path& manifest, int index);

// The Slurm queue as element -> state ("12_3" -> "RUNNING"; pending array elements listed one by one);
// nullopt if squeue cannot be run or fails.
std::optional<std::map<std::string, std::string>> slurm_queue(const std::string& squeue = "squeue");

}  // namespace msol::exp
