// Squashed diagonal Gaussians against closed forms computed here by hand: the log-probability with tanh's
// log-determinant (also where the naive log(1 - tanh^2) is -inf), the entropy, the KL (and a Monte-Carlo estimate
// of the squashed KL, which a bijection leaves unchanged), gradients against central differences, and draws that
// repeat with the generator's seed and have the distribution's moments.
#include "models/gaussian.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

namespace msol::models {
namespace {

constexpr double kPi = 3.14159265358979323846;

torch::Tensor d64(std::initializer_list<double> v) { return torch::tensor(std::vector<double>(v), torch::kFloat64); }

double normal_log_pdf(double x, double m, double s) {
  return -0.5 * std::pow((x - m) / s, 2) - std::log(s) - 0.5 * std::log(2 * kPi);
}

TEST(SquashedGaussian, LogProbabilityIsTheGaussiansMinusTheTanhLogDeterminant) {
  const SquashedGaussian d{d64({0.3, -1.0}), d64({std::log(0.5), std::log(2.0)})};
  const double u0 = 0.8, u1 = -2.5;
  const double want = normal_log_pdf(u0, 0.3, 0.5) - std::log(1 - std::pow(std::tanh(u0), 2)) +
                      normal_log_pdf(u1, -1.0, 2.0) - std::log(1 - std::pow(std::tanh(u1), 2));
  EXPECT_NEAR(squashed_log_prob(d, d64({u0, u1})).item<double>(), want, 1e-12);
}

TEST(SquashedGaussian, TheLogDeterminantStaysFiniteWhereTanhRoundsToOne) {
  // At u = 20, 1 - tanh(u)^2 is 0 in doubles; log(1 - tanh^2) = log(4) - 2u - 2 log(1 + e^{-2u}) ~ 1.386 - 40.
  const SquashedGaussian d{d64({0.0}), d64({0.0})};
  EXPECT_EQ(1.0 - std::pow(std::tanh(20.0), 2), 0.0);
  const double want = normal_log_pdf(20.0, 0.0, 1.0) - (std::log(4.0) - 40.0);
  EXPECT_NEAR(squashed_log_prob(d, d64({20.0})).item<double>(), want, 1e-9);
  EXPECT_NEAR(squashed_log_prob(d, d64({-20.0})).item<double>(), want, 1e-9);
}

TEST(SquashedGaussian, PreTanhInvertsTanhAndStaysFiniteAtTheBounds) {
  const torch::Tensor u = d64({-3.0, -0.2, 0.0, 1.7});
  EXPECT_TRUE(torch::allclose(pre_tanh_of(u.tanh()), u, 1e-9, 1e-9));
  EXPECT_TRUE(torch::isfinite(pre_tanh_of(d64({-1.0, 1.0}))).all().item<bool>());
}

TEST(SquashedGaussian, EntropyAndKlMatchTheirClosedForms) {
  const SquashedGaussian p{d64({0.3, -1.0}), d64({std::log(0.5), std::log(2.0)})};
  const SquashedGaussian q{d64({-0.2, 0.5}), d64({std::log(1.5), std::log(0.7)})};
  const double h = std::log(0.5) + std::log(2.0) + 2 * 0.5 * std::log(2 * kPi * std::exp(1.0));
  EXPECT_NEAR(gaussian_entropy(p).item<double>(), h, 1e-12);
  auto kl1 = [](double mp, double sp, double mq, double sq) {
    return std::log(sq / sp) + (sp * sp + (mp - mq) * (mp - mq)) / (2 * sq * sq) - 0.5;
  };
  EXPECT_NEAR(gaussian_kl(p, q).item<double>(), kl1(0.3, 0.5, -0.2, 1.5) + kl1(-1.0, 2.0, 0.5, 0.7), 1e-12);
  EXPECT_NEAR(gaussian_kl(p, p).item<double>(), 0.0, 1e-15);
  // One log-std per option broadcast over a batch of means: each row its own KL.
  const SquashedGaussian rows{torch::zeros({3, 2}, torch::kFloat64), d64({0.0, 0.0})};
  EXPECT_EQ(gaussian_kl(rows, q).sizes(), (std::vector<int64_t>{3}));
  EXPECT_EQ(gaussian_entropy(rows).sizes(), (std::vector<int64_t>{3}));
}

// The entropy of a = tanh(u), u ~ N(m, s^2), by quadrature: -int p(a) log p(a) da with p(a) = N(u; m, s) /
// (1 - tanh(u)^2), written in u (da = (1 - tanh(u)^2) du), midpoints of 200000 cells over m +- 12 s.
double squashed_entropy_by_quadrature(double m, double s) {
  const int cells = 200000;
  const double lo = m - 12 * s, width = 24 * s / cells;
  double h = 0.0;
  for (int i = 0; i < cells; ++i) {
    const double u = lo + (i + 0.5) * width;
    // log(1 - tanh(u)^2) = log(4 sech(u)^2 / 4) = log 4 - 2|u| - 2 log(1 + e^{-2|u|}), finite where tanh rounds to 1.
    const double log_det = std::log(4.0) - 2 * std::fabs(u) - 2 * std::log1p(std::exp(-2 * std::fabs(u)));
    const double log_p_of_a = normal_log_pdf(u, m, s) - log_det;
    h -= std::exp(normal_log_pdf(u, m, s)) * log_p_of_a * width;
  }
  return h;
}

TEST(SquashedGaussian, TheSquashedEntropyEstimateAveragesToTheEntropyOfTheActionAndPullsSaturatedMeansIn) {
  const int64_t n = 400000;
  at::Generator gen = at::detail::createCPUGenerator(9);
  for (const auto& [m, s] : {std::pair{0.0, 1.0}, {1.5, 0.5}, {-3.0, 2.0}}) {
    const SquashedGaussian d{d64({m}).expand({n, 1}).contiguous(), d64({std::log(s)})};
    const GaussianSample draw = sample_squashed(d, gen);
    const double estimate = squashed_entropy_at(d, draw.pre_tanh).mean().item<double>();
    const double want = squashed_entropy_by_quadrature(m, s);
    EXPECT_NEAR(estimate, want, 0.01) << "mean " << m << " std " << s;
    EXPECT_LT(want, std::log(2.0)) << "bounded by the uniform's log 2";
    EXPECT_LT(want, gaussian_entropy(SquashedGaussian{d64({m}), d64({std::log(s)})}).item<double>());
  }
  // A saturated mean: the pre-squash entropy's gradient has no component along the mean; the squashed one points
  // the mean back towards zero, at every draw.
  const torch::Tensor mean = d64({4.0, -4.0}).requires_grad_(true), log_std = d64({0.0, 0.0}).requires_grad_(true);
  const SquashedGaussian d{mean, log_std};
  squashed_entropy_at(d, d64({4.3, -3.2})).backward();
  EXPECT_LT(mean.grad()[0].item<double>(), 0.0);
  EXPECT_GT(mean.grad()[1].item<double>(), 0.0);
  // At the mean itself (eps = 0) the estimate is the Gaussian's entropy plus the log-determinant there.
  const SquashedGaussian at_mean{d64({0.7}), d64({std::log(0.3)})};
  EXPECT_NEAR(squashed_entropy_at(at_mean, d64({0.7})).item<double>(),
              gaussian_entropy(at_mean).item<double>() + std::log(1.0 - std::pow(std::tanh(0.7), 2)), 1e-12);
}

TEST(SquashedGaussian, TheSquashedKlEstimatedFromDrawsIsTheClosedForm) {
  const SquashedGaussian p{d64({0.3, -1.0}), d64({std::log(0.5), std::log(1.2)})};
  const SquashedGaussian q{d64({-0.2, 0.5}), d64({std::log(0.9), std::log(0.7)})};
  const int64_t n = 200000;
  const SquashedGaussian pn{p.mean.expand({n, 2}).contiguous(), p.log_std};
  at::Generator gen = at::detail::createCPUGenerator(7);
  const GaussianSample s = sample_squashed(pn, gen);
  // log p(a) - log q(a) of the squashed actions, each from its own pre-tanh value recovered from the action.
  const torch::Tensor u = pre_tanh_of(s.action);
  const double mc = (squashed_log_prob(pn, u) - squashed_log_prob({q.mean, q.log_std}, u)).mean().item<double>();
  const double exact = gaussian_kl(p, q).item<double>();
  EXPECT_NEAR(mc, exact, 0.02 * exact + 0.01) << "closed form " << exact;
}

TEST(SquashedGaussian, GradientsOfTheLogProbabilityMatchCentralDifferences) {
  const torch::Tensor mean = d64({0.3, -1.0}).requires_grad_(), log_std = d64({-0.4, 0.2}).requires_grad_();
  const torch::Tensor u = d64({0.8, -2.5});
  squashed_log_prob({mean, log_std}, u).backward();
  const double h = 1e-6;
  for (int k = 0; k < 2; ++k) {
    for (const torch::Tensor* param : {&mean, &log_std}) {
      torch::Tensor plus = param->detach().clone(), minus = param->detach().clone();
      plus[k] += h;
      minus[k] -= h;
      auto lp = [&](const torch::Tensor& changed) {
        return param == &mean ? squashed_log_prob({changed, log_std.detach()}, u).item<double>()
                              : squashed_log_prob({mean.detach(), changed}, u).item<double>();
      };
      EXPECT_NEAR(param->grad()[k].item<double>(), (lp(plus) - lp(minus)) / (2 * h), 1e-6) << k;
    }
  }
}

TEST(SquashedGaussian, DrawsRepeatWithTheSeedAndHaveTheGaussiansMoments) {
  const SquashedGaussian d{torch::full({100000, 1}, 0.4, torch::kFloat64), d64({std::log(0.3)})};
  at::Generator a = at::detail::createCPUGenerator(3), b = at::detail::createCPUGenerator(3);
  const GaussianSample x = sample_squashed(d, a), y = sample_squashed(d, b);
  EXPECT_TRUE(torch::equal(x.pre_tanh, y.pre_tanh));
  EXPECT_TRUE(torch::allclose(x.action, x.pre_tanh.tanh()));
  EXPECT_NEAR(x.pre_tanh.mean().item<double>(), 0.4, 0.005);
  EXPECT_NEAR(x.pre_tanh.std().item<double>(), 0.3, 0.005);
  EXPECT_TRUE(torch::allclose(mode_squashed(d), d.mean.tanh()));
  EXPECT_LT(x.action.abs().max().item<double>(), 1.0);
}

}  // namespace
}  // namespace msol::models
