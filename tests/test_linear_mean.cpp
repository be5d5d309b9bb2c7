// The linear prior mean (TrainingOptions::linear_mean, GpModel's linear_mean): against
// a GP trained by hand on the residual, Monte Carlo, central differences and the model
// files' round trip.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fstream>
#include <string>

#include "components/error.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/model_file.hpp"
#include "controllers/gp/model_text.hpp"
#include "gp_test_support.hpp"
#include "test_support.hpp"

namespace gpmpc::gp {
namespace {
using namespace gpmpc::gp::fixtures;  // random_inputs, some_hyper, smooth_function

/// Two targets, mostly planes in three inputs, with a small smooth part on top.
struct PlaneData {
  Matrix X, Y;
};
PlaneData plane_data(Eigen::Index n, std::uint64_t seed) {
  PlaneData d;
  d.X = random_inputs(n, 3, seed);
  d.Y.resize(n, 2);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vector x = d.X.row(i).transpose();
    d.Y(i, 0) = 2.0 + 3.0 * x(0) - 1.5 * x(1) + 0.05 * smooth_function(x, 0);
    d.Y(i, 1) = -0.5 * x(2) + 0.8 * x(0) + 0.1 * smooth_function(x, 1);
  }
  return d;
}

/// A model with a given linear mean and fixed hyperparameters (no training), on data
/// whose residual the GPs then model.
GpModel model_with_plane(const PlaneData& d) {
  const std::vector<std::string> in{"a", "b", "c"}, out{"f", "g"};
  const auto xs = AffineScaling::fit(d.X, Scaling::minmax, in);
  const auto ys = AffineScaling::fit_targets(d.Y, Scaling::minmax, out);
  Matrix W(2, 3);
  W << 0.9, -0.4, 0.1, 0.3, 0.05, -0.7;
  std::vector<Hyperparameters> hyper{some_hyper(3), some_hyper(3)};
  hyper[1].log_lengthscale = hyper[1].log_lengthscale.reverse();
  for (auto& h : hyper) h.log_noise_std = std::log(0.02);
  return GpModel(in, out, Scaling::minmax, xs, ys, d.X, d.Y, hyper, std::nullopt, W);
}

/// The data's model trained with a linear mean on both targets.
GpModel trained_with_planes(const PlaneData& d) {
  TrainingOptions options;
  options.linear_mean = {true, true};
  return GpModel::train({"a", "b", "c"}, {"f", "g"}, d.X, d.Y, Scaling::minmax, options);
}

TEST(LinearMean, ThePointPredictionIsThePlanePlusAGpOnWhatItLeaves) {
  const auto d = plane_data(60, 3);
  const GpModel model = model_with_plane(d);
  const Matrix& W = *model.linear_mean();
  // The same GPs by hand: conditioned on the scaled targets less the plane.
  const Matrix Xs = model.input_scaling().to_scaled(d.X);
  const Matrix Ys = model.target_scaling().to_scaled(d.Y) - Xs * W.transpose();
  const Matrix tests = random_inputs(6, 3, 9, -3, 3);  // inside and beyond the data's box
  for (Eigen::Index a = 0; a < 2; ++a) {
    const GaussianProcess gp(Xs, Ys.col(a),
                             model.gps()[static_cast<std::size_t>(a)].hyperparameters());
    const double sy = model.target_scaling().scale(a), oy = model.target_scaling().offset(a);
    for (Eigen::Index t = 0; t < tests.rows(); ++t) {
      const Vector x = tests.row(t).transpose();
      const Vector xs =
          (x - model.input_scaling().offset).cwiseQuotient(model.input_scaling().scale);
      const auto p = model.predict(x, true);
      // 1e-12: the same formulas through the same factorisation; only the order of the
      // plane's sum differs.
      EXPECT_NEAR(p.mean(a), oy + sy * (gp.mean(xs) + W.row(a).dot(xs)),
                  1e-12 * (1 + std::abs(p.mean(a))));
      EXPECT_NEAR(p.variance(a), sy * sy * gp.variance(xs, true), 1e-12 * p.variance(a));
    }
  }
  // The Jacobian carries the plane's slope: central differences in physical units.
  const Vector x = (Vector(3) << 0.3, -0.7, 1.1).finished();
  const auto p = model.predict(x, false, true);
  for (Eigen::Index k = 0; k < 3; ++k) {
    const double h = 1e-5;
    Vector xp = x, xm = x;
    xp(k) += h;
    xm(k) -= h;
    for (Eigen::Index a = 0; a < 2; ++a) {
      const double fd =
          (model.predict(xp, false).mean(a) - model.predict(xm, false).mean(a)) / (2 * h);
      // Tolerance: O(h^2) truncation and 1e-16 / h round-off on values of order 1.
      EXPECT_NEAR(p.mean_jacobian(a, k), fd, 1e-8 * (1 + std::abs(fd))) << a << k;
    }
  }
}

TEST(LinearMean, FarFromTheDataTheModelFollowsThePlaneNotAConstant) {
  const auto d = plane_data(80, 5);
  const auto model = trained_with_planes(d);
  ASSERT_TRUE(model.linear_mean().has_value());
  TrainingOptions zero;  // the default: a constant prior mean
  const auto constant =
      GpModel::train({"a", "b", "c"}, {"f", "g"}, d.X, d.Y, Scaling::minmax, zero);
  EXPECT_FALSE(constant.linear_mean().has_value());
  // 1e3 spreads out, where every kernel entry is 0: the prediction is the prior mean,
  // the training rows' least-squares plane, here by the normal equations in long double.
  const Vector far = (Vector(3) << 2e3, -1e3, 5e2).finished();
  using MatrixL = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
  MatrixL A(d.X.rows(), 4);
  A << MatrixL::Ones(d.X.rows(), 1), d.X.cast<long double>();
  const MatrixL coef = (A.transpose() * A).ldlt().solve(A.transpose() * d.Y.cast<long double>());
  const auto p = model.predict(far, false);
  for (Eigen::Index a = 0; a < 2; ++a) {
    const long double plane =
        coef(0, a) + far(0) * coef(1, a) + far(1) * coef(2, a) + far(2) * coef(3, a);
    // 1e-9 relative: two least-squares solutions of a well-conditioned 80 x 4 system
    // (~1e-13 apart) extrapolated 500 input spreads.
    EXPECT_NEAR(p.mean(a), static_cast<double>(plane), 1e-9 * std::abs(static_cast<double>(plane)))
        << a;
  }
  // Not the plane the data were made from: the smooth part has a linear share too.
  EXPECT_GT(std::abs(p.mean(0) - (2.0 + 3.0 * far(0) - 1.5 * far(1))), 1.0);
  // The constant-mean model reverts to the training mean there instead.
  EXPECT_NEAR(constant.predict(far, false).mean(0), d.Y.col(0).mean(), 1e-9);
  // And near the data both fit: the training rows to within their smooth part's size.
  for (Eigen::Index i = 0; i < 5; ++i)
    EXPECT_NEAR(model.predict(d.X.row(i).transpose(), false).mean(0), d.Y(i, 0), 0.05);
}

/// <m_bar, mean> + <S_bar, cov> + <C_bar, cross> of the model's prediction.
double loss(const GpModel& model, const Vector& mu, const Matrix& Sigma, PropagationMode mode,
            const PredictionAdjoint& adj) {
  const auto p = model.predict(mu, Sigma, mode, false);
  return adj.mean.dot(p.mean) + adj.covariance.cwiseProduct(p.covariance).sum() +
         adj.input_output_covariance.cwiseProduct(p.input_output_covariance).sum();
}

TEST(LinearMean, ExactMomentMatchingWithThePlaneAgreesWithMonteCarlo) {
  const auto d = plane_data(60, 3);
  const GpModel model = model_with_plane(d);
  const Vector mu = (Vector(3) << 0.2, -0.4, 0.6).finished();
  Matrix C(3, 3);
  C << 1.0, 0.6, -0.4, 0.6, 1.0, -0.3, -0.4, -0.3, 1.0;
  const Vector sd = (Vector(3) << 0.5, 0.4, 0.6).finished();
  const Matrix Sigma = sd.asDiagonal() * C * sd.asDiagonal();
  const auto mm = model.predict(mu, Sigma, PropagationMode::exact, false);
  // Monte Carlo of the predictive distribution over x ~ N(mu, Sigma): its mean, its
  // covariance (of the means, plus the mean variance) and Cov[x, mean].
  const int N = 200000;
  const Matrix L = Sigma.llt().matrixL();
  Random r(31);
  Matrix m(N, 2), v(N, 2), xs(N, 3);
  for (int s = 0; s < N; ++s) {
    Vector z(3);
    for (Eigen::Index k = 0; k < 3; ++k) z(k) = r.normal();
    const Vector x = mu + L * z;
    const auto p = model.predict(x, false);
    m.row(s) = p.mean.transpose();
    v.row(s) = p.variance.transpose();
    xs.row(s) = x.transpose();
  }
  const Vector mc_mean = m.colwise().mean().transpose();
  const Matrix dm = m.rowwise() - mc_mean.transpose();
  const Matrix dx = xs.rowwise() - xs.colwise().mean();
  const double n = N;
  for (Eigen::Index a = 0; a < 2; ++a) {
    // Tolerances: 4 standard errors of each Monte Carlo estimate.
    const double mean_se = std::sqrt(dm.col(a).squaredNorm() / (n - 1) / n);
    EXPECT_NEAR(mm.mean(a), mc_mean(a), 4 * mean_se) << a;
    for (Eigen::Index b = 0; b < 2; ++b) {
      Eigen::ArrayXd sample = dm.col(a).array() * dm.col(b).array();
      if (a == b) sample += v.col(a).array();
      const double se = std::sqrt((sample - sample.mean()).square().sum() / (n - 1) / n);
      EXPECT_NEAR(mm.covariance(a, b), sample.sum() / (n - 1), 4 * se) << a << b;
    }
    for (Eigen::Index k = 0; k < 3; ++k) {
      const Eigen::ArrayXd sample = dx.col(k).array() * dm.col(a).array();
      const double se = std::sqrt((sample - sample.mean()).square().sum() / (n - 1) / n);
      EXPECT_NEAR(mm.input_output_covariance(k, a), sample.sum() / (n - 1), 4 * se) << k << a;
    }
  }
  // The plane carries most of the variance here: the check is not of the GP alone.
  const Matrix Wp = model.target_scaling().scale.asDiagonal() * *model.linear_mean() *
                    model.input_scaling().scale.cwiseInverse().asDiagonal();
  EXPECT_GT((Wp * Sigma * Wp.transpose())(0, 0), 0.5 * mm.covariance(0, 0));
}

TEST(LinearMean, ReverseModeMatchesCentralDifferencesInEveryMode) {
  const auto d = plane_data(60, 3);
  const GpModel model = model_with_plane(d);
  const Vector mu = (Vector(3) << 0.2, -0.4, 0.6).finished();
  Matrix Sigma(3, 3);
  Sigma << 0.2, 0.05, -0.03, 0.05, 0.1, 0.02, -0.03, 0.02, 0.3;
  Random r(23);
  PredictionAdjoint adj{Vector(2), Matrix(2, 2), Matrix(3, 2)};
  for (Eigen::Index i = 0; i < 2; ++i) adj.mean(i) = r.normal();
  for (Eigen::Index i = 0; i < 4; ++i) adj.covariance(i) = r.normal();  // need not be symmetric
  for (Eigen::Index i = 0; i < 6; ++i) adj.input_output_covariance(i) = r.normal();
  for (const auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    SCOPED_TRACE(static_cast<int>(mode));  // 0 exact, 1 taylor, 2 mean
    const auto g = model.predict_vjp(mu, Sigma, adj, mode);
    // Central differences, step 1e-4: as MomentMatchingAdjoint (test_gp.cpp), round-off
    // and truncation ~1e-9. Tolerance 1e-6 relative plus 1e-8.
    const double h = 1e-4;
    for (Eigen::Index k = 0; k < 3; ++k) {
      Vector p = mu, m = mu;
      p(k) += h;
      m(k) -= h;
      const double fd =
          (loss(model, p, Sigma, mode, adj) - loss(model, m, Sigma, mode, adj)) / (2 * h);
      EXPECT_NEAR(g.mu(k), fd, 1e-6 * std::abs(fd) + 1e-8) << "mu " << k;
    }
    for (Eigen::Index i = 0; i < 3; ++i) {
      for (Eigen::Index j = 0; j <= i; ++j) {
        Matrix E = Matrix::Zero(3, 3);
        E(i, j) = E(j, i) = 1.0;  // a symmetric perturbation
        const double fd = (loss(model, mu, Sigma + h * E, mode, adj) -
                           loss(model, mu, Sigma - h * E, mode, adj)) /
                          (2 * h);
        const double analytic = i == j ? g.Sigma(i, i) : 2 * g.Sigma(i, j);
        EXPECT_NEAR(analytic, fd, 1e-6 * std::abs(fd) + 1e-8) << "Sigma " << i << j;
      }
    }
  }
}

TEST(LinearMean, BothModelFilesKeepThePlaneAndRefuseOneThatDoesNotFit) {
  const auto d = plane_data(40, 7);
  const auto model = trained_with_planes(d);
  const auto dir = test::scratch_dir("linear_mean");
  write_model(model, dir / "m.xml");
  test::write_text(dir / "m.txt", model_text(model));
  const Vector x = (Vector(3) << 0.4, 1.3, -0.8).finished();
  const auto expected = model.predict(x, true);
  for (const char* name : {"m.xml", "m.txt"}) {
    SCOPED_TRACE(name);
    const auto back = read_model_file(dir / name);
    ASSERT_TRUE(back.linear_mean().has_value());
    EXPECT_EQ(*back.linear_mean(), *model.linear_mean());  // written to 17 digits
    const auto p = back.predict(x, true);
    EXPECT_EQ(p.mean, expected.mean);
    EXPECT_EQ(p.variance, expected.variance);
  }
  std::ifstream in(dir / "m.xml");
  const std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto first = xml.find("<linear_mean>");
  ASSERT_NE(first, std::string::npos);
  const auto close = xml.find("</linear_mean>", first);
  auto refused = [&](const std::string& text, const std::string& expected_message) {
    test::write_text(dir / "bad.xml", text);
    try {
      (void)read_model(dir / "bad.xml");
      ADD_FAILURE() << "accepted: " << expected_message;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::bad_model_file);
      EXPECT_NE(std::string(e.what()).find(expected_message), std::string::npos) << e.what();
    }
  };
  // Two coefficients for three inputs, then a plane on the first target only.
  std::string short_row = xml;
  short_row.replace(first, close - first, "<linear_mean>0.5 0.25");
  refused(short_row,
          "<linear_mean> of target 'f' holds 2 coefficients; expected one per input (3)");
  std::string one = xml;
  const auto second = one.find("<linear_mean>", close);
  one.erase(second, one.find("</linear_mean>", second) + 14 - second);
  refused(one, "either every <target> has one <linear_mean> or none has");
  // A plane on the second target only, and two on the first: caught inside the target
  // that has the extra one, and named.
  std::string later = xml;
  later.erase(first, close + 14 - first);
  refused(later, "<linear_mean> in target 'g': either every <target> has one <linear_mean> or none has");
  std::string twice = xml;
  twice.insert(close + 14, "<linear_mean>1 2 3</linear_mean>");
  refused(twice, "<linear_mean> in target 'f': either every <target> has one <linear_mean> or none has");
  // The text form names the line.
  std::string text = model_text(model);
  const auto line = text.find("linear_mean g");
  ASSERT_NE(line, std::string::npos);
  text.replace(line, 13, "linear_mean h");
  try {
    (void)parse_model_text(text, "m.txt");
    ADD_FAILURE() << "accepted a linear_mean line of another target";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected 'linear_mean g' and 3 coefficients"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace gpmpc::gp
