// Who may write where in an experiment's output: OUT/.lock, held by a local launch (and inherited by its runs) or
// by one Slurm submission while it submits, and one lock per run (OUT/locks/<id>-seed<S>.lock), taken by the
// process that starts the run and inherited by its `msol train`, so that no run directory has two writers.
#pragma once

#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

namespace msol::exp {

// An exclusive flock on a file, released when the last process holding its descriptor closes it.
class FileLock {
 public:
  // Takes the lock if it is free and writes `holder` into the file; nullopt if another process holds it.
  // `inherit`: the descriptor survives exec, so that children keep the lock after the taker has gone.
  static std::optional<FileLock> try_take(const std::filesystem::path& file, const std::string& holder, bool inherit);
  // Waits up to `wait_seconds` (saying so once on `log`), then throws a std::runtime_error naming the holder
  // and `advice`.
  static FileLock take(const std::filesystem::path& file, const std::string& holder, bool inherit, double wait_seconds,
                       std::FILE* log, const std::string& advice);
  FileLock(FileLock&& other) noexcept;
  FileLock& operator=(FileLock&& other) noexcept;
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock();
  void release();  // this process's descriptor; children that inherited it keep the lock
 private:
  explicit FileLock(int fd) : fd_(fd) {}
  int fd_ = -1;
};

// What the holder of a lock file wrote ("pid 123 on node1: ..."), "" if nothing.
std::string lock_holder(const std::filesystem::path& file);
// "pid <pid> on <host>: <what>": what a lock's holder writes into it.
std::string holder_text(const std::string& what);

// OUT/.lock, held while a launch or a submission writes into OUT.
std::filesystem::path output_lock_file(const std::filesystem::path& out);
// OUT/locks/<id>-seed<S>.lock of a run directory OUT/runs/<id>/seed<S>.
std::filesystem::path run_lock_file(const std::filesystem::path& run_dir);

}  // namespace msol::exp
