// The vector width of the float kernels: probed once from the processor, lowered by tests.
#include "models/simd.h"

#include <algorithm>
#include <atomic>

namespace msol::simd {
namespace {

Level probe() {
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
    return Level::Avx512;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Level::Avx2;
  return Level::Scalar;
}

std::atomic<int>& current() {
  static std::atomic<int> level{int(probe())};
  return level;
}

}  // namespace

Level level() { return Level(current().load(std::memory_order_relaxed)); }

Level supported() {
  static const Level s = probe();
  return s;
}

Level limit(Level most) {
  return Level(current().exchange(std::min(int(most), int(supported())), std::memory_order_relaxed));
}

const char* name(Level l) {
  switch (l) {
    case Level::Avx512: return "avx512";
    case Level::Avx2: return "avx2";
    case Level::Scalar: break;
  }
  return "scalar";
}

}  // namespace msol::simd
