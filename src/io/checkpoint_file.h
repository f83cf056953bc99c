// The one checkpoint file format: a versioned, checksummed envelope around an opaque payload (a torch
// archive) with a kind string and JSON metadata, written atomically, and the <prefix>-<step>.ckpt naming that
// periodic checkpoints use. No torch here: models serialise themselves into the payload.
//
// Layout (version 1, integers little-endian):
//   "MSOLCKPT"          8 bytes of magic
//   version             uint32, kCheckpointFormatVersion
//   kind length, kind   uint64, then that many bytes (at most kMaxCheckpointKindBytes)
//   meta length, meta   uint64, then that many bytes of JSON text
//   payload length, payload   uint64, then that many bytes
//   crc32               uint32, zlib CRC-32 of every byte before it
// Every later version keeps the magic, the version field and the trailing CRC-32 of everything before it.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "io/fs.h"

namespace msol::io {

inline constexpr uint32_t kCheckpointFormatVersion = 1;
inline constexpr uint64_t kMaxCheckpointKindBytes = 256;
inline constexpr uint64_t kMaxCheckpointMetaBytes = uint64_t(256) << 20;

// A checkpoint could not be read or written; one line naming the file, what is wrong and where.
struct CheckpointError : IoError {
  using IoError::IoError;
};

struct CheckpointBlob {
  std::string kind;     // what the payload is, e.g. "msol-agent"; the reader checks it before loading
  nlohmann::json meta;  // small structured facts: step, config, versions
  std::string payload;  // opaque bytes
};

// The file bytes of a blob. Throws CheckpointError for a kind over kMaxCheckpointKindBytes or meta that
// cannot be written as JSON (invalid UTF-8).
std::string serialize_checkpoint(const CheckpointBlob& blob);
// Parses file bytes; source names them in messages. Never trusts a length before checking it against the
// bytes that are actually there.
CheckpointBlob read_checkpoint_bytes(std::string_view bytes, const std::string& source = "<memory>");

// Writes the checkpoint so that a crash leaves either the old file or the complete new one (fs.h).
void write_checkpoint_atomic(const std::string& path, const CheckpointBlob& blob);
CheckpointBlob read_checkpoint(const std::string& path);

// "<prefix>-<step, 10 digits zero-padded>.ckpt"; throws std::invalid_argument for a negative step or a
// prefix that is empty or contains '/'.
std::string checkpoint_file_name(const std::string& prefix, int64_t step);
// The step of a file named by checkpoint_file_name with this prefix, or nullopt.
std::optional<int64_t> checkpoint_step(std::string_view file_name, std::string_view prefix);
// Paths (dir/name) of the checkpoints of prefix in dir, by increasing step; empty if dir does not exist.
std::vector<std::string> list_checkpoints(const std::string& dir, const std::string& prefix);
// Deletes all but the keep_last_k latest checkpoints of prefix in dir. keep_last_k must be at least 1
// (std::invalid_argument otherwise), so that pruning never removes the only checkpoint.
void prune_checkpoints(const std::string& dir, const std::string& prefix, size_t keep_last_k);

}  // namespace msol::io
