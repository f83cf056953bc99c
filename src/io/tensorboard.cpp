// TFRecord framing, CRC-32C and the hand-encoded Event / Summary / Value protobuf fields TensorBoard reads.
#include "io/tensorboard.h"

#include <fmt/format.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <system_error>

namespace msol::io {
namespace {

namespace fs = std::filesystem;
constexpr const char* kPrefix = "events.out.tfevents.";

const std::array<uint32_t, 256>& crc_table() {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0x82F63B78u ^ (c >> 1) : c >> 1;  // Castagnoli, reflected
      t[i] = c;
    }
    return t;
  }();
  return table;
}

void put_varint(std::string& out, uint64_t v) {
  while (v >= 0x80) {
    out.push_back(char(uint8_t(v) | 0x80));
    v >>= 7;
  }
  out.push_back(char(v));
}

template <class T>
void put_le(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));  // little-endian hosts only (x86-64, aarch64)
  out.append(b, sizeof(T));
}

void put_bytes_field(std::string& out, uint32_t field, std::string_view bytes) {
  put_varint(out, (uint64_t(field) << 3) | 2u);
  put_varint(out, bytes.size());
  out.append(bytes);
}

std::string event(double wall_time, int64_t step, uint32_t what_field, std::string_view what) {
  std::string e;
  put_varint(e, (1u << 3) | 1u);  // wall_time, fixed64
  put_le(e, wall_time);
  if (step != 0) {
    put_varint(e, 2u << 3);  // step, varint
    put_varint(e, uint64_t(step));
  }
  put_bytes_field(e, what_field, what);
  return e;
}

std::string errno_message(int err) { return std::error_code(err, std::generic_category()).message(); }

// A byte reader over one protobuf message or file; every read checks the bytes are there.
struct Cursor {
  std::string_view bytes;
  size_t at = 0;
  std::string source;
  bool done() const { return at >= bytes.size(); }
  [[noreturn]] void fail(const char* what) const {
    throw IoError(fmt::format("events file '{}': {} at byte {}", source, what, at));
  }
  uint64_t varint() {
    uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (done()) fail("varint cut short");
      const auto b = uint8_t(bytes[at++]);
      v |= uint64_t(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
    fail("varint too long");
  }
  std::string_view take(uint64_t n) {
    if (n > bytes.size() - at) fail("field runs past the end");
    const std::string_view s = bytes.substr(at, size_t(n));
    at += size_t(n);
    return s;
  }
  template <class T>
  T le() {
    T v;
    std::memcpy(&v, take(sizeof(T)).data(), sizeof(T));
    return v;
  }
  void skip(uint32_t wire) {
    if (wire == 0) varint();
    else if (wire == 1) take(8);
    else if (wire == 2) take(varint());
    else if (wire == 5) take(4);
    else fail("unknown wire type");
  }
};

struct Record {
  std::string data;
  int64_t step = 0;
  bool scalars = false;
};

std::pair<std::string, float> decode_value(std::string_view bytes, const std::string& source) {
  Cursor c{bytes, 0, source};
  std::pair<std::string, float> v{"", 0.0f};
  while (!c.done()) {
    const uint64_t key = c.varint();
    if (key == ((1u << 3) | 2u)) v.first = std::string(c.take(c.varint()));
    else if (key == ((2u << 3) | 5u)) v.second = c.le<float>();
    else c.skip(uint32_t(key & 7u));
  }
  return v;
}

ScalarEvent decode_event(std::string_view bytes, const std::string& source, bool* scalars) {
  Cursor c{bytes, 0, source};
  ScalarEvent e;
  *scalars = false;
  while (!c.done()) {
    const uint64_t key = c.varint();
    if (key == ((1u << 3) | 1u)) {
      e.wall_time = c.le<double>();
    } else if (key == (2u << 3)) {
      e.step = int64_t(c.varint());
    } else if (key == ((5u << 3) | 2u)) {
      *scalars = true;
      Cursor s{c.take(c.varint()), 0, source};
      while (!s.done()) {
        const uint64_t k = s.varint();
        if (k == ((1u << 3) | 2u)) e.values.push_back(decode_value(s.take(s.varint()), source));
        else s.skip(uint32_t(k & 7u));
      }
    } else {
      c.skip(uint32_t(key & 7u));
    }
  }
  return e;
}

// The file's records; a record cut short at the end (a crash mid-write) ends the list when torn_tail_ok.
std::vector<Record> read_records(const std::string& path, bool torn_tail_ok) {
  const std::string bytes = read_file(path, "events file");
  std::vector<Record> out;
  size_t at = 0;
  while (at < bytes.size()) {
    if (bytes.size() - at < 12) {
      if (torn_tail_ok) break;
      throw IoError(fmt::format("events file '{}': record header cut short at byte {}", path, at));
    }
    uint64_t length;
    uint32_t length_crc;
    std::memcpy(&length, bytes.data() + at, 8);
    std::memcpy(&length_crc, bytes.data() + at + 8, 4);
    if (length_crc != masked_crc32c(std::string_view(bytes.data() + at, 8)))
      throw IoError(fmt::format("events file '{}': length CRC mismatch at byte {}", path, at));
    if (length > bytes.size() - at - 12 || bytes.size() - at - 12 - length < 4) {
      if (torn_tail_ok) break;
      throw IoError(fmt::format("events file '{}': record cut short at byte {}", path, at));
    }
    Record r;
    r.data = bytes.substr(at + 12, size_t(length));
    uint32_t data_crc;
    std::memcpy(&data_crc, bytes.data() + at + 12 + length, 4);
    if (data_crc != masked_crc32c(r.data))
      throw IoError(fmt::format("events file '{}': data CRC mismatch at byte {}", path, at));
    r.step = decode_event(r.data, path, &r.scalars).step;
    out.push_back(std::move(r));
    at += 12 + size_t(length) + 4;
  }
  return out;
}

std::string framed(const std::string& data) {
  std::string out;
  put_le(out, uint64_t(data.size()));
  put_le(out, masked_crc32c(std::string_view(out.data(), 8)));
  out += data;
  put_le(out, masked_crc32c(data));
  return out;
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

uint32_t crc32c(std::string_view bytes) {
  const auto& t = crc_table();
  uint32_t c = 0xFFFFFFFFu;
  for (const char ch : bytes) c = t[(c ^ uint8_t(ch)) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

uint32_t masked_crc32c(std::string_view bytes) {
  const uint32_t c = crc32c(bytes);
  return ((c >> 15) | (c << 17)) + 0xa282ead8u;
}

EventWriter EventWriter::open(const std::string& dir, int64_t max_step, bool resume) {
  std::string existing;
  std::error_code ec;
  if (resume)
    for (const auto& entry : fs::directory_iterator(dir, ec))
      if (entry.path().filename().string().rfind(kPrefix, 0) == 0) existing = entry.path().string();
  if (!existing.empty()) {
    std::string kept;
    for (const Record& r : read_records(existing, true))
      if (!r.scalars || r.step <= max_step) kept += framed(r.data);
    write_file_atomic(existing, kept);
  }
  const std::string path =
      existing.empty() ? (fs::path(dir) / fmt::format("{}{}.msol", kPrefix, int64_t(now_seconds()))).string() : existing;
  std::FILE* f = std::fopen(path.c_str(), existing.empty() ? "wb" : "ab");
  if (!f) throw IoError(fmt::format("cannot write events file '{}': {}", path, errno_message(errno)));
  EventWriter w(path, f);
  if (existing.empty()) w.write_record(event(now_seconds(), 0, 3, "brain.Event:2"));
  return w;
}

void EventWriter::add_scalars(int64_t step, double wall_time, const std::vector<std::pair<std::string, float>>& values) {
  std::string summary;
  for (const auto& [tag, value] : values) {
    std::string v;
    put_bytes_field(v, 1, tag);
    put_varint(v, (2u << 3) | 5u);
    put_le(v, value);
    put_bytes_field(summary, 1, v);
  }
  write_record(event(wall_time, step, 5, summary));
}

void EventWriter::write_record(const std::string& data) {
  const std::string bytes = framed(data);
  if (write_failure_injected(path_)) {  // as a full disk: half the record reaches the file
    std::fwrite(bytes.data(), 1, bytes.size() / 2, file_.get());
    std::fflush(file_.get());
    throw IoError(fmt::format("cannot write events file '{}': {} (injected for testing)", path_, errno_message(ENOSPC)));
  }
  if (std::fwrite(bytes.data(), 1, bytes.size(), file_.get()) != bytes.size() || std::fflush(file_.get()) != 0)
    throw IoError(fmt::format("cannot write events file '{}': {}", path_, errno_message(errno)));
}

std::vector<ScalarEvent> read_scalar_events(const std::string& path) {
  std::vector<ScalarEvent> out;
  for (const Record& r : read_records(path, false)) {
    bool scalars = false;
    ScalarEvent e = decode_event(r.data, path, &scalars);
    if (scalars) out.push_back(std::move(e));
  }
  return out;
}

}  // namespace msol::io
