// GP regression, training and uncertainty propagation against independent answers:
// a plain dense implementation, central finite differences and Monte Carlo.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <functional>
#include <numbers>

#include "components/error.hpp"
#include "components/random.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/model_file.hpp"
#include "gp_test_support.hpp"
#include "test_support.hpp"

namespace gpmpc::gp {
namespace {
using namespace gpmpc::gp::fixtures;  // random_inputs, DenseGp, monte_carlo, ...  (gp_test_support.hpp)


TEST(GaussianProcess, MatchesAPlainDenseImplementation) {
  const Matrix X = random_inputs(25, 3, 11);
  Vector y(25);
  for (Eigen::Index i = 0; i < 25; ++i) y(i) = smooth_function(X.row(i).transpose(), 0);
  const auto h = some_hyper(3);
  const GaussianProcess gp(X, y, h);
  const DenseGp dense{X, y, h};
  // The dense version inverts K explicitly (condition number ~1e4 here): agreement to
  // ~1e-12 relative is round-off; 1e-9 is a safe bound.
  EXPECT_NEAR(gp.log_marginal_likelihood(), dense.lml(), 1e-9 * std::abs(dense.lml()));
  for (std::uint64_t s = 0; s < 5; ++s) {
    const Vector x = random_inputs(1, 3, 100 + s).row(0).transpose();
    EXPECT_NEAR(gp.mean(x), dense.mean(x), 1e-9);
    EXPECT_NEAR(gp.variance(x, false), dense.var(x), 1e-9);
    EXPECT_NEAR(gp.variance(x, true), dense.var(x) + std::exp(2 * h.log_noise_std), 1e-9);
  }
}

TEST(GaussianProcess, MeanAndVarianceGradientsMatchCentralDifferences) {
  const Matrix X = random_inputs(30, 3, 12);
  Vector y(30);
  for (Eigen::Index i = 0; i < 30; ++i) y(i) = smooth_function(X.row(i).transpose(), 1);
  const GaussianProcess gp(X, y, some_hyper(3));
  const Vector x = (Vector(3) << 0.3, -0.4, 1.1).finished();
  Vector gm, gv;
  gp.mean(x, &gm);
  gp.variance(x, false, &gv);
  // Step 1e-5: truncation ~1e-10, round-off ~1e-16/1e-5 = 1e-11 on O(1) values.
  const double h = 1e-5;
  for (Eigen::Index d = 0; d < 3; ++d) {
    Vector p = x, m = x;
    p(d) += h;
    m(d) -= h;
    EXPECT_NEAR(gm(d), (gp.mean(p) - gp.mean(m)) / (2 * h), 1e-7) << d;
    EXPECT_NEAR(gv(d), (gp.variance(p, false) - gp.variance(m, false)) / (2 * h), 1e-7) << d;
  }
}

TEST(Training, LogMarginalLikelihoodGradientMatchesCentralDifferences) {
  const Matrix X = random_inputs(40, 3, 13);
  Vector y(40);
  for (Eigen::Index i = 0; i < 40; ++i) y(i) = smooth_function(X.row(i).transpose(), 0);
  const PairwiseDifferences differences(X);
  const Vector theta = some_hyper(3).pack();
  Vector g;
  const double f = negative_log_marginal_likelihood(differences, y, theta, &g);
  EXPECT_NEAR(f, -GaussianProcess(X, y, some_hyper(3)).log_marginal_likelihood(), 1e-9 * std::abs(f));
  // Step 1e-5 in log space; relative tolerance 1e-6 (truncation ~1e-10 relative).
  for (Eigen::Index i = 0; i < theta.size(); ++i) {
    Vector p = theta, m = theta;
    p(i) += 1e-5;
    m(i) -= 1e-5;
    const double fd = (negative_log_marginal_likelihood(differences, y, p) -
                       negative_log_marginal_likelihood(differences, y, m)) / 2e-5;
    EXPECT_NEAR(g(i), fd, 1e-6 * std::max(1.0, std::abs(fd))) << "theta " << i;
  }
}

TEST(Training, RecoversKnownLengthscalesFromSyntheticData) {
  // Sample one function from a GP prior with l = (0.5, 2.0), sf = 1, sn = 0.05.
  const Eigen::Index n = 250;
  const Matrix X = random_inputs(n, 2, 21);
  Hyperparameters truth;
  truth.log_lengthscale = (Vector(2) << std::log(0.5), std::log(2.0)).finished();
  truth.log_signal_std = 0;
  truth.log_noise_std = std::log(0.05);
  Matrix K = kernel_matrix(X, X, truth);
  K.diagonal().array() += truth.noise_variance();
  const Matrix L = K.llt().matrixL();
  Random r(5);
  Vector z(n);
  for (Eigen::Index i = 0; i < n; ++i) z(i) = r.normal();
  const Vector y = L * z;
  std::vector<TrainingResult> results;
  const auto model = GpModel::train({"a", "b"}, {"f"}, X, y, Scaling::none, TrainingOptions{}, &results);
  const Vector l = results[0].hyper.lengthscale();
  // With 250 points the posterior on each log lengthscale is a few tenths wide:
  // within a factor 1.5 of the truth, and the ordering is unmistakable.
  EXPECT_NEAR(std::log(l(0)), std::log(0.5), std::log(1.5));
  EXPECT_NEAR(std::log(l(1)), std::log(2.0), std::log(1.5));
  EXPECT_NEAR(results[0].hyper.log_noise_std, std::log(0.05), std::log(1.5));
  EXPECT_GE(results[0].log_marginal_likelihood, GaussianProcess(X, y, truth).log_marginal_likelihood());
}

TEST(Training, TheLengthscaleCurbIsAnOptionWithItsBox) {
  // f depends on a only; b is irrelevant. At a signal-to-noise ratio of about 300 a
  // lengthscale of 100 std(b) still lets b move f by 1e-3 sf^2, a hundred noise
  // variances, so the evidence keeps climbing past the default curb (README,
  // "Calibration": the cascade model's d_phi).
  const Eigen::Index n = 200;
  const Matrix X = random_inputs(n, 2, 41);
  Random r(43);
  Matrix Y(n, 1);
  for (Eigen::Index i = 0; i < n; ++i) Y(i, 0) = std::sin(1.5 * X(i, 0)) + 3e-3 * r.normal();
  struct Fit {
    double log_evidence, ratio_b;
  };
  auto fit = [&](double ratio) {
    TrainingOptions options;
    options.lengthscale_prior_sd = 0;  // the evidence alone: the curb is what binds
    options.max_lengthscale_ratio = ratio;
    const auto box = hyperparameter_box(X, Y.col(0), options);
    for (Eigen::Index d = 0; d < 2; ++d) {
      // The box is [1 / ratio, ratio] std(input), in log space (round-off of two logs).
      EXPECT_NEAR(box.upper(d) - box.log_input_spread(d), std::log(ratio), 1e-12);
      EXPECT_NEAR(box.log_input_spread(d) - box.lower(d), std::log(ratio), 1e-12);
    }
    std::vector<TrainingResult> results;
    (void)GpModel::train({"a", "b"}, {"f"}, X, Y, Scaling::none, options, &results);
    return Fit{results[0].log_marginal_likelihood,
               results[0].hyper.lengthscale()(1) / std::exp(box.log_input_spread(1))};
  };
  const Fit curbed = fit(100), free = fit(1e4);
  // Measured: b's lengthscale ends at 92 std(b) under the default curb, where its penalty
  // balances the evidence's pull, and at 5400 std(b) with the curb at 1e4.
  EXPECT_GT(curbed.ratio_b, 50.0);
  EXPECT_LE(curbed.ratio_b, 100.0);
  EXPECT_GT(free.ratio_b, 300.0);
  // Measured 6.3 nats more evidence; stated: more than 1.
  EXPECT_GT(free.log_evidence, curbed.log_evidence + 1.0);
}

TEST(Training, NoiseFreeDataAreInterpolated) {
  const Matrix X = random_inputs(60, 3, 31);
  Matrix Y(60, 1);
  for (Eigen::Index i = 0; i < 60; ++i) Y(i, 0) = smooth_function(X.row(i).transpose(), 0);
  TrainingOptions options;
  options.max_signal_to_noise = 1e6;  // let the noise go down to its floor
  const auto model = GpModel::train({"a", "b", "c"}, {"f"}, X, Y, Scaling::standard, options);
  double worst = 0;
  for (Eigen::Index i = 0; i < 60; ++i) {
    worst = std::max(worst, std::abs(model.predict(X.row(i).transpose(), false).mean(0) - Y(i, 0)));
  }
  // sn may fall to 1e-6 sf; the residuals at the training points are of that order
  // times the (tiny) posterior weight of the noise: 1e-4 of a unit-size function.
  EXPECT_LT(worst, 1e-4);
}

TEST(Training, PenaltyGradientMatchesCentralDifferences) {
  const Vector theta = (Vector(4) << 2.0, -3.5, 1.0, -6.0).finished();
  const Vector spread = (Vector(2) << -0.5, 0.3).finished();
  for (const double prior_sd : {0.0, 0.7}) {
    SCOPED_TRACE(prior_sd);
    TrainingOptions options;
    options.lengthscale_prior_sd = prior_sd;
    Vector g = Vector::Zero(4);
    const double f = training_penalty(theta, spread, options, &g);
    EXPECT_GT(f, 0.0);
    for (Eigen::Index i = 0; i < 4; ++i) {
      Vector p = theta, m = theta;
      p(i) += 1e-6;
      m(i) -= 1e-6;
      const double fd = (training_penalty(p, spread, options, nullptr) - training_penalty(m, spread, options, nullptr)) / 2e-6;
      // The curb is a 30th power: relative FD truncation ~ (30 h / u)^2 ~ 1e-9 (the
      // prior is quadratic, exact under central differences).
      EXPECT_NEAR(g(i), fd, 1e-6 * std::max(1.0, std::abs(fd))) << i;
    }
  }
  // The prior alone, against its closed form: l_0 = exp(2), std(x_0) = exp(-0.5), D = 2.
  TrainingOptions with, without;
  with.lengthscale_prior_sd = 0.7;
  without.lengthscale_prior_sd = 0;
  const double mu = std::sqrt(2.0) + 0.5 * std::log(24.0);
  const double u0 = 2.0 + 0.5 - mu, u1 = -3.5 - 0.3 - mu;
  // 1e-12: a sum of a few terms of order 10.
  EXPECT_NEAR(training_penalty(theta, spread, with, nullptr) - training_penalty(theta, spread, without, nullptr),
              (u0 * u0 + u1 * u1) / (2 * 0.49), 1e-12);
}

TEST(Training, RepeatsToTheBitWithinOneProcess) {
  // Workspaces come from recycled heap memory the second time: the result must not
  // depend on their old contents or their addresses. 170 points make the n x n buffers
  // (231 kB) large enough for glibc to map them freshly first and recycle them later.
  const Matrix X = random_inputs(170, 4, 91);
  Matrix Y(170, 2);
  for (Eigen::Index i = 0; i < 170; ++i) {
    Y(i, 0) = std::sin(X(i, 0)) * X(i, 1) + 0.01 * X(i, 3);
    Y(i, 1) = std::cos(X(i, 2)) - 0.2 * X(i, 0);
  }
  auto train = [&] {
    std::vector<TrainingResult> r;
    (void)GpModel::train({"a", "b", "c", "d"}, {"f", "g"}, X, Y, Scaling::standard, TrainingOptions{}, &r);
    return r;
  };
  const auto first = train();
  std::vector<Matrix> clutter;
  for (int k = 0; k < 8; ++k) clutter.push_back(Matrix::Constant(97 + k, 83, 3.7));  // move the heap
  const auto second = train();
  for (std::size_t a = 0; a < first.size(); ++a) {
    EXPECT_EQ(first[a].hyper.pack(), second[a].hyper.pack()) << a;
    EXPECT_EQ(first[a].log_marginal_likelihood, second[a].log_marginal_likelihood) << a;
  }
}

TEST(Training, NotPositiveDefiniteEvenWithJitterIsAClearError) {
  Matrix K = Matrix::Identity(3, 3);
  K(2, 2) = -1.0;
  try {
    (void)factorise_with_jitter(K);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not positive definite even with a jitter"), std::string::npos);
  }
  // Duplicate rows without noise are singular; the jitter rescues them.
  Matrix X(3, 1);
  X << 0.1, 0.1, 0.5;
  Hyperparameters h{Vector::Ones(1), 0.0, -40.0};
  const GaussianProcess gp(X, Vector::Ones(3), h);
  EXPECT_GT(gp.jitter(), 0.0);
}

// --- uncertainty propagation -------------------------------------------------------

/// Two GPs on the rows of X (D inputs), on smooth_function's first two targets, the
/// second with some_hyper's lengthscales reversed.
std::vector<GaussianProcess> two_gps_on(const Matrix& X) {
  const Eigen::Index D = X.cols();
  std::vector<GaussianProcess> gps;
  for (int a = 0; a < 2; ++a) {
    Vector y(X.rows());
    for (Eigen::Index i = 0; i < X.rows(); ++i) y(i) = smooth_function(X.row(i).transpose(), a);
    Hyperparameters h = some_hyper(D);
    if (a == 1) h.log_lengthscale = h.log_lengthscale.reverse();
    gps.emplace_back(X, y, h);
  }
  return gps;
}

std::vector<GaussianProcess> two_gps() { return two_gps_on(random_inputs(40, 3, 41)); }

class MomentMatchingVsMonteCarlo : public testing::TestWithParam<int> {};

TEST_P(MomentMatchingVsMonteCarlo, MeanCovarianceAndCrossCovarianceWithinFourStandardErrors) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << 0.2, -0.3, 0.5).finished();
  Matrix Sigma(3, 3);
  switch (GetParam()) {
    case 0: Sigma = 0.01 * Matrix::Identity(3, 3); break;           // small, diagonal
    case 1: Sigma = (Vector(3) << 0.5, 0.2, 0.8).finished().asDiagonal(); break;  // large
    default: {                                                      // strongly correlated
      Matrix C(3, 3);
      C << 1.0, 0.95, -0.9, 0.95, 1.0, -0.85, -0.9, -0.85, 1.0;
      const Vector sd = (Vector(3) << 0.6, 0.4, 0.5).finished();
      Sigma = sd.asDiagonal() * C * sd.asDiagonal();
    }
  }
  const auto mm = moment_match(gps, mu, Sigma, false);
  const auto mc = monte_carlo(gps, mu, Sigma, 100000);
  for (Eigen::Index a = 0; a < 2; ++a) {
    EXPECT_NEAR(mm.mean(a), mc.mean(a), 4 * mc.mean_se(a)) << "mean " << a;
    for (Eigen::Index b = 0; b < 2; ++b) {
      EXPECT_NEAR(mm.covariance(a, b), mc.cov(a, b), 4 * mc.cov_se(a, b)) << "cov " << a << b;
    }
    for (Eigen::Index d = 0; d < 3; ++d) {
      EXPECT_NEAR(mm.input_output_covariance(d, a), mc.cross(d, a), 4 * mc.cross_se(d, a)) << "cross " << d << a;
    }
  }
  EXPECT_LT((mm.covariance - mm.covariance.transpose()).norm(), 1e-14);
}

INSTANTIATE_TEST_SUITE_P(Covariances, MomentMatchingVsMonteCarlo, testing::Values(0, 1, 2));

// An input covariance that is not one is refused with a clear message, at the first
// check it fails. Sigma = -0.8 l^2 (one input) passes the target's Sigma + Lambda =
// 0.2 l^2 > 0 but not the diagonal pair's Sigma (2 / l^2) + 1 = -0.6, so it reaches the
// pair's own check; -1.2 l^2 fails the target's first.
TEST(MomentMatching, AnIndefiniteInputCovarianceIsAClearError) {
  const Matrix X = random_inputs(12, 1, 17);
  Vector y(12);
  for (Eigen::Index i = 0; i < 12; ++i) y(i) = std::sin(X(i, 0));
  Hyperparameters h{Vector::Constant(1, std::log(0.9)), 0.0, std::log(0.05)};
  const std::vector<GaussianProcess> gps{GaussianProcess(X, y, h)};
  const double l2 = 0.9 * 0.9;
  const Vector mu = Vector::Constant(1, 0.1);
  const auto message = [&](double variance) {
    try {
      (void)moment_match(gps, mu, Matrix::Constant(1, 1, variance), false);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(-0.8 * l2).find("Sigma (Lambda_a^-1 + Lambda_b^-1) + I is not positive definite"),
            std::string::npos)
      << message(-0.8 * l2);
  EXPECT_NE(message(-1.2 * l2).find("Sigma + Lambda is not positive definite"), std::string::npos)
      << message(-1.2 * l2);
}

TEST(MomentMatching, VanishingInputCovarianceGivesTheDeterministicPrediction) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << -0.4, 0.6, 0.1).finished();
  const auto mm = moment_match(gps, mu, 1e-14 * Matrix::Identity(3, 3), true);
  for (Eigen::Index a = 0; a < 2; ++a) {
    const auto& gp = gps[static_cast<std::size_t>(a)];
    // Sigma = 1e-14 moves the moments by ~1e-14 |f''| and the variance's centred terms
    // by as little; what is left is round-off of values ~1: 1e-12.
    EXPECT_NEAR(mm.mean(a), gp.mean(mu), 1e-12);
    EXPECT_NEAR(mm.covariance(a, a), gp.variance(mu, true), 1e-12);
  }
  EXPECT_NEAR(mm.covariance(0, 1), 0.0, 1e-12);
  EXPECT_LT(mm.input_output_covariance.norm(), 1e-12);
}

TEST(MomentMatching, TaylorModeMatchesItsClosedForm) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << 0.1, 0.2, -0.3).finished();
  Matrix Sigma(3, 3);
  Sigma << 0.2, 0.05, 0.0, 0.05, 0.1, 0.02, 0.0, 0.02, 0.3;
  const auto t = predict_gaussian(gps, mu, Sigma, PropagationMode::taylor, false);
  // J by central differences (step 1e-6; error ~1e-10), written out here.
  Matrix J(2, 3);
  for (Eigen::Index d = 0; d < 3; ++d) {
    Vector p = mu, m = mu;
    p(d) += 1e-6;
    m(d) -= 1e-6;
    for (Eigen::Index a = 0; a < 2; ++a) {
      J(a, d) = (gps[static_cast<std::size_t>(a)].mean(p) - gps[static_cast<std::size_t>(a)].mean(m)) / 2e-6;
    }
  }
  Matrix expected = J * Sigma * J.transpose();
  for (Eigen::Index a = 0; a < 2; ++a) expected(a, a) += gps[static_cast<std::size_t>(a)].variance(mu, false);
  EXPECT_TRUE(test::all_near(std::span(t.covariance.data(), 4), std::span(expected.data(), 4), 1e-8));
  const Matrix cross = Sigma * J.transpose();
  EXPECT_TRUE(test::all_near(std::span(t.input_output_covariance.data(), 6), std::span(cross.data(), 6), 1e-8));
  const auto m = predict_gaussian(gps, mu, Sigma, PropagationMode::mean, false);
  EXPECT_EQ(m.covariance(0, 1), 0.0);
  EXPECT_DOUBLE_EQ(m.covariance(0, 0), gps[0].variance(mu, false));
}

/// The scalar the adjoint test differentiates: <m_bar, mean> + <S_bar, cov> + <C_bar, cross>.
double adjoint_loss(const std::vector<GaussianProcess>& gps, const Vector& mu, const Matrix& Sigma,
                    const PredictionAdjoint& adj) {
  const auto p = moment_match(gps, mu, Sigma, false);
  return adj.mean.dot(p.mean) + adj.covariance.cwiseProduct(p.covariance).sum() +
         adj.input_output_covariance.cwiseProduct(p.input_output_covariance).sum();
}

class MomentMatchingAdjoint : public testing::TestWithParam<int> {};

TEST_P(MomentMatchingAdjoint, ReverseModeMatchesCentralDifferences) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << 0.2, -0.3, 0.5).finished();
  Matrix Sigma(3, 3);
  if (GetParam() == 0) {
    Sigma << 0.2, 0.05, -0.03, 0.05, 0.1, 0.02, -0.03, 0.02, 0.3;
  } else {
    // The last input deterministic (a control): a singular Sigma.
    Sigma << 0.2, 0.08, 0.0, 0.08, 0.1, 0.0, 0.0, 0.0, 0.0;
  }
  Random r(17);
  PredictionAdjoint adj{Vector(2), Matrix(2, 2), Matrix(3, 2)};
  for (Eigen::Index i = 0; i < 2; ++i) adj.mean(i) = r.normal();
  for (Eigen::Index i = 0; i < 4; ++i) adj.covariance(i) = r.normal();  // need not be symmetric
  for (Eigen::Index i = 0; i < 6; ++i) adj.input_output_covariance(i) = r.normal();
  const auto g = moment_match_vjp(gps, mu, Sigma, adj);
  // Central differences with step 1e-4. The covariance is E[ff] - E[f]^2, a cancellation
  // that leaves ~1e-13 of round-off: at h = 1e-4 that is 1e-9, and the truncation
  // (h^2/6 times the third derivative) is ~1e-9 too; measured, h = 1e-6 is already
  // round-off dominated. Tolerance: 1e-6 relative plus 1e-8 absolute.
  const double h = 1e-4;
  for (Eigen::Index d = 0; d < 3; ++d) {
    Vector p = mu, m = mu;
    p(d) += h;
    m(d) -= h;
    const double fd = (adjoint_loss(gps, p, Sigma, adj) - adjoint_loss(gps, m, Sigma, adj)) / (2 * h);
    EXPECT_NEAR(g.mu(d), fd, 1e-6 * std::abs(fd) + 1e-8) << "mu " << d;
  }
  for (Eigen::Index i = 0; i < 3; ++i) {
    for (Eigen::Index j = 0; j <= i; ++j) {
      Matrix E = Matrix::Zero(3, 3);
      E(i, j) = E(j, i) = 1.0;  // a symmetric perturbation
      const double fd = (adjoint_loss(gps, mu, Sigma + h * E, adj) - adjoint_loss(gps, mu, Sigma - h * E, adj)) / (2 * h);
      const double analytic = i == j ? g.Sigma(i, i) : 2 * g.Sigma(i, j);
      EXPECT_NEAR(analytic, fd, 1e-6 * std::abs(fd) + 1e-8) << "Sigma " << i << j;
    }
  }
  EXPECT_LT((g.Sigma - g.Sigma.transpose()).norm(), 1e-14);
}

INSTANTIATE_TEST_SUITE_P(FullAndSingular, MomentMatchingAdjoint, testing::Values(0, 1));

// Inputs whose row and column of Sigma are zero are held at their mean, and the step
// integrates over the others only (moment_matching.cpp, Subspace). Against the same
// formulas over all inputs: a variance of 1e-30 on those inputs makes Sigma nonsingular
// and takes the full path, and moves every moment by ~1e-30 / l^2, far below round-off.
TEST(MomentMatching, FixedInputsGiveTheMomentsOfTheFullComputation) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << 0.2, -0.3, 0.5).finished();
  for (const int fixed : {0, 2}) {  // the first input, then the last
    SCOPED_TRACE(fixed);
    Matrix Sigma(3, 3);
    Sigma << 0.2, 0.08, -0.02, 0.08, 0.1, 0.03, -0.02, 0.03, 0.15;
    Sigma.row(fixed).setZero();
    Sigma.col(fixed).setZero();
    Matrix nearly = Sigma;
    nearly(fixed, fixed) = 1e-30;
    const auto reduced = moment_match(gps, mu, Sigma, true);
    const auto full = moment_match(gps, mu, nearly, true);
    // The same sums in another order over fewer terms: 1e-13 of each moment's size. A
    // variance is sf^2 - q^T K^-1 q + ..., a difference of terms of the order of sf^2:
    // its round-off is 1e-13 of sf^2, not of the variance.
    for (Eigen::Index a = 0; a < 2; ++a) {
      EXPECT_NEAR(reduced.mean(a), full.mean(a), 1e-13 * (1 + std::abs(full.mean(a))));
      for (Eigen::Index b = 0; b < 2; ++b) {
        const double size = std::abs(full.covariance(a, b)) +
                            (a == b ? gps[static_cast<std::size_t>(a)].hyperparameters().signal_variance() : 0.0);
        EXPECT_NEAR(reduced.covariance(a, b), full.covariance(a, b), 1e-13 * size) << a << b;
      }
      for (Eigen::Index d = 0; d < 3; ++d) {
        EXPECT_NEAR(reduced.input_output_covariance(d, a), full.input_output_covariance(d, a),
                    1e-13 * full.input_output_covariance.col(a).norm());
      }
      EXPECT_EQ(reduced.input_output_covariance(fixed, a), 0.0);  // a fixed input does not covary
    }
  }
}

/// Adjoints of two_gps' outputs at 3 inputs, every one non-zero and the covariance's dense.
PredictionAdjoint two_gp_adjoint() {
  PredictionAdjoint adj{Vector::Zero(2), Matrix::Zero(2, 2), Matrix::Zero(3, 2)};
  adj.mean << 0.3, -0.8;
  adj.covariance << 1.1, -0.4, -0.4, 0.6;
  adj.input_output_covariance << 0.2, -0.5, 1.3, 0.4, -0.7, 0.9;
  return adj;
}

// The reverse pass forms each pair's exponent over the inputs Sigma covers only, and,
// with sigma_inputs = k, its products over those and the leading k: against the pass
// at a Sigma whose fixed inputs carry a variance of 1e-30 (every input covered, the
// general path), the same adjoints, and with sigma_inputs the leading block of Sigma's
// adjoint alone, zero elsewhere. Fixed: the last input (a control), then the first
// two, one of them inside the leading block. In every mode.
TEST(MomentMatching, TheReversePassOverFixedInputsAndOnTheLeadingBlockIsTheFullOnes) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << 0.2, -0.3, 0.5).finished();
  const PredictionAdjoint adj = two_gp_adjoint();
  for (const std::vector<int>& fixed : {std::vector<int>{2}, std::vector<int>{0, 2}}) {
    SCOPED_TRACE(fixed.size());
    Matrix Sigma(3, 3);
    Sigma << 0.2, 0.08, -0.02, 0.08, 0.1, 0.03, -0.02, 0.03, 0.15;
    Matrix nearly = Sigma;
    for (const int f : fixed) {
      Sigma.row(f).setZero();
      Sigma.col(f).setZero();
      nearly.row(f).setZero();
      nearly.col(f).setZero();
      nearly(f, f) = 1e-30;
    }
    for (const auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
      SCOPED_TRACE(static_cast<int>(mode));
      const auto reference = predict_gaussian_vjp(gps, mu, nearly, mode, adj);
      const auto full = predict_gaussian_vjp(gps, mu, Sigma, mode, adj);
      const auto leading = predict_gaussian_vjp(gps, mu, Sigma, mode, adj, nullptr, 2);
      // The same sums over fewer terms, and a 1e-30 variance: 1e-12 of each adjoint's size.
      const double mu_size = reference.mu.norm(), Sigma_size = reference.Sigma.norm();
      for (Eigen::Index d = 0; d < 3; ++d) {
        EXPECT_NEAR(full.mu(d), reference.mu(d), 1e-12 * mu_size) << d;
        EXPECT_NEAR(leading.mu(d), reference.mu(d), 1e-12 * mu_size) << d;
        for (Eigen::Index e = 0; e < 3; ++e) {
          EXPECT_NEAR(full.Sigma(d, e), reference.Sigma(d, e), 1e-12 * Sigma_size) << d << e;
          if (d < 2 && e < 2) {
            EXPECT_NEAR(leading.Sigma(d, e), reference.Sigma(d, e), 1e-12 * Sigma_size) << d << e;
          } else {
            EXPECT_EQ(leading.Sigma(d, e), 0.0) << d << e;
          }
        }
      }
    }
  }
  // Sigma = 0, every input fixed: the mean's adjoint of the nearly deterministic input,
  // with all of Sigma's adjoint or none of it (no product inputs at all).
  const Matrix nearly = 1e-30 * Matrix::Identity(3, 3);
  const auto reference = moment_match_vjp(gps, mu, nearly, adj);
  for (const Eigen::Index wanted : {Eigen::Index{-1}, Eigen::Index{0}}) {
    const auto g = moment_match_vjp(gps, mu, Matrix::Zero(3, 3), adj, wanted);
    for (Eigen::Index d = 0; d < 3; ++d) EXPECT_NEAR(g.mu(d), reference.mu(d), 1e-12 * reference.mu.norm()) << d;
    if (wanted == 0) {
      EXPECT_TRUE((g.Sigma.array() == 0).all());
    }
  }
}

// The forward step's kept pair terms (Linearisation, exact mode): moment_match with
// `keep` gives the same bits as without, and moment_match_vjp from them the adjoints of
// the pass that forms its pairs itself. Over every input covered, a fixed control, two
// fixed inputs (one inside the leading block), with all of Sigma's adjoint and with the
// leading block, and Sigma = 0; with every pair kept, and the diagonal ones only (for a
// diagonal covariance adjoint; this one is not, so the pass forms the others itself).
// Kept terms made at another Sigma or for another block are not used: the pass is then
// the one without them, bit for bit.
TEST(MomentMatching, TheForwardStepsKeptPairTermsGiveTheSameStepAndReversePass) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << 0.2, -0.3, 0.5).finished();
  const PredictionAdjoint adj = two_gp_adjoint();
  Matrix full(3, 3);
  full << 0.2, 0.08, -0.02, 0.08, 0.1, 0.03, -0.02, 0.03, 0.15;
  for (const std::vector<int>& fixed : {std::vector<int>{}, std::vector<int>{2},
                                        std::vector<int>{0, 2}, std::vector<int>{0, 1, 2}}) {
    Matrix Sigma = full;
    for (const int f : fixed) {
      Sigma.row(f).setZero();
      Sigma.col(f).setZero();
    }
    for (const Eigen::Index wanted : {Eigen::Index{-1}, Eigen::Index{2}, Eigen::Index{0}}) {
      for (const bool diagonal_only : {false, true}) {
        SCOPED_TRACE(testing::Message() << fixed.size() << " fixed, sigma_inputs " << wanted
                                        << ", diagonal pairs only " << diagonal_only);
        Linearisation keep;
        keep.sigma_inputs = wanted;
        keep.diagonal_pairs_only = diagonal_only;  // the reverse pass then forms the others
        const auto kept_step = moment_match(gps, mu, Sigma, true, &keep);
        const auto step = moment_match(gps, mu, Sigma, true);
        EXPECT_TRUE(kept_step.mean == step.mean);
        EXPECT_TRUE(kept_step.covariance == step.covariance);
        EXPECT_TRUE(kept_step.input_output_covariance == step.input_output_covariance);
        const auto reference = moment_match_vjp(gps, mu, Sigma, adj, wanted);
        const auto g = moment_match_vjp(gps, mu, Sigma, adj, wanted, &keep);
        // The same sums, the kept ones formed over the covered inputs and scaled after the
        // kernel: round-off, 1e-12 of each adjoint's size.
        const double mu_size = reference.mu.norm(), Sigma_size = reference.Sigma.norm();
        for (Eigen::Index d = 0; d < 3; ++d) {
          EXPECT_NEAR(g.mu(d), reference.mu(d), 1e-12 * mu_size) << d;
          for (Eigen::Index e = 0; e < 3; ++e)
            EXPECT_NEAR(g.Sigma(d, e), reference.Sigma(d, e), 1e-12 * Sigma_size) << d << e;
        }
        if (wanted >= 0) {
          EXPECT_TRUE((g.Sigma.bottomRows(3 - wanted).array() == 0).all());
          EXPECT_TRUE((g.Sigma.rightCols(3 - wanted).array() == 0).all());
        }
        // Kept for another block, or at another Sigma: not used.
        const auto other_block = moment_match_vjp(gps, mu, Sigma, adj, wanted == 2 ? -1 : 2, &keep);
        const auto other_block_reference =
            moment_match_vjp(gps, mu, Sigma, adj, wanted == 2 ? -1 : 2);
        EXPECT_TRUE(other_block.mu == other_block_reference.mu);
        EXPECT_TRUE(other_block.Sigma == other_block_reference.Sigma);
        const Matrix moved = Sigma + 1e-3 * Matrix::Identity(3, 3);
        const auto other_Sigma = moment_match_vjp(gps, mu, moved, adj, wanted, &keep);
        const auto other_Sigma_reference = moment_match_vjp(gps, mu, moved, adj, wanted);
        EXPECT_TRUE(other_Sigma.mu == other_Sigma_reference.mu);
        EXPECT_TRUE(other_Sigma.Sigma == other_Sigma_reference.Sigma);
      }
    }
  }
  // One Linearisation reused, as a step model's storage is: every pair kept at one
  // Sigma, then the diagonal ones only at another. The off-diagonal pairs' terms of the
  // first step must not be read at the second (they would be off by far more than 1e-12).
  Linearisation reused;
  (void)moment_match(gps, mu, full, true, &reused);
  reused.diagonal_pairs_only = true;
  const Matrix other = 0.5 * full;
  (void)moment_match(gps, mu, other, true, &reused);
  const auto g = moment_match_vjp(gps, mu, other, adj, -1, &reused);
  const auto reference = moment_match_vjp(gps, mu, other, adj);
  EXPECT_LT((g.mu - reference.mu).norm(), 1e-12 * reference.mu.norm());
  EXPECT_LT((g.Sigma - reference.Sigma).norm(), 1e-12 * reference.Sigma.norm());
}

/// Exact moment matching of `gps` at (mu, Sigma) in long double, plain loops, two ways:
/// the textbook uncentred form Cov = beta_a^T Q beta_b - mean_a mean_b with
/// Q_ij = k_a,i k_b,j |R|^-1/2 exp(1/2 z_ij^T R^-1 Sigma z_ij), and the centred form
/// beta_a^T (q_a q_b^T o expm1(Delta)) beta_b. The variance's sf^2 - q^T K^-1 q takes K^-1
/// from a long-double Cholesky of the GP's own kernel matrix (with its jitter).
struct LongDoubleMoments {
  Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> centred, uncentred;
};
LongDoubleMoments long_double_moment_match(const std::vector<GaussianProcess>& gps,
                                           const Vector& mu, const Matrix& Sigma) {
  using LD = long double;
  using ML = Eigen::Matrix<LD, Eigen::Dynamic, Eigen::Dynamic>;
  using VL = Eigen::Matrix<LD, Eigen::Dynamic, 1>;
  const auto E = static_cast<Eigen::Index>(gps.size());
  const ML X = gps[0].inputs().cast<LD>(), S = Sigma.cast<LD>();
  const Eigen::Index n = X.rows();
  const ML nu = X.rowwise() - mu.cast<LD>().transpose();
  std::vector<VL> inv_l(E), q(E), log_k(E), beta(E);
  std::vector<ML> A(E), T_self(E);
  std::vector<LD> log_det_self(E), mean(E), sf2(E);
  for (Eigen::Index a = 0; a < E; ++a) {
    const auto& h = gps[static_cast<std::size_t>(a)].hyperparameters();
    inv_l[a] = (-2.0L * h.log_lengthscale.cast<LD>().array()).exp().matrix();
    sf2[a] = std::exp(2.0L * static_cast<LD>(h.log_signal_std));
    beta[a] = gps[static_cast<std::size_t>(a)].beta().cast<LD>();
    A[a] = nu * inv_l[a].asDiagonal();
    ML R = S * inv_l[a].asDiagonal();
    R.diagonal().array() += 1.0L;
    const Eigen::PartialPivLU<ML> lu(R);
    T_self[a] = lu.solve(S);
    log_det_self[a] = std::log(lu.determinant());
    q[a].resize(n);
    log_k[a] = (std::log(sf2[a]) - 0.5L * nu.cwiseProduct(A[a]).rowwise().sum().array()).matrix();
  }
  // log q_i = log sf^2 - 1/2 log|R_a| - 1/2 nu_i^T (Sigma + Lambda)^-1 nu_i.
  for (Eigen::Index a = 0; a < E; ++a) {
    ML P = S;
    P.diagonal().array() += inv_l[a].array().inverse();
    const Eigen::LLT<ML> llt(P);
    const ML V = llt.solve(nu.transpose());
    for (Eigen::Index i = 0; i < n; ++i)
      q[a](i) = std::exp(std::log(sf2[a]) - 0.5L * log_det_self[a] - 0.5L * nu.row(i).dot(V.col(i).transpose()));
    mean[a] = beta[a].dot(q[a]);
  }
  LongDoubleMoments out{ML(E, E), ML(E, E)};
  for (Eigen::Index a = 0; a < E; ++a) {
    for (Eigen::Index b = 0; b <= a; ++b) {
      ML R = S * (inv_l[a] + inv_l[b]).asDiagonal();
      R.diagonal().array() += 1.0L;
      const Eigen::PartialPivLU<ML> lu(R);
      ML T = lu.solve(S);
      T = (0.5L * (T + T.transpose())).eval();
      const LD log_det = std::log(lu.determinant());
      const ML AT = A[a] * T, BT = A[b] * T;
      const ML TaA = A[a] * (T - T_self[a]), TbB = A[b] * (T - T_self[b]);
      LD centred = 0, uncentred = 0, centred_trace = 0, uncentred_trace = 0;
      ML K_inv;
      if (a == b) {
        const auto& gp = gps[static_cast<std::size_t>(a)];
        ML K = kernel_matrix(gp.inputs(), gp.inputs(), gp.hyperparameters()).cast<LD>();
        K.diagonal().array() += static_cast<LD>(gp.hyperparameters().noise_variance()) + static_cast<LD>(gp.jitter());
        K_inv = Eigen::LLT<ML>(K).solve(ML::Identity(n, n));
      }
      for (Eigen::Index j = 0; j < n; ++j) {
        const LD cb = 0.5L * TbB.row(j).dot(A[b].row(j)), zb = 0.5L * BT.row(j).dot(A[b].row(j));
        for (Eigen::Index i = 0; i < n; ++i) {
          const LD cross = AT.row(i).dot(A[b].row(j));
          const LD delta = 0.5L * (log_det_self[a] + log_det_self[b] - log_det) +
                           0.5L * TaA.row(i).dot(A[a].row(i)) + cb + cross;
          const LD Qc = q[a](i) * q[b](j) * std::expm1(delta);
          const LD Qu = std::exp(log_k[a](i) + log_k[b](j) - 0.5L * log_det + 0.5L * AT.row(i).dot(A[a].row(i)) + zb + cross);
          centred += beta[a](i) * beta[b](j) * Qc;
          uncentred += beta[a](i) * beta[b](j) * Qu;
          if (a == b) {
            centred_trace += K_inv(i, j) * Qc;
            uncentred_trace += K_inv(i, j) * Qu;
          }
        }
      }
      out.centred(a, b) = centred;
      out.uncentred(a, b) = uncentred - mean[a] * mean[b];
      if (a == b) {
        out.centred(a, a) += sf2[a] - q[a].dot(K_inv * q[a]) - centred_trace;
        out.uncentred(a, a) += sf2[a] - uncentred_trace;
      }
      out.centred(b, a) = out.centred(a, b);
      out.uncentred(b, a) = out.uncentred(a, b);
    }
  }
  return out;
}

// The covariance of an exact step must keep its digits on models whose kernel matrix is
// ill-conditioned (sf / sn ~ 1e3, D = 400), where the textbook E[f f] - E[f]^2 loses
// them: there beta alternates in sign and sum |beta_i q_i| is far larger than the mean,
// so the round-off of the second moment lands on the small covariance. On
// speed/models/cascade.xml that form left 6e-5 of relative noise on the MPC cost.
TEST(MomentMatching, CovarianceKeepsItsDigitsOnIllConditionedShippedModels) {
  for (const char* file : {"scenarios/models/translation.xml", "scenarios/speed/models/cascade.xml"}) {
    SCOPED_TRACE(file);
    const auto model = read_model(test::source_dir() / file);
    const auto& gps = model.gps();
    const Eigen::Index D = gps[0].input_size();
    // Near a training input; the states uncertain by 3e-3 of their scaled range, the
    // three controls (the last inputs) deterministic, as in the MPC's horizon.
    const Vector mu = gps[0].inputs().row(7).transpose().array() + 3e-3;
    Vector sd = Vector::Constant(D, 3e-3);
    sd.tail(3).setZero();
    const Matrix Sigma = sd.cwiseAbs2().asDiagonal();
    const auto mm = moment_match(gps, mu, Sigma, false);
    const auto ref = long_double_moment_match(gps, mu, Sigma);
    const auto E = static_cast<Eigen::Index>(gps.size());
    // Tolerances, from what round-off leaves (the textbook form in double missed by up to
    // 2.5e-4 of sd_a sd_b off the diagonal, and 4.8e-4 of the variance, measured):
    //  - off the diagonal, 1e-8 of sd_a sd_b: the centred sums' own round-off (measured
    //    2.5e-10);
    //  - on it, 1e-11 sf^2: the floor of sf^2 - |L^-1 q|^2, which the deterministic
    //    variance shares (measured 1.3e-12 sf^2 at Sigma = 0, 1.7e-12 here);
    //  - the two long-double forms, 1e-6 of sd_a sd_b: the textbook one's round-off
    //    (2.5e-7 measured), which checks the centring's algebra on these models.
    for (Eigen::Index a = 0; a < E; ++a) {
      const double sf2 = gps[static_cast<std::size_t>(a)].hyperparameters().signal_variance();
      for (Eigen::Index b = 0; b <= a; ++b) {
        SCOPED_TRACE(model.target_names()[static_cast<std::size_t>(a)] + ", " +
                     model.target_names()[static_cast<std::size_t>(b)]);
        const double scale = std::sqrt(static_cast<double>(ref.centred(a, a) * ref.centred(b, b)));
        const double error = std::abs(mm.covariance(a, b) - static_cast<double>(ref.centred(a, b)));
        if (a == b) {
          EXPECT_LT(error, 1e-11 * sf2);
        } else {
          EXPECT_LT(error, 1e-8 * scale);
        }
        EXPECT_LT(static_cast<double>(std::abs(ref.centred(a, b) - ref.uncentred(a, b))), 1e-6 * scale);
      }
    }
  }
}

// The D x D algebra of a step (the SPD inverses, the pairs' T) is unrolled for up to 12
// inputs and runs in general loops beyond: both sides of that line, and a small D, against
// the long-double reference, at an input covariance on the expm1 polynomial's fast path
// and at one large enough for the general path.
TEST(MomentMatching, EveryInputCountMatchesTheLongDoubleReference) {
  for (const Eigen::Index D : {3, 6, 12, 13, 16}) {
    const Matrix X = random_inputs(30, D, 70 + static_cast<std::uint64_t>(D), -1, 1);
    const auto gps = two_gps_on(X);
    Random r(5 + static_cast<std::uint64_t>(D));
    Matrix F(D, D);
    for (Eigen::Index i = 0; i < F.size(); ++i) F.data()[i] = r.normal();
    const Vector mu = X.row(3).transpose().array() + 0.05;
    for (const double scale : {0.002, 0.3}) {
      SCOPED_TRACE("D = " + std::to_string(D) + ", Sigma scale " + std::to_string(scale));
      const Matrix Sigma = scale * (F * F.transpose()) / static_cast<double>(D);
      const auto mm = moment_match(gps, mu, Sigma, false);
      const auto ref = long_double_moment_match(gps, mu, Sigma);
      for (Eigen::Index a = 0; a < 2; ++a) {
        for (Eigen::Index b = 0; b <= a; ++b) {
          // The centred sums' round-off: at most 5e-14 of sd_a sd_b (+ sf^2 on the
          // diagonal), measured; 1e-11 leaves a margin, and a factor 1.000001 on T or on
          // one Cholesky entry still fails it.
          const double size = std::sqrt(static_cast<double>(ref.centred(a, a) * ref.centred(b, b))) +
                              (a == b ? gps[static_cast<std::size_t>(a)].hyperparameters().signal_variance() : 0.0);
          EXPECT_NEAR(mm.covariance(a, b), static_cast<double>(ref.centred(a, b)), 1e-11 * size) << a << b;
        }
      }
    }
  }
}

// The reverse pass's D x D algebra runs on unrolled local storage up to 12 inputs and on
// per-thread storage above (moment_matching.cpp, add_pair_input_adjoint). At D = 5 and
// 13, with one fixed input (a control), the directional derivatives of the adjoint loss
// along random directions of mu and of a symmetric Sigma, against central differences,
// through the pass that forms its pairs and through the forward step's kept terms.
TEST(MomentMatching, ReverseModeAtEveryInputCountMatchesCentralDifferences) {
  for (const Eigen::Index D : {5, 13}) {
    SCOPED_TRACE("D = " + std::to_string(D));
    const Matrix X = random_inputs(30, D, 90 + static_cast<std::uint64_t>(D), -1, 1);
    const auto gps = two_gps_on(X);
    Random r(31 + static_cast<std::uint64_t>(D));
    Matrix F(D, D);
    for (Eigen::Index i = 0; i < F.size(); ++i) F.data()[i] = r.normal();
    Matrix Sigma = 0.1 * (F * F.transpose()) / static_cast<double>(D);
    Sigma.row(D - 1).setZero();  // the last input fixed at its mean
    Sigma.col(D - 1).setZero();
    const Vector mu = X.row(4).transpose().array() + 0.05;
    PredictionAdjoint adj{Vector(2), Matrix(2, 2), Matrix(D, 2)};
    for (Eigen::Index i = 0; i < 2; ++i) adj.mean(i) = r.normal();
    for (Eigen::Index i = 0; i < 4; ++i) adj.covariance(i) = r.normal();
    for (Eigen::Index i = 0; i < 2 * D; ++i) adj.input_output_covariance(i) = r.normal();
    Vector dmu(D);
    for (Eigen::Index i = 0; i < D; ++i) dmu(i) = r.normal();
    // A symmetric direction on the covered block (Sigma - h dS stays a covariance).
    Matrix G(D, D);
    for (Eigen::Index i = 0; i < G.size(); ++i) G.data()[i] = r.normal();
    Matrix dS = 0.5 * (G + G.transpose());
    dS.row(D - 1).setZero();
    dS.col(D - 1).setZero();
    Linearisation keep;
    (void)moment_match(gps, mu, Sigma, false, &keep);
    const auto formed = moment_match_vjp(gps, mu, Sigma, adj);
    const auto kept = moment_match_vjp(gps, mu, Sigma, adj, -1, &keep);
    // Central differences, step 1e-4, tolerance 1e-6 relative + 1e-8 (as
    // ReverseModeMatchesCentralDifferences: round-off and truncation both ~1e-9 there).
    const double h = 1e-4;
    const double fd_mu =
        (adjoint_loss(gps, mu + h * dmu, Sigma, adj) - adjoint_loss(gps, mu - h * dmu, Sigma, adj)) / (2 * h);
    const double fd_S = (adjoint_loss(gps, mu, Sigma + h * dS, adj) - adjoint_loss(gps, mu, Sigma - h * dS, adj)) / (2 * h);
    for (const auto* g : {&formed, &kept}) {
      SCOPED_TRACE(g == &formed ? "pairs formed in the reverse pass" : "the forward step's kept pair terms");
      EXPECT_NEAR(g->mu.dot(dmu), fd_mu, 1e-6 * std::abs(fd_mu) + 1e-8);
      EXPECT_NEAR(g->Sigma.cwiseProduct(dS).sum(), fd_S, 1e-6 * std::abs(fd_S) + 1e-8);
      EXPECT_LT((g->Sigma - g->Sigma.transpose()).norm(), 1e-14 * (1 + g->Sigma.norm()));
    }
    // The fixed input's row of the adjoint: a variance on it makes Sigma + t E positive
    // semi-definite for t >= 0 only, so a one-sided difference (tolerance: the
    // truncation, ~h of the second derivative, 1e-3 relative at these sizes).
    Matrix E = Matrix::Zero(D, D);
    E(D - 1, D - 1) = 1.0;
    const double fd_fixed = (adjoint_loss(gps, mu, Sigma + h * E, adj) - adjoint_loss(gps, mu, Sigma, adj)) / h;
    EXPECT_NEAR(formed.Sigma(D - 1, D - 1), fd_fixed, 1e-3 * std::abs(fd_fixed) + 1e-6);
    EXPECT_NEAR(kept.Sigma(D - 1, D - 1), fd_fixed, 1e-3 * std::abs(fd_fixed) + 1e-6);
  }
}

TEST(MomentMatching, FullJacobiansAgreeWithTheReverseModeAndDifferences) {
  const auto gps = two_gps();
  const Vector mu = (Vector(3) << -0.1, 0.4, 0.2).finished();
  Matrix Sigma(3, 3);
  Sigma << 0.1, 0.02, 0.0, 0.02, 0.2, 0.01, 0.0, 0.01, 0.05;
  const auto J = moment_match_jacobians(gps, mu, Sigma);
  // d / d mu by central differences (step 1e-4; tolerance as in the test above).
  for (Eigen::Index d = 0; d < 3; ++d) {
    Vector p = mu, m = mu;
    p(d) += 1e-4;
    m(d) -= 1e-4;
    const auto fp = moment_match(gps, p, Sigma, false), fm = moment_match(gps, m, Sigma, false);
    for (Eigen::Index a = 0; a < 2; ++a) {
      const double fd = (fp.mean(a) - fm.mean(a)) / 2e-4;
      EXPECT_NEAR(J.dmean_dmu(a, d), fd, 1e-6 * std::abs(fd) + 1e-8);
      for (Eigen::Index b = 0; b < 2; ++b) {
        const double fdc = (fp.covariance(a, b) - fm.covariance(a, b)) / 2e-4;
        EXPECT_NEAR(J.dcov_dmu(b * 2 + a, d), fdc, 1e-6 * std::abs(fdc) + 1e-8);
      }
      for (Eigen::Index e = 0; e < 3; ++e) {
        const double fdx = (fp.input_output_covariance(e, a) - fm.input_output_covariance(e, a)) / 2e-4;
        EXPECT_NEAR(J.dcross_dmu(a * 3 + e, d), fdx, 1e-6 * std::abs(fdx) + 1e-8);
      }
    }
  }
  // A Jacobian-transpose product equals the reverse mode for the same adjoint
  // (the same arithmetic summed in another order: 1e-12).
  PredictionAdjoint adj{Vector::Zero(2), Matrix::Zero(2, 2), Matrix::Zero(3, 2)};
  adj.mean(1) = 0.7;
  adj.covariance(0, 1) = adj.covariance(1, 0) = -0.4;
  adj.input_output_covariance(2, 0) = 1.3;
  const auto g = moment_match_vjp(gps, mu, Sigma, adj);
  const Vector via_J = J.dmean_dmu.transpose() * adj.mean +
                       J.dcov_dmu.transpose() * Eigen::Map<const Vector>(adj.covariance.data(), 4) +
                       J.dcross_dmu.transpose() * Eigen::Map<const Vector>(adj.input_output_covariance.data(), 6);
  EXPECT_TRUE(test::all_near(std::span(via_J.data(), 3), std::span(g.mu.data(), 3), 1e-12));
  const Vector via_J_Sigma = J.dmean_dSigma.transpose() * adj.mean +
                             J.dcov_dSigma.transpose() * Eigen::Map<const Vector>(adj.covariance.data(), 4) +
                             J.dcross_dSigma.transpose() * Eigen::Map<const Vector>(adj.input_output_covariance.data(), 6);
  EXPECT_TRUE(test::all_near(std::span(via_J_Sigma.data(), 9), std::span(g.Sigma.data(), 9), 1e-12));
}

TEST(GpModel, CentredTargetsRevertToTheTrainingMeanWithThePriorVarianceFarFromTheData) {
  // Issue 12 §2, for every scaling: far from the data every kernel entry underflows to 0,
  // so the prediction is the prior's, the training mean with variance (scale sf)^2.
  const Matrix X = random_inputs(50, 3, 53);
  Matrix Y(50, 2);
  for (Eigen::Index i = 0; i < 50; ++i) {
    Y(i, 0) = 1e-3 * smooth_function(X.row(i).transpose(), 0);
    Y(i, 1) = 5.0 + smooth_function(X.row(i).transpose(), 1);  // far from zero
  }
  const Vector mean = Y.colwise().mean().transpose();
  // 1e3 spreads from the data: exp(-(1e3 / 100)^2 / 2) < 1e-21 even at the longest
  // lengthscale the box allows (100 spreads), so k is 0 to within rounding.
  const Vector far = X.colwise().maxCoeff().transpose() +
                     1e3 * (X.colwise().maxCoeff() - X.colwise().minCoeff()).transpose();
  for (auto scaling : {Scaling::none, Scaling::standard, Scaling::minmax}) {
    SCOPED_TRACE(std::string(to_string(scaling)));
    const TrainingOptions options;  // the default: centred targets
    ASSERT_TRUE(options.centre_targets);
    const auto model = GpModel::train({"a", "b", "c"}, {"f", "g"}, X, Y, scaling, options);
    for (const bool noise : {false, true}) {
      const auto p = model.predict(far, noise);
      for (Eigen::Index a = 0; a < 2; ++a) {
        const auto& h = model.gps()[static_cast<std::size_t>(a)].hyperparameters();
        const double sy = model.target_scaling().scale(a);
        const double prior = sy * sy * (std::exp(2 * h.log_signal_std) + (noise ? std::exp(2 * h.log_noise_std) : 0.0));
        // 1e-14: the offset plus scale * 0, and the mean's own rounding.
        EXPECT_NEAR(p.mean(a), mean(a), 1e-14 * (std::abs(mean(a)) + sy)) << a;
        // 1e-12: sf^2 - |L^-1 k|^2 with k = 0, only the exponentials' rounding.
        EXPECT_NEAR(p.variance(a), prior, 1e-12 * prior) << a;
      }
    }
  }
  // Without centring (no longer the default), minmax puts the prior mean at 0.1 of the
  // way up from the minimum (the paper's scaling), so far predictions are not the mean:
  // what §2 mends.
  TrainingOptions paper;
  paper.centre_targets = false;
  const auto uncentred = GpModel::train({"a", "b", "c"}, {"f", "g"}, X, Y, Scaling::minmax, paper);
  const double sd = std::sqrt((Y.col(1).array() - mean(1)).square().mean());
  EXPECT_GT(std::abs(uncentred.predict(far, false).mean(1) - mean(1)), 0.5 * sd);
}

TEST(GpModel, ScalingIsTransparentAndConstantColumnsAreRejected) {
  Matrix X = random_inputs(50, 3, 51);
  X.col(1) = X.col(1) * 100.0 + Vector::Constant(50, 1000.0);  // far from unit scale
  Matrix Y(50, 2);
  for (Eigen::Index i = 0; i < 50; ++i) {
    Vector xi = X.row(i).transpose();
    xi(1) = (xi(1) - 1000.0) / 100.0;
    Y(i, 0) = 1e-3 * smooth_function(xi, 0);
    Y(i, 1) = 5.0 + smooth_function(xi, 1);
  }
  for (auto scaling : {Scaling::none, Scaling::standard, Scaling::minmax}) {
    if (scaling == Scaling::none) continue;  // unit-free hyperparameter bounds need scaled data
    const auto model = GpModel::train({"a", "b", "c"}, {"f", "g"}, X, Y, scaling, TrainingOptions{});
    // The physical-unit Jacobian against central differences in physical units.
    const Vector x = X.row(7).transpose() + (Vector(3) << 0.05, 3.0, -0.04).finished();
    const auto p = model.predict(x, false, true);
    // Step 1e-4 of each input's scale. This fit nearly interpolates (noise at its
    // floor), so each mean is a sum of terms ~1e4 larger than itself: FD round-off is
    // ~1e-16 * 1e4 / 1e-4 = 1e-8 relative; truncation ~h^2 = 1e-8. Tolerance 1e-5.
    for (Eigen::Index d = 0; d < 3; ++d) {
      const double h = 1e-4 * (d == 1 ? 100.0 : 1.0);
      Vector xp = x, xm = x;
      xp(d) += h;
      xm(d) -= h;
      const auto pp = model.predict(xp, false), pm = model.predict(xm, false);
      for (Eigen::Index a = 0; a < 2; ++a) {
        const double fd = (pp.mean(a) - pm.mean(a)) / (2 * h);
        EXPECT_NEAR(p.mean_jacobian(a, d), fd, 1e-5 * std::abs(fd) + 1e-10) << a << d;
        const double fdv = (pp.variance(a) - pm.variance(a)) / (2 * h);
        EXPECT_NEAR(p.variance_jacobian(a, d), fdv, 1e-4 * std::abs(fdv) + 1e-14) << a << d;
      }
    }
    // A training point is reproduced in physical units.
    EXPECT_NEAR(model.predict(X.row(3).transpose(), false).mean(1), Y(3, 1), 1e-3);
  }
  Matrix constant = X;
  constant.col(2).setConstant(4.0);
  try {
    (void)GpModel::train({"a", "b", "c"}, {"f", "g"}, constant, Y, Scaling::minmax, TrainingOptions{});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("column 'c' is constant (4); minmax scaling needs max > min"),
              std::string::npos)
        << e.what();
  }
}

TEST(Propagation, ReverseModeThroughAStepMatchesCentralDifferences) {
  const Matrix X = random_inputs(50, 3, 71, -1, 1);
  Matrix Y(50, 2);
  Random noise(72);
  for (Eigen::Index i = 0; i < 50; ++i) {
    // Measurement noise of 5 % keeps the fit well conditioned (|beta| small), so the
    // finite differences below are not swamped by round-off.
    Y(i, 0) = 0.1 * std::sin(2 * X(i, 0)) + 0.05 * X(i, 2) + 0.005 * noise.normal();
    Y(i, 1) = 0.1 * X(i, 0) * X(i, 1) - 0.02 * X(i, 2) * X(i, 2) + 0.005 * noise.normal();
  }
  const auto model = GpModel::train({"s1", "s2", "u"}, {"d1", "d2"}, X, Y, Scaling::standard, TrainingOptions{});
  StateDistribution state{(Vector(2) << 0.2, -0.1).finished(), Matrix(2, 2)};
  state.covariance << 0.04, 0.01, 0.01, 0.02;
  const Vector u = (Vector(1) << 0.3).finished();
  // An expected-cost-like scalar: w^T mu' + tr(W Sigma').
  const Vector w = (Vector(2) << 1.5, -0.7).finished();
  Matrix W(2, 2);
  W << 2.0, 0.3, 0.3, 1.0;
  auto loss = [&](const StateDistribution& s0, const Vector& c) {
    const auto next = propagate(model, s0, c, PropagationMode::exact, true);
    return w.dot(next.mean) + W.cwiseProduct(next.covariance).sum();
  };
  const auto g = propagate_vjp(model, state, u, w, W);
  // Richardson extrapolation of central differences over steps 2e-3 and 1e-3: the h^2
  // truncation cancels, leaving ~h^4; round-off in the loss (~1e-13) over 1e-3 is 1e-10.
  // Tolerance 1e-6 relative plus 1e-8 absolute.
  auto richardson = [](const std::function<double(double)>& f) {
    const double d1 = (f(1e-3) - f(-1e-3)) / 2e-3, d2 = (f(2e-3) - f(-2e-3)) / 4e-3;
    return (4 * d1 - d2) / 3;
  };
  for (Eigen::Index i = 0; i < 2; ++i) {
    const double fd = richardson([&](double e) {
      auto s = state;
      s.mean(i) += e;
      return loss(s, u);
    });
    EXPECT_NEAR(g.mean(i), fd, 1e-6 * std::abs(fd) + 1e-8) << i;
    for (Eigen::Index j = 0; j <= i; ++j) {
      const double fds = richardson([&](double e) {
        auto s = state;
        s.covariance(i, j) += e;
        if (i != j) s.covariance(j, i) += e;
        return loss(s, u);
      });
      EXPECT_NEAR(i == j ? g.covariance(i, i) : 2 * g.covariance(i, j), fds, 1e-6 * std::abs(fds) + 1e-8) << i << j;
    }
  }
  const double fdu = richardson([&](double e) {
    const Vector c = u.array() + e;
    return loss(state, c);
  });
  EXPECT_NEAR(g.control(0), fdu, 1e-6 * std::abs(fdu) + 1e-8);
}

TEST(Propagation, OneStepMatchesMonteCarloWithADeterministicControl) {
  // State (2) + control (1) -> state differences (2).
  const Matrix X = random_inputs(50, 3, 61, -1, 1);
  Matrix Y(50, 2);
  for (Eigen::Index i = 0; i < 50; ++i) {
    Y(i, 0) = 0.1 * std::sin(2 * X(i, 0)) + 0.05 * X(i, 2);
    Y(i, 1) = 0.1 * X(i, 0) * X(i, 1) - 0.02 * X(i, 2);
  }
  const auto model = GpModel::train({"s1", "s2", "u"}, {"d1", "d2"}, X, Y, Scaling::standard, TrainingOptions{});
  StateDistribution state{(Vector(2) << 0.2, -0.1).finished(), Matrix(2, 2)};
  state.covariance << 0.04, 0.01, 0.01, 0.02;
  const Vector u = (Vector(1) << 0.3).finished();
  const auto next = propagate(model, state, u, PropagationMode::exact, true);

  // Monte Carlo: x ~ N(state), delta_a ~ N(m_a(x,u), v_a(x,u)) independently.
  const int N = 100000;
  const Matrix L = state.covariance.llt().matrixL();
  Random r(7);
  Matrix samples(N, 2);
  for (int s = 0; s < N; ++s) {
    const Vector x = state.mean + L * (Vector(2) << r.normal(), r.normal()).finished();
    const Vector in = (Vector(3) << x, u).finished();
    const auto p = model.predict(in, true);
    for (Eigen::Index a = 0; a < 2; ++a) samples(s, a) = x(a) + p.mean(a) + std::sqrt(p.variance(a)) * r.normal();
  }
  const Vector mean = samples.colwise().mean().transpose();
  const Matrix c = samples.rowwise() - mean.transpose();
  for (Eigen::Index a = 0; a < 2; ++a) {
    const double se_mean = std::sqrt(c.col(a).squaredNorm() / (N - 1) / N);
    EXPECT_NEAR(next.mean(a), mean(a), 4 * se_mean) << a;
    for (Eigen::Index b = 0; b < 2; ++b) {
      const Eigen::ArrayXd prod = c.col(a).array() * c.col(b).array();
      const double cov = prod.sum() / (N - 1);
      const double se = std::sqrt((prod - prod.mean()).square().sum() / (N - 1) / N);
      EXPECT_NEAR(next.covariance(a, b), cov, 4 * se) << a << b;
    }
  }
}

}  // namespace
}  // namespace gpmpc::gp
