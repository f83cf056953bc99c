// Whole-file reads and atomic replacement (POSIX: open, write, fsync, rename, fsync of the directory).
#include "io/fs.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>

namespace msol::io {
namespace {

std::string errno_message(int err) { return std::error_code(err, std::generic_category()).message(); }

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

// Owns a file descriptor; the temporary file of an unfinished atomic write is removed with it.
class TempFile {
 public:
  TempFile(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  ~TempFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!committed_) ::unlink(path_.c_str());
  }
  int fd() const { return fd_; }
  // Closes the descriptor, reporting the error close() may carry for delayed writes (e.g. NFS, quota).
  int close() {
    const int rc = ::close(fd_);
    fd_ = -1;
    return rc;
  }
  void commit() { committed_ = true; }

 private:
  std::string path_;
  int fd_ = -1;
  bool committed_ = false;
};

struct InjectedFailure {
  std::string part;
  int skip = 0;
  bool from_environment_read = false;
};

InjectedFailure& injected() {
  static InjectedFailure f;
  if (!f.from_environment_read) {
    f.from_environment_read = true;
    if (const char* spec = std::getenv("MSOL_INJECT_WRITE_FAILURE")) {
      const std::string s(spec);
      const size_t colon = s.rfind(':');
      f.part = colon == std::string::npos ? s : s.substr(0, colon);
      f.skip = colon == std::string::npos ? 0 : std::atoi(s.c_str() + colon + 1);
    }
  }
  return f;
}

}  // namespace

void inject_write_failure(const std::string& path_part, int skip) {
  InjectedFailure& f = injected();
  f.part = path_part;
  f.skip = skip;
}

bool write_failure_injected(const std::string& path) {
  InjectedFailure& f = injected();
  if (f.part.empty() || path.find(f.part) == std::string::npos) return false;
  if (f.skip > 0) {
    --f.skip;
    return false;
  }
  return true;
}

std::string read_file(const std::string& path, std::string_view what, uint64_t max_bytes) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) throw IoError(fmt::format("{} '{}' not found", what, path));
  if (std::filesystem::is_directory(status)) throw IoError(fmt::format("{} '{}' is a directory", what, path));
  if (!std::filesystem::is_regular_file(status))
    throw IoError(fmt::format("{} '{}' is not a regular file", what, path));

  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "rb"));
  if (!file) throw IoError(fmt::format("cannot open {} '{}': {}", what, path, errno_message(errno)));
  std::string bytes;
  const uint64_t size_hint = std::filesystem::file_size(path, ec);
  if (!ec) bytes.reserve(size_t(std::min(size_hint, max_bytes)));
  char buffer[1 << 16];
  for (;;) {
    const size_t n = std::fread(buffer, 1, sizeof buffer, file.get());
    if (n > 0) {
      if (bytes.size() + n > max_bytes)
        throw IoError(fmt::format("{} '{}' is too large (over {} bytes)", what, path, max_bytes));
      bytes.append(buffer, n);
    }
    if (n < sizeof buffer) {
      if (std::ferror(file.get()))
        throw IoError(fmt::format("cannot read {} '{}': {}", what, path, errno_message(errno)));
      break;
    }
  }
  return bytes;
}

void write_file_atomic(const std::string& path, std::string_view bytes) {
  static std::atomic<uint64_t> counter{0};
  // pid and counter keep concurrent writers (processes and threads) from sharing a temporary file.
  if (write_failure_injected(path))
    throw IoError(fmt::format("cannot write '{}': {} (injected for testing; the old file is untouched)", path,
                              errno_message(ENOSPC)));
  const std::string tmp_path = fmt::format("{}.tmp.{}.{}", path, long(::getpid()), counter++);
  const int fd = ::open(tmp_path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0)
    throw IoError(fmt::format("cannot write '{}' (creating its temporary file): {}", path, errno_message(errno)));
  TempFile tmp(tmp_path, fd);

  size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(tmp.fd(), bytes.data() + written, bytes.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw IoError(fmt::format("cannot write '{}': {} (after {} of {} bytes; the old file is untouched)", path,
                                errno_message(errno), written, bytes.size()));
    }
    written += size_t(n);
  }
  if (::fsync(tmp.fd()) != 0)
    throw IoError(fmt::format("cannot write '{}': fsync failed: {}", path, errno_message(errno)));
  if (tmp.close() != 0) throw IoError(fmt::format("cannot write '{}': {}", path, errno_message(errno)));
  if (::rename(tmp_path.c_str(), path.c_str()) != 0)
    throw IoError(fmt::format("cannot replace '{}': {}", path, errno_message(errno)));
  tmp.commit();

  // Makes the rename itself durable. Best effort: the new file is already in place, and some filesystems
  // refuse fsync on a directory, which must not turn a successful write into a reported failure.
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  const std::string dir = parent.empty() ? std::string(".") : parent.string();
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
}

}  // namespace msol::io
