// The RecordFunction hook behind FlopCounter: reads the operand shapes of every dispatched mm, addmm, bmm and
// baddbmm at its start.
#include "perf/flop_counter.h"

#include <ATen/record_function.h>

#include "models/gemm.h"
#include "models/row_kernels.h"

#include <cstring>
#include <memory>
#include <stdexcept>

namespace msol::train {
namespace {

thread_local FlopCounter* t_counter = nullptr;
thread_local int t_depth = 0;  // counted products running on this thread (nested ones are not counted)

// The operands' positions among a product's inputs; -1: not a counted product.
int first_operand(const char* name) {
  if (std::strcmp(name, "aten::mm") == 0 || std::strcmp(name, "aten::bmm") == 0) return 0;
  if (std::strcmp(name, "aten::addmm") == 0 || std::strcmp(name, "aten::baddbmm") == 0) return 1;
  return -1;
}

bool transposed(const at::Tensor& t) { return t.size(-1) > 1 && t.stride(-1) != 1; }

struct Counted : at::ObserverContext {};

std::unique_ptr<at::ObserverContext> on_start(const at::RecordFunction& fn) {
  const int first = first_operand(fn.name());
  if (first < 0 || !t_counter) return nullptr;
  if (t_depth++ > 0) return std::make_unique<Counted>();
  const auto inputs = fn.inputs();
  if (inputs.size() < size_t(first + 2) || !inputs[size_t(first)].isTensor() || !inputs[size_t(first + 1)].isTensor())
    return std::make_unique<Counted>();
  const at::Tensor& a = inputs[size_t(first)].toTensor();
  const at::Tensor& b = inputs[size_t(first + 1)].toTensor();
  GemmShape s;
  s.batch = a.dim() == 3 ? a.size(0) : 1;
  s.m = a.size(-2);
  s.k = a.size(-1);
  s.n = b.size(-1);
  s.trans_a = transposed(a);
  s.trans_b = transposed(b);
  t_counter->add(s);
  return std::make_unique<Counted>();
}

void on_end(const at::RecordFunction&, at::ObserverContext* ctx) {
  if (ctx) --t_depth;
}

// The row kernels' products (models/row_kernels.h): `count` rows [1, k] x [k, n], counted as one [count, k] x
// [k, n] product (the same FLOPs; the bench's GEMM rate then times LibTorch on that shape).
void on_row_products(int64_t count, int64_t k, int64_t n) {
  if (t_counter) t_counter->add(GemmShape{1, count, k, n, false, false});
}

void on_gemm_products(int64_t m, int64_t k, int64_t n, bool trans_a, bool trans_b) {
  if (t_counter) t_counter->add(GemmShape{1, m, k, n, trans_a, trans_b, true});
}

}  // namespace

FlopCounter::FlopCounter() : previous_(t_counter) {
  t_counter = this;
  models::rows::product_tally() = on_row_products;
  models::gemm::product_tally() = on_gemm_products;
  handle_ = at::addThreadLocalCallback(at::RecordFunctionCallback(on_start, on_end).needsInputs(true));
}

FlopCounter::~FlopCounter() {
  at::removeCallback(handle_);
  t_counter = previous_;
  if (!t_counter) {
    models::rows::product_tally() = nullptr;
    models::gemm::product_tally() = nullptr;
  }
}

double FlopCounter::flops() const {
  double total = 0.0;
  for (const auto& [shape, count] : shapes_) total += shape.flops() * double(count);
  return total;
}

}  // namespace msol::train
