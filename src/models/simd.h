// Which vector instructions the float kernels use (the optimisers' passes, models/row_kernels): the widest the
// processor has, chosen once per process. Every kernel that has several widths computes each element by the same
// operations in the same order at every width, so the level changes speed, never a result; tests lower it to
// check that (and an A/B measurement can). No torch here.
#pragma once

namespace msol::simd {

enum class Level : int { Scalar = 0, Avx2 = 1, Avx512 = 2 };  // Avx2 includes FMA; Avx512 is AVX-512F

// The level the kernels use now: the processor's, or less after limit().
Level level();
// What the processor supports (AVX2 counts only with FMA).
Level supported();
// Use at most `most` from now on (never more than supported()); returns the level in force before.
Level limit(Level most);

const char* name(Level l);

}  // namespace msol::simd
