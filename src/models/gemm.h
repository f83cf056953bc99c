// The matrix products of the one-hot encoders' state layers (forward and StateLayersNode's backward), through
// oneDNN's sgemm.
//
// LibTorch's own products go to OpenBLAS, whose kernels this machine kind pins to Haswell (AVX2:
// OPENBLAS_CORETYPE, see perf/blas_core.h). oneDNN (libdnnl, which LibTorch already links) picks its kernels
// from the processor's instruction sets at run time; on this AVX-512 machine its sgemm ran these shapes
// ([50-72, 512] x [512, 256] and the like) at 2.0-2.3x OpenBLAS's rate.
//
// The products are the same functions with a different order of float sums, so results differ from torch::mm
// in the last bits (within the float error bound, checked by a probe once per process; if the probe fails, or
// MSOL_GEMM=torch, every call is torch's). Without autograd only: with gradients wanted, torch's op is used.
//
// A row's product is the same float however many rows share the call and wherever the row sits (the rollout
// encodes a state alone or among 72, the update its distinct rows): the rows run in whole blocks (row_block()),
// the size a second probe finds per process. OpenBLAS (MSOL_GEMM=torch) had no such block on an AVX2 EPYC, not
// even for calls of one fixed size, so there its rows' floats can depend on the batch.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>

#include "models/parameter_stamp.h"

namespace msol::models::gemm {

// Whether each row of a product must come out the same float whatever batch it is in (a layer's forward over
// states: the rows run in whole blocks, row_block()), or may depend on it (gradients: a weight's rows, or rows that
// are summed next; no padding).
enum class Rows { independent, any };

// a [M, K] x b [K, N] (float, CPU). Either operand may be a transposed view of a contiguous matrix.
at::Tensor mm(const at::Tensor& a, const at::Tensor& b, Rows rows = Rows::independent);
// c = a x b into a contiguous [M, N] c (the bench's timing loop).
at::Tensor& mm_out(at::Tensor& c, const at::Tensor& a, const at::Tensor& b);
// bias [N] (added to every row) + a x b, as torch::addmm(bias, a, b).
at::Tensor addmm(const at::Tensor& bias, const at::Tensor& a, const at::Tensor& b);

// A weight stored [out, in] (torch::nn::Linear's layout) copied to [in, out], kept while the weight is unchanged
// (models/parameter_stamp.h).
class KeptInMajor {
 public:
  const at::Tensor& of(const at::Tensor& weight);

 private:
  at::Tensor in_major_;
  ParameterStamp stamp_;
};

// bias + x W^T for a weight W stored [out, in], as torch::addmm(bias, x, W.t()). oneDNN multiplies fewer than 16
// rows by a transposed operand with other kernels, whose sums differ in the last bits; those go through the kept
// [in, out] copy instead, so that a row's product does not depend on how many rows share the call.
at::Tensor linear(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, KeptInMajor& kept);

// "onednn <isa>" (e.g. "onednn avx512_core") when the products run on oneDNN, else "torch" (MSOL_GEMM=torch, or
// the probe refused it, or the library reported an error).
const char* backend();
// Throws std::invalid_argument, naming the fix, when MSOL_GEMM holds anything but onednn or torch (the CLI checks
// it before any command runs; the library's first product would throw the same).
void check_choice();
// True when the products above run on oneDNN (backend() is not "torch").
bool on_onednn();
// The rows of a product run in whole blocks of this many (zero rows pad the last): the smallest block with which
// a row's product is the same float however many rows share the call and wherever it sits, as a probe of the
// backend found it once per process (e.g. 12 on oneDNN's AVX2 kernels, 2 on its AVX-512 ones, where one row
// alone takes the matrix-vector path). 0: the probe found no such block and the rows run as they come.
int64_t row_block();

// The products computed on oneDNN are reported to the thread's tally (msol bench's executed-FLOP count,
// perf/flop_counter.h) as [m, k] x [k, n] with the operands' layouts; torch's own products are seen by its
// RecordFunction hooks instead. Null: nothing is counted.
using ProductTally = void (*)(int64_t m, int64_t k, int64_t n, bool trans_a, bool trans_b);
ProductTally& product_tally();

}  // namespace msol::models::gemm
