// Run status records and their reading; see status.h.
#include "exp/status.h"

#include <signal.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <fstream>
#include <sstream>
#include <nlohmann/json.hpp>

#include "exp/launcher.h"
#include "io/fs.h"

namespace msol::exp {
namespace fs = std::filesystem;

fs::path status_file(const Plan& plan, const PlannedRun& run) {
  return plan.options.out / "status" / fmt::format("{}-seed{}.json", run.id, run.seed);
}

void record_status(const fs::path& file, const StatusRecord& r) {
  nlohmann::json j = {{"state", r.state}, {"job", r.job}, {"host", r.host}, {"pid", r.pid}, {"detail", r.detail}};
  if (r.started) j["started"] = r.started;
  fs::create_directories(file.parent_path());
  io::write_file_atomic(file.string(), j.dump() + "\n");
}

void record_status(const Plan& plan, const PlannedRun& run, const StatusRecord& record) {
  record_status(status_file(plan, run), record);
}

std::optional<StatusRecord> read_status(const fs::path& file) {
  std::ifstream f(file);
  if (!f) return std::nullopt;
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    StatusRecord r;
    r.state = j.value("state", "");
    r.job = j.value("job", "");
    r.host = j.value("host", "");
    r.pid = j.value("pid", int64_t(0));
    r.detail = j.value("detail", "");
    r.started = j.value("started", int64_t(0));
    return r;
  } catch (const nlohmann::json::exception&) {
    return std::nullopt;
  }
}

std::string this_host() {
  char name[256] = {};
  if (gethostname(name, sizeof name - 1) != 0) return "localhost";
  return name;
}

int64_t process_start_time(pid_t pid) {
  std::ifstream f(fmt::format("/proc/{}/stat", pid));
  std::string stat;
  if (!f || !std::getline(f, stat)) return 0;
  // "pid (comm) state ppid ...": comm may hold spaces and parentheses; the fields after the last ')' are plain.
  const auto close = stat.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream fields(stat.substr(close + 1));
  std::string field;
  for (int i = 3; i <= 22 && fields >> field; ++i)
    if (i == 22) return std::atoll(field.c_str());
  return 0;
}

const char* run_status_name(RunStatus s) {
  switch (s) {
    case RunStatus::NotStarted: return "not started";
    case RunStatus::Queued: return "queued";
    case RunStatus::Running: return "running";
    case RunStatus::Interrupted: return "interrupted";
    case RunStatus::Failed: return "failed";
    case RunStatus::Finished: return "finished";
  }
  return "?";
}

namespace {

// Is the process or element of a record still alive? nullopt: cannot tell from here.
std::optional<bool> alive(const StatusRecord& r, const std::optional<std::map<std::string, std::string>>& jobs,
                          std::string* queue_state) {
  if (!r.job.empty()) {
    if (!jobs) return std::nullopt;
    const auto it = jobs->find(r.job);
    if (it == jobs->end()) return false;
    *queue_state = it->second;
    return true;
  }
  if (r.pid > 0 && r.host == this_host()) {
    if (r.started) return process_start_time(pid_t(r.pid)) == r.started;  // not a pid reused since
    return kill(pid_t(r.pid), 0) == 0 || errno == EPERM;
  }
  return std::nullopt;
}

std::string progress_text(const PlannedRun& run) {
  const RunProgress p = read_progress(run.dir);
  if (p.phase.empty()) return "starting";
  const auto& budget = p.phase == "transfer" ? run.transfer : run.train;
  return budget ? fmt::format("{} {}/{} frames per task", p.phase, p.frames_per_task, budget->frames_per_task)
                : p.phase;
}

}  // namespace

std::vector<RunStatusRow> run_statuses(const Plan& plan,
                                       const std::optional<std::map<std::string, std::string>>& jobs) {
  std::vector<RunStatusRow> rows;
  for (size_t i = 0; i < plan.runs.size(); ++i) {
    const PlannedRun& run = plan.runs[i];
    RunStatusRow row;
    row.run = i;
    const bool started = fs::exists(run.dir / "config.toml");
    const std::optional<StatusRecord> rec = read_status(status_file(plan, run));
    const std::string where = rec ? (rec->job.empty() ? fmt::format("pid {} on {}", rec->pid, rec->host)
                                                      : fmt::format("Slurm job {} on {}", rec->job, rec->host))
                                  : "";
    if (fs::exists(run.dir / "summary.json")) {
      row.status = RunStatus::Finished;
    } else if (rec && (rec->state == "running" || rec->state == "queued")) {
      std::string queue_state;
      const std::optional<bool> live = alive(*rec, jobs, &queue_state);
      const bool queued = live ? queue_state == "PENDING" : rec->state == "queued";
      if (live.value_or(true) && queued) {
        row.status = RunStatus::Queued;
        row.detail = fmt::format("Slurm job {}", rec->job);
      } else if (live.value_or(true)) {
        row.status = RunStatus::Running;
        row.detail = fmt::format("{}: {}", where, progress_text(run));
      } else if (started) {
        row.status = RunStatus::Interrupted;
        row.detail = fmt::format("{} ended without a word (killed?) at {}; launch again to resume", where,
                                 progress_text(run));
      } else {
        row.status = RunStatus::NotStarted;
        if (rec->state == "queued") row.detail = fmt::format("Slurm job {} left the queue before it started", rec->job);
      }
    } else if (rec && rec->state == "failed") {
      row.status = RunStatus::Failed;
      row.detail = rec->detail;
    } else if (started) {
      row.status = RunStatus::Interrupted;
      row.detail = fmt::format("at {}; launch again to resume", progress_text(run));
    }
    rows.push_back(row);
  }
  return rows;
}

std::vector<std::string> live_runs(const Plan& plan, const std::optional<std::map<std::string, std::string>>& jobs) {
  std::vector<std::string> live;
  for (const RunStatusRow& row : run_statuses(plan, jobs))
    if (row.status == RunStatus::Queued || row.status == RunStatus::Running)
      live.push_back(fmt::format("{} ({})", plan.runs[row.run].label(), row.detail));
  return live;
}

void refuse_live_runs(const std::vector<std::string>& live, const std::string& then) {
  if (live.empty()) return;
  throw std::runtime_error(fmt::format("{} run(s) of this plan are still queued or running: {}{}; wait for them or "
                                       "scancel them, then {}", live.size(), live.front(),
                                       live.size() > 1 ? fmt::format(" and {} more", live.size() - 1) : "", then));
}

}  // namespace msol::exp
