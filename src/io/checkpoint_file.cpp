// Checkpoint envelope encoding and defensive decoding, and the periodic-checkpoint file naming.
#include "io/checkpoint_file.h"

#include <fmt/format.h>
#include <zlib.h>

#include <algorithm>
#include <filesystem>
#include <stdexcept>
#include <utility>

namespace msol::io {
namespace {

constexpr std::string_view kMagic = "MSOLCKPT";
constexpr std::string_view kExtension = ".ckpt";
constexpr size_t kStepDigits = 10;
constexpr size_t kMaxStepDigits = 18;  // fits int64_t

uint32_t crc32_of(std::string_view bytes) {
  return uint32_t(crc32_z(0L, reinterpret_cast<const Bytef*>(bytes.data()), bytes.size()));
}

void put_le(std::string& out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(char((v >> (8 * i)) & 0xFF));
}

uint64_t get_le(std::string_view in, size_t pos, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= uint64_t(static_cast<unsigned char>(in[pos + size_t(i)])) << (8 * i);
  return v;
}

// Walks the bytes part by part; every length is checked against what is left before it is used.
class Reader {
 public:
  Reader(std::string_view bytes, const std::string& source) : bytes_(bytes), source_(source) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw CheckpointError(fmt::format("checkpoint '{}': {}", source_, what));
  }
  size_t remaining() const { return bytes_.size() - pos_; }
  size_t pos() const { return pos_; }

  uint64_t fixed(int width, std::string_view part) {
    if (remaining() < size_t(width))
      fail(fmt::format("truncated in the {} ({} of {} bytes present, file is {} bytes)", part, remaining(), width,
                       bytes_.size()));
    const uint64_t v = get_le(bytes_, pos_, width);
    pos_ += size_t(width);
    return v;
  }

  std::string_view sized(std::string_view part, uint64_t max_length) {
    const uint64_t length = fixed(8, fmt::format("{} length", part));
    if (length > max_length)
      fail(fmt::format("implausible {} length {} (at most {}); the header is corrupt", part, length, max_length));
    if (length > remaining())
      fail(fmt::format("truncated in the {} ({} bytes declared, {} present)", part, length, remaining()));
    const std::string_view v = bytes_.substr(pos_, size_t(length));
    pos_ += size_t(length);
    return v;
  }

 private:
  std::string_view bytes_;
  const std::string& source_;
  size_t pos_ = 0;
};

bool stored_crc_matches(std::string_view bytes) {
  if (bytes.size() < 4) return false;
  return uint32_t(get_le(bytes, bytes.size() - 4, 4)) == crc32_of(bytes.substr(0, bytes.size() - 4));
}

std::string meta_text(const nlohmann::json& meta) {
  try {
    return meta.dump();
  } catch (const nlohmann::json::exception& e) {
    throw CheckpointError(fmt::format("checkpoint meta cannot be written as JSON: {}", e.what()));
  }
}

}  // namespace

std::string serialize_checkpoint(const CheckpointBlob& blob) {
  if (blob.kind.size() > kMaxCheckpointKindBytes)
    throw CheckpointError(
        fmt::format("checkpoint kind is {} bytes (at most {})", blob.kind.size(), kMaxCheckpointKindBytes));
  const std::string meta = meta_text(blob.meta);
  if (meta.size() > kMaxCheckpointMetaBytes)
    throw CheckpointError(
        fmt::format("checkpoint meta is {} bytes (at most {})", meta.size(), kMaxCheckpointMetaBytes));

  std::string out;
  out.reserve(kMagic.size() + 4 + 3 * 8 + blob.kind.size() + meta.size() + blob.payload.size() + 4);
  out += kMagic;
  put_le(out, kCheckpointFormatVersion, 4);
  for (const std::string* part : {&blob.kind, &meta, &blob.payload}) {
    put_le(out, part->size(), 8);
    out += *part;
  }
  put_le(out, crc32_of(out), 4);
  return out;
}

CheckpointBlob read_checkpoint_bytes(std::string_view bytes, const std::string& source) {
  Reader in(bytes, source);
  const std::string_view head = bytes.substr(0, kMagic.size());
  if (head != kMagic.substr(0, head.size())) in.fail("not a msol checkpoint (bad magic bytes)");
  if (head.size() < kMagic.size())
    in.fail(fmt::format("truncated in the magic ({} of {} bytes present)", head.size(), kMagic.size()));
  in.fixed(int(kMagic.size()), "magic");

  const auto version = uint32_t(in.fixed(4, "format version"));
  if (version != kCheckpointFormatVersion) {
    // Every version ends in the CRC of the rest, so a valid one tells a newer file from a damaged field.
    if (stored_crc_matches(bytes))
      in.fail(fmt::format("unsupported format version {} (this build reads version {}); it was written by a newer msol",
                          version, kCheckpointFormatVersion));
    in.fail(fmt::format(
        "corrupt: format version field reads {} (this build reads version {}) and the checksum does not match", version,
        kCheckpointFormatVersion));
  }

  const std::string_view kind = in.sized("kind", kMaxCheckpointKindBytes);
  const std::string_view meta = in.sized("meta", kMaxCheckpointMetaBytes);
  const std::string_view payload = in.sized("payload", uint64_t(-1));
  const size_t body_end = in.pos();
  const auto stored = uint32_t(in.fixed(4, "checksum"));
  if (in.remaining() != 0)
    in.fail(fmt::format("corrupt: {} unexpected bytes after the checksum (a length field is damaged)", in.remaining()));
  const uint32_t computed = crc32_of(bytes.substr(0, body_end));
  if (stored != computed)
    in.fail(fmt::format("checksum mismatch (stored {:08x}, computed {:08x}): the file is corrupted", stored, computed));

  CheckpointBlob blob;
  blob.kind = std::string(kind);
  blob.meta = nlohmann::json::parse(meta, nullptr, /*allow_exceptions=*/false);
  if (blob.meta.is_discarded()) in.fail("meta is not valid JSON");
  blob.payload = std::string(payload);
  return blob;
}

void write_checkpoint_atomic(const std::string& path, const CheckpointBlob& blob) {
  const std::string bytes = serialize_checkpoint(blob);
  try {
    write_file_atomic(path, bytes);
  } catch (const IoError& e) {
    throw CheckpointError(fmt::format("checkpoint: {}", e.what()));
  }
}

CheckpointBlob read_checkpoint(const std::string& path) {
  std::string bytes;
  try {
    bytes = read_file(path, "checkpoint");
  } catch (const IoError& e) {
    throw CheckpointError(e.what());
  }
  return read_checkpoint_bytes(bytes, path);
}

std::string checkpoint_file_name(const std::string& prefix, int64_t step) {
  if (prefix.empty() || prefix.find('/') != std::string::npos)
    throw std::invalid_argument(fmt::format("checkpoint prefix '{}' must be non-empty and contain no '/'", prefix));
  if (step < 0) throw std::invalid_argument(fmt::format("checkpoint step {} is negative", step));
  return fmt::format("{}-{:0{}}{}", prefix, step, kStepDigits, kExtension);
}

std::optional<int64_t> checkpoint_step(std::string_view file_name, std::string_view prefix) {
  const size_t head = prefix.size() + 1;
  if (file_name.size() < head + kExtension.size()) return std::nullopt;
  if (file_name.substr(0, prefix.size()) != prefix || file_name[prefix.size()] != '-') return std::nullopt;
  if (file_name.substr(file_name.size() - kExtension.size()) != kExtension) return std::nullopt;
  const std::string_view digits = file_name.substr(head, file_name.size() - head - kExtension.size());
  if (digits.size() < kStepDigits || digits.size() > kMaxStepDigits) return std::nullopt;
  int64_t step = 0;
  for (const char c : digits) {
    if (c < '0' || c > '9') return std::nullopt;
    step = step * 10 + (c - '0');
  }
  return step;
}

std::vector<std::string> list_checkpoints(const std::string& dir, const std::string& prefix) {
  std::vector<std::pair<int64_t, std::string>> found;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    const std::string name = it->path().filename().string();
    if (const auto step = checkpoint_step(name, prefix)) found.emplace_back(*step, it->path().string());
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> paths;
  for (auto& f : found) paths.push_back(std::move(f.second));
  return paths;
}

void prune_checkpoints(const std::string& dir, const std::string& prefix, size_t keep_last_k) {
  if (keep_last_k == 0) throw std::invalid_argument("prune_checkpoints: keep_last_k must be at least 1");
  const std::vector<std::string> paths = list_checkpoints(dir, prefix);
  if (paths.size() <= keep_last_k) return;
  for (size_t i = 0; i + keep_last_k < paths.size(); ++i) {
    std::error_code ec;
    if (!std::filesystem::remove(paths[i], ec) && ec)
      throw CheckpointError(fmt::format("cannot remove old checkpoint '{}': {}", paths[i], ec.message()));
  }
}

}  // namespace msol::io
