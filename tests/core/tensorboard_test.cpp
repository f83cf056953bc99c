// TensorBoard event files, decoded by a reader written here independently of io/tensorboard.cpp (bitwise
// CRC-32C, its own protobuf walk): every record's framing and both CRCs hold, the first record is the file
// version, and the scalars (tags grouped charts/, losses/, options/; steps and values) equal metrics.csv, also
// after a run killed past its last checkpoint is resumed (no step twice, none after the resume point kept).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "io/checkpoint_file.h"
#include "train/run_config.h"
#include "train/run_loop.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

uint32_t bitwise_crc32c(const std::string& s) {
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char ch : s) {
    c ^= ch;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0x82F63B78u & (0u - (c & 1u)));
  }
  return ~c;
}
uint32_t masked(const std::string& s) {
  const uint32_t c = bitwise_crc32c(s);
  return ((c >> 15) | (c << 17)) + 0xa282ead8u;
}

struct Decoded {
  std::string file_version;
  int64_t step = 0;
  std::map<std::string, float> values;
};

uint64_t varint(const std::string& s, size_t& at) {
  uint64_t v = 0;
  for (int shift = 0;; shift += 7) {
    const auto b = static_cast<unsigned char>(s.at(at++));
    v |= uint64_t(b & 0x7f) << shift;
    if (!(b & 0x80)) return v;
  }
}

Decoded decode(const std::string& data) {
  Decoded d;
  size_t at = 0;
  while (at < data.size()) {
    const uint64_t key = varint(data, at);
    const uint64_t field = key >> 3, wire = key & 7;
    if (wire == 1) {
      at += 8;  // wall_time
    } else if (wire == 0) {
      const uint64_t v = varint(data, at);
      if (field == 2) d.step = int64_t(v);
    } else if (wire == 2) {
      const uint64_t n = varint(data, at);
      const std::string body = data.substr(at, n);
      at += n;
      if (field == 3) d.file_version = body;
      if (field != 5) continue;
      for (size_t s = 0; s < body.size();) {  // Summary: repeated Value value = 1
        EXPECT_EQ(varint(body, s), (1u << 3) | 2u);
        const uint64_t vn = varint(body, s);
        const std::string value = body.substr(s, vn);
        s += vn;
        std::string tag;
        float simple = NAN;
        for (size_t v = 0; v < value.size();) {
          const uint64_t vk = varint(value, v);
          if (vk == ((1u << 3) | 2u)) {
            const uint64_t tn = varint(value, v);
            tag = value.substr(v, tn);
            v += tn;
          } else {
            EXPECT_EQ(vk, (2u << 3) | 5u);
            std::memcpy(&simple, value.data() + v, 4);
            v += 4;
          }
        }
        d.values[tag] = simple;
      }
    } else {
      ADD_FAILURE() << "unexpected wire type " << wire;
      return d;
    }
  }
  return d;
}

std::vector<Decoded> read_events(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().rfind("events.out.tfevents.", 0) == 0) files.push_back(e.path());
  EXPECT_EQ(files.size(), 1u);
  std::ifstream f(files.at(0), std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string bytes = ss.str();
  std::vector<Decoded> out;
  for (size_t at = 0; at < bytes.size();) {
    EXPECT_GE(bytes.size() - at, 16u) << "record cut short";
    uint64_t n;
    uint32_t length_crc, data_crc;
    std::memcpy(&n, bytes.data() + at, 8);
    std::memcpy(&length_crc, bytes.data() + at + 8, 4);
    EXPECT_EQ(length_crc, masked(bytes.substr(at, 8))) << "length CRC of the record at byte " << at;
    const std::string data = bytes.substr(at + 12, n);
    std::memcpy(&data_crc, bytes.data() + at + 12 + n, 4);
    EXPECT_EQ(data_crc, masked(data)) << "data CRC of the record at byte " << at;
    out.push_back(decode(data));
    at += 12 + n + 4;
  }
  return out;
}

std::string group(const std::string& column) {
  if (column.rfind("option_", 0) == 0) return "options/";  // the option diagnostics, option_master_entropy too
  for (const char* loss : {"value_loss", "policy_loss", "prior_loss", "entropy"})
    if (column == loss) return "losses/";
  for (const char* option : {"kl_option", "kl_termination", "termination_rate"})
    if (column == option) return "options/";
  return "charts/";
}

// Every metrics row is one event at its step with every non-NaN number of the row.
void expect_events_equal_metrics(const fs::path& dir) {
  const std::vector<Decoded> events = read_events(dir);
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.front().file_version, "brain.Event:2");
  const auto rows = testing::read_csv(dir / "metrics.csv");
  ASSERT_EQ(events.size(), rows.size() + 1);
  for (size_t i = 0; i < rows.size(); ++i) {
    const Decoded& e = events[i + 1];
    EXPECT_EQ(e.step, std::stoll(rows[i].at("step")));
    size_t numbers = 0;
    for (const auto& [column, text] : rows[i]) {
      if (column == "step" || column == "phase" || column == "update" || text == "nan") continue;
      ++numbers;
      const auto it = e.values.find(group(column) + column);
      ASSERT_NE(it, e.values.end()) << "no " << group(column) + column << " at step " << e.step;
      EXPECT_EQ(it->second, float(std::stod(text))) << column << " at step " << e.step;
    }
    EXPECT_EQ(e.values.size(), numbers) << "step " << e.step;
  }
}

io::Config small() {
  return testing::config_from("taxi-msol.toml",
                              {"model.hidden=32", "model.hidden2=16", "model.option_embed=8", "model.features=32",
                               "train.frames_per_task=600", "transfer.frames_per_task=300", "log.interval_frames=60",
                               "eval.interval_frames=300", "eval.episodes_per_task=2",
                               "log.checkpoint_interval_frames=150"});
}

TEST(TensorBoard, EveryMetricsRowIsOneEventWithTheSameScalarsGroupedByPrefix) {
  const fs::path dir = testing::fresh_dir("tb");
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  train::run(small(), o);
  expect_events_equal_metrics(dir);
  fs::remove_all(dir);
}

TEST(TensorBoard, AResumedRunKeepsEachStepOnceAndDropsEventsAfterTheResumePoint) {
  const fs::path dir = testing::fresh_dir("tb_resume");
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  o.stop_after_updates = 27;  // into the training phase, past its checkpoints at updates 10 and 20
  EXPECT_THROW(train::run(small(), o), train::Interrupted);
  // As if killed after the rows of update 27 but before its checkpoint: resume from update 20.
  fs::remove(dir / "checkpoints" / io::checkpoint_file_name("train", 27));
  io::Config c(train::run_config_schema());
  c.merge_file((dir / "config.toml").string());
  train::RunOptions r;
  r.out_dir = dir.string();
  r.quiet = true;
  r.resume = true;
  train::run(c, r);
  expect_events_equal_metrics(dir);
  fs::remove_all(dir);
}

TEST(TensorBoard, OffWritesNoEventsFile) {
  const fs::path dir = testing::fresh_dir("tb_off");
  train::RunOptions o;
  o.out_dir = dir.string();
  o.quiet = true;
  io::Config c = small();
  c.set("log.tensorboard=false");
  train::run(c, o);
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_NE(e.path().filename().string().rfind("events.out.tfevents.", 0), 0u) << e.path();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
