// libFuzzer target for the checkpoint reader: any bytes must be read or refused with a CheckpointError,
// never crash or allocate from an unchecked length; the same bytes with a valid checksum reach the checks
// behind it; and a blob made from the bytes must read back exactly as written.
//
// Build (from the repository root, one command; not built by CMake) and run:
//   clang++-14 -std=c++17 -g -O1 -fsanitize=fuzzer,address,undefined -Isrc tests/fuzz/fuzz_checkpoint.cpp
//     src/io/checkpoint_file.cpp src/io/fs.cpp -o /tmp/fuzz_checkpoint -lfmt -lz
//   /tmp/fuzz_checkpoint -max_total_time=60 CORPUS_DIR
#include <zlib.h>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "io/checkpoint_file.h"

namespace {

void read_or_refuse(std::string_view bytes) {
  try {
    msol::io::read_checkpoint_bytes(bytes, "fuzz.ckpt");
  } catch (const msol::io::CheckpointError& e) {
    if (std::string_view(e.what()).find('\n') != std::string_view::npos) std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  read_or_refuse(bytes);

  if (size >= 4) {
    std::string sealed(bytes);
    const auto crc = uint32_t(crc32_z(0L, reinterpret_cast<const Bytef*>(sealed.data()), sealed.size() - 4));
    for (int i = 0; i < 4; ++i) sealed[sealed.size() - 4 + size_t(i)] = char((crc >> (8 * i)) & 0xFF);
    read_or_refuse(sealed);
  }

  // Round trip: kind from the first bytes, meta from the middle when it is JSON, the rest as payload.
  msol::io::CheckpointBlob blob;
  const size_t kind_len = size == 0 ? 0 : std::min(size_t(data[0] % 32), size - 1);
  blob.kind = std::string(bytes.substr(size == 0 ? 0 : 1, kind_len));
  const std::string_view rest = bytes.substr(std::min(size, kind_len + 1));
  const size_t meta_len = rest.size() / 2;
  blob.meta = nlohmann::json::parse(rest.substr(0, meta_len), nullptr, /*allow_exceptions=*/false);
  if (blob.meta.is_discarded()) blob.meta = {{"size", size}};
  blob.payload = std::string(rest.substr(meta_len));
  const msol::io::CheckpointBlob back = msol::io::read_checkpoint_bytes(msol::io::serialize_checkpoint(blob));
  if (back.kind != blob.kind || back.meta != blob.meta || back.payload != blob.payload) std::abort();
  return 0;
}
