// What each planned run is doing, whoever runs it: the local launcher and the Slurm elements leave the last
// word of the process that ran a run in OUT/status/<id>-seed<S>.json (queued as a Slurm element, running on a
// host, or how it ended), and `msol experiment status` reads them beside the run directories and the
// scheduler's queue.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "exp/experiment.h"

namespace msol::exp {

struct StatusRecord {
  std::string state;   // "queued" | "running" | "finished" | "interrupted" | "failed"
  std::string job;     // the Slurm element ("<array job>_<index>"), "" for a local process
  std::string host;    // where it runs or ran
  int64_t pid = 0;     // the process that runs it (local), 0 if none
  std::string detail;  // how it ended: "exit 1: <last log line> (log: ...)"
  int64_t started = 0; // the process's start time (clock ticks after boot, /proc/PID/stat), 0 unknown: a pid
                       // reused by another process since is not the run's
};

std::filesystem::path status_file(const Plan& plan, const PlannedRun& run);
void record_status(const std::filesystem::path& file, const StatusRecord& record);
void record_status(const Plan& plan, const PlannedRun& run, const StatusRecord& record);
std::optional<StatusRecord> read_status(const std::filesystem::path& file);  // nullopt: none, or unreadable
std::string this_host();
// A live process's start time in clock ticks after boot (field 22 of /proc/PID/stat), 0 if it is not alive here.
int64_t process_start_time(pid_t pid);

enum class RunStatus { NotStarted, Queued, Running, Interrupted, Failed, Finished };
const char* run_status_name(RunStatus s);

struct RunStatusRow {
  size_t run = 0;  // index into plan.runs
  RunStatus status = RunStatus::NotStarted;
  std::string detail;  // the job and progress of a live run, the reason of a failed one
};

// The status of every planned run. `jobs` maps Slurm elements ("12_3") to their queue state ("PENDING",
// "RUNNING", ...); nullopt when no queue could be read (a local launch), in which case a run recorded as a
// Slurm element is judged by its files alone.
std::vector<RunStatusRow> run_statuses(const Plan& plan,
                                       const std::optional<std::map<std::string, std::string>>& jobs);

// "<run>/seed<S> (<detail>)" of every run that is queued or running; empty if none.
std::vector<std::string> live_runs(const Plan& plan, const std::optional<std::map<std::string, std::string>>& jobs);
// Throws a std::runtime_error naming the first live run and how many more, unless `live` is empty.
void refuse_live_runs(const std::vector<std::string>& live, const std::string& then);

}  // namespace msol::exp
