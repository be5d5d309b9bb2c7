// gpmpc evaluate: hold-out errors, predictive density and coverage, and the baselines,
// against a plain computation in the test and against a model whose calibration is
// known by construction.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <numbers>

#include "cli_runner.hpp"
#include "components/csv.hpp"
#include "components/random.hpp"
#include "controllers/gp/evaluation.hpp"
#include "controllers/gp/model_file.hpp"
#include "test_support.hpp"

namespace gpmpc::gp {
namespace {

using test::cli;

struct Sample {
  Matrix X, Y;
};

// f = sin(2 x0) + 0.5 x1 (nonlinear) and g = 0.3 x0 - 0.2 x1 (linear), noise 0.05.
Sample sample(Eigen::Index n, std::uint64_t seed) {
  Random r(seed);
  Sample s{Matrix(n, 2), Matrix(n, 2)};
  for (Eigen::Index i = 0; i < n; ++i) {
    s.X(i, 0) = -2 + 4 * r.uniform();
    s.X(i, 1) = -1 + 2 * r.uniform();
    s.Y(i, 0) = std::sin(2 * s.X(i, 0)) + 0.5 * s.X(i, 1) + 0.05 * r.normal();
    s.Y(i, 1) = 0.3 * s.X(i, 0) - 0.2 * s.X(i, 1) + 0.05 * r.normal();
  }
  return s;
}

TEST(Evaluation, MatchesAPlainComputation) {
  const auto train = sample(80, 1), held = sample(300, 2);
  const auto model = GpModel::train({"a", "b"}, {"f", "g"}, train.X, train.Y, Scaling::minmax, TrainingOptions{});
  const auto r = evaluate_model(model, held.X, held.Y, true);
  ASSERT_EQ(r.rows, 300U);
  ASSERT_EQ(r.targets.size(), 2U);
  // The linear baseline by the normal equations (the library uses a pivoting QR).
  Matrix A(80, 3), H(300, 3);
  A << train.X, Vector::Ones(80);
  H << held.X, Vector::Ones(300);
  const Matrix coefficients = (A.transpose() * A).ldlt().solve(A.transpose() * train.Y);
  for (Eigen::Index a = 0; a < 2; ++a) {
    double se = 0, ae = 0, nlpd = 0, in1 = 0, in2 = 0, zero = 0, mean = 0, linear = 0;
    const double ybar = train.Y.col(a).mean();
    for (Eigen::Index i = 0; i < 300; ++i) {
      const auto p = model.predict(held.X.row(i).transpose(), true);
      const double e = held.Y(i, a) - p.mean(a), v = p.variance(a);
      se += e * e;
      ae += std::abs(e);
      nlpd += 0.5 * std::log(2 * std::numbers::pi * v) + e * e / (2 * v);
      in1 += e * e <= v ? 1 : 0;
      in2 += e * e <= 4 * v ? 1 : 0;
      zero += held.Y(i, a) * held.Y(i, a);
      mean += (held.Y(i, a) - ybar) * (held.Y(i, a) - ybar);
      const double l = H.row(i).dot(coefficients.col(a));
      linear += (held.Y(i, a) - l) * (held.Y(i, a) - l);
    }
    const auto& t = r.targets[static_cast<std::size_t>(a)];
    // Sums of 300 terms in another order: 1e-12 relative.
    EXPECT_NEAR(t.rmse, std::sqrt(se / 300), 1e-12 * t.rmse);
    EXPECT_NEAR(t.mae, ae / 300, 1e-12 * t.mae);
    EXPECT_NEAR(t.nlpd, nlpd / 300, 1e-12 * std::abs(t.nlpd));
    EXPECT_DOUBLE_EQ(t.coverage_1sd, in1 / 300);
    EXPECT_DOUBLE_EQ(t.coverage_2sd, in2 / 300);
    EXPECT_NEAR(t.rmse_zero, std::sqrt(zero / 300), 1e-12 * t.rmse_zero);
    EXPECT_NEAR(t.rmse_mean, std::sqrt(mean / 300), 1e-12 * t.rmse_mean);
    // Normal equations square the condition number (~10 here): 1e-10 relative.
    EXPECT_NEAR(t.rmse_linear, std::sqrt(linear / 300), 1e-10 * t.rmse_linear);
  }
  // The nonlinear target: the GP far better than the line; the linear one: no better.
  EXPECT_LT(r.targets[0].ratio_to_linear(), 0.5);
  EXPECT_GT(r.targets[1].ratio_to_linear(), 0.9);
}

TEST(Evaluation, AModelWithTheTrueHyperparametersCoversAtTheNominalRates) {
  // Targets drawn from the GP prior itself (SE kernel l = 0.6, sf = 1, noise 0.1), and a
  // model with exactly those hyperparameters: its predictive distribution is the true
  // conditional one, so the hold-out errors fall within 1 and 2 SD at 68.3 % and 95.4 %.
  const Eigen::Index n_train = 60, n_held = 3000, n = n_train + n_held;
  Random r(7);
  Matrix X(n, 1);
  for (Eigen::Index i = 0; i < n; ++i) X(i, 0) = -3 + 6 * r.uniform();
  Matrix K(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) K(i, j) = std::exp(-0.5 * std::pow((X(i, 0) - X(j, 0)) / 0.6, 2));
  }
  K.diagonal().array() += 1e-8;  // a latent draw: jitter for the factorisation only
  const Matrix L = K.llt().matrixL();
  Vector z(n);
  for (Eigen::Index i = 0; i < n; ++i) z(i) = r.normal();
  Vector y = L * z;
  for (Eigen::Index i = 0; i < n; ++i) y(i) += 0.1 * r.normal();
  Hyperparameters h{Vector::Constant(1, std::log(0.6)), 0.0, std::log(0.1)};
  const GpModel model({"x"}, {"y"}, Scaling::none, {Vector::Zero(1), Vector::Ones(1)}, {Vector::Zero(1), Vector::Ones(1)},
                      X.topRows(n_train), y.head(n_train), {h});
  const auto e = evaluate_model(model, X.bottomRows(n_held), y.tail(n_held), true);
  // The binomial SD of a share at 3000 points is 0.85 % (1 SD) and 0.38 % (2 SD). The
  // errors share their latent part between nearby points, but with 10 training points
  // per unit the latent SD is a fraction of the noise's, so they are nearly independent:
  // 6 binomial SD allowed.
  EXPECT_NEAR(e.targets[0].coverage_1sd, 0.6827, 6 * 0.0085);
  EXPECT_NEAR(e.targets[0].coverage_2sd, 0.9545, 6 * 0.0038);
  // Without the noise the variance is the latent one: clearly too small for noisy data.
  const auto latent = evaluate_model(model, X.bottomRows(n_held), y.tail(n_held), false);
  EXPECT_LT(latent.targets[0].coverage_2sd, e.targets[0].coverage_2sd);
}

TEST(EvaluateCommand, PrintsTheTableNamesAWorseThanLinearTargetAndWritesTheReport) {
  const auto dir = test::scratch_dir("gp_evaluate");
  auto write = [&](const std::string& name, const Sample& s) {
    std::ofstream out(dir / name);
    out << "a,b,f,g\n";
    for (Eigen::Index i = 0; i < s.X.rows(); ++i) {
      out << format_real(s.X(i, 0)) << "," << format_real(s.X(i, 1)) << "," << format_real(s.Y(i, 0)) << ","
          << format_real(s.Y(i, 1)) << "\n";
    }
  };
  write("train.csv", sample(60, 3));
  write("held.csv", sample(400, 4));
  const auto model = (dir / "m.xml").string();
  ASSERT_EQ(cli({"train", (dir / "train.csv").string(), "--inputs", "a,b", "--targets", "f,g", "-o", model}).code, 0);
  const auto report = (dir / "report.csv").string();
  auto r = cli({"evaluate", model, (dir / "held.csv").string(), "--noise", "-o", report});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("on 400 rows of"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("RMSE linear"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("f: worse than the linear baseline"), std::string::npos) << r.out;
  // The report: a header and one row per target (the first column is the name, so it
  // is split here rather than read as numbers).
  const auto lines = test::read_csv_fields(report);
  ASSERT_EQ(lines.size(), 3U);
  EXPECT_EQ(lines[0].front(), "target");
  EXPECT_EQ(lines[0].back(), "with_noise");
  EXPECT_EQ(lines[1].front(), "f");
  EXPECT_EQ(lines[2].back(), "1");
  const auto column = static_cast<std::size_t>(std::find(lines[0].begin(), lines[0].end(), "ratio_to_linear") - lines[0].begin());
  ASSERT_LT(column, lines[0].size());
  // The linear target g: the GP is not better than the least-squares line, and says so
  // when it is worse.
  const double g_ratio = std::stod(lines[2][column]);
  EXPECT_GT(g_ratio, 0.9);
  EXPECT_EQ(r.out.find("g: worse than the linear baseline") != std::string::npos, g_ratio > 1) << r.out;

  // Bad input: a missing column names it and the model's columns; exit code 1, no report.
  std::ofstream(dir / "short.csv") << "a,f,g\n1,2,3\n";
  r = cli({"evaluate", model, (dir / "short.csv").string(), "-o", (dir / "bad.csv").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("'b'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("has the columns a, b, f, g"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.csv"));
  std::ofstream(dir / "empty.csv") << "a,b,f,g\n";
  r = cli({"evaluate", model, (dir / "empty.csv").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("no data rows to evaluate on"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace gpmpc::gp
