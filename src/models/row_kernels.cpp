// Row kernels: AVX2/FMA where the CPU has them (models/simd.h), plain loops otherwise; the gradient kernels also
// at AVX-512.
#include "models/row_kernels.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>

#include "models/simd.h"

namespace msol::models::rows {
namespace {

bool has_avx2() { return simd::level() >= simd::Level::Avx2; }
bool has_avx512() { return simd::level() >= simd::Level::Avx512; }

void affine_in_major_plain(const float* x, const float* w, const float* b, int64_t k, int64_t n, float* y) {
  for (int64_t j = 0; j < n; ++j) y[j] = b[j];
  for (int64_t i = 0; i < k; ++i)
    for (int64_t j = 0; j < n; ++j) y[j] += x[i] * w[i * n + j];
}

void affine_out_major_plain(const float* x, const float* w, const float* b, int64_t k, int64_t n, float* y) {
  for (int64_t j = 0; j < n; ++j) {
    float s = 0.0f;
    for (int64_t i = 0; i < k; ++i) s += x[i] * w[j * k + i];
    y[j] = b[j] + s;
  }
}

// Lanes 0..width-1 set.
__attribute__((target("avx2"))) __m256i lanes(int64_t width) {
  const __m256i index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(int(width)), index);
}

// Eight outputs at a time; four accumulators over the inputs hide the FMA latency.
__attribute__((target("avx2,fma"))) void affine_in_major_avx2(const float* x, const float* w, const float* b, int64_t k,
                                                              int64_t n, float* y) {
  for (int64_t c = 0; c < n; c += 8) {
    const __m256i mask = lanes(std::min<int64_t>(8, n - c));
    __m256 a0 = _mm256_maskload_ps(b + c, mask), a1 = _mm256_setzero_ps(), a2 = a1, a3 = a1;
    const float* col = w + c;
    int64_t i = 0;
    for (; i + 4 <= k; i += 4) {
      a0 = _mm256_fmadd_ps(_mm256_set1_ps(x[i]), _mm256_maskload_ps(col + i * n, mask), a0);
      a1 = _mm256_fmadd_ps(_mm256_set1_ps(x[i + 1]), _mm256_maskload_ps(col + (i + 1) * n, mask), a1);
      a2 = _mm256_fmadd_ps(_mm256_set1_ps(x[i + 2]), _mm256_maskload_ps(col + (i + 2) * n, mask), a2);
      a3 = _mm256_fmadd_ps(_mm256_set1_ps(x[i + 3]), _mm256_maskload_ps(col + (i + 3) * n, mask), a3);
    }
    for (; i < k; ++i) a0 = _mm256_fmadd_ps(_mm256_set1_ps(x[i]), _mm256_maskload_ps(col + i * n, mask), a0);
    _mm256_maskstore_ps(y + c, mask, _mm256_add_ps(_mm256_add_ps(a0, a1), _mm256_add_ps(a2, a3)));
  }
}

__attribute__((target("avx2,fma"))) float dot_avx2(const float* x, const float* v, int64_t k) {
  __m256 a0 = _mm256_setzero_ps(), a1 = a0;
  int64_t i = 0;
  for (; i + 16 <= k; i += 16) {
    a0 = _mm256_fmadd_ps(_mm256_loadu_ps(x + i), _mm256_loadu_ps(v + i), a0);
    a1 = _mm256_fmadd_ps(_mm256_loadu_ps(x + i + 8), _mm256_loadu_ps(v + i + 8), a1);
  }
  for (; i + 8 <= k; i += 8) a0 = _mm256_fmadd_ps(_mm256_loadu_ps(x + i), _mm256_loadu_ps(v + i), a0);
  const __m256 a = _mm256_add_ps(a0, a1);
  const __m128 h = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
  const __m128 q = _mm_add_ps(h, _mm_movehl_ps(h, h));
  float s = _mm_cvtss_f32(_mm_add_ss(q, _mm_shuffle_ps(q, q, 1)));
  for (; i < k; ++i) s += x[i] * v[i];
  return s;
}

__attribute__((target("avx2,fma"))) void affine_out_major_avx2(const float* x, const float* w, const float* b, int64_t k,
                                                               int64_t n, float* y) {
  for (int64_t j = 0; j < n; ++j) y[j] = b[j] + dot_avx2(x, w + j * k, k);
}

__attribute__((target("avx2"))) void relu_sum_avx2(const float* s, const float* o, int64_t k, float* y) {
  const __m256 zero = _mm256_setzero_ps();
  int64_t i = 0;
  for (; i + 8 <= k; i += 8)
    _mm256_storeu_ps(y + i, _mm256_max_ps(_mm256_add_ps(_mm256_loadu_ps(s + i), _mm256_loadu_ps(o + i)), zero));
  for (; i < k; ++i) y[i] = std::max(s[i] + o[i], 0.0f);
}

// rank_update for NJ (1..8) rows of w at once: NJ x IB accumulators, IB blocks of 8 columns, run over every row
// r (IB blocks side by side keep the FMA units busy when NJ is small: each accumulator is a chain over r).
template <int NJ, int IB>
__attribute__((target("avx2,fma"))) int64_t rank_update_blocks(const float* dy, int64_t ldd, const float* x, int64_t rows,
                                                               int64_t k, float* w, int64_t i) {
  for (; i + 8 * IB <= k; i += 8 * IB) {
    __m256 acc[IB][NJ];
    for (int q = 0; q < IB; ++q)
      for (int j = 0; j < NJ; ++j) acc[q][j] = _mm256_loadu_ps(w + j * k + i + 8 * q);
    for (int64_t r = 0; r < rows; ++r) {
      for (int q = 0; q < IB; ++q) {
        const __m256 xv = _mm256_loadu_ps(x + r * k + i + 8 * q);
        for (int j = 0; j < NJ; ++j) acc[q][j] = _mm256_fmadd_ps(_mm256_set1_ps(dy[r * ldd + j]), xv, acc[q][j]);
      }
    }
    for (int q = 0; q < IB; ++q)
      for (int j = 0; j < NJ; ++j) _mm256_storeu_ps(w + j * k + i + 8 * q, acc[q][j]);
  }
  return i;
}

// Columns i.. one by one (the tail past the last 8-wide block), in an fma function so that std::fma is the
// instruction.
template <int NJ>
__attribute__((target("avx2,fma"))) void rank_update_columns(const float* dy, int64_t ldd, const float* x,
                                                            int64_t rows, int64_t k, float* w, int64_t i) {
  for (; i < k; ++i)
    for (int j = 0; j < NJ; ++j) {
      float v = w[j * k + i];
      for (int64_t r = 0; r < rows; ++r) v = std::fma(dy[r * ldd + j], x[r * k + i], v);
      w[j * k + i] = v;
    }
}

template <int NJ, int IB>
__attribute__((target("avx2,fma"))) void rank_update_avx2(const float* dy, int64_t ldd, const float* x, int64_t rows,
                                                         int64_t k, float* w) {
  int64_t i = rank_update_blocks<NJ, IB>(dy, ldd, x, rows, k, w, 0);
  if (IB > 1) i = rank_update_blocks<NJ, 1>(dy, ldd, x, rows, k, w, i);
  rank_update_columns<NJ>(dy, ldd, x, rows, k, w, i);
}

// One row from column i: four blocks of 8 columns side by side, then single blocks, then single columns; each
// accumulator is a chain over the outputs j.
__attribute__((target("avx2,fma"))) void rows_times_row_avx2(const float* dy, const float* w, int64_t k, int64_t n,
                                                             float* y, int64_t i) {
  for (; i + 32 <= k; i += 32) {
    __m256 a0 = _mm256_loadu_ps(y + i), a1 = _mm256_loadu_ps(y + i + 8), a2 = _mm256_loadu_ps(y + i + 16),
           a3 = _mm256_loadu_ps(y + i + 24);
    for (int64_t j = 0; j < n; ++j) {
      const __m256 d = _mm256_set1_ps(dy[j]);
      const float* wj = w + j * k + i;
      a0 = _mm256_fmadd_ps(d, _mm256_loadu_ps(wj), a0);
      a1 = _mm256_fmadd_ps(d, _mm256_loadu_ps(wj + 8), a1);
      a2 = _mm256_fmadd_ps(d, _mm256_loadu_ps(wj + 16), a2);
      a3 = _mm256_fmadd_ps(d, _mm256_loadu_ps(wj + 24), a3);
    }
    _mm256_storeu_ps(y + i, a0);
    _mm256_storeu_ps(y + i + 8, a1);
    _mm256_storeu_ps(y + i + 16, a2);
    _mm256_storeu_ps(y + i + 24, a3);
  }
  for (; i + 8 <= k; i += 8) {
    __m256 acc = _mm256_loadu_ps(y + i);
    for (int64_t j = 0; j < n; ++j) acc = _mm256_fmadd_ps(_mm256_set1_ps(dy[j]), _mm256_loadu_ps(w + j * k + i), acc);
    _mm256_storeu_ps(y + i, acc);
  }
  for (; i < k; ++i) {
    float v = y[i];
    for (int64_t j = 0; j < n; ++j) v = std::fma(dy[j], w[j * k + i], v);
    y[i] = v;
  }
}

__attribute__((target("avx2,fma"))) void rows_times_avx2(const float* dy, const float* w, int64_t rows, int64_t k,
                                                         int64_t n, float* y) {
  for (int64_t r = 0; r < rows; ++r, y += k, dy += n) rows_times_row_avx2(dy, w, k, n, y, 0);
}

// rank_update_blocks and rows_times_avx2 on 16 columns per register. Each entry is the same chain of fused
// multiply-adds as at 8 (the columns are independent), so the results are the same bit for bit; columns left
// over go to the 8-wide kernels.
template <int NJ, int IB>
__attribute__((target("avx512f"))) int64_t rank_update_blocks16(const float* dy, int64_t ldd, const float* x,
                                                                 int64_t rows, int64_t k, float* w, int64_t i) {
  for (; i + 16 * IB <= k; i += 16 * IB) {
    __m512 acc[IB][NJ];
    for (int q = 0; q < IB; ++q)
      for (int j = 0; j < NJ; ++j) acc[q][j] = _mm512_loadu_ps(w + j * k + i + 16 * q);
    for (int64_t r = 0; r < rows; ++r) {
      for (int q = 0; q < IB; ++q) {
        const __m512 xv = _mm512_loadu_ps(x + r * k + i + 16 * q);
        for (int j = 0; j < NJ; ++j) acc[q][j] = _mm512_fmadd_ps(_mm512_set1_ps(dy[r * ldd + j]), xv, acc[q][j]);
      }
    }
    for (int q = 0; q < IB; ++q)
      for (int j = 0; j < NJ; ++j) _mm512_storeu_ps(w + j * k + i + 16 * q, acc[q][j]);
  }
  return i;
}

template <int NJ, int IB>
__attribute__((target("avx2,fma,avx512f"))) void rank_update_avx512(const float* dy, int64_t ldd, const float* x,
                                                                   int64_t rows, int64_t k, float* w) {
  int64_t i = rank_update_blocks16<NJ, IB>(dy, ldd, x, rows, k, w, 0);
  if (IB > 1) i = rank_update_blocks16<NJ, 1>(dy, ldd, x, rows, k, w, i);
  i = rank_update_blocks<NJ, 1>(dy, ldd, x, rows, k, w, i);
  rank_update_columns<NJ>(dy, ldd, x, rows, k, w, i);
}

__attribute__((target("avx2,fma,avx512f"))) void rows_times_avx512(const float* dy, const float* w, int64_t rows,
                                                                  int64_t k, int64_t n, float* y) {
  for (int64_t r = 0; r < rows; ++r, y += k, dy += n) {
    int64_t i = 0;
    for (; i + 64 <= k; i += 64) {
      __m512 a0 = _mm512_loadu_ps(y + i), a1 = _mm512_loadu_ps(y + i + 16), a2 = _mm512_loadu_ps(y + i + 32),
             a3 = _mm512_loadu_ps(y + i + 48);
      for (int64_t j = 0; j < n; ++j) {
        const __m512 d = _mm512_set1_ps(dy[j]);
        const float* wj = w + j * k + i;
        a0 = _mm512_fmadd_ps(d, _mm512_loadu_ps(wj), a0);
        a1 = _mm512_fmadd_ps(d, _mm512_loadu_ps(wj + 16), a1);
        a2 = _mm512_fmadd_ps(d, _mm512_loadu_ps(wj + 32), a2);
        a3 = _mm512_fmadd_ps(d, _mm512_loadu_ps(wj + 48), a3);
      }
      _mm512_storeu_ps(y + i, a0);
      _mm512_storeu_ps(y + i + 16, a1);
      _mm512_storeu_ps(y + i + 32, a2);
      _mm512_storeu_ps(y + i + 48, a3);
    }
    for (; i + 16 <= k; i += 16) {
      __m512 acc = _mm512_loadu_ps(y + i);
      for (int64_t j = 0; j < n; ++j) acc = _mm512_fmadd_ps(_mm512_set1_ps(dy[j]), _mm512_loadu_ps(w + j * k + i), acc);
      _mm512_storeu_ps(y + i, acc);
    }
    rows_times_row_avx2(dy, w, k, n, y, i);  // under 16 columns left: 8-wide blocks and single columns
  }
}

__attribute__((target("avx2"))) void relu_grad_avx2(const float* y, const float* g, int64_t k, float* d) {
  const __m256 zero = _mm256_setzero_ps();
  int64_t i = 0;
  for (; i + 8 <= k; i += 8)
    _mm256_storeu_ps(d + i, _mm256_and_ps(_mm256_cmp_ps(_mm256_loadu_ps(y + i), zero, _CMP_GT_OQ), _mm256_loadu_ps(g + i)));
  for (; i < k; ++i) d[i] = y[i] > 0.0f ? g[i] : 0.0f;
}

__attribute__((target("avx2"))) void add_avx2(const float* x, int64_t k, float* y) {
  int64_t i = 0;
  for (; i + 8 <= k; i += 8) _mm256_storeu_ps(y + i, _mm256_add_ps(_mm256_loadu_ps(y + i), _mm256_loadu_ps(x + i)));
  for (; i < k; ++i) y[i] = y[i] + x[i];
}

}  // namespace

void rank_update(const float* dy, const float* x, int64_t rows, int64_t k, int64_t n, float* w) {
  if (!has_avx2()) {
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t j = 0; j < n; ++j)
        for (int64_t i = 0; i < k; ++i) w[j * k + i] = std::fma(dy[r * n + j], x[r * k + i], w[j * k + i]);
    return;
  }
  using Block = void (*)(const float*, int64_t, const float*, int64_t, int64_t, float*);
  static constexpr Block blocks[8] = {rank_update_avx2<1, 4>, rank_update_avx2<2, 4>, rank_update_avx2<3, 2>,
                                      rank_update_avx2<4, 2>, rank_update_avx2<5, 2>, rank_update_avx2<6, 2>,
                                      rank_update_avx2<7, 1>, rank_update_avx2<8, 1>};
  // With 32 registers: NJ x IB accumulators up to 16.
  static constexpr Block blocks16[8] = {rank_update_avx512<1, 4>, rank_update_avx512<2, 4>, rank_update_avx512<3, 4>,
                                        rank_update_avx512<4, 4>, rank_update_avx512<5, 2>, rank_update_avx512<6, 2>,
                                        rank_update_avx512<7, 2>, rank_update_avx512<8, 2>};
  const Block* chosen = has_avx512() ? blocks16 : blocks;
  for (int64_t j = 0; j < n; j += 8) chosen[std::min<int64_t>(8, n - j) - 1](dy + j, n, x, rows, k, w + j * k);
}

void rows_times(const float* dy, const float* w, int64_t rows, int64_t k, int64_t n, float* y) {
  if (has_avx512()) return rows_times_avx512(dy, w, rows, k, n, y);
  if (has_avx2()) return rows_times_avx2(dy, w, rows, k, n, y);
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t j = 0; j < n; ++j)
      for (int64_t i = 0; i < k; ++i) y[r * k + i] = std::fma(dy[r * n + j], w[j * k + i], y[r * k + i]);
}

void affine_in_major(const float* x, const float* w, const float* b, int64_t k, int64_t n, float* y) {
  has_avx2() ? affine_in_major_avx2(x, w, b, k, n, y) : affine_in_major_plain(x, w, b, k, n, y);
}

void affine_out_major(const float* x, const float* w, const float* b, int64_t k, int64_t n, float* y) {
  has_avx2() ? affine_out_major_avx2(x, w, b, k, n, y) : affine_out_major_plain(x, w, b, k, n, y);
}

void relu_sum(const float* s, const float* o, int64_t k, float* y) {
  if (has_avx2()) return relu_sum_avx2(s, o, k, y);
  for (int64_t i = 0; i < k; ++i) y[i] = std::max(s[i] + o[i], 0.0f);
}

void relu_grad(const float* y, const float* g, int64_t k, float* d) {
  if (has_avx2()) return relu_grad_avx2(y, g, k, d);
  for (int64_t i = 0; i < k; ++i) d[i] = y[i] > 0.0f ? g[i] : 0.0f;
}

void add(const float* x, int64_t k, float* y) {
  if (has_avx2()) return add_avx2(x, k, y);
  for (int64_t i = 0; i < k; ++i) y[i] = y[i] + x[i];
}

void log_softmax(float* x, int64_t n) {
  float top = x[0];
  for (int64_t j = 1; j < n; ++j) top = std::max(top, x[j]);
  float sum = 0.0f;
  for (int64_t j = 0; j < n; ++j) sum += std::exp(x[j] - top);
  const float shift = top + std::log(sum);
  for (int64_t j = 0; j < n; ++j) x[j] -= shift;
}

int64_t sample(const float* logp, int64_t n, float u) {
  double cdf = 0.0;
  int64_t below = 0;
  for (int64_t j = 0; j < n; ++j) {
    cdf += double(std::exp(logp[j]));
    below += float(cdf) < u ? 1 : 0;
  }
  return std::min(below, n - 1);
}

int64_t argmax(const float* x, int64_t n) {
  int64_t best = 0;
  for (int64_t j = 1; j < n; ++j)
    if (x[j] > x[best]) best = j;
  return best;
}

float entropy(const float* logp, int64_t n) {
  float s = 0.0f;
  for (int64_t j = 0; j < n; ++j) s += std::exp(logp[j]) * logp[j];
  return -s;
}

ProductTally& product_tally() {
  thread_local ProductTally tally = nullptr;
  return tally;
}

void tally(int64_t count, int64_t k, int64_t n) {
  if (ProductTally t = product_tally()) t(count, k, n);
}

}  // namespace msol::models::rows
