// One pass per parameter, each operation rounded to float as torch's tensor operations round it. RMSprop:
// square_avg = alpha * square_avg + (1 - alpha) * g * g; p += -lr * g / (sqrt(square_avg) + eps). Adam: the
// moments, then p += -lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps). LibTorch's CPU kernels may compute addcmul_
// and add_(x, alpha) with one fused multiply-add (it depends on the kernels the machine runs): which rounding
// they use is found once, on probe values, and mirrored; if neither matches, torch steps.
#include "algos/fused_optim.h"

#include <optional>

#include <c10/util/string_utils.h>

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "models/simd.h"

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

// sqrt of all 16 lanes. The mask form (every lane selected) is the same instruction: GCC 12 warns that the
// unmasked _mm512_sqrt_ps's undefined pass-through may be used uninitialised.
__attribute__((target("avx512f"))) inline __m512 sqrt16(__m512 v) {
  return _mm512_mask_sqrt_ps(v, __mmask16(0xFFFF), v);
}

// The same on 16 elements at a time (sqrt and div are most of the pass: twice the width, 0.6 of the time).
template <bool kFused>
__attribute__((target("avx512f"))) void step_avx512(float* w, float* sq, const float* g, int64_t n, Scalars s) {
  const __m512 alpha = _mm512_set1_ps(s.alpha), rest = _mm512_set1_ps(s.rest), eps = _mm512_set1_ps(s.eps),
               step = _mm512_set1_ps(s.step), clip = _mm512_set1_ps(s.clip);
  const bool clipped = s.clip != 1.0f;
  int64_t i = 0;
  for (; i + 16 <= n; i += 16) {
    __m512 gc = _mm512_loadu_ps(g + i);
    if (clipped) gc = _mm512_mul_ps(gc, clip);
    const __m512 decayed = _mm512_mul_ps(_mm512_loadu_ps(sq + i), alpha);
    const __m512 v = kFused ? _mm512_fmadd_ps(_mm512_mul_ps(rest, gc), gc, decayed)
                            : _mm512_add_ps(decayed, _mm512_mul_ps(_mm512_mul_ps(rest, gc), gc));
    _mm512_storeu_ps(sq + i, v);
    const __m512 avg = _mm512_add_ps(sqrt16(v), eps);
    _mm512_storeu_ps(w + i, _mm512_add_ps(_mm512_loadu_ps(w + i), _mm512_div_ps(_mm512_mul_ps(step, gc), avg)));
  }
  for (; i < n; ++i) step_one<kFused>(w, sq, g, i, s);
}

template <bool kFused>
void step_parameter(float* w, float* sq, const float* g, int64_t n, const Scalars& s) {
  switch (simd::level()) {
    case simd::Level::Avx512: return step_avx512<kFused>(w, sq, g, n, s);
    case simd::Level::Avx2: return step_avx2<kFused>(w, sq, g, n, s);
    case simd::Level::Scalar: break;
  }
  for (int64_t i = 0; i < n; ++i) step_one<kFused>(w, sq, g, i, s);
}

void step_parameter(float* w, float* sq, const float* g, int64_t n, const Scalars& s, bool fused) {
  fused ? step_parameter<true>(w, sq, g, n, s) : step_parameter<false>(w, sq, g, n, s);
}

__attribute__((target("fma"))) float fma_of(float a, float b, float c) { return __builtin_fmaf(a, b, c); }

// Probe values from a generator of their own (the run's random streams stay untouched), on a vectorised
// length and a short remainder.
struct Probe {
  static constexpr int64_t kSize = 1027;
  std::vector<float> a, b;
  Probe() : a(kSize), b(kSize) {
    std::mt19937 rng(12345);
    std::uniform_real_distribution<float> small(0.0f, 1e-3f), grad(-1.0f, 1.0f);
    for (size_t i = 0; i < size_t(kSize); ++i) {
      a[i] = small(rng);
      b[i] = grad(rng);
    }
  }
  torch::Tensor tensor(std::vector<float>& v) const { return torch::from_blob(v.data(), {kSize}, torch::kFloat); }
};

// Which of the two roundings `out` shows everywhere.
template <class Plain, class Fused>
Rounding rounding_of(const torch::Tensor& out, Plain plain_of, Fused fused_of) {
  const float* o = out.data_ptr<float>();
  bool plain = true, fused = true;
  for (size_t i = 0; i < size_t(Probe::kSize); ++i) {
    plain = plain && o[i] == plain_of(i);
    fused = fused && o[i] == fused_of(i);
  }
  return plain && !fused ? Rounding::Plain : fused && !plain ? Rounding::FusedMultiplyAdd : Rounding::Unknown;
}

// self.addcmul_(t, t, value): self + value * t * t.
Rounding probe_addcmul() {
  if (!__builtin_cpu_supports("fma")) return Rounding::Plain;  // then neither can LibTorch's kernels fuse
  torch::NoGradGuard no_grad;
  Probe p;
  const float value = float(1 - 0.99);
  const torch::Tensor out = p.tensor(p.a).clone().addcmul_(p.tensor(p.b), p.tensor(p.b), value);
  return rounding_of(
      out, [&](size_t i) { return p.a[i] + value * p.b[i] * p.b[i]; },
      [&](size_t i) { return fma_of(value * p.b[i], p.b[i], p.a[i]); });
}

// self.add_(t, alpha): self + alpha * t.
Rounding probe_add() {
  if (!__builtin_cpu_supports("fma")) return Rounding::Plain;
  torch::NoGradGuard no_grad;
  Probe p;
  const float alpha = float(1 - 0.9);
  const torch::Tensor out = p.tensor(p.a).clone().add_(p.tensor(p.b), alpha);
  return rounding_of(
      out, [&](size_t i) { return p.a[i] + alpha * p.b[i]; }, [&](size_t i) { return fma_of(p.b[i], alpha, p.a[i]); });
}

// t / double: a division by the scalar rounded to float (not a multiplication by its reciprocal).
bool division_is_plain() {
  torch::NoGradGuard no_grad;
  Probe p;
  const double d = std::sqrt(1 - std::pow(0.999, 3));
  const torch::Tensor out = p.tensor(p.b) / d;
  const float* o = out.data_ptr<float>();
  for (size_t i = 0; i < size_t(Probe::kSize); ++i)
    if (o[i] != p.b[i] / float(d)) return false;
  return true;
}

Rounding addcmul_rounding() {
  static const Rounding r = probe_addcmul();
  return r;
}

Rounding add_rounding() {
  static const Rounding r = division_is_plain() ? probe_add() : Rounding::Unknown;
  return r;
}

// A parameter's optimiser state under torch's key, created as torch creates it (step 0, `init` zeroes the
// buffers), with its step count advanced.
template <class State, class Init>
State& stepped_state(torch::optim::Optimizer& optimizer, const torch::Tensor& p, Init init) {
  const std::string key = c10::guts::to_string(p.unsafeGetTensorImpl());
  auto found = optimizer.state().find(key);
  if (found == optimizer.state().end()) {
    auto fresh = std::make_unique<State>();
    fresh->step(0);
    init(*fresh);
    found = optimizer.state().emplace(key, std::move(fresh)).first;
  }
  auto& state = static_cast<State&>(*found->second);
  state.step(state.step() + 1);
  return state;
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
      auto& state = stepped_state<torch::optim::RMSpropParamState>(*this, p, [&](auto& fresh) {
        fresh.square_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
      });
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

namespace {

// clip_grad_norm_'s total norm and coefficient, bit for bit; the fused steps scale the gradients inside their
// pass rather than in place first. Nullopt: no parameter has a gradient.
struct Clip {
  float coefficient;
  double total_norm;
};

// LibTorch's CPU 2-norm of a contiguous float vector whose length is a multiple of 8 (one thread): eight
// float lanes of fused multiply-adds, then the lanes summed in order and the square root. Lengths with a
// remainder, and machines where the probe below disagrees, keep torch's norm.
__attribute__((target("avx2,fma"))) float norm_of_lanes(const float* x, int64_t n) {
  __m256 acc = _mm256_setzero_ps();
  for (int64_t i = 0; i < n; i += 8) {
    const __m256 v = _mm256_loadu_ps(x + i);
    acc = _mm256_fmadd_ps(v, v, acc);
  }
  alignas(32) float lanes[8];
  _mm256_store_ps(lanes, acc);
  float sum = lanes[0];
  for (int j = 1; j < 8; ++j) sum = sum + lanes[j];
  return std::sqrt(sum);
}

bool probe_norm() {
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) return false;
  torch::NoGradGuard no_grad;
  std::mt19937 rng(6789);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  for (const int64_t n : {8, 64, 1024, 4096, 32768}) {
    for (int repeat = 0; repeat < 4; ++repeat) {
      std::vector<float> v(static_cast<size_t>(n));
      for (float& x : v) x = normal(rng) * std::pow(10.0f, float(repeat - 2));
      if (torch::from_blob(v.data(), {n}, torch::kFloat).norm(2.0).item<float>() != norm_of_lanes(v.data(), n))
        return false;
    }
  }
  return true;
}

bool lanes_match_torch() {
  static const bool matches = probe_norm();
  return matches;
}

// t.norm(2.0) of a float tensor, as torch computes it.
float norm2(const torch::Tensor& t) {
  const int64_t n = t.numel();
  if (n > 0 && n % 8 == 0 && t.scalar_type() == torch::kFloat && t.is_contiguous() && t.device().is_cpu() &&
      (n <= at::internal::GRAIN_SIZE || at::get_num_threads() == 1) && lanes_match_torch())
    return norm_of_lanes(t.data_ptr<float>(), n);
  return t.norm(2.0).item<float>();
}

std::optional<Clip> clip_of(const std::vector<torch::Tensor>& params, double max_norm) {
  std::vector<float> norms;
  for (const torch::Tensor& p : params)
    if (p.grad().defined()) norms.push_back(norm2(p.grad()));
  if (norms.empty()) return std::nullopt;
  // torch::stack(norms).norm(2.0), then clamp(max_norm / (total + 1e-6), max 1): the scalars rounded to float
  // as the tensor operations round them.
  const float total =
      norms.size() == 1 ? norms[0] : norm2(torch::from_blob(norms.data(), {int64_t(norms.size())}, torch::kFloat));
  const float coefficient = std::min(float(max_norm) / (total + float(1e-6)), 1.0f);
  return Clip{coefficient, double(total)};
}

// clip_and_step of either optimiser: clip_grad_norm_ and torch's step when the fused pass does not apply.
template <class PlainStep, class FusedStep>
double clip_then_step(const std::vector<torch::Tensor>& params, double max_norm, bool fusable, PlainStep plain,
                      FusedStep fused) {
  if (!fusable) {
    const double norm = torch::nn::utils::clip_grad_norm_(params, max_norm);
    plain();
    return norm;
  }
  const std::optional<Clip> clip = clip_of(params, max_norm);
  if (!clip) return 0.0;
  fused(clip->coefficient);
  return clip->total_norm;
}

}  // namespace

double FusedRmsprop::clip_and_step(const std::vector<torch::Tensor>& params, double max_norm) {
  return clip_then_step(params, max_norm, fusable_now(), [&] { step(); }, [&](float c) { step_fused(c); });
}

namespace {

struct AdamScalars {
  float beta1, rest1, beta2, rest2;  // beta1, 1 - beta1, beta2, 1 - beta2
  float root_bc2, eps, step;         // sqrt(1 - beta2^t), eps, -lr / (1 - beta1^t)
  float clip = 1.0f;                 // clip_grad_norm_'s coefficient, applied to g first (g.mul_(clip))
};

// exp_avg.mul_(beta1).add_(g, 1 - beta1); exp_avg_sq.mul_(beta2).addcmul_(g, g, 1 - beta2);
// denom = (exp_avg_sq.sqrt() / sqrt(bc2)).add_(eps); p.addcdiv_(exp_avg, denom, -lr / bc1).
template <bool kAddFused, bool kMulFused>
inline void adam_one(float* w, float* m, float* v, const float* g_in, int64_t i, const AdamScalars& s) {
  const float g = g_in[i] * s.clip;
  const float mi = kAddFused ? std::fma(g, s.rest1, m[i] * s.beta1) : m[i] * s.beta1 + s.rest1 * g;
  const float vi = kMulFused ? std::fma(s.rest2 * g, g, v[i] * s.beta2) : v[i] * s.beta2 + s.rest2 * g * g;
  m[i] = mi;
  v[i] = vi;
  const float denom = std::sqrt(vi) / s.root_bc2 + s.eps;
  w[i] = w[i] + s.step * mi / denom;
}

template <bool kAddFused, bool kMulFused>
__attribute__((target("avx2,fma"))) void adam_avx2(float* w, float* m, float* v, const float* g, int64_t n,
                                                    AdamScalars s) {
  const __m256 beta1 = _mm256_set1_ps(s.beta1), rest1 = _mm256_set1_ps(s.rest1), beta2 = _mm256_set1_ps(s.beta2),
               rest2 = _mm256_set1_ps(s.rest2), root_bc2 = _mm256_set1_ps(s.root_bc2), eps = _mm256_set1_ps(s.eps),
               step = _mm256_set1_ps(s.step), clip = _mm256_set1_ps(s.clip);
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 gi = _mm256_mul_ps(_mm256_loadu_ps(g + i), clip);
    const __m256 md = _mm256_mul_ps(_mm256_loadu_ps(m + i), beta1);
    const __m256 mi = kAddFused ? _mm256_fmadd_ps(gi, rest1, md) : _mm256_add_ps(md, _mm256_mul_ps(rest1, gi));
    const __m256 vd = _mm256_mul_ps(_mm256_loadu_ps(v + i), beta2);
    const __m256 vi = kMulFused ? _mm256_fmadd_ps(_mm256_mul_ps(rest2, gi), gi, vd)
                                : _mm256_add_ps(vd, _mm256_mul_ps(_mm256_mul_ps(rest2, gi), gi));
    _mm256_storeu_ps(m + i, mi);
    _mm256_storeu_ps(v + i, vi);
    const __m256 denom = _mm256_add_ps(_mm256_div_ps(_mm256_sqrt_ps(vi), root_bc2), eps);
    _mm256_storeu_ps(w + i, _mm256_add_ps(_mm256_loadu_ps(w + i), _mm256_div_ps(_mm256_mul_ps(step, mi), denom)));
  }
  for (; i < n; ++i) adam_one<kAddFused, kMulFused>(w, m, v, g, i, s);
}

template <bool kAddFused, bool kMulFused>
__attribute__((target("avx512f"))) void adam_avx512(float* w, float* m, float* v, const float* g, int64_t n,
                                                     AdamScalars s) {
  const __m512 beta1 = _mm512_set1_ps(s.beta1), rest1 = _mm512_set1_ps(s.rest1), beta2 = _mm512_set1_ps(s.beta2),
               rest2 = _mm512_set1_ps(s.rest2), root_bc2 = _mm512_set1_ps(s.root_bc2), eps = _mm512_set1_ps(s.eps),
               step = _mm512_set1_ps(s.step), clip = _mm512_set1_ps(s.clip);
  int64_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m512 gi = _mm512_mul_ps(_mm512_loadu_ps(g + i), clip);
    const __m512 md = _mm512_mul_ps(_mm512_loadu_ps(m + i), beta1);
    const __m512 mi = kAddFused ? _mm512_fmadd_ps(gi, rest1, md) : _mm512_add_ps(md, _mm512_mul_ps(rest1, gi));
    const __m512 vd = _mm512_mul_ps(_mm512_loadu_ps(v + i), beta2);
    const __m512 vi = kMulFused ? _mm512_fmadd_ps(_mm512_mul_ps(rest2, gi), gi, vd)
                                : _mm512_add_ps(vd, _mm512_mul_ps(_mm512_mul_ps(rest2, gi), gi));
    _mm512_storeu_ps(m + i, mi);
    _mm512_storeu_ps(v + i, vi);
    const __m512 denom = _mm512_add_ps(_mm512_div_ps(sqrt16(vi), root_bc2), eps);
    _mm512_storeu_ps(w + i, _mm512_add_ps(_mm512_loadu_ps(w + i), _mm512_div_ps(_mm512_mul_ps(step, mi), denom)));
  }
  for (; i < n; ++i) adam_one<kAddFused, kMulFused>(w, m, v, g, i, s);
}

template <bool kAddFused, bool kMulFused>
void adam_parameter(float* w, float* m, float* v, const float* g, int64_t n, const AdamScalars& s) {
  switch (simd::level()) {
    case simd::Level::Avx512: return adam_avx512<kAddFused, kMulFused>(w, m, v, g, n, s);
    case simd::Level::Avx2: return adam_avx2<kAddFused, kMulFused>(w, m, v, g, n, s);
    case simd::Level::Scalar: break;
  }
  for (int64_t i = 0; i < n; ++i) adam_one<kAddFused, kMulFused>(w, m, v, g, i, s);
}

bool fusable(const torch::optim::AdamOptions& o) { return o.weight_decay() == 0.0 && !o.amsgrad(); }

}  // namespace

bool FusedAdam::fusable_now() {
  bool all = add_rounding() != Rounding::Unknown && addcmul_rounding() != Rounding::Unknown;
  for (auto& group : param_groups())
    for (auto& p : group.params())
      if (p.grad().defined() &&
          (!fusable(static_cast<torch::optim::AdamOptions&>(group.options())) || !fusable(p, p.grad())))
        all = false;
  return all;
}

torch::Tensor FusedAdam::step(LossClosure closure) {
  if (!fusable_now()) return torch::optim::Adam::step(std::move(closure));
  torch::Tensor loss;
  if (closure != nullptr) {
    at::AutoGradMode enable_grad(true);
    loss = closure();
  }
  step_fused(1.0f);
  return loss;
}

double FusedAdam::clip_and_step(const std::vector<torch::Tensor>& params, double max_norm) {
  return clip_then_step(params, max_norm, fusable_now(), [&] { step(); }, [&](float c) { step_fused(c); });
}

void FusedAdam::step_fused(float clip) {
  torch::NoGradGuard no_grad;
  const Rounding add = add_rounding(), mul = addcmul_rounding();
  const bool add_fused = add == Rounding::FusedMultiplyAdd, mul_fused = mul == Rounding::FusedMultiplyAdd;
  for (auto& group : param_groups()) {
    const auto& o = static_cast<torch::optim::AdamOptions&>(group.options());
    const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      auto& state = stepped_state<torch::optim::AdamParamState>(*this, p, [&](auto& fresh) {
        fresh.exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        fresh.exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
      });
      if (!state.exp_avg().is_contiguous()) state.exp_avg(state.exp_avg().contiguous());
      if (!state.exp_avg_sq().is_contiguous()) state.exp_avg_sq(state.exp_avg_sq().contiguous());
      const double bias_correction1 = 1 - std::pow(beta1, double(state.step()));
      const double bias_correction2 = 1 - std::pow(beta2, double(state.step()));
      const AdamScalars s{float(beta1),     float(1 - beta1), float(beta2),
                          float(1 - beta2), float(std::sqrt(bias_correction2)), float(o.eps()),
                          float(-(o.lr() / bias_correction1)), clip};
      float* w = p.data_ptr<float>();
      float* m = state.exp_avg().data_ptr<float>();
      float* v = state.exp_avg_sq().data_ptr<float>();
      const float* g = p.grad().data_ptr<float>();
      const int64_t n = p.numel();
      if (add_fused && mul_fused)
        adam_parameter<true, true>(w, m, v, g, n, s);
      else if (add_fused)
        adam_parameter<true, false>(w, m, v, g, n, s);
      else if (mul_fused)
        adam_parameter<false, true>(w, m, v, g, n, s);
      else
        adam_parameter<false, false>(w, m, v, g, n, s);
      p.unsafeGetTensorImpl()->bump_version();
    }
  }
}

void release_grads(const std::vector<torch::Tensor>& params) {
  for (const torch::Tensor& p : params)
    if (p.mutable_grad().defined()) p.mutable_grad().reset();
}

void reset_optimizer_rows(torch::optim::Optimizer& opt, const std::vector<torch::Tensor>& params, int row) {
  torch::NoGradGuard no_grad;
  auto zero_row = [row](const torch::Tensor& t) {
    if (t.defined()) t[row].zero_();
  };
  for (const auto& p : params) {
    auto it = opt.state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
    if (it == opt.state().end()) continue;
    if (auto* rms = dynamic_cast<torch::optim::RMSpropParamState*>(it->second.get())) {
      for (const auto& t : {rms->square_avg(), rms->momentum_buffer(), rms->grad_avg()}) zero_row(t);
    } else if (auto* adam = dynamic_cast<torch::optim::AdamParamState*>(it->second.get())) {
      for (const auto& t : {adam->exp_avg(), adam->exp_avg_sq(), adam->max_exp_avg_sq()}) zero_row(t);
    }
  }
}

}  // namespace msol::algos
