// Plain float kernels for one row of the policy at a time: the rollout's sampler (algos/msol_act.cpp
// decide_rows) evaluates its few small heads per row with these instead of ~100 LibTorch operations per step,
// whose dispatch cost (1-3 us each) is most of a step's time on Taxi and Moving Bandits. No torch here.
#pragma once

#include <cstdint>

namespace msol::models::rows {

// y = b + x W for a weight stored [k, n] row-major (TaskHeads' layout: inputs major).
void affine_in_major(const float* x, const float* w, const float* b, int64_t k, int64_t n, float* y);
// y = b + W x for a weight stored [n, k] row-major (torch::nn::Linear's layout: outputs major).
void affine_out_major(const float* x, const float* w, const float* b, int64_t k, int64_t n, float* y);
// The backward pass of the affine maps over `rows` rows at once. Each entry is a chain of fused multiply-adds in
// the order of the rows r, then the outputs j (as y += dy[r, j] x per (r, j) would compute it), whatever the width:
//   w [n, k] += dy^T x   for dy [rows, n], x [rows, k] (a weight's gradient, outputs major);
//   y [rows, k] += dy w  for dy [rows, n], w [n, k]    (the inputs' gradient).
void rank_update(const float* dy, const float* x, int64_t rows, int64_t k, int64_t n, float* w);
void rows_times(const float* dy, const float* w, int64_t rows, int64_t k, int64_t n, float* y);
// y = relu(s + o): the last hidden layer of the encoder from its state and option parts.
void relu_sum(const float* s, const float* o, int64_t k, float* y);
// Its backward: d = g where y > 0, else 0 (what threshold_backward gives).
void relu_grad(const float* y, const float* g, int64_t k, float* d);
// y += x.
void add(const float* x, int64_t k, float* y);
// In place: x becomes log_softmax(x) (x - max - log sum exp(x - max), as LibTorch computes it).
void log_softmax(float* x, int64_t n);
// One category by inverse CDF, exactly as models::sample_categorical: the number of cumulative
// probabilities (summed in double, rounded to float) below u, at most n-1; NaN rows give 0.
int64_t sample(const float* logp, int64_t n, float u);
// The first index of the largest entry.
int64_t argmax(const float* x, int64_t n);
// -sum exp(l) l, the entropy of log-probabilities l.
float entropy(const float* logp, int64_t n);

// Products computed here are reported to the thread's tally (msol bench's executed-FLOP count,
// perf/flop_counter.h), as `count` products [1, k] x [k, n]. Null: nothing is counted.
using ProductTally = void (*)(int64_t count, int64_t k, int64_t n);
ProductTally& product_tally();
// `count` products [1, k] x [k, n] to the thread's tally, if any.
void tally(int64_t count, int64_t k, int64_t n);

}  // namespace msol::models::rows
