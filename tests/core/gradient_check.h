// Gradients of a loss and their comparison within float tolerance, shared by the tests of the hand-derived
// backward passes (fused loss and terms, encoder layers).
#pragma once

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <string>
#include <vector>

namespace msol::testing {

// Every parameter's gradient of `loss` (zeros where none flows); earlier gradients are dropped first.
inline std::vector<torch::Tensor> gradients_of(const std::vector<torch::Tensor>& params, const torch::Tensor& loss) {
  for (auto p : params) p.mutable_grad().reset();
  loss.backward();
  std::vector<torch::Tensor> out;
  for (const auto& p : params) out.push_back(p.grad().defined() ? p.grad().clone() : torch::zeros_like(p));
  return out;
}

// Every gradient within 1e-4 relative (1e-6 absolute) of autograd's, and not all of them zero.
inline void expect_close_gradients(const std::vector<torch::Tensor>& want, const std::vector<torch::Tensor>& got,
                                   const std::string& what) {
  ASSERT_EQ(want.size(), got.size()) << what;
  double norm = 0.0;
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_TRUE(torch::allclose(want[i], got[i], 1e-4, 1e-6))
        << what << ": parameter " << i << " differs by " << (want[i] - got[i]).abs().max().item<double>();
    norm += want[i].abs().sum().item<double>();
  }
  EXPECT_GT(norm, 0.0) << what << ": no gradient at all";
}

}  // namespace msol::testing
