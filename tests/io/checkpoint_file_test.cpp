// Checkpoint container: round trips, every kind of damage detected with the right one-line message, atomic
// replacement that keeps the old file when a write fails, and listing/pruning of periodic checkpoints.
#include "io/checkpoint_file.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>
#include <zlib.h>

#include <filesystem>

#include "temp_dir.h"

namespace msol::io {
namespace {

using testing::read_text;
using testing::TempDir;
using testing::write_text;

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (needle) << "' not in: " << (haystack)

CheckpointBlob sample_blob(size_t payload_bytes = 4096) {
  CheckpointBlob blob;
  blob.kind = "msol-agent";
  blob.meta = {{"step", 12345}, {"config", {{"train", {{"lr", 0.0003}}}}}, {"note", "caf\u00e9"}};
  for (size_t i = 0; i < payload_bytes; ++i) blob.payload.push_back(char((i * 131 + 7) & 0xFF));
  return blob;
}

// The CheckpointError message of reading bytes, or a failure if it returns or throws something else.
std::string read_error(const std::string& bytes) {
  try {
    read_checkpoint_bytes(bytes, "x.ckpt");
  } catch (const CheckpointError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    return msg;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw something other than CheckpointError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "damaged bytes were read without an error";
  return {};
}

void put_u64(std::string& bytes, size_t pos, uint64_t v) {
  for (int i = 0; i < 8; ++i) bytes[pos + size_t(i)] = char((v >> (8 * i)) & 0xFF);
}

void put_u32(std::string& bytes, size_t pos, uint32_t v) {
  for (int i = 0; i < 4; ++i) bytes[pos + size_t(i)] = char((v >> (8 * i)) & 0xFF);
}

// Recomputes the trailing checksum, so that a test reaches the checks behind it.
void reseal(std::string& bytes) {
  const auto crc = uint32_t(crc32_z(0L, reinterpret_cast<const Bytef*>(bytes.data()), bytes.size() - 4));
  put_u32(bytes, bytes.size() - 4, crc);
}

constexpr size_t kKindLengthAt = 12;  // after the magic and the version

TEST(CheckpointFile, RoundTripPreservesKindMetaAndEveryPayloadByte) {
  TempDir dir;
  const CheckpointBlob blob = sample_blob(1 << 20);
  write_checkpoint_atomic(dir.file("a.ckpt"), blob);
  const CheckpointBlob back = read_checkpoint(dir.file("a.ckpt"));
  EXPECT_EQ(back.kind, blob.kind);
  EXPECT_EQ(back.meta, blob.meta);
  EXPECT_EQ(back.payload, blob.payload);
}

TEST(CheckpointFile, EmptyKindMetaAndPayloadRoundTrip) {
  CheckpointBlob blob;
  const CheckpointBlob back = read_checkpoint_bytes(serialize_checkpoint(blob));
  EXPECT_EQ(back.kind, "");
  EXPECT_TRUE(back.meta.is_null());
  EXPECT_EQ(back.payload, "");
}

TEST(CheckpointFile, FileStartsWithMagicAndVersionAndEndsWithCrcOfTheRest) {
  const std::string bytes = serialize_checkpoint(sample_blob(10));
  EXPECT_EQ(bytes.substr(0, 8), "MSOLCKPT");
  EXPECT_EQ(bytes.substr(8, 4), std::string("\x01\x00\x00\x00", 4));
  const auto crc = uint32_t(crc32_z(0L, reinterpret_cast<const Bytef*>(bytes.data()), bytes.size() - 4));
  EXPECT_EQ(bytes.substr(bytes.size() - 4),
            std::string({char(crc & 0xFF), char((crc >> 8) & 0xFF), char((crc >> 16) & 0xFF), char(crc >> 24)}));
}

TEST(CheckpointFile, MissingFileIsReportedWithItsPath) {
  try {
    read_checkpoint("/nonexistent/run/agent-0000000001.ckpt");
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_STREQ(e.what(), "checkpoint '/nonexistent/run/agent-0000000001.ckpt' not found");
  }
}

TEST(CheckpointFile, EveryTruncationIsReportedAsTruncatedNamingThePart) {
  const std::string bytes = serialize_checkpoint(sample_blob(64));
  for (size_t len = 0; len < bytes.size(); ++len) {
    const std::string msg = read_error(bytes.substr(0, len));
    EXPECT_CONTAINS(msg, "checkpoint 'x.ckpt': truncated in the ");
  }
  EXPECT_CONTAINS(read_error(bytes.substr(0, 0)), "truncated in the magic");
  EXPECT_CONTAINS(read_error(bytes.substr(0, 10)), "truncated in the format version");
  EXPECT_CONTAINS(read_error(bytes.substr(0, 15)), "truncated in the kind length");
  EXPECT_CONTAINS(read_error(bytes.substr(0, bytes.size() - 30)), "truncated in the payload (64 bytes declared");
  EXPECT_CONTAINS(read_error(bytes.substr(0, bytes.size() - 2)), "truncated in the checksum");
}

TEST(CheckpointFile, EverySingleByteChangeIsDetected) {
  const std::string bytes = serialize_checkpoint(sample_blob(64));
  for (size_t pos = 0; pos < bytes.size(); ++pos) {
    for (const int mask : {0x01, 0x80, 0xFF}) {
      std::string damaged = bytes;
      damaged[pos] = char(damaged[pos] ^ mask);
      const std::string msg = read_error(damaged);
      EXPECT_FALSE(msg.empty()) << "byte " << pos;
    }
  }
}

TEST(CheckpointFile, ChangedPayloadOrMetaByteIsAChecksumMismatch) {
  const std::string bytes = serialize_checkpoint(sample_blob(64));
  std::string payload_flip = bytes;
  payload_flip[bytes.size() - 10] = char(payload_flip[bytes.size() - 10] ^ 0x10);
  EXPECT_CONTAINS(read_error(payload_flip), "checksum mismatch");
  EXPECT_CONTAINS(read_error(payload_flip), "the file is corrupted");
  std::string meta_flip = bytes;
  const size_t in_meta = kKindLengthAt + 8 + 10 + 8 + 2;
  meta_flip[in_meta] = char(meta_flip[in_meta] ^ 0x01);
  EXPECT_CONTAINS(read_error(meta_flip), "checksum mismatch");
}

TEST(CheckpointFile, OtherFileIsNotAMsolCheckpoint) {
  EXPECT_CONTAINS(read_error("PK\x03\x04 a zip archive, say a bare torch file"),
                  "not a msol checkpoint (bad magic bytes)");
  EXPECT_CONTAINS(read_error("M"), "truncated in the magic");  // a prefix of the magic may be a cut file
  EXPECT_CONTAINS(read_error("X"), "not a msol checkpoint");
}

TEST(CheckpointFile, NewerFormatVersionIsUnsupportedAndNamesBothVersions) {
  std::string bytes = serialize_checkpoint(sample_blob(16));
  put_u32(bytes, 8, 2);
  reseal(bytes);
  EXPECT_CONTAINS(read_error(bytes), "unsupported format version 2 (this build reads version 1)");
}

TEST(CheckpointFile, DamagedVersionFieldIsReportedAsCorrupt) {
  std::string bytes = serialize_checkpoint(sample_blob(16));
  bytes[9] = char(bytes[9] ^ 0x04);
  EXPECT_CONTAINS(read_error(bytes), "corrupt: format version field reads 1025");
}

TEST(CheckpointFile, AbsurdLengthsAreRejectedBeforeAnyAllocation) {
  const std::string bytes = serialize_checkpoint(sample_blob(16));
  std::string kind = bytes;
  put_u64(kind, kKindLengthAt, uint64_t(1) << 62);
  EXPECT_CONTAINS(read_error(kind), "implausible kind length 4611686018427387904 (at most 256)");
  std::string meta = bytes;
  put_u64(meta, kKindLengthAt + 8 + 10, ~uint64_t(0));
  EXPECT_CONTAINS(read_error(meta), "implausible meta length 18446744073709551615");
  std::string payload = bytes;
  const size_t meta_len = sample_blob(16).meta.dump().size();
  put_u64(payload, kKindLengthAt + 8 + 10 + 8 + meta_len, uint64_t(1) << 60);
  EXPECT_CONTAINS(read_error(payload), "truncated in the payload (1152921504606846976 bytes declared");
}

TEST(CheckpointFile, TrailingBytesAreCorrupt) {
  EXPECT_CONTAINS(read_error(serialize_checkpoint(sample_blob(16)) + "junk"),
                  "corrupt: 4 unexpected bytes after the checksum");
}

TEST(CheckpointFile, MetaThatIsNotJsonIsReportedEvenWithAValidChecksum) {
  CheckpointBlob blob;
  blob.kind = "k";
  blob.meta = "abcd";  // dumped as "abcd" with quotes: 6 bytes
  std::string bytes = serialize_checkpoint(blob);
  bytes[kKindLengthAt + 8 + 1 + 8] = '{';
  reseal(bytes);
  EXPECT_CONTAINS(read_error(bytes), "meta is not valid JSON");
}

TEST(CheckpointFile, OversizedKindIsRefusedOnWrite) {
  CheckpointBlob blob;
  blob.kind = std::string(300, 'k');
  EXPECT_THROW(serialize_checkpoint(blob), CheckpointError);
}

TEST(CheckpointFile, AtomicWriteReplacesTheOldFileAndLeavesNoTemporaryFile) {
  TempDir dir;
  CheckpointBlob first = sample_blob(100), second = sample_blob(200);
  second.meta["step"] = 2;
  write_checkpoint_atomic(dir.file("a.ckpt"), first);
  write_checkpoint_atomic(dir.file("a.ckpt"), second);
  EXPECT_EQ(read_checkpoint(dir.file("a.ckpt")).meta["step"], 2);
  size_t files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1u);
}

TEST(CheckpointFile, WriteIntoAMissingDirectoryFailsAndCreatesNothing) {
  TempDir dir;
  try {
    write_checkpoint_atomic(dir.file("no/such/dir/a.ckpt"), sample_blob());
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_CONTAINS(e.what(), "no/such/dir/a.ckpt");
    EXPECT_CONTAINS(e.what(), "No such file or directory");
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

// A full disk in the middle of a write, simulated with a file size limit (SIGXFSZ ignored, so write()
// fails with EFBIG instead of killing the process).
TEST(CheckpointFile, WriteThatFailsHalfwayLeavesTheOldFileIntact) {
  TempDir dir;
  const std::string path = dir.file("agent.ckpt");
  write_checkpoint_atomic(path, sample_blob(100));
  const std::string old_bytes = read_text(path);

  rlimit saved{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &saved), 0);
  rlimit small = saved;
  small.rlim_cur = 64 * 1024;
  auto* old_handler = signal(SIGXFSZ, SIG_IGN);
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  bool threw = false;
  std::string message;
  try {
    write_checkpoint_atomic(path, sample_blob(1 << 20));
  } catch (const CheckpointError& e) {
    threw = true;
    message = e.what();
  }
  setrlimit(RLIMIT_FSIZE, &saved);
  signal(SIGXFSZ, old_handler);

  EXPECT_TRUE(threw);
  EXPECT_CONTAINS(message, "the old file is untouched");
  EXPECT_EQ(read_text(path), old_bytes);
  EXPECT_EQ(read_checkpoint(path).payload, sample_blob(100).payload);
  size_t files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1u) << "the temporary file was left behind";
}

TEST(CheckpointFile, WriteIntoAReadOnlyDirectoryLeavesTheOldFileIntact) {
  if (::geteuid() == 0) GTEST_SKIP() << "root ignores directory permissions";
  TempDir dir;
  const std::string path = dir.file("agent.ckpt");
  write_checkpoint_atomic(path, sample_blob(100));
  std::filesystem::permissions(dir.path(), std::filesystem::perms::owner_read | std::filesystem::perms::owner_exec);
  EXPECT_THROW(write_checkpoint_atomic(path, sample_blob(200)), CheckpointError);
  std::filesystem::permissions(dir.path(), std::filesystem::perms::owner_all);
  EXPECT_EQ(read_checkpoint(path).payload, sample_blob(100).payload);
}

TEST(CheckpointFile, FileNamesAreZeroPaddedAndParseBack) {
  EXPECT_EQ(checkpoint_file_name("agent", 1234), "agent-0000001234.ckpt");
  EXPECT_EQ(checkpoint_step("agent-0000001234.ckpt", "agent"), 1234);
  EXPECT_EQ(checkpoint_step(checkpoint_file_name("run-a", 123456789012), "run-a"), 123456789012);
  EXPECT_EQ(checkpoint_step("agent-12.ckpt", "agent"), std::nullopt);
  EXPECT_EQ(checkpoint_step("agent-000000001x.ckpt", "agent"), std::nullopt);
  EXPECT_EQ(checkpoint_step("agent-0000001234.ckpt.tmp.1.0", "agent"), std::nullopt);
  EXPECT_EQ(checkpoint_step("other-0000001234.ckpt", "agent"), std::nullopt);
  EXPECT_THROW(checkpoint_file_name("agent", -1), std::invalid_argument);
  EXPECT_THROW(checkpoint_file_name("a/b", 1), std::invalid_argument);
}

TEST(CheckpointFile, ListSortsByStepAndIgnoresOtherFiles) {
  TempDir dir;
  for (const int64_t step : {100, 20, 1000, 5})
    write_checkpoint_atomic(dir.file(checkpoint_file_name("agent", step)), sample_blob(1));
  write_text(dir.file("agent-final.ckpt"), "x");
  write_text(dir.file("other-0000000001.ckpt"), "x");
  write_text(dir.file("agent-0000000050.ckpt.tmp.7.0"), "x");
  std::filesystem::create_directories(dir.file("agent-0000000077.ckpt"));  // a directory, not a checkpoint
  const std::vector<std::string> listed = list_checkpoints(dir.path().string(), "agent");
  ASSERT_EQ(listed.size(), 4u);
  EXPECT_EQ(listed[0], dir.file("agent-0000000005.ckpt"));
  EXPECT_EQ(listed[1], dir.file("agent-0000000020.ckpt"));
  EXPECT_EQ(listed[2], dir.file("agent-0000000100.ckpt"));
  EXPECT_EQ(listed[3], dir.file("agent-0000001000.ckpt"));
}

TEST(CheckpointFile, ListOfAMissingDirectoryIsEmpty) {
  EXPECT_TRUE(list_checkpoints("/nonexistent/run", "agent").empty());
}

TEST(CheckpointFile, PruneKeepsTheLastKAndTouchesNothingElse) {
  TempDir dir;
  for (int64_t step = 1; step <= 6; ++step)
    write_checkpoint_atomic(dir.file(checkpoint_file_name("agent", step * 1000)), sample_blob(1));
  write_text(dir.file("best.ckpt"), "x");
  write_text(dir.file("other-0000000001.ckpt"), "x");
  prune_checkpoints(dir.path().string(), "agent", 2);
  const std::vector<std::string> left = list_checkpoints(dir.path().string(), "agent");
  ASSERT_EQ(left.size(), 2u);
  EXPECT_EQ(left[0], dir.file("agent-0000005000.ckpt"));
  EXPECT_EQ(left[1], dir.file("agent-0000006000.ckpt"));
  EXPECT_TRUE(std::filesystem::exists(dir.file("best.ckpt")));
  EXPECT_TRUE(std::filesystem::exists(dir.file("other-0000000001.ckpt")));
  prune_checkpoints(dir.path().string(), "agent", 5);  // fewer than k: nothing to do
  EXPECT_EQ(list_checkpoints(dir.path().string(), "agent").size(), 2u);
  EXPECT_THROW(prune_checkpoints(dir.path().string(), "agent", 0), std::invalid_argument);
}

}  // namespace
}  // namespace msol::io
