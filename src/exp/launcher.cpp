// The local launcher: a pool of `msol train` child processes over a plan; see launcher.h.
#include "exp/launcher.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <thread>

#include "exp/slurm.h"
#include "exp/status.h"
#include "io/progress.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

volatile std::sig_atomic_t g_stop_signal = 0;
void on_stop(int sig) { g_stop_signal = sig; }

// SIGINT and SIGTERM set g_stop_signal while alive; the previous handlers come back afterwards.
struct StopHandlers {
  struct sigaction old_int {}, old_term {};
  StopHandlers() {
    g_stop_signal = 0;
    struct sigaction sa {};
    sa.sa_handler = on_stop;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int);
    sigaction(SIGTERM, &sa, &old_term);
  }
  ~StopHandlers() {
    sigaction(SIGINT, &old_int, nullptr);
    sigaction(SIGTERM, &old_term, nullptr);
  }
};

int64_t done_frames(const PlannedRun& r) {
  if (r.state == RunState::Finished) return r.frames();
  if (!fs::exists(r.dir)) return 0;
  const RunProgress p = read_progress(r.dir);
  if (p.phase == "train" && r.train) return p.frames_per_task * r.train->tasks;
  if (p.phase == "transfer" && r.transfer)
    return (r.train ? r.train->frames() : 0) + p.frames_per_task * r.transfer->tasks;
  return 0;
}

// Holds OUT/.lock for the launch. The descriptor is inherited by the children, so the lock lasts until the last
// of them has exited: a re-launch after a crash waits for runs that are still writing their checkpoints.
class OutputLock {
 public:
  explicit OutputLock(const fs::path& out, std::FILE* log) {
    fs::create_directories(out);
    const fs::path file = out / ".lock";
    fd_ = open(file.c_str(), O_RDWR | O_CREAT, 0644);
    if (fd_ < 0) throw std::runtime_error(fmt::format("{}: cannot be opened: {}", file.string(), std::strerror(errno)));
    bool told = false;
    for (int waited = 0; flock(fd_, LOCK_EX | LOCK_NB) != 0; ++waited) {
      if (waited >= 1200) {
        close(fd_);
        throw std::runtime_error(fmt::format("{} is in use by another msol experiment (or its runs are still running); "
                                             "wait for it or use another --out", out.string()));
      }
      if (!told) {
        std::fprintf(log, "msol experiment: waiting for the runs of another launch in %s to stop...\n", out.c_str());
        told = true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  ~OutputLock() { close(fd_); }
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;

 private:
  int fd_ = -1;
};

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

pid_t spawn_run(const std::vector<std::string>& args, const fs::path& log, bool die_with_parent) {
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(fmt::format("fork failed: {}", std::strerror(errno)));
  if (pid > 0) return pid;
  // Child: die with the launcher (SIGTERM lets the run write its checkpoint), one thread, output to the log.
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
  void stop(int signal, const std::function<void(const std::string&)>& note) {
    stopping_ = true;
    result_.signal = signal;
    note(fmt::format("msol experiment: signal {}: stopping {} running run(s) at their next update", signal,
                     running_.size()));
    for (const auto& [pid, i] : running_) kill(pid, SIGTERM);
  }
  bool stopping() const { return stopping_; }

  // Starts runs whose dependency has finished, in plan order, while there are free jobs.
  void start_ready() {
    while (!stopping_ && int(running_.size()) < options_.jobs) {
      const size_t next = next_ready();
      if (next == slot_.size()) return;
      PlannedRun& r = plan_.runs[next];
      if (r.state == RunState::NotStarted && fs::exists(r.dir) && fs::is_empty(r.dir)) fs::remove(r.dir);
      const fs::path from = r.depends_on >= 0 ? plan_.runs[size_t(r.depends_on)].dir : fs::path();
      const pid_t pid = spawn_run(train_args(r, from, options_.msol_binary), log_file(plan_, r), true);
      running_[pid] = next;
      record_status(plan_, r, {"running", "", this_host(), int64_t(pid), ""});
      slot_[next] = Slot::Running;
    }
  }

  // A child that ended: finished (with its summary), interrupted by the launch's stop, or failed.
  bool reap(pid_t pid, int status, const std::function<void(const std::string&)>& note) {
    if (!running_.count(pid)) return false;
    const size_t i = running_.at(pid);
    running_.erase(pid);
    PlannedRun& r = plan_.runs[i];
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0 && fs::exists(r.dir / "summary.json")) {
      r.state = RunState::Finished;
      slot_[i] = Slot::Done;
      ++result_.finished;
      ++finished_;
      record_status(plan_, r, {"finished", "", this_host(), 0, ""});
      note(fmt::format("msol experiment: {} finished ({}/{} runs)", r.label(), finished_, slot_.size()));
    } else if (stopping_) {
      r.state = fs::exists(r.dir / "config.toml") ? RunState::Interrupted : RunState::NotStarted;
      slot_[i] = Slot::Blocked;
      record_status(plan_, r, {"interrupted", "", this_host(), 0, exit_text(status)});
    } else {
      slot_[i] = Slot::Failed;
      ++result_.failed;
      const std::string why = fmt::format("{}: {}: {} (log: {})", r.label(), exit_text(status),
                                          last_line(log_file(plan_, r)), log_file(plan_, r).string());
      result_.failures.push_back(why);
      record_status(plan_, r, {"failed", "", this_host(), 0, why});
      note("msol experiment: failed: " + why);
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

LaunchResult launch(Plan& plan, const LaunchOptions& options) {
  const OutputLock lock(plan.options.out, options.out);
  // Runs of a Slurm submission into the same folder (the local launch's own runs are kept apart by the lock).
  if (const auto queue = slurm_queue()) refuse_live_runs(live_runs(plan, queue), "launch again");
  refresh_states(plan);  // runs of an earlier launch may have ended while this one waited for the lock
  write_planned_configs(plan);
  fs::create_directories(plan.options.out / "logs");
  RunPool pool(plan, options);
  StopHandlers handlers;
  io::Progress progress("experiment", double(pool.frames_to_run()), options.out,
                        io::ProgressOptions{options.quiet ? io::ProgressMode::Plain : io::ProgressMode::Auto, {}, 0});
  const auto note = [&](const std::string& line) {
    if (progress.live()) std::fprintf(options.out, "\r\033[K");
    std::fprintf(options.out, "%s\n", line.c_str());
    std::fflush(options.out);
  };
  for (;;) {
    if (g_stop_signal && !pool.stopping()) pool.stop(int(g_stop_signal), note);
    pool.start_ready();
    if (pool.idle()) break;
    int status = 0;
    const pid_t pid = waitpid(-1, &status, WNOHANG);
    if (pid > 0 && pool.reap(pid, status, note)) continue;
    if (pid < 0 && errno == ECHILD) break;
    pool.update(progress);
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  const LaunchResult result = pool.result();
  if (!result.signal) progress.finish();
  return result;
}

}  // namespace msol::exp
