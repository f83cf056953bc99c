// File helpers shared by the io layer: whole-file reads with clear errors, and atomic replacement so that a
// crash or a full disk leaves either the old file or the complete new one, never a torn mix.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

namespace msol::io {

// A file could not be read or written; the message is one line naming the path and the reason.
struct IoError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Reads a whole regular file. `what` names the file in messages ("config file" gives "config file 'x' not
// found"). Refuses files larger than max_bytes, so that a path to a device or a huge file cannot exhaust
// memory.
std::string read_file(const std::string& path, std::string_view what, uint64_t max_bytes = uint64_t(1) << 40);

// Replaces path with bytes: writes a temporary file in the same directory, fsyncs it, renames it over path
// and fsyncs the directory. On any failure the temporary file is removed, path is untouched and IoError
// is thrown.
void write_file_atomic(const std::string& path, std::string_view bytes);

// Testing seam for failed writes: after `skip` more writes to paths containing `path_part`, every such write
// fails as on a full disk (the atomic write before touching anything; a metrics row after half its bytes).
// An empty path_part turns it off. The environment variable MSOL_INJECT_WRITE_FAILURE="PART[:SKIP]" sets it
// for a whole process (e.g. the CLI in tests).
void inject_write_failure(const std::string& path_part, int skip = 0);
// Whether this write to `path` is to fail (counts the matching writes); throws nothing.
bool write_failure_injected(const std::string& path);

}  // namespace msol::io
