// Sampling order and regularised-reward terms of one step; thread pinning.
#include "train/act.h"

#include <dlfcn.h>
#include <malloc.h>

#include "algos/msol.h"

namespace msol::train {
namespace {

torch::Tensor pick(const torch::Tensor& logp, const torch::Tensor& index) {
  return logp.gather(1, index.unsqueeze(1)).squeeze(1);
}

torch::Tensor choose(const torch::Tensor& logp, bool greedy, at::Generator& gen) {
  return greedy ? logp.argmax(-1) : models::sample_categorical(logp, gen);
}

}  // namespace

Decision decide(models::PolicyPass& pass, const torch::Tensor& z_prev,
                const torch::Tensor& start, const ActOptions& o, at::Generator& gen) {
  Decision d;
  const int64_t n = z_prev.size(0);
  d.mask = 1.0 - start;
  if (o.hierarchical) {
    const torch::Tensor logq_t = pass.termination_logp(z_prev);
    d.b = torch::maximum(choose(logq_t, o.greedy, gen).to(torch::kFloat), start);
    const torch::Tensor logq_h = pass.master_logp();
    const torch::Tensor z_master = choose(logq_h, o.greedy, gen);
    d.z = torch::where(d.b > 0.5, z_master, z_prev);
    // The termination prior learns whether the master would have switched, from a fresh sample.
    d.b_tilde = (models::sample_categorical(logq_h, gen) != z_prev).to(torch::kInt64);
    const torch::Tensor b_index = d.b.to(torch::kInt64);
    const torch::Tensor log_prior_t = o.fixed_termination_prior
                                          ? algos::fixed_termination_prior_logp(d.b, o.termination_alpha)
                                          : pick(pass.prior_termination_logp(z_prev), b_index);
    d.termination_log_ratio = (log_prior_t - pick(logq_t, b_index)) * d.mask;
  } else {
    d.b = torch::ones({n});
    d.z = torch::zeros({n}, torch::kInt64);
    d.b_tilde = torch::zeros({n}, torch::kInt64);
    d.termination_log_ratio = torch::zeros({n});
  }
  const torch::Tensor logq_l = pass.action_logp(d.z);
  d.a = choose(logq_l, o.greedy, gen);
  d.action_log_ratio = pick(pass.prior_action_logp(d.z), d.a) - pick(logq_l, d.a);
  return d;
}

void pin_threads(int threads) {
  // The training loop frees and re-allocates the same tensor sizes every step; by default glibc hands large
  // blocks back to the kernel and every re-allocation page-faults (15% of the time in the Taxi loop).
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  at::set_num_threads(threads);
  using SetThreads = void (*)(int);
  if (auto fn = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) fn(threads);
}

}  // namespace msol::train
