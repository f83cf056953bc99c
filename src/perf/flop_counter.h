// Counts the matrix products LibTorch actually executes on this thread (forward and autograd's backward), by
// shape, through the dispatcher's RecordFunction hooks, and those of the row kernels and of the oneDNN products
// (models/row_kernels.h, models/gemm.h) through their tallies: the "executed FLOPs" of `msol bench`, whatever the
// code path (tabulated states, de-duplicated encoder rows, any method). Products called from inside another
// counted product are not counted twice.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <tuple>
#include <vector>

namespace msol::train {

// One executed product shape: [batch x] [m, k] x [k, n]; trans_a/trans_b: the operand is a transposed view
// (its last dimension is not contiguous).
// onednn: computed by models/gemm.h's oneDNN products rather than LibTorch's.
struct GemmShape {
  int64_t batch = 1, m = 0, k = 0, n = 0;
  bool trans_a = false, trans_b = false;
  bool onednn = false;
  double flops() const { return 2.0 * double(batch) * double(m) * double(k) * double(n); }
  auto key() const { return std::tie(batch, m, k, n, trans_a, trans_b, onednn); }
  bool operator<(const GemmShape& o) const { return key() < o.key(); }
  bool operator==(const GemmShape& o) const { return key() == o.key(); }
};

class FlopCounter {
 public:
  // Counts from now until destroyed (one counter per thread at a time).
  FlopCounter();
  ~FlopCounter();
  FlopCounter(const FlopCounter&) = delete;
  FlopCounter& operator=(const FlopCounter&) = delete;

  double flops() const;
  // How many times each shape ran.
  const std::map<GemmShape, int64_t>& shapes() const { return shapes_; }
  void clear() { shapes_.clear(); }

  // Called by the hook.
  void add(const GemmShape& s) { ++shapes_[s]; }

 private:
  uint64_t handle_ = 0;
  FlopCounter* previous_ = nullptr;
  std::map<GemmShape, int64_t> shapes_;
};

}  // namespace msol::train
