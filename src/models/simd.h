// Which vector instructions the float kernels use (the optimisers' passes, models/row_kernels): the widest the
// processor has, chosen once per process. The optimisers' passes and the gradient kernels (rows::rank_update,
// rows::rows_times) compute each element by the same operations in the same order at every width, so for them the
// level changes speed, never a result; their tests lower it to check that. The row kernels' dot products and
// reductions (affine maps, log-softmax) are summed in another order by their plain loops than at AVX2, so results
// there depend on the level (as they depend on the processor). No torch here.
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
