// libFuzzer target for the config parser: any bytes, as a TOML file and as --set lines, must give either a
// valid Config or a ConfigError (one line), never a crash; and every accepted config must read back equal
// from its own to_toml().
//
// Build (from the repository root, one command; not built by CMake) and run:
//   clang++-14 -std=c++17 -g -O1 -fsanitize=fuzzer,address,undefined '-DTOML_ASSERT(expr)=((void)0)' -Isrc
//     tests/fuzz/fuzz_config.cpp src/io/config.cpp src/io/fs.cpp -o /tmp/fuzz_config -lfmt
//   mkdir -p /tmp/fuzz_cwd && cd /tmp/fuzz_cwd && /tmp/fuzz_config -max_total_time=60 CORPUS_DIR
// toml++ is compiled header-only here. Its debug assertions are turned off to match the release library
// msol links: toml++ 3.3 asserts on some malformed table headers ("[.a", "[[[") that the release build
// reports as ordinary parse errors (upstream pull request #301). Run it in an empty directory, since a
// `base = "..."` in an input is read relative to it.
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <string>
#include <string_view>

#include "io/config.h"

namespace {

const msol::io::ConfigSchema& schema() {
  static const msol::io::ConfigSchema s = [] {
    msol::io::ConfigSchema x;
    x.add_int("seed", 1, "Run seed.", 0)
        .add_string("env.family", "taxi", "Task family.", {"taxi", "taxi-directional", "moving-bandits"})
        .add_int("env.time_limit", 50, "Episode step limit.", 1, 10000)
        .add_bool("env.plus_action", false, "Append the last action.")
        .add_float("train.lr", 3e-4, "Learning rate.", 0.0, {}, true)
        .add_float("train.gamma", 0.95, "Discount.", 0.0, 1.0, false, true)
        .add_float("train.clip", std::numeric_limits<double>::infinity(), "Gradient clip.")
        .add_int("train.steps", 1000000, "Environment steps.")
        .add_string("train.name", "run", "Free text.");
    return x;
  }();
  return s;
}

void check_one_line(const msol::io::ConfigError& e) {
  if (std::string_view(e.what()).find('\n') != std::string_view::npos) std::abort();
}

void check_round_trip(const msol::io::Config& config) {
  msol::io::Config back(schema());
  back.merge_string(config.to_toml(), "roundtrip.toml");  // must not throw
  if (!(back == config)) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  msol::io::Config config(schema());
  try {
    config.merge_string(text, "fuzz.toml");
  } catch (const msol::io::ConfigError& e) {
    check_one_line(e);
  }
  check_round_trip(config);

  // Every line of the input as a command-line override.
  size_t begin = 0;
  for (int lines = 0; begin <= text.size() && lines < 16; ++lines) {
    const size_t end = std::min(text.find('\n', begin), text.size());
    try {
      config.set(std::string(text.substr(begin, end - begin)));
    } catch (const msol::io::ConfigError& e) {
      check_one_line(e);
    }
    begin = end + 1;
  }
  check_round_trip(config);
  return 0;
}
