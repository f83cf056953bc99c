// Runs a plan's runs as parallel `msol train` processes (one thread each, each in a process group of its own and
// under its run's lock, locks.h): finished runs are skipped, interrupted ones resumed, a run starts once the run it
// depends on has finished. Prints overall progress (runs done, frames, rate, time left); SIGINT/SIGTERM stop every
// child at its next update (each writes a checkpoint), a second one ends the launch at once, and a re-launch
// continues where they stopped. Children get SIGTERM when the launcher dies, and are stopped and waited for when
// it fails.
#pragma once

#include <sys/types.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "exp/experiment.h"

namespace msol::exp {

struct LaunchOptions {
  int jobs = 1;
  std::filesystem::path msol_binary;  // the `msol` executable the children run
  bool quiet = false;                 // no progress line (one line per finished or failed run is kept)
  std::FILE* out = stderr;
};

struct LaunchResult {
  int finished = 0, skipped = 0, failed = 0, not_run = 0;  // not_run: depends on a failed run, or interrupted
  int signal = 0;  // the signal that stopped the launch, 0 if none
  std::vector<std::string> failures;  // "<run>: exit 1: <last log line>"
};

// The `msol train` command line of a run: `--resume DIR` if its directory holds a config, else the planned
// config with `--out` (and `--from FROM_DIR` if it starts from another run's networks).
std::vector<std::string> train_args(const PlannedRun& run, const std::filesystem::path& from_dir,
                                    const std::filesystem::path& msol_binary);
// Forks and execs `args` with stdout and stderr appended to `log`, stdin from /dev/null and one thread
// (OMP/OpenBLAS). With die_with_parent, the child gets SIGTERM when the caller dies; with own_group it leads a
// process group of its own, so that a terminal's Ctrl-C reaches the caller only (the caller stops it).
pid_t spawn_run(const std::vector<std::string>& args, const std::filesystem::path& log, bool die_with_parent,
                bool own_group);
// In a forked child: stdin from /dev/null, then execvp(args); on failure one line on stderr and _exit(127).
[[noreturn]] void exec_child(const std::vector<std::string>& args);
// "exit N" or "killed by signal N" of a waitpid status.
std::string exit_text(int status);

// The log of a run's processes (appended by every attempt): OUT/logs/<id>-seed<S>.log.
std::filesystem::path log_file(const Plan& plan, const PlannedRun& run);
// The last non-empty line of a file ("" if none).
std::string last_line(const std::filesystem::path& file);
// Frames per task done by a run directory so far, per phase, from the last row of its metrics.csv.
struct RunProgress {
  std::string phase;
  int64_t frames_per_task = 0;
};
RunProgress read_progress(const std::filesystem::path& run_dir);

// The wall time of launching the plan with `jobs` parallel processes if run i takes seconds[i] (0 for a finished
// run): the launcher's own policy simulated (the first ready run in plan order takes a free slot).
double predict_wall_seconds(const Plan& plan, const std::vector<double>& seconds, int jobs);

// Updates the runs' states as they finish. Writes the planned configs first.
LaunchResult launch(Plan& plan, const LaunchOptions& options);

}  // namespace msol::exp
