// The local launcher: a pool of `msol train` child processes over a plan; see launcher.h.
#include "exp/launcher.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <thread>

#include "exp/locks.h"
#include "exp/slurm.h"
#include "exp/status.h"
#include "io/progress.h"
#include "io/signals.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

int64_t done_frames(const PlannedRun& r) {
  if (r.state == RunState::Finished) return r.frames();
  if (!fs::exists(r.dir)) return 0;
  const RunProgress p = read_progress(r.dir);
  if (p.phase == "train" && r.train) return p.frames_per_task * r.train->tasks;
  if (p.phase == "transfer" && r.transfer)
    return (r.train ? r.train->frames() : 0) + p.frames_per_task * r.transfer->tasks;
  return 0;
}

}  // namespace

std::vector<std::string> train_args(const PlannedRun& r, const fs::path& from_dir, const fs::path& binary) {
  std::vector<std::string> a = {binary.string(), "train"};
  if (fs::exists(r.dir / "config.toml")) {
    a.insert(a.end(), {"--resume", r.dir.string()});
  } else {
    a.insert(a.end(), {r.config_file.string(), "--out", r.dir.string()});
    if (!from_dir.empty()) a.insert(a.end(), {"--from", from_dir.string()});
  }
  a.push_back("--quiet");
  return a;
}

pid_t spawn_run(const std::vector<std::string>& args, const fs::path& log, bool die_with_parent, bool own_group) {
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(fmt::format("fork failed: {}", std::strerror(errno)));
  if (pid > 0) {
    if (own_group) setpgid(pid, pid);  // both sides: whichever runs first, the group exists before a signal
    return pid;
  }
  // Child: its own process group (a Ctrl-C on the terminal reaches the launcher alone, which stops the runs), die
  // with the launcher (SIGTERM lets the run write its checkpoint), one thread, output to the log.
  if (own_group) setpgid(0, 0);
  if (die_with_parent) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(143);
  }
  signal(SIGINT, SIG_DFL);
  signal(SIGTERM, SIG_DFL);
  const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (fd >= 0) {
    dup2(fd, STDOUT_FILENO);
    dup2(fd, STDERR_FILENO);
    close(fd);
  }
  setenv("OMP_NUM_THREADS", "1", 1);
  setenv("OPENBLAS_NUM_THREADS", "1", 1);
  unsetenv("MSOL_INJECT_WRITE_FAILURE");
  exec_child(args);
}

void exec_child(const std::vector<std::string>& args) {
  const int devnull = open("/dev/null", O_RDONLY);
  if (devnull >= 0) dup2(devnull, STDIN_FILENO);
  std::vector<char*> argv;
  for (const auto& s : args) argv.push_back(const_cast<char*>(s.c_str()));
  argv.push_back(nullptr);
  execvp(argv[0], argv.data());
  std::fprintf(stderr, "cannot run %s: %s\n", argv[0], std::strerror(errno));
  _exit(127);
}

std::string exit_text(int status) {
  if (WIFEXITED(status)) return fmt::format("exit {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return fmt::format("killed by signal {}", WTERMSIG(status));
  return "stopped";
}

fs::path log_file(const Plan& plan, const PlannedRun& run) {
  return plan.options.out / "logs" / fmt::format("{}-seed{}.log", run.id, run.seed);
}

std::string last_line(const fs::path& file) {
  std::ifstream f(file, std::ios::binary);
  if (!f) return {};
  f.seekg(0, std::ios::end);
  const std::streamoff size = f.tellg();
  const std::streamoff from = std::max<std::streamoff>(0, size - 8192);
  f.seekg(from);
  std::string tail((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::istringstream lines(tail);
  std::string line, last;
  while (std::getline(lines, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto cr = line.rfind('\r');  // a progress line rewritten in place: its final state
    if (cr != std::string::npos) line = line.substr(cr + 1);
    if (!line.empty()) last = line;
  }
  return last;
}

RunProgress read_progress(const fs::path& run_dir) {
  RunProgress p;
  std::ifstream f(run_dir / "metrics.csv");
  std::string header;
  if (!f || !std::getline(f, header)) return p;
  const std::string row = last_line(run_dir / "metrics.csv");
  if (row == header) return p;
  std::vector<std::string> names, cells;
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    std::stringstream ss(s);
    std::string c;
    while (std::getline(ss, c, ',')) out.push_back(c);
    return out;
  };
  names = split(header);
  cells = split(row);
  for (size_t i = 0; i < names.size() && i < cells.size(); ++i) {
    if (names[i] == "phase") p.phase = cells[i];
    if (names[i] == "frames_per_task") p.frames_per_task = std::atoll(cells[i].c_str());
  }
  return p;
}

double predict_wall_seconds(const Plan& plan, const std::vector<double>& seconds, int jobs) {
  const size_t n = plan.runs.size();
  std::vector<double> end(n, -1.0);  // finish time of started runs
  std::vector<bool> started(n, false);
  for (size_t i = 0; i < n; ++i)
    if (plan.runs[i].state == RunState::Finished) started[i] = true, end[i] = 0.0;
  std::vector<double> slots(size_t(std::max(1, jobs)), 0.0);  // when each slot is free
  for (;;) {
    // The slot that frees first takes the first run whose dependency has ended by then (or the earliest to end).
    auto slot = std::min_element(slots.begin(), slots.end());
    size_t pick = n;
    double start = 0.0;
    for (size_t i = 0; i < n; ++i) {
      if (started[i]) continue;
      const int dep = plan.runs[i].depends_on;
      const double ready = dep < 0 ? 0.0 : end[size_t(dep)];
      if (ready < 0.0) continue;  // its dependency has not been scheduled yet
      const double s = std::max(*slot, ready);
      if (pick == n || s < start) pick = i, start = s;
      if (s <= *slot) break;
    }
    if (pick == n) break;
    started[pick] = true;
    end[pick] = start + seconds[pick];
    *slot = end[pick];
  }
  return slots.empty() ? 0.0 : *std::max_element(slots.begin(), slots.end());
}

namespace {

// The launch's runs while it goes: which wait, run, are done, failed, or cannot run (their dependency failed),
// the children running them, and the lines it prints between progress updates.
using Note = std::function<void(const std::string&)>;

class RunPool {
 public:
  enum class Slot { Waiting, Running, Done, Failed, Blocked };

  RunPool(Plan& plan, const LaunchOptions& options) : plan_(plan), options_(options), slot_(plan.runs.size()) {
    for (size_t i = 0; i < slot_.size(); ++i) {
      total_ += plan.runs[i].frames();
      slot_[i] = Slot::Waiting;
      if (plan.runs[i].state == RunState::Finished) {
        slot_[i] = Slot::Done;
        ++result_.skipped;
        ++finished_;
      }
      done_at_start_ += done_frames(plan.runs[i]);
    }
  }
  int64_t frames_to_run() const { return total_ - done_at_start_; }
  bool idle() const { return running_.empty(); }

  // Every child is asked to stop at its next update (each writes a checkpoint).
  void stop(int signal, const Note& note) {
    stopping_ = true;
    result_.signal = signal;
    note(fmt::format("msol experiment: signal {}: stopping {} running run(s) at their next update", signal,
                     running_.size()));
    for (const auto& [pid, i] : running_) kill(pid, SIGTERM);
  }
  bool stopping() const { return stopping_; }

  // Starts runs whose dependency has finished, in plan order, while there are free jobs.
  void start_ready(const Note& note) {
    while (!stopping_ && int(running_.size()) < options_.jobs) {
      const size_t next = next_ready();
      if (next == slot_.size()) return;
      PlannedRun& r = plan_.runs[next];
      // The run's lock, inherited by its `msol train`: a Slurm element or a process started by hand that runs it
      // already keeps this launch out of its directory.
      std::optional<FileLock> lock = FileLock::try_take(run_lock_file(r.dir), holder_text("msol train of " + r.label()), true);
      if (!lock) {
        fail(next, fmt::format("{}: is being run by another process ({}); wait for it to end, then launch again",
                               r.label(), lock_holder(run_lock_file(r.dir))), note);
        continue;
      }
      if (r.state == RunState::NotStarted && fs::exists(r.dir) && fs::is_empty(r.dir)) fs::remove(r.dir);
      const fs::path from = r.depends_on >= 0 ? plan_.runs[size_t(r.depends_on)].dir : fs::path();
      const pid_t pid = spawn_run(train_args(r, from, options_.msol_binary), log_file(plan_, r), true, true);
      lock->release();  // the child holds it now
      running_[pid] = next;
      slot_[next] = Slot::Running;
      record_status(plan_, r, {"running", "", this_host(), int64_t(pid), "", process_start_time(pid)});
    }
  }

  // After an error of the launch itself: every child is stopped (SIGTERM: each writes a checkpoint) and waited
  // for, so that none runs on unsupervised, and recorded interrupted.
  void abandon() noexcept {
    stopping_ = true;
    for (const auto& [pid, i] : running_) kill(pid, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!running_.empty()) {
      int status = 0;
      const pid_t pid = waitpid(-1, &status, WNOHANG);
      if (pid > 0 && running_.count(pid)) {
        const size_t i = running_.at(pid);
        running_.erase(pid);
        try {
          record_status(plan_, plan_.runs[i], {"interrupted", "", this_host(), 0, exit_text(status), 0});
        } catch (const std::exception&) {  // the error being handled may be this very write
        }
        continue;
      }
      if (pid < 0 && errno == ECHILD) break;
      if (std::chrono::steady_clock::now() > deadline)
        for (const auto& [p, i] : running_) kill(p, SIGKILL);
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }

  // A child that ended: finished (with its summary), interrupted by the launch's stop, or failed.
  bool reap(pid_t pid, int status, const Note& note) {
    if (!running_.count(pid)) return false;
    const size_t i = running_.at(pid);
    running_.erase(pid);
    PlannedRun& r = plan_.runs[i];
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0 && fs::exists(r.dir / "summary.json")) {
      r.state = RunState::Finished;
      slot_[i] = Slot::Done;
      ++result_.finished;
      ++finished_;
      record_status(plan_, r, {"finished", "", this_host(), 0, "", 0});
      note(fmt::format("msol experiment: {} finished ({}/{} runs)", r.label(), finished_, slot_.size()));
    } else if (stopping_) {
      r.state = fs::exists(r.dir / "config.toml") ? RunState::Interrupted : RunState::NotStarted;
      slot_[i] = Slot::Blocked;
      record_status(plan_, r, {"interrupted", "", this_host(), 0, exit_text(status), 0});
    } else {
      fail(i, fmt::format("{}: {}: {} (log: {})", r.label(), exit_text(status), last_line(log_file(plan_, r)),
                          log_file(plan_, r).string()), note);
    }
    return true;
  }

  void update(io::Progress& progress) const {
    int64_t done = 0;
    for (const auto& r : plan_.runs) done += done_frames(r);
    progress.update(double(done - done_at_start_), {{"runs", fmt::format("{}/{}", finished_, slot_.size())},
                                                    {"running", std::to_string(running_.size())}});
  }

  LaunchResult result() {
    for (const Slot s : slot_)
      if (s == Slot::Blocked || s == Slot::Waiting) ++result_.not_run;
    return result_;
  }

 private:
  void fail(size_t i, const std::string& why, const Note& note) {
    slot_[i] = Slot::Failed;
    ++result_.failed;
    result_.failures.push_back(why);
    record_status(plan_, plan_.runs[i], {"failed", "", this_host(), 0, why, 0});
    note("msol experiment: failed: " + why);
  }

  // The first waiting run whose dependency is done; a run whose dependency failed is blocked on the way.
  size_t next_ready() {
    for (size_t i = 0; i < slot_.size(); ++i) {
      if (slot_[i] != Slot::Waiting) continue;
      const int dep = plan_.runs[i].depends_on;
      if (dep >= 0 && (slot_[size_t(dep)] == Slot::Failed || slot_[size_t(dep)] == Slot::Blocked)) {
        slot_[i] = Slot::Blocked;
        continue;
      }
      if (dep < 0 || slot_[size_t(dep)] == Slot::Done) return i;
    }
    return slot_.size();
  }

  Plan& plan_;
  const LaunchOptions& options_;
  std::vector<Slot> slot_;
  std::map<pid_t, size_t> running_;
  LaunchResult result_;
  int64_t total_ = 0, done_at_start_ = 0;
  size_t finished_ = 0;
  bool stopping_ = false;
};

}  // namespace

namespace {

// Starts, reaps and stops the pool's children until every run has ended or the launch was stopped.
void supervise(RunPool& pool, io::Progress& progress, const io::StopSignals& signals, const Note& note) {
  for (;;) {
    if (signals.pending() && !pool.stopping()) pool.stop(signals.pending(), note);
    pool.start_ready(note);
    if (pool.idle()) break;
    int status = 0;
    const pid_t pid = waitpid(-1, &status, WNOHANG);
    if (pid > 0 && pool.reap(pid, status, note)) continue;
    if (pid < 0 && errno == ECHILD) break;
    pool.update(progress);
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
}

}  // namespace

LaunchResult launch(Plan& plan, const LaunchOptions& options) {
  // Inherited by the children: a re-launch after a crash waits for runs that are still writing their checkpoints.
  const FileLock lock = FileLock::take(output_lock_file(plan.options.out), holder_text("msol experiment (local launch)"),
                                       true, 120.0, options.out, "wait for it or use another --out");
  // Runs of a Slurm submission into the same folder (the local launch's own runs are kept apart by the lock).
  if (const auto queue = slurm_queue()) refuse_live_runs(live_runs(plan, queue), "launch again");
  refresh_states(plan);  // runs of an earlier launch may have ended (or started) while this one waited for the lock
  write_planned_configs(plan);
  fs::create_directories(plan.options.out / "logs");
  RunPool pool(plan, options);
  const io::StopSignals signals;  // a second Ctrl-C ends the launch at once (and its runs, through PDEATHSIG)
  io::Progress progress("experiment", double(pool.frames_to_run()), options.out,
                        io::ProgressOptions{options.quiet ? io::ProgressMode::Plain : io::ProgressMode::Auto, {}, 0});
  const Note note = [&](const std::string& line) {
    if (progress.live()) std::fprintf(options.out, "\r\033[K");
    std::fprintf(options.out, "%s\n", line.c_str());
    std::fflush(options.out);
  };
  try {
    supervise(pool, progress, signals, note);
  } catch (...) {
    pool.abandon();
    throw;
  }
  const LaunchResult result = pool.result();
  if (!result.signal) progress.finish();
  return result;
}

}  // namespace msol::exp
