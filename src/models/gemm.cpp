// oneDNN's sgemm behind torch-shaped calls, with a one-time probe against a double-precision reference.
#include "models/gemm.h"

#include <oneapi/dnnl/dnnl.h>
#include <ATen/record_function.h>
#include <torch/torch.h>

#include <array>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace msol::models::gemm {
namespace {

// One operand as sgemm reads it: row-major, 'N' as it is or 'T' as the transpose of the matrix in memory.
struct Operand {
  torch::Tensor data;  // keeps a contiguous copy alive when one was needed
  char trans = 'N';
  int64_t ld = 1;
};

Operand operand(const torch::Tensor& x) {
  const int64_t rows = x.size(0), cols = x.size(1);
  if (x.is_contiguous()) return {x, 'N', std::max<int64_t>(cols, 1)};
  if (x.t().is_contiguous()) return {x, 'T', std::max<int64_t>(rows, 1)};
  return {x.contiguous(), 'N', std::max<int64_t>(cols, 1)};
}

// The backend's product on the rows as given: c [M, N] (contiguous) = a b + beta c. False if oneDNN reported an error.
bool raw_product(bool onednn, const torch::Tensor& a, const torch::Tensor& b, float beta, torch::Tensor& c) {
  const int64_t m = a.size(0), k = a.size(1), n = b.size(1);
  if (!onednn) {
    if (beta == 0.0f)
      at::mm_out(c, a, b);
    else
      at::addmm_out(c, c, a, b);
    return true;
  }
  const Operand oa = operand(a), ob = operand(b);
  return dnnl_sgemm(oa.trans, ob.trans, m, n, k, 1.0f, oa.data.data_ptr<float>(), oa.ld, ob.data.data_ptr<float>(), ob.ld,
                    beta, c.data_ptr<float>(), std::max<int64_t>(n, 1)) == dnnl_success;
}

// The product with the rows padded (zero rows below) to a multiple of `block`: the kernels that multiply a tail
// of rows sum in another order than the full tiles' (oneDNN's AVX2 sgemm: tiles of 6 rows, and other kernels
// below 12 rows; its matrix-vector path for one row), so that only whole blocks keep a row's floats the same
// whatever the number of rows in the call and its place among them.
bool blocked_product(bool onednn, int64_t block, const torch::Tensor& a, const torch::Tensor& b, float beta, torch::Tensor& c) {
  const int64_t m = a.size(0), padded = (m + block - 1) / block * block;
  if (padded == m) return raw_product(onednn, a, b, beta, c);
  torch::Tensor a_padded = torch::zeros({padded, a.size(1)}), c_padded = torch::zeros({padded, c.size(1)});
  a_padded.narrow(0, 0, m).copy_(a);
  if (beta != 0.0f) c_padded.narrow(0, 0, m).copy_(c);
  if (!raw_product(onednn, a_padded, b, beta, c_padded)) return false;
  c.copy_(c_padded.narrow(0, 0, m));
  return true;
}

// The smallest block of rows (of kBlocks) for which a row's product is the same float in every call whose rows
// are whole blocks, wherever the row sits: against one call of 96 rows or more, chunks of 1, 2 and 5 blocks at
// two offsets, [in, out] operands at every size and [out, in] ones from 16 rows (gemm::linear's split), at
// the encoders' widths. 0 when no block size gives that (the products then go as they are).
int64_t probe_row_block(bool onednn) {
  torch::NoGradGuard no_grad;
  const at::DisableRecordFunctionGuard uncounted;
  const auto gen = at::make_generator<at::CPUGeneratorImpl>(20201221);
  constexpr std::array<int64_t, 10> kBlocks{1, 2, 4, 6, 8, 12, 16, 24, 32, 48};
  constexpr std::array<std::array<int64_t, 2>, 3> kWidths{{{512, 256}, {256, 512}, {50, 32}}};
  // True when every chunk of whole blocks gives the rows of one call of them all.
  auto rows_independent = [&](int64_t block, int64_t k, int64_t n) {
    const int64_t rows = (96 + block - 1) / block * block + 5 * block;
    const torch::Tensor a = torch::randn({rows, k}, gen), b = torch::randn({k, n}, gen), b_t = b.t().contiguous().t();
    torch::Tensor whole = torch::empty({rows, n});
    if (!raw_product(onednn, a, b, 0.0f, whole)) return false;
    for (const int64_t blocks : {1, 2, 5}) {
      const int64_t m = blocks * block;
      for (const int64_t first : {int64_t{1}, rows - m}) {
        const torch::Tensor x = a.narrow(0, first, m).contiguous();
        for (const bool transposed : {false, true}) {
          if (transposed && m < 16) continue;
          torch::Tensor c = torch::empty({m, n});
          if (!raw_product(onednn, x, transposed ? b_t : b, 0.0f, c) || !torch::equal(c, whole.narrow(0, first, m))) return false;
        }
      }
    }
    return true;
  };
  for (const int64_t block : kBlocks) {
    bool same = true;
    for (const auto& [k, n] : kWidths) same = same && rows_independent(block, k, n);
    if (same) return block;
  }
  return 0;
}

// c [M, N] (contiguous) = a b + beta c in whole blocks of rows (blocked_product), reported to the tally as the
// caller's shape if `counted`. False if oneDNN reported an error.
bool sgemm(const torch::Tensor& a, const torch::Tensor& b, float beta, torch::Tensor& c, Rows rows = Rows::independent,
           bool counted = true);

const char* isa_name(dnnl_cpu_isa_t isa) {
  switch (isa) {
    case dnnl_cpu_isa_sse41: return "onednn sse41";
    case dnnl_cpu_isa_avx: return "onednn avx";
    case dnnl_cpu_isa_avx2: return "onednn avx2";
    case dnnl_cpu_isa_avx2_vnni: return "onednn avx2_vnni";
    case dnnl_cpu_isa_avx512_core: return "onednn avx512_core";
    case dnnl_cpu_isa_avx512_core_vnni: return "onednn avx512_core_vnni";
    case dnnl_cpu_isa_avx512_core_bf16: return "onednn avx512_core_bf16";
    case dnnl_cpu_isa_avx512_core_amx: return "onednn avx512_core_amx";
    default: return "onednn";
  }
}

// Products of the kinds the callers run (one row, fewer than 16, many; every layout; the encoder's widths), within
// the float error bound of the exact sums: |fl(a b) - a b| <= 2 K u (|a| |b|) elementwise, u = 2^-24, against a
// double-precision reference. About a millisecond, once per process.
bool probe() {
  torch::NoGradGuard no_grad;
  const at::DisableRecordFunctionGuard uncounted;  // the reference products are not the caller's
  const auto gen = at::make_generator<at::CPUGeneratorImpl>(20201205);
  struct Case {
    int64_t m, k, n;
    int layout;  // bit 0: a transposed, bit 1: b transposed
  };
  std::vector<Case> cases = {{24, 512, 256, 2}, {72, 256, 512, 0}, {512, 40, 256, 1}, {256, 40, 512, 3}};
  for (const auto& [m, k, n] : std::array<std::array<int64_t, 3>, 4>{{{1, 64, 32}, {7, 48, 24}, {20, 40, 36}, {37, 128, 7}}})
    for (int layout = 0; layout < 4; ++layout) cases.push_back({m, k, n, layout});
  for (const Case& c : cases) {
    const torch::Tensor a = (c.layout & 1) ? torch::randn({c.k, c.m}, gen).t() : torch::randn({c.m, c.k}, gen);
    const torch::Tensor b = (c.layout & 2) ? torch::randn({c.n, c.k}, gen).t() : torch::randn({c.k, c.n}, gen);
    torch::Tensor out = torch::empty({c.m, c.n});
    if (!raw_product(/*onednn=*/true, a, b, 0.0f, out)) return false;
    const torch::Tensor exact = torch::mm(a.to(torch::kDouble), b.to(torch::kDouble));
    const torch::Tensor bound = torch::mm(a.abs().to(torch::kDouble), b.abs().to(torch::kDouble)) * (2.0 * double(c.k) * 0x1p-24) + 1e-30;
    if (!(out.to(torch::kDouble) - exact).abs().le(bound).all().item<bool>()) return false;
  }
  return true;
}

// MSOL_GEMM: unset, empty or "onednn" (false), "torch" (true).
bool torch_chosen() {
  const char* choice = std::getenv("MSOL_GEMM");
  if (choice == nullptr || *choice == '\0' || std::strcmp(choice, "onednn") == 0) return false;
  if (std::strcmp(choice, "torch") == 0) return true;
  throw std::invalid_argument(std::string("MSOL_GEMM=") + choice +
                              " is not a backend: set it to onednn (the default) or torch, or unset it");
}

struct Backend {
  bool onednn = false;
  const char* name = "torch";
  int64_t row_block = 1;
  Backend() {
    if (!torch_chosen()) onednn = probe();
    if (onednn) name = isa_name(dnnl_get_effective_cpu_isa());
    row_block = probe_row_block(onednn);
  }
};

const Backend& backend_state() {
  static const Backend b;
  return b;
}

bool sgemm(const torch::Tensor& a, const torch::Tensor& b, float beta, torch::Tensor& c, Rows rows, bool counted) {
  const Backend& backend = backend_state();
  if (ProductTally t = product_tally(); t && counted && backend.onednn)
    t(a.size(0), a.size(1), b.size(1), operand(a).trans == 'T', operand(b).trans == 'T');
  const int64_t block = rows == Rows::independent ? std::max<int64_t>(backend.row_block, 1) : 1;
  return blocked_product(backend.onednn, block, a, b, beta, c);
}

// torch's op: with gradients wanted, other dtypes or devices, or without oneDNN unless torch's own products need
// blocks of rows.
bool use_torch(std::initializer_list<const torch::Tensor*> xs) {
  const bool grad = torch::GradMode::is_enabled();
  for (const torch::Tensor* x : xs)
    if ((grad && x->requires_grad()) || x->scalar_type() != torch::kFloat || !x->device().is_cpu()) return true;
  const Backend& backend = backend_state();
  return !backend.onednn && backend.row_block <= 1;
}

}  // namespace

at::Tensor mm(const at::Tensor& a, const at::Tensor& b, Rows rows) {
  if (use_torch({&a, &b}) || a.dim() != 2 || b.dim() != 2 || a.size(1) != b.size(0)) return torch::mm(a, b);
  torch::Tensor c = torch::empty({a.size(0), b.size(1)});
  if (a.size(1) == 0) return c.zero_();
  if (c.numel() == 0 || sgemm(a, b, 0.0f, c, rows)) return c;
  return torch::mm(a, b);
}

at::Tensor addmm(const at::Tensor& bias, const at::Tensor& a, const at::Tensor& b) {
  if (use_torch({&bias, &a, &b}) || a.dim() != 2 || b.dim() != 2 || a.size(1) != b.size(0) || bias.dim() != 1 ||
      bias.size(0) != b.size(1))
    return torch::addmm(bias, a, b);
  torch::Tensor c = torch::empty({a.size(0), b.size(1)});
  c.copy_(bias.expand({a.size(0), b.size(1)}));  // a copy even for one row: never the bias's own storage
  if (c.numel() == 0 || a.size(1) == 0 || sgemm(a, b, 1.0f, c)) return c;
  return torch::addmm(bias, a, b);
}

const at::Tensor& KeptInMajor::of(const at::Tensor& weight) {
  if (!stamp_.holds({weight})) {  // holds only after a take, which sets in_major_
    torch::NoGradGuard no_grad;
    in_major_ = weight.t().contiguous();
    stamp_.take({weight});
  }
  return in_major_;
}

at::Tensor linear(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, KeptInMajor& kept) {
  constexpr int64_t kSmallRows = 16;  // below this oneDNN's products with a transposed operand take other kernels
  if (use_torch({&x, &weight, &bias}) || x.dim() != 2 || x.size(0) >= kSmallRows) return gemm::addmm(bias, x, weight.t());
  return gemm::addmm(bias, x, kept.of(weight));
}

void check_choice() { torch_chosen(); }

const char* backend() { return backend_state().name; }

bool on_onednn() { return backend_state().onednn; }

int64_t row_block() { return backend_state().row_block; }

ProductTally& product_tally() {
  thread_local ProductTally tally = nullptr;
  return tally;
}

at::Tensor& mm_out(at::Tensor& c, const at::Tensor& a, const at::Tensor& b) {
  if (!backend_state().onednn || !sgemm(a, b, 0.0f, c)) at::mm_out(c, a, b);
  return c;
}

}  // namespace msol::models::gemm
