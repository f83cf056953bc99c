// Running normalisation as every PPO for MuJoCo has it (Stable-Baselines3's VecNormalize, the RL Zoo's
// `normalize: true`): observations standardised by their running mean and variance (the statistics live with the
// network that reads them, models/gaussian_policy.h), and rewards divided by the running standard deviation of
// each env's discounted return, both clipped. Plain C++ over float rows, no torch: a few hundred flops a step.
#pragma once

#include <cstdint>
#include <vector>

namespace msol::algos {

// Merges n rows of `dim` floats (row-major) into a running mean, variance and count (Chan et al.'s parallel
// formula; the batch's variance is its population variance, as SB3's RunningMeanStd).
void merge_moments(double* mean, double* var, double* count, int dim, const float* rows, int64_t n);
// out = clip((rows - mean) / sqrt(var + eps), -clip, clip), per column; out may be rows.
void standardize(const double* mean, const double* var, int dim, double eps, double clip, const float* rows, int64_t n,
                 float* out);

// Rewards scaled by the running std of the discounted return (SB3's VecNormalize with norm_reward): per env
// return_e = gamma return_e + r_e, merged into the return's statistics (which start at mean 0, variance 1 and
// count 1e-4), then r_e / sqrt(var + eps) clipped to +-clip; return_e is zeroed where the episode ended.
class RewardScaler {
 public:
  RewardScaler(int envs, double gamma, double clip = 10.0, double epsilon = 1e-8);
  // One step's rewards of every env ([envs]) in place; done [envs] is 1 where the episode ended with the step.
  void scale(float* rewards, const float* done);
  double return_std() const;

  // For checkpoints: the return's mean, variance and count, then each env's running return.
  std::vector<double> state() const;
  // Restores state(); std::invalid_argument (nothing changed) if the size does not fit, a value is not finite or
  // the variance is negative.
  void load_state(const std::vector<double>& state);

 private:
  double gamma_, clip_, epsilon_;
  double mean_ = 0.0, var_ = 1.0, count_ = 1e-4;
  std::vector<double> returns_;
  std::vector<float> scratch_;
};

}  // namespace msol::algos
