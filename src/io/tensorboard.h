// TensorBoard event files: scalars written as TFRecord-framed `Event` protos (wall_time, step, a Summary of
// simple values), in the format TensorBoard reads (and Weights & Biases syncs). The few protobuf fields are
// encoded by hand; records carry the masked CRC-32C of their length and of their data. No torch here.
//
// Record layout: uint64 length, uint32 masked_crc32c(length), data[length], uint32 masked_crc32c(data);
// masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8, integers little-endian.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "io/fs.h"

namespace msol::io {

uint32_t crc32c(std::string_view bytes);
uint32_t masked_crc32c(std::string_view bytes);

// One decoded scalar event.
struct ScalarEvent {
  int64_t step = 0;
  double wall_time = 0.0;
  std::vector<std::pair<std::string, float>> values;  // tag, simple_value
};

class EventWriter {
 public:
  // Creates `dir`/events.out.tfevents.<unix seconds>.msol with its file_version record, or, when the directory
  // already holds an events file of an earlier invocation (a resumed run), keeps its records of steps up to
  // max_step (rewriting it atomically) and appends after them. Throws IoError naming the file.
  static EventWriter open(const std::string& dir, int64_t max_step, bool resume);

  EventWriter(EventWriter&&) noexcept = default;
  EventWriter& operator=(EventWriter&&) noexcept = default;

  // One Event with a simple value per tag, flushed to the OS before returning; IoError on a failed write.
  void add_scalars(int64_t step, double wall_time, const std::vector<std::pair<std::string, float>>& values);
  const std::string& path() const { return path_; }

 private:
  struct FileCloser {
    void operator()(std::FILE* f) const { std::fclose(f); }
  };
  EventWriter(std::string path, std::FILE* file) : path_(std::move(path)), file_(file) {}
  void write_record(const std::string& data);

  std::string path_;
  std::unique_ptr<std::FILE, FileCloser> file_;
};

// The scalar events of a file written by EventWriter (records failing their CRC, or cut short, throw IoError).
std::vector<ScalarEvent> read_scalar_events(const std::string& path);

}  // namespace msol::io
