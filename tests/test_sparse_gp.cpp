// Sparse (VFE) GPs against independent answers: a plain dense implementation of the
// bound and of the predictive distribution written here, the full GP when the inducing
// inputs are the training inputs, central finite differences and Monte Carlo.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>

#include "components/error.hpp"
#include "controllers/gp/kernels/kernels.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/moment_matching.hpp"
#include "controllers/gp/sparse.hpp"
#include "gp_test_support.hpp"

namespace gpmpc::gp {
namespace {
using namespace gpmpc::gp::fixtures;  // random_inputs, DenseGp, monte_carlo (gp_test_support.hpp)

/// The VFE quantities by their textbook formulas, with dense N x N matrices.
struct DenseVfe {
  Matrix X, Z;
  Vector y;
  Hyperparameters h;
  [[nodiscard]] Matrix k(const Matrix& A, const Matrix& B) const {
    const DenseGp plain{Matrix(), Vector(), h};
    Matrix K(A.rows(), B.rows());
    for (Eigen::Index i = 0; i < A.rows(); ++i) {
      for (Eigen::Index j = 0; j < B.rows(); ++j) K(i, j) = plain.k(A.row(i), B.row(j));
    }
    return K;
  }
  /// k(Z, Z) with the inducing values' noise, kSparseJitter sf^2 (sparse.hpp).
  [[nodiscard]] Matrix kmm() const {
    return k(Z, Z) + kSparseJitter * std::exp(2 * h.log_signal_std) * Matrix::Identity(Z.rows(), Z.rows());
  }
  [[nodiscard]] double bound() const {
    const double sn2 = std::exp(2 * h.log_noise_std);
    const Matrix Kmm = kmm(), Kmn = k(Z, X), Knn = k(X, X);
    const Matrix Q = Kmn.transpose() * Kmm.inverse() * Kmn;
    const Matrix S = Q + sn2 * Matrix::Identity(X.rows(), X.rows());
    const auto n = static_cast<double>(X.rows());
    return -0.5 * y.dot(S.inverse() * y) - 0.5 * std::log(S.determinant()) - 0.5 * n * std::log(2 * std::numbers::pi) -
           (Knn - Q).trace() / (2 * sn2);
  }
  /// Titsias' predictive mean and latent variance at x.
  [[nodiscard]] std::pair<double, double> predict(const Vector& x) const {
    const double sn2 = std::exp(2 * h.log_noise_std);
    const Matrix Kmm = kmm(), Kmn = k(Z, X);
    const Matrix Sigma = (Kmm + Kmn * Kmn.transpose() / sn2).inverse();
    const Vector ks = k(Z, x.transpose()).col(0);
    const double mean = ks.dot(Sigma * Kmn * y) / sn2;
    const double var = std::exp(2 * h.log_signal_std) - ks.dot((Kmm.inverse() - Sigma) * ks);
    return {mean, var};
  }
};

struct Problem {
  Matrix X;
  Vector y;
  Matrix Z;
  Hyperparameters h;
};

Problem problem(Eigen::Index n, Eigen::Index m, int which = 0) {
  Problem p;
  p.X = random_inputs(n, 3, 11 + static_cast<std::uint64_t>(which));
  p.y.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) p.y(i) = smooth_function(p.X.row(i).transpose(), which);
  p.Z = select_inducing_inputs(p.X, m, InducingSelection::kmeans, 5);
  p.h = some_hyper(3);
  if (which == 1) p.h.log_lengthscale = p.h.log_lengthscale.reverse();
  return p;
}

/// The kernel arguments of the bound of problem p at theta, with `jitter_relative`.
kernels::SparseEvidenceArgs evidence_args(const Problem& p, const Vector& theta, double* gradient,
                                          double jitter_relative) {
  kernels::SparseEvidenceArgs args;
  args.n = p.X.rows();
  args.m = p.Z.rows();
  args.d = p.X.cols();
  args.X = p.X.data();
  args.Z = p.Z.data();
  args.y = p.y.data();
  args.theta = theta.data();
  args.gradient = gradient;
  args.jitter_relative = jitter_relative;
  return args;
}

TEST(SparseGp, BoundMatchesAPlainDenseImplementation) {
  for (const Eigen::Index m : {1, 5, 12}) {
    const auto p = problem(40, m);
    const DenseVfe dense{p.X, p.Z, p.y, p.h};
    const SparseEvidence evidence(p.X, p.y, p.Z);
    // Tolerance: the dense version inverts N x N matrices of condition ~1e4.
    EXPECT_NEAR(-evidence.evaluate(p.h.pack(), nullptr), dense.bound(), 1e-8 * std::abs(dense.bound())) << "M = " << m;
    EXPECT_NEAR(make_sparse_gp(p.X, p.y, p.Z, p.h).log_marginal_likelihood(), dense.bound(), 1e-8 * std::abs(dense.bound()));
  }
}

TEST(SparseGp, EveryInstructionSetVariantGivesTheSameBoundAndGradient) {
  const auto p = problem(70, 9);
  const Vector theta = p.h.pack();
  const DenseVfe dense{p.X, p.Z, p.y, p.h};
  for (std::size_t v = 0; v < kernels::available_count(); ++v) {
    const auto& table = kernels::available(v);
    Vector g(theta.size());
    auto args = evidence_args(p, theta, g.data(), kSparseJitter);
    const auto r = table.sparse_evidence(args);
    ASSERT_TRUE(r.factorised) << table.name;
    // Tolerance: the variants round differently (FMA, vector widths) in sums of ~1e4 terms.
    EXPECT_NEAR(-r.value, dense.bound(), 1e-8 * std::abs(dense.bound())) << table.name;
    Vector reference;
    Matrix z_reference;
    (void)SparseEvidence(p.X, p.y, p.Z).evaluate(theta, &reference, &z_reference);
    EXPECT_LT((g - reference).norm(), 1e-8 * std::max(1.0, reference.norm())) << table.name;
    Matrix gz(p.Z.rows(), p.Z.cols());
    args.gradient = nullptr;  // the inducing-input gradient alone
    args.z_gradient = gz.data();
    ASSERT_TRUE(table.sparse_evidence(args).factorised) << table.name;
    EXPECT_LT((gz - z_reference).norm(), 1e-8 * std::max(1.0, z_reference.norm())) << table.name;
  }
}

TEST(SparseGp, TheBoundIsBelowTheEvidenceAndReachesItWhenTheInducingInputsAreTheData) {
  const auto p = problem(30, 8);
  const GaussianProcess full(p.X, p.y, p.h);
  EXPECT_LT(make_sparse_gp(p.X, p.y, p.Z, p.h).log_marginal_likelihood(), full.log_marginal_likelihood());
  // Tolerance: the two factorise differently conditioned matrices (K_mm, then I + A A^T).
  EXPECT_NEAR(make_sparse_gp(p.X, p.y, p.X, p.h, 0.0).log_marginal_likelihood(), full.log_marginal_likelihood(), 1e-7);
  // With the default jitter j the inducing values are noisy, and the bound stays below
  // the evidence, by about tr(K - K (K + j I)^-1 K) / (2 sn^2) <= N j / (2 sn^2).
  const double j = kSparseJitter * p.h.signal_variance(), sn2 = p.h.noise_variance();
  const double jittered = make_sparse_gp(p.X, p.y, p.X, p.h).log_marginal_likelihood();
  EXPECT_LT(jittered, full.log_marginal_likelihood());
  EXPECT_GT(jittered, full.log_marginal_likelihood() - static_cast<double>(p.X.rows()) * j / sn2);
}

TEST(SparseGp, BoundGradientMatchesCentralDifferences) {
  for (int which : {0, 1}) {
    const auto p = problem(50, 10, which);
    const SparseEvidence evidence(p.X, p.y, p.Z);
    const Vector theta = p.h.pack();
    Vector g;
    (void)evidence.evaluate(theta, &g);
    ASSERT_EQ(g.size(), theta.size());
    for (Eigen::Index i = 0; i < theta.size(); ++i) {
      const double step = 1e-5;
      Vector a = theta, b = theta;
      a(i) += step;
      b(i) -= step;
      const double fd = (evidence.evaluate(a, nullptr) - evidence.evaluate(b, nullptr)) / (2 * step);
      // Tolerance: central differences of a value ~1e2 carry ~1e-9 / 1e-5 round-off plus O(h^2).
      EXPECT_NEAR(g(i), fd, 1e-5 * std::max(1.0, std::abs(fd))) << "target " << which << ", theta " << i;
    }
  }
}

TEST(SparseGp, TheBoundsSignalGradientCarriesTheJitterThatScalesWithIt) {
  // A jitter of 1e-2 sf^2, far above kSparseJitter, so that its share of the gradient
  // (2 j tr(dF/dK_mm)) is far above the differences' error.
  const auto p = problem(50, 10);
  const Vector theta = p.h.pack();
  const auto value = [&](const Vector& t, double* gradient) {
    const auto r = kernels::active().sparse_evidence(evidence_args(p, t, gradient, 1e-2));
    EXPECT_TRUE(r.factorised);
    return r.value;
  };
  Vector g(theta.size());
  (void)value(theta, g.data());
  for (Eigen::Index i = 0; i < theta.size(); ++i) {
    const double step = 1e-5;
    Vector a = theta, b = theta;
    a(i) += step;
    b(i) -= step;
    const double fd = (value(a, nullptr) - value(b, nullptr)) / (2 * step);
    // Tolerance: central differences of a value ~1e2 carry ~1e-9 / 1e-5 round-off plus O(h^2).
    EXPECT_NEAR(g(i), fd, 1e-5 * std::max(1.0, std::abs(fd))) << "theta " << i;
  }
}

TEST(SparseGp, TheLatentVarianceOfANearlyLinearHighSignalTargetIsNotRoundOff) {
  // The case of the speed study's d_x: a nearly linear target, long lengthscales and
  // sf^2 / sn^2 = 1e6, where K_mm without jitter has a condition number of ~1e13 and
  // sf^2 - k^T S k cancelled to a few sn^2 of round-off. The reference is Titsias'
  // variance through triangular solves in long double, with the same jitter.
  const Matrix X = random_inputs(2000, 3, 41);
  Vector y(X.rows());
  for (Eigen::Index i = 0; i < X.rows(); ++i) y(i) = 0.3 * X(i, 0) - 0.2 * X(i, 1) + 0.01 * X(i, 2) * X(i, 2);
  Hyperparameters h;
  h.log_lengthscale = (Vector(3) << std::log(8.0), std::log(10.0), std::log(6.0)).finished();
  h.log_signal_std = 0;
  h.log_noise_std = std::log(1e-3);
  const Matrix Z = select_inducing_inputs(X, 40, InducingSelection::kmeans, 7);
  const GaussianProcess gp = make_sparse_gp(X, y, Z, h);
  using LD = long double;
  using MatrixL = Eigen::Matrix<LD, Eigen::Dynamic, Eigen::Dynamic>;
  const auto kernel = [&](const Matrix& A, const Matrix& B) {
    MatrixL K(A.rows(), B.rows());
    for (Eigen::Index i = 0; i < A.rows(); ++i) {
      for (Eigen::Index k = 0; k < B.rows(); ++k) {
        LD s = 0;
        for (Eigen::Index d = 0; d < A.cols(); ++d) {
          const LD r = (static_cast<LD>(A(i, d)) - static_cast<LD>(B(k, d))) / std::exp(static_cast<LD>(h.log_lengthscale(d)));
          s += r * r;
        }
        K(i, k) = std::exp(-s / 2);
      }
    }
    return K;
  };
  MatrixL Kmm = kernel(Z, Z);
  Kmm.diagonal().array() += static_cast<LD>(kSparseJitter);
  const Eigen::LLT<MatrixL> L(Kmm);
  ASSERT_EQ(L.info(), Eigen::Success);
  const LD sn = static_cast<LD>(1e-3);
  const MatrixL A = L.matrixL().solve(kernel(Z, X)) / sn;
  MatrixL B = A * A.transpose();
  B.diagonal().array() += 1;
  const Eigen::LLT<MatrixL> LB(B);
  const Matrix tests = random_inputs(20, 3, 43, -1.9, 1.9);
  for (Eigen::Index t = 0; t < tests.rows(); ++t) {
    const MatrixL phi = L.matrixL().solve(kernel(Z, tests.row(t)));
    const LD reference = 1 - phi.squaredNorm() + LB.matrixL().solve(phi).squaredNorm();
    // Tolerance: a tenth of the noise variance, well inside what +-2 SD coverage can
    // tell (a latent variance of 0.1 sn^2 moves it by 0.2 %).
    EXPECT_NEAR(gp.variance(tests.row(t).transpose(), false), static_cast<double>(reference), 0.1 * 1e-6) << "point " << t;
  }
}

TEST(SparseGp, InducingInputGradientMatchesCentralDifferences) {
  for (int which : {0, 1}) {
    const auto p = problem(50, 10, which);
    const Vector theta = p.h.pack();
    Vector g;
    Matrix gz;
    (void)SparseEvidence(p.X, p.y, p.Z).evaluate(theta, &g, &gz);
    ASSERT_EQ(gz.rows(), p.Z.rows());
    ASSERT_EQ(gz.cols(), p.Z.cols());
    EXPECT_GT(gz.norm(), 1e-3);  // k-means centres are no optimum: the gradient is not 0
    for (Eigen::Index i = 0; i < p.Z.rows(); ++i) {
      for (Eigen::Index d = 0; d < p.Z.cols(); ++d) {
        const double step = 1e-5;
        Matrix a = p.Z, b = p.Z;
        a(i, d) += step;
        b(i, d) -= step;
        const double fd = (SparseEvidence(p.X, p.y, a).evaluate(theta, nullptr) -
                           SparseEvidence(p.X, p.y, b).evaluate(theta, nullptr)) / (2 * step);
        // Tolerance: as for theta above (a value ~1e2, step 1e-5).
        EXPECT_NEAR(gz(i, d), fd, 1e-5 * std::max(1.0, std::abs(fd))) << "target " << which << ", z(" << i << ", " << d << ")";
      }
    }
  }
}

// --inducing optimise: k-means centres, then Z and both targets' hyperparameters moved
// together. Few inducing points for a wiggly function, so where they sit matters.
TEST(SparseGp, OptimisingTheInducingInputsRaisesTheBoundsTogether) {
  Random r(7);
  Matrix X(200, 2), Y(200, 2), Xt(400, 2), Yt(400, 2);
  auto fill = [&](Matrix& A, Matrix& B, double noise) {
    for (Eigen::Index i = 0; i < A.rows(); ++i) {
      A(i, 0) = -2 + 4 * r.uniform();
      A(i, 1) = -1 + 2 * r.uniform();
      B(i, 0) = std::sin(2 * A(i, 0)) + 0.5 * A(i, 1) + noise * r.normal();
      B(i, 1) = std::exp(-A(i, 0) * A(i, 0)) * std::cos(3 * A(i, 1)) + noise * r.normal();
    }
  };
  fill(X, Y, 0.05);
  fill(Xt, Yt, 0.0);
  TrainingOptions options;
  options.sparse_points = 8;
  // The evidence alone: this function's lengthscales (about 0.4 of the inputs' spread)
  // lie 5 prior SDs below the default lengthscale prior's median (20 spreads at two
  // inputs), which assumes smooth dynamics; with it the bound's optimum moves the
  // inducing points for a smoother fit (measured: target 1 then holds out 2x worse
  // than k-means).
  options.lengthscale_prior_sd = 0;
  std::vector<TrainingResult> fixed, moved;
  const auto kmeans = GpModel::train({"a", "b"}, {"f", "g"}, X, Y, Scaling::standard, options, &fixed);
  options.inducing = InducingSelection::optimised;
  options.threads = 2;  // the joint evaluation splits the targets over threads; the result must not change
  const auto optimised = GpModel::train({"a", "b"}, {"f", "g"}, X, Y, Scaling::standard, options, &moved);
  options.threads = 1;
  std::vector<TrainingResult> moved_one_thread;
  const auto optimised_one = GpModel::train({"a", "b"}, {"f", "g"}, X, Y, Scaling::standard, options, &moved_one_thread);
  ASSERT_EQ(moved.size(), 2u);
  EXPECT_EQ(*optimised.inducing_inputs(), *optimised_one.inducing_inputs());
  // restarts = 0: a sparse model's default starts, not the full GP's (which a full
  // model of the same data runs).
  EXPECT_EQ(fixed[0].starts.size(), static_cast<std::size_t>(kDefaultSparseRestarts));
  EXPECT_EQ(kmeans.training_reports().at(0).starts, kDefaultSparseRestarts);
  {
    TrainingOptions full;
    full.lengthscale_prior_sd = 0;
    std::vector<TrainingResult> dense;
    (void)GpModel::train({"a", "b"}, {"f", "g"}, X, Y, Scaling::standard, full, &dense);
    EXPECT_EQ(dense[0].starts.size(), static_cast<std::size_t>(kDefaultRestarts));
    static_assert(kDefaultSparseRestarts != kDefaultRestarts, "the check above tells them apart");
  }
  double sum_fixed = 0, sum_moved = 0;
  for (std::size_t t = 0; t < 2; ++t) {
    sum_fixed += fixed[t].log_marginal_likelihood;
    sum_moved += moved[t].log_marginal_likelihood;
    EXPECT_EQ(moved[t].log_marginal_likelihood, moved_one_thread[t].log_marginal_likelihood);
    // The reported bound is the one the model conditions on. Tolerance: the model takes
    // Z back to physical units and scales it again (a few ulps per coordinate).
    EXPECT_NEAR(optimised.gps()[t].log_marginal_likelihood(), moved[t].log_marginal_likelihood,
                1e-8 * std::abs(moved[t].log_marginal_likelihood));
    EXPECT_GT(moved[t].evaluations, fixed[t].evaluations);
  }
  // Measured: the sum rises from -174.4 to +80.0 nats; 50 leaves room for another
  // build's rounding to stop the optimiser elsewhere.
  EXPECT_GT(sum_moved, sum_fixed + 50) << "k-means " << sum_fixed << ", optimised " << sum_moved;
  const Matrix& Z = *optimised.inducing_inputs();
  ASSERT_EQ(Z.rows(), 8);
  for (Eigen::Index d = 0; d < 2; ++d) {
    EXPECT_GE(Z.col(d).minCoeff(), X.col(d).minCoeff() - 1e-12);  // within the data's box
    EXPECT_LE(Z.col(d).maxCoeff(), X.col(d).maxCoeff() + 1e-12);
  }
  EXPECT_NE(Z, *kmeans.inducing_inputs());
  auto rmse = [&](const GpModel& m, Eigen::Index t) {
    double se = 0;
    for (Eigen::Index i = 0; i < Xt.rows(); ++i) {
      const double e = m.predict(Xt.row(i).transpose(), false).mean(t) - Yt(i, t);
      se += e * e;
    }
    return std::sqrt(se / static_cast<double>(Xt.rows()));
  };
  for (Eigen::Index t = 0; t < 2; ++t) {
    // A higher bound is a better fit here: the hold-out error falls too (measured:
    // 0.098 -> 0.016 and 0.202 -> 0.052), asked here to at least halve.
    EXPECT_LT(rmse(optimised, t), 0.5 * rmse(kmeans, t)) << "target " << t;
  }
}

TEST(SparseGp, PredictionMatchesTheDenseFormulasWithGradientsMatchingDifferences) {
  const auto p = problem(40, 9);
  const DenseVfe dense{p.X, p.Z, p.y, p.h};
  const auto gp = make_sparse_gp(p.X, p.y, p.Z, p.h);
  ASSERT_TRUE(gp.is_sparse());
  ASSERT_EQ(gp.training_size(), 9);
  const Matrix tests = random_inputs(6, 3, 77, -2.5, 2.5);
  for (Eigen::Index t = 0; t < tests.rows(); ++t) {
    const Vector x = tests.row(t).transpose();
    const auto [mean, var] = dense.predict(x);
    Vector gm, gv;
    const auto moments = gp.moments(x, false, &gm, &gv);
    // Tolerance: the dense formulas invert K_mm (condition up to ~1e6 for 9 clustered centres).
    EXPECT_NEAR(moments.mean, mean, 1e-8);
    EXPECT_NEAR(moments.variance, var, 1e-8);
    EXPECT_NEAR(gp.variance(x, true), var + p.h.noise_variance(), 1e-8);
    for (Eigen::Index d = 0; d < 3; ++d) {
      const double step = 1e-6;
      Vector a = x, b = x;
      a(d) += step;
      b(d) -= step;
      // Tolerance: central differences, O(h^2) plus 1e-16 / h round-off.
      EXPECT_NEAR(gm(d), (gp.mean(a) - gp.mean(b)) / (2 * step), 1e-7);
      EXPECT_NEAR(gv(d), (gp.variance(a, false) - gp.variance(b, false)) / (2 * step), 1e-7);
    }
  }
}

TEST(SparseGp, WithTheTrainingInputsAsInducingInputsItIsTheFullGp) {
  const auto p = problem(25, 5);
  std::vector<GaussianProcess> full, sparse, jittered;
  for (int which : {0, 1}) {
    auto q = problem(25, 5, which);
    q.X = p.X;  // shared inputs, as the targets of one model have
    for (Eigen::Index i = 0; i < q.X.rows(); ++i) q.y(i) = smooth_function(q.X.row(i).transpose(), which);
    full.emplace_back(q.X, q.y, q.h);
    sparse.push_back(make_sparse_gp(q.X, q.y, q.X, q.h, 0.0));  // the formulas, without the jitter
    jittered.push_back(make_sparse_gp(q.X, q.y, q.X, q.h));
  }
  const Matrix tests = random_inputs(5, 3, 78);
  // Tolerance: S = K^-1 - (K + K K / sn^2)^-1 against (K + sn^2 I)^-1: differences of
  // inverses of a matrix of condition ~1e5 leave ~1e-10 of sf^2.
  constexpr double tol = 1e-8;
  // Tolerance: inducing values observed with noise j move the posterior by O(j / sn^2)
  // of sf^2.
  const double sf2 = p.h.signal_variance();
  const double jitter_tol = kSparseJitter * sf2 / p.h.noise_variance() * sf2;
  for (Eigen::Index t = 0; t < tests.rows(); ++t) {
    const Vector x = tests.row(t).transpose();
    for (std::size_t a = 0; a < 2; ++a) {
      Vector gf, gs, vf, vs, gj, vj;
      const auto f = full[a].moments(x, true, &gf, &vf);
      const auto s = sparse[a].moments(x, true, &gs, &vs);
      EXPECT_NEAR(s.mean, f.mean, tol);
      EXPECT_NEAR(s.variance, f.variance, tol);
      EXPECT_LT((gs - gf).norm(), tol);
      EXPECT_LT((vs - vf).norm(), tol);
      const auto j = jittered[a].moments(x, true, &gj, &vj);
      EXPECT_NEAR(j.mean, f.mean, jitter_tol);
      EXPECT_NEAR(j.variance, f.variance, jitter_tol);
      EXPECT_GE(j.variance, f.variance);  // noisier inducing values: less certain
    }
  }
  // Moment matching, Taylor and mean modes, and the reverse pass: the same code on
  // the same numbers.
  const Vector mu = (Vector(3) << 0.3, -0.2, 0.4).finished();
  const Matrix Sigma = (Vector(3) << 0.2, 0.1, 0.3).finished().asDiagonal();
  for (const auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    const auto f = predict_gaussian(full, mu, Sigma, mode, true);
    const auto s = predict_gaussian(sparse, mu, Sigma, mode, true);
    EXPECT_LT((s.mean - f.mean).norm(), tol);
    EXPECT_LT((s.covariance - f.covariance).norm(), tol);
    EXPECT_LT((s.input_output_covariance - f.input_output_covariance).norm(), tol);
    PredictionAdjoint adjoint{Vector::Ones(2), Matrix::Identity(2, 2), Matrix::Ones(3, 2)};
    const auto af = predict_gaussian_vjp(full, mu, Sigma, mode, adjoint);
    const auto as = predict_gaussian_vjp(sparse, mu, Sigma, mode, adjoint);
    EXPECT_LT((as.mu - af.mu).norm(), 1e-7);
    EXPECT_LT((as.Sigma - af.Sigma).norm(), 1e-7);
  }
}

TEST(SparseGp, ExactMomentMatchingAgreesWithMonteCarlo) {
  // Two targets on shared inputs and shared inducing inputs, as in a model.
  const Matrix X = random_inputs(200, 3, 21);
  const Matrix Z = select_inducing_inputs(X, 15, InducingSelection::kmeans, 3);
  std::vector<GaussianProcess> gps;
  for (int which : {0, 1}) {
    Vector y(X.rows());
    for (Eigen::Index i = 0; i < X.rows(); ++i) y(i) = smooth_function(X.row(i).transpose(), which);
    Hyperparameters h = some_hyper(3);
    if (which == 1) h.log_lengthscale = h.log_lengthscale.reverse();
    gps.push_back(make_sparse_gp(X, y, Z, h));
  }
  const Vector mu = (Vector(3) << 0.2, -0.3, 0.5).finished();
  Matrix C(3, 3);
  C << 1.0, 0.6, -0.4, 0.6, 1.0, -0.3, -0.4, -0.3, 1.0;
  const Vector sd = (Vector(3) << 0.5, 0.4, 0.6).finished();
  const Matrix Sigma = sd.asDiagonal() * C * sd.asDiagonal();
  const auto mm = moment_match(gps, mu, Sigma, false);
  const auto mc = monte_carlo(gps, mu, Sigma, 100000);
  for (Eigen::Index a = 0; a < 2; ++a) {
    // Tolerance: 4 Monte Carlo standard errors (a false alarm about once in 16,000).
    EXPECT_NEAR(mm.mean(a), mc.mean(a), 4 * mc.mean_se(a)) << "mean " << a;
    for (Eigen::Index b = 0; b < 2; ++b) EXPECT_NEAR(mm.covariance(a, b), mc.cov(a, b), 4 * mc.cov_se(a, b));
    for (Eigen::Index d = 0; d < 3; ++d) {
      EXPECT_NEAR(mm.input_output_covariance(d, a), mc.cross(d, a), 4 * mc.cross_se(d, a));
    }
  }
}

TEST(SparseGp, ReverseModeMomentMatchingMatchesCentralDifferences) {
  const auto p = problem(60, 8);
  std::vector<GaussianProcess> gps{make_sparse_gp(p.X, p.y, p.Z, p.h)};
  const Vector mu = (Vector(3) << 0.1, 0.4, -0.2).finished();
  Matrix Sigma(3, 3);
  Sigma << 0.3, 0.05, 0.0, 0.05, 0.2, -0.04, 0.0, -0.04, 0.25;
  // loss = mean + 2 cov + sum(cross)
  auto loss = [&](const Vector& m, const Matrix& S) {
    const auto r = moment_match(gps, m, S, false);
    return r.mean(0) + 2 * r.covariance(0, 0) + r.input_output_covariance.sum();
  };
  PredictionAdjoint adjoint{Vector::Ones(1), 2 * Matrix::Ones(1, 1), Matrix::Ones(3, 1)};
  const auto a = moment_match_vjp(gps, mu, Sigma, adjoint);
  const double step = 1e-6;
  for (Eigen::Index d = 0; d < 3; ++d) {
    Vector up = mu, down = mu;
    up(d) += step;
    down(d) -= step;
    // Tolerance: central differences, O(h^2) plus 1e-16 / h round-off.
    EXPECT_NEAR(a.mu(d), (loss(up, Sigma) - loss(down, Sigma)) / (2 * step), 1e-6) << d;
  }
  for (Eigen::Index i = 0; i < 3; ++i) {
    for (Eigen::Index j = 0; j <= i; ++j) {
      Matrix up = Sigma, down = Sigma;  // a symmetric perturbation of entries (i, j) and (j, i)
      up(i, j) += step;
      down(i, j) -= step;
      if (i != j) {
        up(j, i) += step;
        down(j, i) -= step;
      }
      const double fd = (loss(mu, up) - loss(mu, down)) / (2 * step);
      EXPECT_NEAR(i == j ? a.Sigma(i, i) : a.Sigma(i, j) + a.Sigma(j, i), fd, 1e-6) << i << j;
    }
  }
  // From the forward step's kept pair terms (the sparse S in K^-1's place): the same
  // step to the bit, and the same adjoints to round-off (1e-12 of their size).
  Linearisation keep;
  const auto kept_step = moment_match(gps, mu, Sigma, false, &keep);
  EXPECT_TRUE(kept_step.covariance == moment_match(gps, mu, Sigma, false).covariance);
  const auto kept = moment_match_vjp(gps, mu, Sigma, adjoint, -1, &keep);
  EXPECT_LT((kept.mu - a.mu).norm(), 1e-12 * a.mu.norm());
  EXPECT_LT((kept.Sigma - a.Sigma).norm(), 1e-12 * a.Sigma.norm());
}

TEST(SparseGp, InducingInputsAreDeterministicDistinctAndChecked) {
  const Matrix X = random_inputs(300, 4, 31);
  for (const auto selection : {InducingSelection::kmeans, InducingSelection::greedy}) {
    const Matrix Z = select_inducing_inputs(X, 20, selection, 9);
    EXPECT_EQ(Z.rows(), 20);
    EXPECT_EQ(Z.cols(), 4);
    EXPECT_EQ(Z, select_inducing_inputs(X, 20, selection, 9)) << "the same seed gives the same points";
    for (Eigen::Index m = 0; m < Z.rows(); ++m) {
      for (Eigen::Index n = 0; n < m; ++n) EXPECT_GT((Z.row(m) - Z.row(n)).norm(), 1e-6) << "points " << m << ", " << n;
    }
  }
  // Lloyd's iterations end at a fixed point: every centre is the mean of its cluster.
  const Matrix Z = select_inducing_inputs(X, 10, InducingSelection::kmeans, 2);
  Matrix sums = Matrix::Zero(10, 4);
  Vector counts = Vector::Zero(10);
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    Eigen::Index best = 0;
    (Z.rowwise() - X.row(i)).rowwise().squaredNorm().minCoeff(&best);
    sums.row(best) += X.row(i);
    counts(best) += 1;
  }
  for (Eigen::Index m = 0; m < 10; ++m) {
    ASSERT_GT(counts(m), 0);
    EXPECT_LT((sums.row(m) / counts(m) - Z.row(m)).norm(), 1e-12) << m;
  }
  for (const Eigen::Index bad : {0, 301}) {
    try {
      (void)select_inducing_inputs(X, bad, InducingSelection::kmeans, 1);
      ADD_FAILURE() << "M = " << bad << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(std::to_string(bad) + " inducing points requested; expected 1 to the number "
                                                                  "of training points (300)"),
                std::string::npos)
          << e.what();
    }
  }
}

}  // namespace
}  // namespace gpmpc::gp

namespace gpmpc::gp {
namespace {

// Trained end to end (GpModel::train with sparse_points): on a nonlinear 2-D function
// that M = 40 inducing points can resolve, the sparse model's hold-out error is within
// 5 % of the full GP's, and its bound lies below the full GP's evidence.
TEST(SparseGp, TrainedOnNonlinearDataItPredictsAsWellAsTheFullGp) {
  Random r(41);
  auto f = [](double a, double b) { return std::sin(3 * a) * std::cos(2 * b) + 0.3 * a; };
  auto sample = [&](Eigen::Index n, Matrix& X, Matrix& Y, double noise) {
    X.resize(n, 2);
    Y.resize(n, 1);
    for (Eigen::Index i = 0; i < n; ++i) {
      X(i, 0) = -1.5 + 3 * r.uniform();
      X(i, 1) = -1.5 + 3 * r.uniform();
      Y(i, 0) = f(X(i, 0), X(i, 1)) + noise * r.normal();
    }
  };
  Matrix X, Y, Xt, Yt;
  sample(300, X, Y, 0.05);
  sample(500, Xt, Yt, 0.0);
  TrainingOptions options;
  std::vector<TrainingResult> full_results, sparse_results;
  const auto full = GpModel::train({"a", "b"}, {"f"}, X, Y, Scaling::standard, options, &full_results);
  options.sparse_points = 40;
  const auto sparse = GpModel::train({"a", "b"}, {"f"}, X, Y, Scaling::standard, options, &sparse_results);
  ASSERT_TRUE(sparse.inducing_inputs().has_value());
  EXPECT_LT(sparse_results[0].log_marginal_likelihood, full_results[0].log_marginal_likelihood);
  auto rmse = [&](const GpModel& m) {
    double se = 0;
    for (Eigen::Index i = 0; i < Xt.rows(); ++i) {
      const double e = m.predict(Xt.row(i).transpose(), false).mean(0) - Yt(i, 0);
      se += e * e;
    }
    return std::sqrt(se / static_cast<double>(Xt.rows()));
  };
  const double full_rmse = rmse(full), sparse_rmse = rmse(sparse);
  // The target: within 5 % of the full GP's hold-out RMSE. The data's noise
  // (0.05) is not in the hold-out targets, so both errors are the fit's alone.
  EXPECT_LT(sparse_rmse, 1.05 * full_rmse) << "full " << full_rmse << ", sparse " << sparse_rmse;
  EXPECT_LT(full_rmse, 0.05);  // the full GP itself fits: well below the noise
}

}  // namespace
}  // namespace gpmpc::gp
