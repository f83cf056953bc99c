// The fused RMSprop and Adam against torch::optim::RMSprop and Adam: the same parameters and state, bit for bit,
// step after step.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <vector>

#include "algos/fused_optim.h"
#include "models/simd.h"

namespace {

// Parameter shapes of the encoder, per-task heads and priors, including sizes with a vector remainder; eight of
// them, so that the clipping's norm of norms has no remainder either.
std::vector<torch::Tensor> params(uint64_t seed) {
  torch::manual_seed(seed);
  std::vector<torch::Tensor> out;
  for (const auto& shape : std::vector<std::vector<int64_t>>{{72, 512}, {256, 512}, {12, 512, 6}, {12, 2}, {7}, {1003}, {64, 128}, {10, 64, 2}})
    out.push_back(torch::randn(shape).requires_grad_());
  return out;
}

// Two copies of the same parameters, one stepped by the fused optimiser and one by torch's.
template <class Fused = msol::algos::FusedRmsprop, class Reference = torch::optim::RMSprop,
          class Options = torch::optim::RMSpropOptions>
struct Twins {
  std::vector<torch::Tensor> fused_params, torch_params;
  Fused fused;
  Reference reference;
  Twins(uint64_t seed, const Options& o)
      : fused_params(params(seed)), torch_params(params(seed)), fused(fused_params, o), reference(torch_params, o) {}
  // The same gradient, grad_of(parameter), on both copies of every parameter.
  template <class F>
  void give_gradients(F grad_of) {
    for (size_t i = 0; i < fused_params.size(); ++i) {
      const torch::Tensor g = grad_of(fused_params[i]);
      fused_params[i].mutable_grad() = g.clone();
      torch_params[i].mutable_grad() = g.clone();
    }
  }
  void expect_equal_parameters(int step) const {
    for (size_t i = 0; i < fused_params.size(); ++i)
      ASSERT_TRUE(torch::equal(fused_params[i], torch_params[i])) << "parameter " << i << " after step " << step;
  }
};

const auto kPaperOptions = torch::optim::RMSpropOptions(1e-3).alpha(0.99).eps(5e-5);

// Runs body once at every vector width this processor has (models/simd.h: scalar, AVX2, AVX-512), then restores
// the level: each width must give torch's values bit for bit.
template <class F>
void at_every_width(F body) {
  const msol::simd::Level before = msol::simd::level();
  for (int l = 0; l <= int(msol::simd::supported()); ++l) {
    msol::simd::limit(msol::simd::Level(l));
    SCOPED_TRACE(msol::simd::name(msol::simd::Level(l)));
    body();
  }
  msol::simd::limit(before);
}

TEST(FusedRmsprop, StepsBitForBitAsTorchRmspropOverManyStepsWithTheSameStateAtEveryVectorWidth) {
  at_every_width([] {
    Twins<> t(1, kPaperOptions);
    torch::manual_seed(2);
    for (int step = 0; step < 30; ++step) {
      // Gradients of very different scales, some exactly zero.
      t.give_gradients([&](const torch::Tensor& p) {
        return torch::randn_like(p) * std::pow(10.0, step % 7 - 3) * (torch::rand_like(p) > 0.1).to(torch::kFloat);
      });
      t.fused.step();
      t.reference.step();
      t.expect_equal_parameters(step);
    }
    ASSERT_EQ(t.fused.state().size(), t.reference.state().size());
    for (size_t i = 0; i < t.fused_params.size(); ++i) {
      const auto& a = static_cast<torch::optim::RMSpropParamState&>(
          *t.fused.state().at(c10::guts::to_string(t.fused_params[i].unsafeGetTensorImpl())));
      const auto& b = static_cast<torch::optim::RMSpropParamState&>(
          *t.reference.state().at(c10::guts::to_string(t.torch_params[i].unsafeGetTensorImpl())));
      EXPECT_EQ(a.step(), b.step());
      EXPECT_TRUE(torch::equal(a.square_avg(), b.square_avg())) << "square_avg " << i;
    }
  });
}

// clip_and_step against clip_grad_norm_ and then torch's step, with norms far above and far below the bound of
// 0.5 alternating, on one intra-op thread (where the clipping computes every norm without a remainder itself)
// and on two.
template <class T>
void expect_clip_and_step_as_torch(T& t) {
  const int threads = at::get_num_threads();
  for (int step = 0; step < 12; ++step) {
    at::set_num_threads(step < 6 ? 1 : 2);
    const double scale = step % 2 ? 1e-4 : 1.0;
    t.give_gradients([&](const torch::Tensor& p) { return torch::randn_like(p) * scale; });
    const double fused_norm = t.fused.clip_and_step(t.fused_params, 0.5);
    const double torch_norm = torch::nn::utils::clip_grad_norm_(t.torch_params, 0.5);
    t.reference.step();
    EXPECT_EQ(fused_norm, torch_norm) << "step " << step;
    t.expect_equal_parameters(step);
  }
  at::set_num_threads(threads);
}

TEST(FusedRmsprop, ClipAndStepEqualsClipGradNormThenStepBitForBitWithAndWithoutClippingAtEveryVectorWidth) {
  at_every_width([] {
    Twins<> t(4, kPaperOptions);
    torch::manual_seed(5);
    expect_clip_and_step_as_torch(t);
  });
}

TEST(FusedRmsprop, ReleasedGradientsAreWrittenAfreshByTheNextBackwardPass) {
  const torch::Tensor w = torch::ones({3}, torch::requires_grad());
  (w * 2.0).sum().backward();
  msol::algos::release_grads({w});
  EXPECT_FALSE(w.grad().defined());
  (w * 3.0).sum().backward();
  EXPECT_TRUE(torch::equal(w.grad(), torch::full({3}, 3.0f)));
}

TEST(FusedAdam, StepsBitForBitAsTorchAdamOverManyStepsWithTheSameStateAtEveryVectorWidth) {
  using AdamTwins = Twins<msol::algos::FusedAdam, torch::optim::Adam, torch::optim::AdamOptions>;
  at_every_width([] {
    for (const double eps : {1e-5, 1e-8}) {  // MLSH's and MSOL-PPO's
      AdamTwins t(6, torch::optim::AdamOptions(3e-4).eps(eps));
      torch::manual_seed(7);
      for (int step = 0; step < 30; ++step) {
        t.give_gradients([&](const torch::Tensor& p) {
          return torch::randn_like(p) * std::pow(10.0, step % 5 - 2) * (torch::rand_like(p) > 0.1).to(torch::kFloat);
        });
        t.fused.step();
        t.reference.step();
        t.expect_equal_parameters(step);
      }
      for (size_t i = 0; i < t.fused_params.size(); ++i) {
        const auto& a = static_cast<torch::optim::AdamParamState&>(
            *t.fused.state().at(c10::guts::to_string(t.fused_params[i].unsafeGetTensorImpl())));
        const auto& b = static_cast<torch::optim::AdamParamState&>(
            *t.reference.state().at(c10::guts::to_string(t.torch_params[i].unsafeGetTensorImpl())));
        EXPECT_EQ(a.step(), b.step());
        EXPECT_TRUE(torch::equal(a.exp_avg(), b.exp_avg())) << "exp_avg " << i;
        EXPECT_TRUE(torch::equal(a.exp_avg_sq(), b.exp_avg_sq())) << "exp_avg_sq " << i;
      }
    }
  });
}

TEST(FusedAdam, ClipAndStepEqualsClipGradNormThenStepBitForBitWithAndWithoutClippingAtEveryVectorWidth) {
  using AdamTwins = Twins<msol::algos::FusedAdam, torch::optim::Adam, torch::optim::AdamOptions>;
  at_every_width([] {
    AdamTwins t(8, torch::optim::AdamOptions(3e-4).eps(1e-8));
    torch::manual_seed(9);
    expect_clip_and_step_as_torch(t);
  });
}

TEST(FusedAdam, AmsgradFallsBackToTorchAdam) {
  Twins<msol::algos::FusedAdam, torch::optim::Adam, torch::optim::AdamOptions> t(8,
                                                                                 torch::optim::AdamOptions(1e-2).amsgrad(true));
  for (int step = 0; step < 3; ++step) {
    t.give_gradients([](const torch::Tensor& p) { return torch::randn_like(p); });
    t.fused.step();
    t.reference.step();
    t.expect_equal_parameters(step);
  }
}

TEST(FusedRmsprop, MomentumFallsBackToTorchRmsprop) {
  Twins<> t(3, torch::optim::RMSpropOptions(1e-2).momentum(0.9));
  for (int step = 0; step < 3; ++step) {
    t.give_gradients([](const torch::Tensor& p) { return torch::randn_like(p); });
    t.fused.step();
    t.reference.step();
    t.expect_equal_parameters(step);
  }
}

}  // namespace
