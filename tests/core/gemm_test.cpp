// models/gemm.h: oneDNN's products against a double-precision reference, their layouts, the fall-back to
// torch's autograd, and the FLOP counter's view of them.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <array>
#include <cstdio>
#include <utility>
#include <string>

#include "models/gemm.h"
#include "perf/flop_counter.h"

namespace {

namespace gemm = msol::models::gemm;

// Every entry within the float error bound of the exact product: |c - a b| <= 2 K u (|a| |b|), u = 2^-24.
void expect_within_float_bound(const torch::Tensor& c, const torch::Tensor& a, const torch::Tensor& b,
                               const torch::Tensor& bias, const std::string& what) {
  torch::Tensor exact = torch::mm(a.to(torch::kDouble), b.to(torch::kDouble));
  torch::Tensor scale = torch::mm(a.abs().to(torch::kDouble), b.abs().to(torch::kDouble));
  if (bias.defined()) {
    exact = exact + bias.to(torch::kDouble);
    scale = scale + bias.abs().to(torch::kDouble);
  }
  const double k = double(a.size(1)) + (bias.defined() ? 1.0 : 0.0);
  ASSERT_EQ(c.sizes(), exact.sizes()) << what;
  EXPECT_EQ(c.scalar_type(), torch::kFloat) << what;
  const torch::Tensor excess = (c.to(torch::kDouble) - exact).abs() - scale * (2.0 * k * 0x1p-24);
  EXPECT_LE(excess.max().item<double>(), 1e-30) << what;
}

TEST(Gemm, ProductsOfEveryLayoutAreWithinTheFloatErrorBoundOfTheExactProduct) {
  torch::manual_seed(3);
  const std::array<std::array<int64_t, 3>, 7> shapes{{{1, 512, 256}, {50, 512, 256}, {72, 256, 512}, {256, 50, 512}, {180, 512, 6}, {3, 1, 5}, {4, 7, 1}}};
  for (const auto& [m, k, n] : shapes) {
    for (int layout = 0; layout < 4; ++layout) {
      const torch::Tensor a = (layout & 1) ? torch::randn({k, m}).t() : torch::randn({m, k});
      const torch::Tensor b = (layout & 2) ? torch::randn({n, k}).t() : torch::randn({k, n});
      const std::string what = std::to_string(m) + "x" + std::to_string(k) + "x" + std::to_string(n) + " layout " +
                               std::to_string(layout);
      expect_within_float_bound(gemm::mm(a, b), a, b, torch::Tensor(), what);
      expect_within_float_bound(gemm::mm(a, b, gemm::Rows::any), a, b, torch::Tensor(), what + ", rows in any order");
      const torch::Tensor bias = torch::randn({n});
      expect_within_float_bound(gemm::addmm(bias, a, b), a, b, bias, what + " with bias");
    }
  }
}

TEST(Gemm, StridedOperandsAndEmptyShapesGiveTorchsValues) {
  torch::manual_seed(4);
  // A column slice is neither contiguous nor a transposed contiguous matrix.
  const torch::Tensor wide = torch::randn({20, 64});
  const torch::Tensor a = wide.narrow(1, 8, 32), b = torch::randn({32, 16});
  expect_within_float_bound(gemm::mm(a, b), a, b, torch::Tensor(), "column slice");
  EXPECT_TRUE(torch::equal(gemm::mm(torch::randn({0, 5}), torch::randn({5, 3})), torch::zeros({0, 3})));
  EXPECT_TRUE(torch::equal(gemm::mm(torch::randn({4, 0}), torch::randn({0, 3})), torch::zeros({4, 3})));
  const torch::Tensor bias = torch::randn({3});
  EXPECT_TRUE(torch::equal(gemm::addmm(bias, torch::randn({4, 0}), torch::randn({0, 3})), bias.expand({4, 3})));
}

TEST(Gemm, ProductsOfARowDoNotDependOnTheOtherRowsOfTheBatch) {
  // The rollout's tables, its lazy covers and the update's distinct rows encode the same state in batches of
  // different sizes and positions: through gemm::linear (the encoder's layers, weights stored [out, in]) and
  // with an operand stored [in, out], each row's product is the same float, one row alone included.
  torch::manual_seed(5);
  for (const auto& [k, n] : std::array<std::pair<int64_t, int64_t>, 3>{{{512, 256}, {256, 512}, {50, 32}}}) {
    const torch::Tensor a = torch::randn({90, k}), w = torch::randn({n, k}), bias = torch::randn({n});
    const torch::Tensor w_in_major = w.t().contiguous();
    gemm::KeptInMajor kept;
    const torch::Tensor whole = gemm::linear(a, w, bias, kept), whole_in_major = gemm::mm(a, w_in_major);
    for (const int64_t rows : {1, 2, 5, 15, 16, 17, 50, 72}) {
      for (const int64_t first : {0, 3, 18}) {
        const torch::Tensor x = a.narrow(0, first, rows).contiguous();
        const std::string what = std::to_string(k) + "x" + std::to_string(n) + ": " + std::to_string(rows) + " rows from " + std::to_string(first);
        EXPECT_TRUE(torch::equal(gemm::linear(x, w, bias, kept), whole.narrow(0, first, rows))) << what;
        EXPECT_TRUE(torch::equal(gemm::mm(x, w_in_major), whole_in_major.narrow(0, first, rows))) << what << ", [in, out]";
      }
    }
  }
}

TEST(Gemm, TheKeptInMajorCopyFollowsEveryInPlaceChangeOfItsWeight) {
  torch::NoGradGuard no_grad;
  torch::Tensor w = torch::randn({6, 4});
  gemm::KeptInMajor kept;
  const torch::Tensor x = torch::randn({3, 4}), bias = torch::zeros({6});
  const torch::Tensor before = gemm::linear(x, w, bias, kept);
  EXPECT_TRUE(torch::equal(kept.of(w), w.t().contiguous()));
  w.mul_(2.0);  // an optimiser-like in-place step
  EXPECT_TRUE(torch::equal(kept.of(w), w.t().contiguous()));
  EXPECT_TRUE(torch::allclose(gemm::linear(x, w, bias, kept), 2.0 * before));
  w.set_data(torch::randn({6, 4}));  // new storage, as a checkpoint load gives
  EXPECT_TRUE(torch::equal(kept.of(w), w.t().contiguous()));
}

TEST(Gemm, ABiasedProductOfOneRowLeavesTheBiasAlone) {
  // bias.expand({1, n}) is the bias's own storage: the product must not be accumulated into it.
  const torch::Tensor bias = torch::arange(4, torch::kFloat), before = bias.clone();
  const torch::Tensor y = gemm::addmm(bias, torch::ones({1, 3}), torch::ones({3, 4}));
  EXPECT_TRUE(torch::equal(bias, before));
  EXPECT_TRUE(torch::equal(y, (before + 3.0f).unsqueeze(0)));
}

TEST(Gemm, WithGradientsWantedTheProductsAreTorchsOwnUnderAutograd) {
  torch::manual_seed(6);
  const torch::Tensor a = torch::randn({6, 5}, torch::requires_grad()), b = torch::randn({5, 4}, torch::requires_grad());
  const torch::Tensor bias = torch::randn({4}, torch::requires_grad());
  const torch::Tensor c = gemm::mm(a, b), d = gemm::addmm(bias, a, b);
  ASSERT_TRUE(c.requires_grad());
  ASSERT_TRUE(d.requires_grad());
  EXPECT_TRUE(torch::equal(c, torch::mm(a, b)));
  EXPECT_TRUE(torch::equal(d, torch::addmm(bias, a, b)));
  (c.sum() + d.sum()).backward();
  EXPECT_TRUE(torch::allclose(a.grad(), 2.0 * torch::ones({6, 4}).mm(b.detach().t())));
  EXPECT_TRUE(torch::allclose(bias.grad(), torch::full({4}, 6.0)));
}

TEST(Gemm, TheFlopCounterSeesTheProductsOnTheBackendThatRanThem) {
  torch::NoGradGuard no_grad;
  msol::train::FlopCounter counter;
  gemm::mm(torch::ones({3, 8}), torch::ones({8, 2}));
  gemm::addmm(torch::zeros({2}), torch::ones({3, 8}), torch::ones({2, 8}).t());
  EXPECT_DOUBLE_EQ(counter.flops(), 2.0 * (2.0 * 3 * 8 * 2));
  int64_t products = 0;
  for (const auto& [shape, count] : counter.shapes()) {
    products += count;
    EXPECT_EQ(shape.onednn, msol::models::gemm::on_onednn());
  }
  EXPECT_EQ(products, 2);
}

TEST(Gemm, NamesItsBackend) {
  const std::string name = msol::models::gemm::backend();
  std::printf("gemm backend: %s, rows in blocks of %lld\n", name.c_str(), static_cast<long long>(msol::models::gemm::row_block()));
  EXPECT_EQ(msol::models::gemm::on_onednn(), name.rfind("onednn", 0) == 0) << name;
  // oneDNN's products have a block of rows that keeps each row's floats (models/gemm.h: row_block).
  if (msol::models::gemm::on_onednn()) {
    EXPECT_GT(msol::models::gemm::row_block(), 0);
  }
  if (!msol::models::gemm::on_onednn()) {
    EXPECT_EQ(name, "torch");
  }
}

}  // namespace
