// Slurm submission, array elements and the queue; see slurm.h.
#include "exp/slurm.h"

#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "exp/launcher.h"
#include "exp/locks.h"
#include "exp/status.h"
#include "io/fs.h"
#include "io/signals.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

struct Captured {
  int status = -1;  // exit status, -1 if it could not run or was killed
  std::string out;  // stdout and stderr
};

// Runs argv (no shell) and captures its output.
Captured capture(const std::vector<std::string>& args) {
  Captured c;
  int fds[2];
  if (pipe(fds) != 0) return c;
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]), close(fds[1]);
    return c;
  }
  if (pid == 0) {
    dup2(fds[1], STDOUT_FILENO);
    dup2(fds[1], STDERR_FILENO);
    close(fds[0]), close(fds[1]);
    exec_child(args);
  }
  close(fds[1]);
  char buf[4096];
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0 || (n < 0 && errno == EINTR))
    if (n > 0) c.out.append(buf, size_t(n));
  close(fds[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  c.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return c;
}

std::string quoted(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

std::string first_line(const std::string& text) {
  std::string line = text.substr(0, text.find('\n'));
  return line.empty() ? "(no output)" : line;
}

// `sbatch --parsable ... SCRIPT`: the job id, or a runtime_error with sbatch's message.
std::string sbatch(const SlurmOptions& o, const std::vector<std::string>& extra, const fs::path& script) {
  std::vector<std::string> args = {o.sbatch, "--parsable"};
  args.insert(args.end(), extra.begin(), extra.end());
  args.push_back(script.string());
  const Captured c = capture(args);
  std::string id = c.out;
  while (!id.empty() && (id.back() == '\n' || id.back() == '\r')) id.pop_back();
  id = id.substr(id.rfind('\n') == std::string::npos ? 0 : id.rfind('\n') + 1);
  id = id.substr(0, id.find(';'));  // "<id>;<cluster>" on federated clusters
  if (c.status != 0 || id.empty() || id.find_first_not_of("0123456789") != std::string::npos)
    throw std::runtime_error(fmt::format("sbatch failed ({}): {}", c.status == 127 ? "is Slurm installed?" : "exit " +
                                         std::to_string(c.status), first_line(c.out)));
  return id;
}

// The #SBATCH lines every job of a submission shares.
std::string common_directives(const SlurmOptions& o) {
  std::string s;
  if (!o.partition.empty()) s += fmt::format("#SBATCH --partition={}\n", o.partition);
  for (const auto& a : o.sbatch_args) s += fmt::format("#SBATCH {}\n", a);
  return s;
}

// A new submission folder OUT/slurm/<n>, created here (an exclusive mkdir: two submissions never share one).
fs::path new_submission_dir(const fs::path& out) {
  fs::create_directories(out / "slurm");
  for (int n = 1;; ++n) {
    const fs::path d = out / "slurm" / std::to_string(n);
    if (fs::create_directory(d)) return d;
  }
}

}  // namespace

std::optional<std::map<std::string, std::string>> slurm_queue(const std::string& squeue) {
  const Captured c = capture({squeue, "-h", "-r", "-o", "%i %T"});
  if (c.status != 0) return std::nullopt;
  std::map<std::string, std::string> jobs;
  std::istringstream lines(c.out);
  std::string id, state;
  while (lines >> id >> state) jobs[id] = state;
  return jobs;
}

namespace {

// Levels: a run goes one level after the unfinished run it starts from; -1 for a finished run.
std::vector<int> submission_levels(const Plan& plan, SlurmSubmission& sub, int& levels) {
  std::vector<int> level(plan.runs.size(), -1);
  levels = 0;
  for (size_t i = 0; i < plan.runs.size(); ++i) {
    const PlannedRun& r = plan.runs[i];
    if (r.state == RunState::Finished) {
      ++sub.finished;
      continue;
    }
    const int dep = r.depends_on;
    level[i] = dep >= 0 && level[size_t(dep)] >= 0 ? level[size_t(dep)] + 1 : 0;
    levels = std::max(levels, level[i] + 1);
  }
  return level;
}

// One level's job array, held until its elements' records say queued: the manifest the elements read, the
// sbatch script, the submission (after the previous level's array) and the records. Returns the job id.
std::string submit_level(Plan& plan, const SlurmOptions& o, SlurmSubmission& sub, const std::vector<int>& level, int l,
                         const std::string& directives, const std::string& previous) {
  const fs::path out = plan.options.out;
  nlohmann::json runs = nlohmann::json::array();
  std::vector<size_t> members;
  for (size_t i = 0; i < plan.runs.size(); ++i) {
    if (level[i] != l) continue;
    const PlannedRun& r = plan.runs[i];
    const PlannedRun* from = r.depends_on >= 0 ? &plan.runs[size_t(r.depends_on)] : nullptr;
    runs.push_back({{"label", r.label()}, {"dir", r.dir.string()}, {"config", r.config_file.string()},
                    {"from", from ? from->dir.string() : ""}, {"from_label", from ? from->label() : ""},
                    {"log", log_file(plan, r).string()}, {"status", status_file(plan, r).string()}});
    members.push_back(i);
  }
  const fs::path manifest = sub.dir / fmt::format("level{}.json", l);
  io::write_file_atomic(manifest.string(), nlohmann::json{{"msol", o.msol_binary.string()}, {"runs", runs}}.dump(2) + "\n");
  const fs::path script = sub.dir / fmt::format("level{}.sbatch", l);
  io::write_file_atomic(
      script.string(),
      fmt::format("#!/bin/bash\n"
                  "# msol experiment: {} run(s), one per array element (written by `msol experiment --launcher "
                  "slurm`; submitting it again by hand is safe: finished runs are skipped, others resumed).\n"
                  "#SBATCH --job-name=msol-level{}\n#SBATCH --array=0-{}\n#SBATCH --ntasks=1\n"
                  "#SBATCH --cpus-per-task=1\n#SBATCH --output={}/%x-%A_%a.out\n#SBATCH --open-mode=append\n"
                  "#SBATCH --requeue\n{}{}"
                  "exec {} experiment element {}\n",
                  members.size(), l, members.size() - 1, (out / "logs" / "slurm").string(),
                  o.time.empty() ? "" : fmt::format("#SBATCH --time={}\n", o.time), directives,
                  quoted(o.msol_binary.string()), quoted(manifest.string())));
  std::vector<std::string> extra = {"--hold"};  // released once its elements' records say queued
  if (!previous.empty()) extra.push_back("--dependency=afterany:" + previous);
  const std::string job = sbatch(o, extra, script);
  for (size_t k = 0; k < members.size(); ++k)
    record_status(plan, plan.runs[members[k]], {"queued", fmt::format("{}_{}", job, k), "", 0, "", 0});
  sub.array_jobs.push_back(job);
  sub.array_sizes.push_back(int(members.size()));
  sub.submitted += int(members.size());
  return job;
}

// The aggregation job after every array, then the arrays released.
void submit_aggregation(const Plan& plan, const SlurmOptions& o, SlurmSubmission& sub, const std::string& directives) {
  std::string command = quoted(o.msol_binary.string());
  for (const auto& a : o.aggregate_args) command += " " + quoted(a);
  const fs::path script = sub.dir / "aggregate.sbatch";
  io::write_file_atomic(script.string(),
                        fmt::format("#!/bin/bash\n# msol experiment: curves, tables and figures of the finished runs.\n"
                                    "#SBATCH --job-name=msol-aggregate\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"
                                    "#SBATCH --output={}/aggregate-%j.out\n{}exec {}\n",
                                    (plan.options.out / "logs" / "slurm").string(), directives, command));
  std::string deps = "--dependency=afterany";
  for (const auto& j : sub.array_jobs) deps += ":" + j;
  sub.aggregate_job = sbatch(o, {deps}, script);
  for (const auto& job : sub.array_jobs) {
    const Captured c = capture({o.scontrol, "release", job});
    if (c.status != 0) throw std::runtime_error(fmt::format("scontrol release {} failed: {}", job, first_line(c.out)));
  }
}

}  // namespace

SlurmSubmission submit_slurm(Plan& plan, const SlurmOptions& o) {
  const fs::path out = plan.options.out;
  // Held until every element is recorded queued: a second submission waits, then finds them and refuses. A local
  // launch holds it while its runs run.
  const FileLock lock = FileLock::take(output_lock_file(out), holder_text("msol experiment --launcher slurm"), false,
                                       30.0, o.out, "wait for it to stop, or submit with another --out");
  refresh_states(plan);
  refuse_live_runs(live_runs(plan, slurm_queue()), "submit again");
  write_planned_configs(plan);
  fs::create_directories(out / "logs" / "slurm");

  SlurmSubmission sub;
  sub.dir = new_submission_dir(out);
  int levels = 0;
  const std::vector<int> level = submission_levels(plan, sub, levels);
  try {
    const std::string directives = common_directives(o);
    std::string previous;
    for (int l = 0; l < levels; ++l) previous = submit_level(plan, o, sub, level, l, directives, previous);
    if (sub.array_jobs.empty()) return sub;
    submit_aggregation(plan, o, sub, directives);
  } catch (const std::exception&) {
    // Nothing half-submitted stays behind: the arrays submitted so far are still held; cancel them.
    for (const auto& job : sub.array_jobs) capture({o.scancel, job});
    if (!sub.aggregate_job.empty()) capture({o.scancel, sub.aggregate_job});
    throw;
  }
  return sub;
}

namespace {

struct ElementRecord {
  fs::path file;
  std::string job;
};

// Runs `msol train` as the element's child and records how it ended; returns its wait status. Slurm signals the
// element on scancel, preemption and the time limit: every signal is passed on (the run writes its checkpoint;
// a second signal stops it at once) and the element itself stays to record the end.
int run_and_record(const std::vector<std::string>& args, const fs::path& dir, const fs::path& log,
                   const ElementRecord& record) {
  io::StopSignals signals(io::StopSignalOptions{false});
  const pid_t pid = spawn_run(args, log, true, false);  // Slurm's process tracking may follow the process group
  signals.forward_to(pid);
  record_status(record.file, {"running", record.job, this_host(), int64_t(getpid()), "", process_start_time(getpid())});
  int st = 0;
  while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  signals.forward_to(0);
  const bool ok = WIFEXITED(st) && WEXITSTATUS(st) == 0 && fs::exists(dir / "summary.json");
  const bool stopped = signals.pending() != 0 || (WIFEXITED(st) && WEXITSTATUS(st) > 128) || WIFSIGNALED(st);
  if (ok) {
    record_status(record.file, {"finished", record.job, this_host(), 0, "", 0});
  } else if (stopped && fs::exists(dir / "config.toml")) {
    record_status(record.file, {"interrupted", record.job, this_host(), 0, exit_text(st), 0});
  } else {
    record_status(record.file, {"failed", record.job, this_host(), 0,
                                fmt::format("{}: {} (log: {})", exit_text(st), last_line(log), log.string()), 0});
  }
  return st;
}

}  // namespace

int run_element(const fs::path& manifest_file, int index) {
  if (index < 0) {
    const char* id = std::getenv("SLURM_ARRAY_TASK_ID");
    if (!id || !*id) throw std::runtime_error("msol experiment element: no index: pass --index or run it as a Slurm "
                                              "array element (SLURM_ARRAY_TASK_ID)");
    index = std::atoi(id);
  }
  nlohmann::json manifest;
  try {
    manifest = nlohmann::json::parse(io::read_file(manifest_file.string(), "the element manifest"));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(fmt::format("{}: not a submission manifest ({}); submit the experiment again",
                                         manifest_file.string(), e.what()));
  }
  const nlohmann::json& runs = manifest.at("runs");
  if (index >= int(runs.size()))
    throw std::runtime_error(fmt::format("{}: element {} does not exist (the manifest has {} runs)",
                                         manifest_file.string(), index, runs.size()));
  const nlohmann::json& e = runs.at(size_t(index));
  PlannedRun run;
  run.dir = e.at("dir").get<std::string>();
  run.config_file = e.at("config").get<std::string>();
  const std::string label = e.at("label").get<std::string>();
  const fs::path from = e.at("from").get<std::string>(), log = e.at("log").get<std::string>();
  const fs::path status = e.at("status").get<std::string>();
  std::string job;
  if (const char* a = std::getenv("SLURM_ARRAY_JOB_ID"); a && *a) job = fmt::format("{}_{}", a, index);
  if (fs::exists(run.dir / "summary.json")) {
    std::printf("msol experiment element: %s already finished\n", label.c_str());
    record_status(status, {"finished", job, this_host(), 0, "", 0});
    return 0;
  }
  if (!from.empty() && !fs::exists(from / "summary.json")) {
    const std::string why = fmt::format("its dependency {} did not finish; submit the experiment again once it has",
                                        e.value("from_label", from.string()));
    std::fprintf(stderr, "msol experiment element: %s: %s\n", label.c_str(), why.c_str());
    record_status(status, {"failed", job, this_host(), 0, why, 0});
    return 1;
  }
  // The run's lock, inherited by its `msol train`: an element submitted again by hand while this run still runs (or
  // a local launch's run) keeps out of its directory and leaves its status record to the process that runs it.
  std::optional<FileLock> lock = FileLock::try_take(run_lock_file(run.dir), holder_text("Slurm element " + job), true);
  if (!lock) {
    std::fprintf(stderr, "msol experiment element: %s is being run by another process (%s); not starting it again\n",
                 label.c_str(), lock_holder(run_lock_file(run.dir)).c_str());
    return 1;
  }
  if (fs::exists(run.dir) && fs::is_empty(run.dir)) fs::remove(run.dir);
  const std::vector<std::string> args = train_args(run, from, manifest.value("msol", std::string("/proc/self/exe")));
  std::printf("msol experiment element %d: %s (%s)\n", index, label.c_str(),
              args.size() > 2 && args[2] == "--resume" ? "resuming" : "starting");
  std::fflush(stdout);
  fs::create_directories(log.parent_path());
  const int st = run_and_record(args, run.dir, log, {status, job});
  std::printf("msol experiment element %d: %s: %s\n", index, label.c_str(),
              WIFEXITED(st) && WEXITSTATUS(st) == 0 ? "finished" : exit_text(st).c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

}  // namespace msol::exp
