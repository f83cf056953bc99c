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

}  // namespace msol::io
