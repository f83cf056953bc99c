// Running normalisation (algos/running_norm.h) and the continuous flat actor-critic's SB3 form
// (models/gaussian_policy.h): merged moments equal the moments of all rows at once, standardisation and its clip,
// the reward scale by the discounted return's std with its reset at episode ends, the state round trip and its
// refusals, and the network's observation statistics, clipped actions and log-probabilities.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <random>
#include <vector>

#include "algos/msol.h"
#include "algos/running_norm.h"
#include "models/gaussian_options.h"
#include "models/gaussian_policy.h"

namespace msol {
namespace {

std::vector<float> random_rows(int64_t n, int d, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(3.0f, 2.0f);
  std::vector<float> x(size_t(n * d));
  for (float& v : x) v = g(rng);
  return x;
}

TEST(RunningNorm, MomentsMergedBatchByBatchEqualTheMomentsOfAllRows) {
  const int d = 3;
  const std::vector<float> x = random_rows(100, d, 1);
  std::vector<double> mean(d, 0.0), var(d, 1.0);
  double count = 1e-4;
  for (int64_t start = 0; start < 100; start += 7)
    algos::merge_moments(mean.data(), var.data(), &count, d, x.data() + start * d, std::min<int64_t>(7, 100 - start));
  EXPECT_NEAR(count, 100 + 1e-4, 1e-9);
  for (int j = 0; j < d; ++j) {
    double m = 0, v = 0;
    for (int i = 0; i < 100; ++i) m += x[size_t(i * d + j)];
    m /= 100;
    for (int i = 0; i < 100; ++i) v += (x[size_t(i * d + j)] - m) * (x[size_t(i * d + j)] - m);
    v /= 100;
    // The prior count of 1e-4 at mean 0, variance 1 shifts the result by about 1e-6 relative.
    EXPECT_NEAR(mean[size_t(j)], m, 1e-5) << j;
    EXPECT_NEAR(var[size_t(j)], v, 1e-4) << j;
  }
}

TEST(RunningNorm, StandardizeSubtractsTheMeanDividesByTheStdAndClips) {
  const double mean[2] = {1.0, -2.0}, var[2] = {4.0, 0.25};
  const float rows[4] = {3.0f, -2.0f, 1.0f, 100.0f};
  float out[4];
  algos::standardize(mean, var, 2, 0.0, 10.0, rows, 2, out);
  EXPECT_FLOAT_EQ(out[0], 1.0f);
  EXPECT_FLOAT_EQ(out[1], 0.0f);
  EXPECT_FLOAT_EQ(out[2], 0.0f);
  EXPECT_FLOAT_EQ(out[3], 10.0f) << "(100 + 2) / 0.5 = 204, clipped to 10";
}

TEST(RunningNorm, RewardsAreDividedByTheDiscountedReturnsStdWhichRestartsAtEpisodeEnds) {
  algos::RewardScaler scaler(2, 0.5, 10.0, 0.0);
  float r[2] = {2.0f, 4.0f};
  const float not_done[2] = {0, 0};
  scaler.scale(r, not_done);
  // Returns (2, 4): the merged variance from (mean 0, var 1, count 1e-4) is about 1 (the batch's population var).
  const double v1 = (1.0 * 1e-4 + 1.0 * 2 + 9.0 * 1e-4 * 2 / (2 + 1e-4)) / (2 + 1e-4);
  EXPECT_NEAR(r[0], 2.0 / std::sqrt(v1), 1e-5);
  EXPECT_NEAR(r[1], 4.0 / std::sqrt(v1), 1e-5);
  const std::vector<double> s = scaler.state();
  ASSERT_EQ(s.size(), 5u);
  EXPECT_DOUBLE_EQ(s[3], 2.0);
  EXPECT_DOUBLE_EQ(s[4], 4.0);
  float r2[2] = {1.0f, 1.0f};
  const float done[2] = {1, 0};
  scaler.scale(r2, done);
  const std::vector<double> s2 = scaler.state();
  EXPECT_DOUBLE_EQ(s2[3], 0.0) << "env 0's episode ended: its return restarts";
  EXPECT_DOUBLE_EQ(s2[4], 0.5 * 4.0 + 1.0);
  // Scaled rewards beyond the clip are clipped (a huge reward also inflates the return's std in its own step, so
  // the clip is shown with a tight bound).
  algos::RewardScaler tight(2, 0.5, 1.5, 0.0);
  float r3[2] = {2.0f, 4.0f};  // returns of mean 3 and variance 1: scaled 2 and 4
  tight.scale(r3, not_done);
  EXPECT_FLOAT_EQ(r3[0], 1.5f);
  EXPECT_FLOAT_EQ(r3[1], 1.5f);
}

TEST(RunningNorm, StateRoundTripsAndABrokenStateIsRefusedUnchanged) {
  algos::RewardScaler a(3, 0.99), b(3, 0.99);
  float r[3] = {1, 2, 3};
  const float d[3] = {0, 0, 0};
  a.scale(r, d);
  b.load_state(a.state());
  EXPECT_EQ(a.state(), b.state());
  std::vector<double> bad = a.state();
  bad[1] = -1.0;
  EXPECT_THROW(b.load_state(bad), std::invalid_argument);
  EXPECT_THROW(b.load_state({1.0, 2.0}), std::invalid_argument);
  bad = a.state();
  bad[0] = std::nan("");
  EXPECT_THROW(b.load_state(bad), std::invalid_argument);
  EXPECT_EQ(a.state(), b.state()) << "a refused state leaves the scaler as it was";
}

TEST(RunningNorm, StandardizePerTaskGivesEachTaskZeroMeanAndUnitStd) {
  const torch::Tensor x = torch::tensor({1.0f, 3.0f, 100.0f, 300.0f, 5.0f, 200.0f});
  const torch::Tensor task = torch::tensor({0, 0, 1, 1, 0, 1}, torch::kInt64);
  const torch::Tensor y = algos::standardize_per_task(x, task, 2);
  for (int t = 0; t < 2; ++t) {
    const torch::Tensor part = y.index({task == t});
    EXPECT_NEAR(part.mean().item<double>(), 0.0, 1e-6);
    EXPECT_NEAR(part.std(/*unbiased=*/false).item<double>(), 1.0, 1e-5);
  }
  // Task 0: mean 3, population std sqrt(8/3).
  EXPECT_NEAR(y[0].item<double>(), (1.0 - 3.0) / std::sqrt(8.0 / 3.0), 1e-5);
}

models::GaussianActorCriticShape sb3_shape() {
  models::GaussianActorCriticShape s;
  s.obs_dim = 4;
  s.action_dim = 2;
  s.tasks = 1;
  s.hidden = 8;
  s.hidden2 = 8;
  s.initial_log_std = 0.0;
  s.separate_value = true;
  s.squash = false;
  s.orthogonal = true;
  s.obs_norm = true;
  return s;
}

TEST(GaussianActorCritic, OrthogonalWeightsAreOrthogonalWithSb3sGains) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(3);
  models::GaussianActorCritic net(sb3_shape(), gen);
  const auto params = net.named_parameters();
  const torch::Tensor w2 = params["w2"];  // [H, H2] = [8, 8], gain sqrt(2)
  EXPECT_TRUE(torch::allclose(torch::mm(w2.t(), w2), 2.0 * torch::eye(8), 1e-5, 1e-5));
  const torch::Tensor mean_w = params["mean_w"][0];  // [H2, A], columns orthonormal times 0.01
  EXPECT_TRUE(torch::allclose(torch::mm(mean_w.t(), mean_w), 1e-4 * torch::eye(2), 1e-8, 1e-9));
  EXPECT_NEAR(params["value_w"][0].norm().item<double>(), 1.0, 1e-5);
  EXPECT_TRUE(params.contains("vw1")) << "the value has a torso of its own";
  EXPECT_FALSE(torch::equal(params["vw1"], params["w1"]));
  EXPECT_EQ(params["log_std"].abs().max().item<float>(), 0.0f);
}

TEST(GaussianActorCritic, ObservationStatisticsAreBuffersAndStandardiseWhatTheNetworkReads) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(3);
  models::GaussianActorCritic net(sb3_shape(), gen);
  const torch::Tensor obs = torch::randn({500, 4}) * 5.0 + 7.0;
  net.observe(obs);
  const torch::Tensor z = net.normalize(obs);
  EXPECT_NEAR(z.mean().item<double>(), 0.0, 1e-3);
  EXPECT_NEAR(z.std().item<double>(), 1.0, 1e-2);
  EXPECT_TRUE(net.named_buffers().contains("obs_mean")) << "saved with the model in every checkpoint";
  EXPECT_NEAR(net.named_buffers()["obs_count"].item<double>(), 500.0, 1e-3);
  // Another network loaded with the same buffers reads the same standardised rows (msol watch, Python).
  at::Generator gen2 = at::make_generator<at::CPUGeneratorImpl>(4);
  models::GaussianActorCritic other(sb3_shape(), gen2);
  {
    torch::NoGradGuard no_grad;
    for (auto& b : other.named_buffers()) b.value().copy_(net.named_buffers()[b.key()]);
  }
  EXPECT_TRUE(torch::equal(other.normalize(obs), z));
}

TEST(GaussianActorCritic, ClippedActionsKeepTheDrawAndTheGaussiansLogProbability) {
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(3);
  models::GaussianActorCritic net(sb3_shape(), gen);
  models::SquashedGaussian d{torch::tensor({{0.5f, -0.2f}}).repeat({1000, 1}), torch::full({1000, 2}, 0.7f)};
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(8);
  const models::UnitAction a = net.act(d, false, g);
  EXPECT_LE(a.action.abs().max().item<float>(), 1.0f);
  EXPECT_GT(a.draw.abs().max().item<float>(), 1.0f) << "the draw itself is not clipped";
  EXPECT_TRUE(torch::equal(a.action, a.draw.clamp(-1.0, 1.0)));
  EXPECT_TRUE(torch::allclose(net.log_prob(d, a.draw), models::gaussian_log_prob(d, a.draw)));
  const models::UnitAction greedy = net.act(d, true, g);
  EXPECT_TRUE(torch::equal(greedy.action, d.mean));
}

TEST(GaussianOptions, PerOptionHeadsGiveEachOptionItsOwnMeanAndTerminationsStartAtTheirProbability) {
  models::GaussianOptionShape s;
  s.obs_dim = 4;
  s.action_dim = 2;
  s.options = 3;
  s.tasks = 2;
  s.hidden = s.hidden2 = s.features = 8;
  s.per_option_heads = true;
  s.initial_termination = 0.05;
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(5);
  models::GaussianOptionPolicy net(s, gen);
  EXPECT_EQ(net.heads().prior_mean_w.sizes(), (std::vector<int64_t>{3, 8, 2}));
  EXPECT_EQ(net.heads().mean_w.sizes(), (std::vector<int64_t>{2, 3, 8, 2}));
  const torch::Tensor obs = torch::randn({5, 4});
  const torch::Tensor tasks = torch::tensor({0, 1, 0, 1, 1}, torch::kInt64);
  models::GaussianOptionPass pass(net, obs, tasks);
  const torch::Tensor z = torch::tensor({0, 1, 2, 0, 2}, torch::kInt64);
  // The posteriors start as the priors, option by option.
  EXPECT_TRUE(torch::allclose(pass.option(z).mean, pass.prior_option(z).mean));
  // Each option's mean is its own head: changing option 1's prior head moves the rows of option 1 alone.
  const torch::Tensor before = pass.prior_option(z).mean.detach().clone();
  {
    torch::NoGradGuard no_grad;
    net.heads().prior_mean_b[1].add_(0.3);
  }
  models::GaussianOptionPass after_pass(net, obs, tasks);
  const torch::Tensor moved = (after_pass.prior_option(z).mean - before).abs().sum(1);
  for (int row = 0; row < 5; ++row)
    EXPECT_NEAR(moved[row].item<float>(), z[row].item<int64_t>() == 1 ? 0.6f : 0.0f, 1e-6) << "row " << row;
  const torch::Tensor end = pass.termination_logp(z).exp().select(1, 1);
  EXPECT_NEAR(end.mean().item<double>(), 0.05, 0.02) << "small termination weights: about the bias's 0.05";
}

}  // namespace
}  // namespace msol
