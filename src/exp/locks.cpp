// flock-based locks on an experiment's output and its runs; see locks.h.
#include "exp/locks.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <thread>

#include "exp/status.h"

namespace msol::exp {
namespace fs = std::filesystem;

std::optional<FileLock> FileLock::try_take(const fs::path& file, const std::string& holder, bool inherit) {
  fs::create_directories(file.parent_path());
  const int fd = open(file.c_str(), O_RDWR | O_CREAT | (inherit ? 0 : O_CLOEXEC), 0644);
  if (fd < 0) throw std::runtime_error(fmt::format("{}: cannot be opened: {}", file.string(), std::strerror(errno)));
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    close(fd);
    return std::nullopt;
  }
  const std::string line = holder + "\n";
  if (ftruncate(fd, 0) != 0 || pwrite(fd, line.data(), line.size(), 0) != ssize_t(line.size())) {
    // The holder's line is only what a waiting process prints; the lock itself holds.
  }
  return FileLock(fd);
}

FileLock FileLock::take(const fs::path& file, const std::string& holder, bool inherit, double wait_seconds,
                        std::FILE* log, const std::string& advice) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_seconds);
  for (bool told = false;; told = true) {
    if (std::optional<FileLock> lock = try_take(file, holder, inherit)) return std::move(*lock);
    const std::string other = lock_holder(file);
    if (std::chrono::steady_clock::now() >= deadline)
      throw std::runtime_error(fmt::format("{} is held by {}; {}", file.string(), other.empty() ? "another process" : other,
                                           advice));
    if (!told && log) {
      std::fprintf(log, "msol experiment: waiting for %s (%s)...\n", file.c_str(),
                   other.empty() ? "another process" : other.c_str());
      std::fflush(log);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

FileLock::FileLock(FileLock&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }

FileLock& FileLock::operator=(FileLock&& other) noexcept {
  if (this != &other) {
    release();
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

FileLock::~FileLock() { release(); }

void FileLock::release() {
  if (fd_ >= 0) close(fd_);
  fd_ = -1;
}

std::string lock_holder(const fs::path& file) {
  std::ifstream f(file);
  std::string line;
  std::getline(f, line);
  return line;
}

std::string holder_text(const std::string& what) { return fmt::format("pid {} on {}: {}", getpid(), this_host(), what); }

fs::path output_lock_file(const fs::path& out) { return out / ".lock"; }

fs::path run_lock_file(const fs::path& run_dir) {
  const fs::path out = run_dir.parent_path().parent_path().parent_path();  // OUT/runs/<id>/seed<S>
  return out / "locks" / fmt::format("{}-{}.lock", run_dir.parent_path().filename().string(), run_dir.filename().string());
}

}  // namespace msol::exp
