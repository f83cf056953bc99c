// One pass per parameter: square_avg = alpha * square_avg + (1 - alpha) * g * g; p += -lr * g / (sqrt(square_avg)
// + eps), each operation rounded to float as torch::optim::RMSprop's tensor operations round it. LibTorch's
// CPU kernels may compute addcmul_ with one fused multiply-add (it depends on the kernels the machine runs):
// which rounding they use is found once, on probe values, and mirrored; if neither matches, torch steps.
#include "algos/fused_rmsprop.h"

#include <c10/util/string_utils.h>

#include <immintrin.h>

#include <cmath>
#include <memory>
#include <random>
#include <vector>

namespace msol::algos {
namespace {

enum class Rounding { Plain, FusedMultiplyAdd, Unknown };

struct Scalars {
  float alpha, rest, eps, step;  // alpha, 1 - alpha, eps, -lr, converted to float as the tensor operations do
  float clip;                    // the gradient clipping coefficient (1: none)
};

// One element: the gradient clipped (clip_grad_norm_'s mul_; skipped at 1, where it is exact), then
// square_avg.mul_(alpha).addcmul_(g, g, 1 - alpha), avg = square_avg.sqrt().add_(eps), p.addcdiv_(g, avg, -lr).
template <bool kFused>
inline void step_one(float* w, float* sq, const float* g, int64_t i, const Scalars& s) {
  const float gc = s.clip == 1.0f ? g[i] : g[i] * s.clip;
  float v;
  if constexpr (kFused)
    v = std::fma(s.rest * gc, gc, sq[i] * s.alpha);
  else
    v = sq[i] * s.alpha + s.rest * gc * gc;
  sq[i] = v;
  const float avg = std::sqrt(v) + s.eps;
  w[i] = w[i] + s.step * gc / avg;
}

// The same operations on 8 elements at a time (each rounded exactly as the scalar ones), the rest one by one.
template <bool kFused>
__attribute__((target("avx2,fma"))) void step_avx2(float* w, float* sq, const float* g, int64_t n, Scalars s) {
  const __m256 alpha = _mm256_set1_ps(s.alpha), rest = _mm256_set1_ps(s.rest), eps = _mm256_set1_ps(s.eps),
               step = _mm256_set1_ps(s.step), clip = _mm256_set1_ps(s.clip);
  const bool clipped = s.clip != 1.0f;
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    __m256 gc = _mm256_loadu_ps(g + i);
    if (clipped) gc = _mm256_mul_ps(gc, clip);
    const __m256 decayed = _mm256_mul_ps(_mm256_loadu_ps(sq + i), alpha);
    const __m256 v = kFused ? _mm256_fmadd_ps(_mm256_mul_ps(rest, gc), gc, decayed)
                            : _mm256_add_ps(decayed, _mm256_mul_ps(_mm256_mul_ps(rest, gc), gc));
    _mm256_storeu_ps(sq + i, v);
    const __m256 avg = _mm256_add_ps(_mm256_sqrt_ps(v), eps);
    _mm256_storeu_ps(w + i, _mm256_add_ps(_mm256_loadu_ps(w + i), _mm256_div_ps(_mm256_mul_ps(step, gc), avg)));
  }
  for (; i < n; ++i) step_one<kFused>(w, sq, g, i, s);
}

void step_parameter(float* w, float* sq, const float* g, int64_t n, const Scalars& s, bool fused) {
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
    if (fused)
      step_avx2<true>(w, sq, g, n, s);
    else
      step_avx2<false>(w, sq, g, n, s);
  } else if (fused) {
    for (int64_t i = 0; i < n; ++i) step_one<true>(w, sq, g, i, s);
  } else {
    for (int64_t i = 0; i < n; ++i) step_one<false>(w, sq, g, i, s);
  }
}

__attribute__((target("fma"))) float fma_of(float a, float b, float c) { return __builtin_fmaf(a, b, c); }

// Compares LibTorch's addcmul_ with both roundings on values where they differ, on a vectorised length and a
// short remainder.
Rounding probe_addcmul() {
  if (!__builtin_cpu_supports("fma")) return Rounding::Plain;  // then neither can LibTorch's kernels fuse
  torch::NoGradGuard no_grad;
  // Probe values from a generator of their own: the run's random streams stay untouched.
  std::mt19937 rng(12345);
  std::uniform_real_distribution<float> small(0.0f, 1e-3f), grad(-1.0f, 1.0f);
  constexpr int64_t kProbe = 1027;
  std::vector<float> a(kProbe), b(kProbe);
  for (int64_t i = 0; i < kProbe; ++i) {
    a[size_t(i)] = small(rng);
    b[size_t(i)] = grad(rng);
  }
  const torch::Tensor t = torch::from_blob(b.data(), {kProbe}, torch::kFloat);
  const float value = float(1 - 0.99);
  const torch::Tensor out = torch::from_blob(a.data(), {kProbe}, torch::kFloat).clone().addcmul_(t, t, value);
  const float* o = out.data_ptr<float>();
  bool plain = true, fused = true;
  for (size_t i = 0; i < size_t(kProbe); ++i) {
    plain = plain && o[i] == a[i] + value * b[i] * b[i];
    fused = fused && o[i] == fma_of(value * b[i], b[i], a[i]);
  }
  return plain && !fused ? Rounding::Plain : fused && !plain ? Rounding::FusedMultiplyAdd : Rounding::Unknown;
}

Rounding addcmul_rounding() {
  static const Rounding r = probe_addcmul();
  return r;
}

bool fusable(const torch::optim::RMSpropOptions& o) {
  return o.momentum() == 0.0 && !o.centered() && o.weight_decay() == 0.0;
}

bool fusable(const torch::Tensor& p, const torch::Tensor& g) {
  return p.scalar_type() == torch::kFloat && g.scalar_type() == torch::kFloat && p.is_contiguous() &&
         g.is_contiguous() && !g.is_sparse() && p.device().is_cpu() && g.device().is_cpu();
}

}  // namespace

bool FusedRmsprop::fusable_now() {
  if (addcmul_rounding() == Rounding::Unknown) return false;
  for (auto& group : param_groups())
    for (auto& p : group.params())
      if (p.grad().defined() &&
          (!fusable(static_cast<torch::optim::RMSpropOptions&>(group.options())) || !fusable(p, p.grad())))
        return false;
  return true;
}

void FusedRmsprop::step_fused(float clip) {
  torch::NoGradGuard no_grad;
  const bool fused = addcmul_rounding() == Rounding::FusedMultiplyAdd;
  for (auto& group : param_groups()) {
    const auto& o = static_cast<torch::optim::RMSpropOptions&>(group.options());
    const Scalars s{float(o.alpha()), float(1 - o.alpha()), float(o.eps()), float(-o.lr()), clip};
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      const std::string key = c10::guts::to_string(p.unsafeGetTensorImpl());
      auto found = state().find(key);
      if (found == state().end()) {
        auto fresh = std::make_unique<torch::optim::RMSpropParamState>();
        fresh->step(0);
        fresh->square_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        found = state().emplace(key, std::move(fresh)).first;
      }
      auto& state = static_cast<torch::optim::RMSpropParamState&>(*found->second);
      state.step(state.step() + 1);
      if (!state.square_avg().is_contiguous()) state.square_avg(state.square_avg().contiguous());
      step_parameter(p.data_ptr<float>(), state.square_avg().data_ptr<float>(), p.grad().data_ptr<float>(), p.numel(),
                     s, fused);
      p.unsafeGetTensorImpl()->bump_version();  // an in-place change, as addcdiv_ would record
    }
  }
}

torch::Tensor FusedRmsprop::step(LossClosure closure) {
  if (!fusable_now()) return torch::optim::RMSprop::step(std::move(closure));
  torch::Tensor loss;
  if (closure != nullptr) {
    at::AutoGradMode enable_grad(true);
    loss = closure();
  }
  step_fused(1.0f);
  return loss;
}

double FusedRmsprop::clip_and_step(const std::vector<torch::Tensor>& params, double max_norm) {
  if (!fusable_now()) {
    const double norm = torch::nn::utils::clip_grad_norm_(params, max_norm);
    step();
    return norm;
  }
  // clip_grad_norm_'s total norm and coefficient, operation for operation; the gradients are scaled inside the
  // step rather than in place first.
  std::vector<torch::Tensor> norms;
  for (const torch::Tensor& p : params)
    if (p.grad().defined()) norms.push_back(p.grad().norm(2.0));
  if (norms.empty()) return 0.0;
  const torch::Tensor total = norms.size() == 1 ? norms[0] : torch::stack(norms).norm(2.0);
  const torch::Tensor coef = torch::clamp(max_norm / (total + 1e-6), c10::nullopt, 1.0);
  step_fused(coef.item<float>());
  return total.item<double>();
}

void release_grads(const std::vector<torch::Tensor>& params) {
  for (const torch::Tensor& p : params)
    if (p.mutable_grad().defined()) p.mutable_grad().reset();
}

}  // namespace msol::algos
