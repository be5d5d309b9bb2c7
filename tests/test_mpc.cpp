// The optimal-control core against independent answers: the deterministic path against
// general moment matching, every reverse-mode product and the expected-cost gradient
// against central differences, and every solver against the LQ solution of a GP
// trained on a linear system.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <functional>
#include <limits>

#include "components/error.hpp"
#include "components/random.hpp"
#include "controllers/mpc/solver.hpp"
#include "test_support.hpp"

namespace gpmpc::mpc {
namespace {

using gp::GpModel;
using gp::PropagationMode;

Matrix uniform_inputs(Eigen::Index n, Eigen::Index D, std::uint64_t seed, double lo, double hi) {
  Random r(seed);
  Matrix X(n, D);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index d = 0; d < D; ++d) X(i, d) = lo + (hi - lo) * r.uniform();
  }
  return X;
}

/// The fixtures' training: the data-driven start alone. The tolerances below were set
/// for its optimum's conditioning; with more starts, a build that rounds differently
/// (the sanitizer preset's -O1) can pick another optimum of nearly equal evidence at a
/// larger sf, where the second moment's cancellation and the differences' round-off
/// are several times bigger.
gp::TrainingOptions fixture_training() {
  gp::TrainingOptions o;
  o.restarts = 1;
  return o;
}

/// A smooth nonlinear two-state, one-control system's state differences, with 5 %
/// measurement noise (keeps |beta| small, so differences are not swamped by round-off).
const GpModel& nonlinear_model() {
  static const GpModel model = [] {
    const Matrix X = uniform_inputs(60, 3, 81, -1, 1);
    Matrix Y(60, 2);
    Random noise(82);
    for (Eigen::Index i = 0; i < 60; ++i) {
      Y(i, 0) = 0.1 * std::sin(2 * X(i, 0)) + 0.08 * X(i, 2) + 0.005 * noise.normal();
      Y(i, 1) = 0.1 * X(i, 0) * X(i, 1) - 0.05 * X(i, 2) * X(i, 2) + 0.03 * X(i, 2) + 0.005 * noise.normal();
    }
    return GpModel::train({"s1", "s2", "u"}, {"d1", "d2"}, X, Y, gp::Scaling::standard, fixture_training());
  }();
  return model;
}

/// Richardson extrapolation of central differences over steps 2e and e: the e^2
/// truncation cancels, leaving ~e^4.
double richardson(const std::function<double(double)>& f, double e) {
  const double d1 = (f(e) - f(-e)) / (2 * e), d2 = (f(2 * e) - f(-2 * e)) / (4 * e);
  return (4 * d1 - d2) / 3;
}

const char* name(PropagationMode mode) {
  return mode == PropagationMode::exact ? "exact" : mode == PropagationMode::taylor ? "taylor" : "mean";
}

TEST(DeterministicPath, EqualsGeneralMomentMatchingAtZeroCovariance) {
  const auto& model = nonlinear_model();
  const StateDistribution state{(Vector(2) << 0.3, -0.4).finished(), Matrix::Zero(2, 2)};
  const Vector u = (Vector(1) << 0.2).finished();
  const Vector mu = (Vector(3) << 0.3, -0.4, 0.2).finished();
  // The general path, called directly with Sigma = 0 (which propagate() never does).
  const auto general = model.predict(mu, Matrix::Zero(3, 3), PropagationMode::exact, true);
  for (auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    const auto fast = gp::propagate(model, state, u, mode, true);
    // Both are sums of the same ~60 kernel terms in another order: 1e-12 absolute on
    // O(0.1) values.
    EXPECT_TRUE(test::all_near(std::span<const double>(fast.mean.data(), 2),
                               std::span<const double>(Vector(state.mean + general.mean).data(), 2), 1e-12))
        << name(mode);
    const Matrix expected_cov = general.covariance;  // Sigma_k = 0 and C = 0 at Sigma = 0
    for (Eigen::Index a = 0; a < 2; ++a) {
      for (Eigen::Index b = 0; b < 2; ++b) {
        // The general second moment is sf^2 - tr(K^-1 Q) + beta^T Q beta - m^2: its
        // cancellation leaves cond(K) eps ~ 1e-10 of the prior variance in round-off.
        const double sy = model.target_scaling().scale(a);
        const double prior = sy * sy * model.gps()[static_cast<std::size_t>(a)].hyperparameters().signal_variance();
        EXPECT_NEAR(fast.covariance(a, b), expected_cov(a, b), 1e-10 * prior) << name(mode) << a << b;
      }
    }
    EXPECT_NEAR(general.input_output_covariance.norm(), 0.0, 1e-15);
  }
  // The control gradient of the fast reverse pass against the general one.
  const Vector mean_bar = (Vector(2) << 1.3, -0.6).finished();
  Matrix cov_bar(2, 2);
  cov_bar << 2.0, 0.4, 0.4, 0.7;
  const auto fast = gp::propagate_vjp(model, state, u, mean_bar, cov_bar);
  gp::PredictionAdjoint adj{mean_bar, cov_bar, Matrix::Zero(3, 2)};
  adj.input_output_covariance.topRows(2) = 2 * cov_bar;
  const auto general_adj = model.predict_vjp(mu, Matrix::Zero(3, 3), adj);
  // Same derivative by two formulas; round-off only.
  EXPECT_NEAR(fast.control(0), general_adj.mu(2), 1e-10);
  EXPECT_NEAR(fast.mean(0), mean_bar(0) + general_adj.mu(0), 1e-10);
  EXPECT_NEAR(fast.mean(1), mean_bar(1) + general_adj.mu(1), 1e-10);
}

TEST(DeterministicPath, MomentsAndGradientsMatchTheSeparateFormulas) {
  const auto& gp = nonlinear_model().gps()[1];
  const Vector x = (Vector(3) << 0.1, 0.5, -0.3).finished();
  Vector gm, gv, gm2, gv2;
  const auto m = gp.moments(x, true, &gm, &gv);
  // Against a plain computation written here: k by a loop, K^-1 from the stored
  // inverse, var = sf^2 - k^T K^-1 k. The kernel uses the inverse Cholesky factor
  // instead; the two differ by cond(K) eps sf^2 ~ 1e-11 sf^2 here (noise 5 % of the signal).
  const auto& h = gp.hyperparameters();
  const Eigen::Index n = gp.training_size();
  Vector k(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    double q = 0;
    for (Eigen::Index c = 0; c < 3; ++c) q += std::pow((x(c) - gp.inputs()(i, c)) / std::exp(h.log_lengthscale(c)), 2);
    k(i) = h.signal_variance() * std::exp(-0.5 * q);
  }
  const Vector v = gp.inverse_kernel() * k;
  const double sf2 = h.signal_variance();
  // k^T beta cancels (beta has both signs): round-off relative to sum |k_i beta_i|.
  EXPECT_NEAR(m.mean, k.dot(gp.beta()), 1e-13 * k.cwiseAbs().dot(gp.beta().cwiseAbs()));
  EXPECT_NEAR(m.variance, sf2 - k.dot(v) + h.noise_variance(), 1e-10 * sf2);
  for (Eigen::Index c = 0; c < 3; ++c) {
    double dm = 0, dv = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double dk = -k(i) * (x(c) - gp.inputs()(i, c)) / std::exp(2 * h.log_lengthscale(c));
      dm += dk * gp.beta()(i);
      dv -= 2 * dk * v(i);
    }
    EXPECT_NEAR(gm(c), dm, 1e-10 * std::abs(dm) + 1e-13) << c;
    EXPECT_NEAR(gv(c), dv, 1e-8 * sf2) << c;
  }
  EXPECT_EQ(gp.mean(x, &gm2), m.mean);  // mean() and variance() are this same path
  EXPECT_EQ(gp.variance(x, true, &gv2), m.variance);
  // The mean's Hessian-vector product against differences of the gradient.
  const Vector p = (Vector(3) << 0.7, -0.2, 0.4).finished();
  const Vector Hp = gp.mean_hessian_product(x, p);
  for (Eigen::Index d = 0; d < 3; ++d) {
    const double fd = richardson(
        [&](double e) {
          Vector g;
          (void)gp.mean(Vector(x + e * p), &g);
          return g(d);
        },
        1e-3);
    // Richardson error ~e^4 |m'''''| plus round-off 1e-14 / 1e-3.
    EXPECT_NEAR(Hp(d), fd, 1e-7 * std::max(1.0, std::abs(fd))) << d;
  }
}

TEST(ReverseMode, TaylorAndMeanModesMatchCentralDifferences) {
  const auto& model = nonlinear_model();
  const Vector mu = (Vector(3) << 0.2, -0.1, 0.3).finished();
  Matrix Sigma = Matrix::Zero(3, 3);
  Sigma.topLeftCorner(2, 2) << 0.04, 0.01, 0.01, 0.02;
  gp::PredictionAdjoint adj{(Vector(2) << 1.5, -0.7).finished(), Matrix(2, 2), Matrix(3, 2)};
  adj.covariance << 2.0, 0.3, 0.3, 1.0;
  adj.input_output_covariance << 0.5, -0.2, 0.1, 0.3, -0.4, 0.6;
  for (auto mode : {PropagationMode::taylor, PropagationMode::mean}) {
    auto loss = [&](const Vector& m, const Matrix& S) {
      const auto p = model.predict(m, S, mode, true);
      return adj.mean.dot(p.mean) + adj.covariance.cwiseProduct(p.covariance).sum() +
             adj.input_output_covariance.cwiseProduct(p.input_output_covariance).sum();
    };
    const auto g = model.predict_vjp(mu, Sigma, adj, mode);
    for (Eigen::Index d = 0; d < 3; ++d) {
      const double fd = richardson([&](double e) {
        Vector m = mu;
        m(d) += e;
        return loss(m, Sigma);
      }, 1e-3);
      // Richardson (~e^4) plus round-off (1e-14 over 1e-3): 1e-7 relative, 1e-9 absolute.
      EXPECT_NEAR(g.mu(d), fd, 1e-7 * std::abs(fd) + 1e-9) << name(mode) << " mu " << d;
      for (Eigen::Index c = 0; c <= d; ++c) {
        const double fds = richardson([&](double e) {
          Matrix S = Sigma;
          S(d, c) += e;
          if (c != d) S(c, d) += e;
          return loss(mu, S);
        }, 1e-3);
        EXPECT_NEAR(c == d ? g.Sigma(d, d) : 2 * g.Sigma(d, c), fds, 1e-7 * std::abs(fds) + 1e-9)
            << name(mode) << " Sigma " << d << c;
      }
    }
  }
}

/// The expected cost's adjoint gradient at u_i = 0.4 cos(1.3 i) - 0.1 against
/// Richardson central differences (e = 3e-3), every control of the horizon.
void expect_cost_gradient_matches_differences(ExpectedCost& cost, int H, const std::string& label) {
  std::vector<double> u(static_cast<std::size_t>(H));
  for (int i = 0; i < H; ++i) u[static_cast<std::size_t>(i)] = 0.4 * std::cos(1.3 * i) - 0.1;
  std::vector<double> g(u.size());
  const double J = cost.evaluate(u, g);
  ASSERT_TRUE(std::isfinite(J)) << label;
  for (std::size_t j = 0; j < u.size(); ++j) {
    const double fd = richardson([&](double e) {
      auto v = u;
      v[j] += e;
      return cost.evaluate(v, {});
    }, 3e-3);
    // Richardson truncation (~e^4) plus round-off: the exact second moment's
    // cancellation (sf^2 - tr(K^-1 Q) + ...) leaves ~1e-10 |J| of noise in J, which
    // the difference divides by e = 3e-3. So 1e-6 relative plus 1e-7 |J|.
    EXPECT_NEAR(g[j], fd, 1e-6 * std::abs(fd) + 1e-7 * std::abs(J)) << label << " u" << j;
  }
}

// --- a model that reads part of the state ---------------------------------------------

/// Three states, one control; the state differences depend on s2 and u only (as drag
/// depends on velocity and not on position), and the model reads just (s2, u).
const GpModel& partial_model() {
  static const GpModel model = [] {
    const Matrix X = uniform_inputs(60, 2, 91, -1, 1);
    Matrix Y(60, 3);
    Random noise(92);
    for (Eigen::Index i = 0; i < 60; ++i) {
      Y(i, 0) = 0.1 * X(i, 0) + 0.005 * noise.normal();
      Y(i, 1) = 0.1 * std::sin(2 * X(i, 0)) + 0.08 * X(i, 1) + 0.005 * noise.normal();
      Y(i, 2) = 0.1 * X(i, 0) * X(i, 1) - 0.05 * X(i, 1) * X(i, 1) + 0.005 * noise.normal();
    }
    return GpModel::train({"s2", "u"}, {"d1", "d2", "d3"}, X, Y, gp::Scaling::standard, fixture_training());
  }();
  return model;
}

StateDistribution uncertain_partial_state() {
  StateDistribution x{(Vector(3) << 0.4, 0.1, -0.2).finished(), Matrix(3, 3)};
  x.covariance << 0.03, 0.01, -0.004, 0.01, 0.02, 0.003, -0.004, 0.003, 0.015;
  return x;
}

// The next state's covariance, with the cross-covariance of the states the model does
// not read (from Stein's lemma), against Monte Carlo: x ~ N(mu, Sigma), the step's mean
// m(x_s) and predictive variance v(x_s) at each sample; Cov[x'] = Cov[x + m] + E[v].
TEST(PartialStateModel, ExactStepMatchesMonteCarlo) {
  const GpStepModel step(partial_model(), PropagationMode::exact, true, {1});
  const auto x = uncertain_partial_state();
  const Vector u = (Vector(1) << 0.3).finished();
  const auto next = step.step(x, u);
  const Eigen::LLT<Matrix> L(x.covariance);
  Random r(93);
  const int n = 200000;
  Vector sum = Vector::Zero(3);
  Matrix outer = Matrix::Zero(3, 3);
  Vector variance = Vector::Zero(3);
  for (int i = 0; i < n; ++i) {
    Vector z(3);
    for (int d = 0; d < 3; ++d) z(d) = r.normal();
    const Vector xi = x.mean + L.matrixL() * z;
    const auto p = partial_model().predict((Vector(2) << xi(1), u(0)).finished(), true);
    const Vector xn = xi + p.mean;
    sum += xn;
    outer += xn * xn.transpose();
    variance += p.variance;
  }
  const Vector mean = sum / n;
  const Matrix cov = outer / n - mean * mean.transpose() + Matrix(Vector(variance / n).asDiagonal());
  // Monte Carlo with 2e5 samples: the standard error of a covariance entry is about
  // sqrt(2 / n) sigma_i sigma_j ~ 3e-3 relative; 5 standard errors of the largest, 5e-4.
  for (Eigen::Index a = 0; a < 3; ++a) {
    EXPECT_NEAR(next.mean(a), mean(a), 2e-3) << a;  // sigma / sqrt(n) ~ 4e-4, 5 standard errors
    for (Eigen::Index b = 0; b < 3; ++b) EXPECT_NEAR(next.covariance(a, b), cov(a, b), 5e-4) << a << "," << b;
  }
  // The unread state s1 is correlated with s2, so it moves with the step: its
  // cross-covariance with the next s2 differs from Sigma's.
  EXPECT_GT(std::abs(next.covariance(0, 1) - x.covariance(0, 1)), 2e-3);
}

// Its reverse mode against central differences in every mode: d/d mu, d/d Sigma
// (symmetric perturbations) and d/d u of a linear functional of (mu', Sigma').
TEST(PartialStateModel, ReverseModeMatchesCentralDifferences) {
  const auto x = uncertain_partial_state();
  const Vector u = (Vector(1) << 0.3).finished();
  const Vector mu_bar = (Vector(3) << 1.2, -0.8, 0.5).finished();
  Matrix cov_bar(3, 3);
  cov_bar << 2.0, 0.3, -0.5, 0.3, 1.0, 0.2, -0.5, 0.2, 1.5;
  for (auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    const GpStepModel step(partial_model(), mode, true, {1});
    auto loss = [&](const StateDistribution& s, const Vector& v) {
      const auto n = step.step(s, v);
      return mu_bar.dot(n.mean) + cov_bar.cwiseProduct(n.covariance).sum();
    };
    const auto g = step.step_vjp(x, u, mu_bar, cov_bar);
    // Richardson (~e^4) plus round-off: exact moment matching's cancellations leave
    // ~1e-12 of noise in the loss, 1e-9 over e = 1e-3 (measured: the error grows as e
    // shrinks below 1e-3). So 1e-7 relative, 1e-9 absolute.
    auto tol = [](double fd) { return 1e-7 * std::abs(fd) + 1e-9; };
    for (Eigen::Index d = 0; d < 3; ++d) {
      const double fd = richardson([&](double e) {
        auto s = x;
        s.mean(d) += e;
        return loss(s, u);
      }, 1e-3);
      EXPECT_NEAR(g.mean(d), fd, tol(fd)) << name(mode) << " mu " << d;
      for (Eigen::Index c = 0; c <= d; ++c) {
        const double fds = richardson([&](double e) {
          auto s = x;
          s.covariance(d, c) += e;
          if (c != d) s.covariance(c, d) += e;
          return loss(s, u);
        }, 1e-3);
        EXPECT_NEAR(c == d ? g.covariance(d, d) : 2 * g.covariance(d, c), fds, tol(fds))
            << name(mode) << " Sigma " << d << c;
      }
    }
    const double fdu = richardson([&](double e) { return loss(x, u + Vector::Constant(1, e)); }, 1e-3);
    EXPECT_NEAR(g.control(0), fdu, tol(fdu)) << name(mode) << " u";
  }
}

// Over a horizon: the expected cost's adjoint gradient for H = 1, 3 and 10 from a
// measured and an uncertain start, against central differences.
TEST(PartialStateModel, CostGradientMatchesCentralDifferences) {
  CostWeights w{(Vector(3) << 1.0, 3.0, 1.5).finished(), (Vector(1) << 0.2).finished(), (Vector(1) << 0.1).finished()};
  for (auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    const GpStepModel step(partial_model(), mode, true, {1});
    for (int H : {1, 3, 10}) {
      for (bool uncertain : {false, true}) {
        ExpectedCost cost(step, w, H);
        Matrix r(H, 3);
        for (int i = 0; i < H; ++i) r.row(i) << 0.1 * i, 0.3 * std::sin(0.4 * i), -0.2 + 0.05 * i;
        cost.set_reference(r);
        auto x0 = uncertain_partial_state();
        if (!uncertain) x0.covariance.setZero();
        cost.set_initial_state(x0);
        expect_cost_gradient_matches_differences(cost, H, std::string(name(mode)) + " H=" + std::to_string(H) +
                                                              " uncertain=" + std::to_string(uncertain));
      }
    }
  }
}

// Reading the whole state in order is the plain model, to the bit.
TEST(PartialStateModel, TheWholeStateInOrderIsThePlainModel) {
  const GpStepModel plain(nonlinear_model(), PropagationMode::exact, true);
  const GpStepModel listed(nonlinear_model(), PropagationMode::exact, true, {0, 1});
  StateDistribution x{(Vector(2) << 0.1, -0.3).finished(), Matrix(2, 2)};
  x.covariance << 0.01, 0.002, 0.002, 0.005;
  const Vector u = (Vector(1) << 0.2).finished();
  EXPECT_EQ(plain.step(x, u).covariance, listed.step(x, u).covariance);
  EXPECT_THROW(GpStepModel(nonlinear_model(), PropagationMode::exact, true, {0, 0}), Error);
  EXPECT_THROW(GpStepModel(nonlinear_model(), PropagationMode::exact, true, {2}), Error);
}

// The taylor and mean modes keep their forward pass for the reverse sweep. It holds the
// numbers the reverse pass would compute itself: the adjoints are bit for bit those of
// gp::propagate_vjp without it, and a step whose forward pass was not kept still works.
TEST(ReverseMode, KeptLinearisationGivesTheRecomputedAdjointsExactly) {
  StateDistribution x{(Vector(2) << 0.1, -0.3).finished(), Matrix(2, 2)};
  x.covariance << 0.01, 0.002, 0.002, 0.005;
  const Vector u = (Vector(1) << 0.2).finished(), u2 = (Vector(1) << -0.4).finished();
  const Vector m_bar = (Vector(2) << 0.7, -1.1).finished();
  Matrix S_bar(2, 2);
  S_bar << 2.0, 0.3, 0.3, 1.0;
  for (auto mode : {PropagationMode::taylor, PropagationMode::mean}) {
    SCOPED_TRACE(name(mode));
    const GpStepModel step(nonlinear_model(), mode, true);
    const auto plain = gp::propagate_vjp(nonlinear_model(), x, u, m_bar, S_bar, mode);
    const auto next = step.step(x, u, Reverse::any);
    EXPECT_EQ(next.mean, gp::propagate(nonlinear_model(), x, u, mode, true).mean);
    const auto kept = step.step_vjp(x, u, m_bar, S_bar);
    EXPECT_EQ(kept.mean, plain.mean);
    EXPECT_EQ(kept.control, plain.control);
    EXPECT_EQ(kept.covariance, plain.covariance);
    // No forward pass kept for u2: the reverse pass computes its own.
    const auto other = step.step_vjp(x, u2, m_bar, S_bar);
    EXPECT_EQ(other.control, gp::propagate_vjp(nonlinear_model(), x, u2, m_bar, S_bar, mode).control);
  }
}

// Every mode, on the plain model and on one that reads part of the state: a step taken
// with a reverse pass to come keeps its forward step (and the partial model its
// prediction), and step_vjp from it gives the adjoints of the pass without it: bit for
// bit in the taylor and mean modes (the same numbers), to round-off in exact mode (its
// pair terms are kept at a unit adjoint and scaled). Reverse::diagonal, kept for a
// diagonal covariance adjoint, still gives the right adjoints for a dense one. The step
// itself is the same bits either way.
TEST(ReverseMode, EveryModeReusesItsKeptForwardStepOnPlainAndPartialStateModels) {
  const Vector u = (Vector(1) << 0.2).finished();
  Matrix S_bar2(2, 2), S_bar3(3, 3);
  S_bar2 << 2.0, 0.3, 0.3, 1.0;
  S_bar3 << 2.0, 0.3, -0.5, 0.3, 1.0, 0.2, -0.5, 0.2, 1.5;
  StateDistribution x2{(Vector(2) << 0.1, -0.3).finished(), Matrix(2, 2)};
  x2.covariance << 0.01, 0.002, 0.002, 0.005;
  for (auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    for (const bool partial : {false, true}) {
      for (const Reverse reverse : {Reverse::any, Reverse::diagonal}) {
        SCOPED_TRACE(testing::Message() << name(mode) << (partial ? " partial" : " plain")
                                        << (reverse == Reverse::diagonal ? " diagonal" : ""));
        const GpStepModel step = partial ? GpStepModel(partial_model(), mode, true, {1})
                                         : GpStepModel(nonlinear_model(), mode, true);
        const StateDistribution x = partial ? uncertain_partial_state() : x2;
        const Matrix& S_bar = partial ? S_bar3 : S_bar2;
        const Vector m_bar = Vector::LinSpaced(x.mean.size(), 0.7, -1.1);
        const GpStepModel fresh = partial ? GpStepModel(partial_model(), mode, true, {1})
                                          : GpStepModel(nonlinear_model(), mode, true);
        const auto plain = fresh.step_vjp(x, u, m_bar, S_bar);  // nothing kept
        const auto next = step.step(x, u, reverse);
        const auto unkept = step.step(x, u);
        EXPECT_TRUE(next.mean == unkept.mean);
        EXPECT_TRUE(next.covariance == unkept.covariance);
        const auto kept = step.step_vjp(x, u, m_bar, S_bar);
        if (mode == PropagationMode::exact) {
          // The same sums in another order and subspace: the adjoints given are O(1) and
          // cancel to results as small as 5e-3 (the partial model's control), so the
          // round-off is absolute: measured up to 1.2e-11; 1e-10.
          EXPECT_LT((kept.mean - plain.mean).norm(), 1e-10);
          EXPECT_LT((kept.control - plain.control).norm(), 1e-10);
          EXPECT_LT((kept.covariance - plain.covariance).norm(), 1e-10);
          EXPECT_GT(plain.mean.norm(), 0.1);  // not vacuous: the adjoints are not ~0
        } else {
          EXPECT_EQ(kept.mean, plain.mean);
          EXPECT_EQ(kept.control, plain.control);
          EXPECT_EQ(kept.covariance, plain.covariance);
        }
      }
    }
  }
}

/// J(u) for the nonlinear model with weights on both states and the control.
ExpectedCost make_cost(const StepModel& model, int H) {
  CostWeights w{(Vector(2) << 3.0, 1.5).finished(), (Vector(1) << 0.2).finished(), (Vector(1) << 0.1).finished()};
  ExpectedCost cost(model, w, H);
  Matrix r(H, 2);
  for (int i = 0; i < H; ++i) r.row(i) << 0.3 * std::sin(0.4 * i), -0.2 + 0.05 * i;
  cost.set_reference(r);
  return cost;
}

TEST(ExpectedCost, GradientMatchesCentralDifferencesForEveryModeAndHorizon) {
  const auto& model = nonlinear_model();
  for (auto mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    const GpStepModel step(model, mode, true);
    for (int H : {1, 3, 10}) {
      for (bool uncertain_start : {false, true}) {
        auto cost = make_cost(step, H);
        StateDistribution x0{(Vector(2) << 0.1, -0.3).finished(), Matrix::Zero(2, 2)};
        if (uncertain_start) x0.covariance << 0.01, 0.002, 0.002, 0.005;
        cost.set_initial_state(x0);
        expect_cost_gradient_matches_differences(cost, H, std::string(name(mode)) + " H=" + std::to_string(H) +
                                                              " uncertain=" + std::to_string(uncertain_start));
      }
    }
  }
}

TEST(ExpectedCost, UncertaintyEntersThroughTheTrace) {
  // tr(Q Sigma) is part of J: the cost of a run equals the hand sum over its trajectory.
  const GpStepModel step(nonlinear_model(), PropagationMode::exact, true);
  auto cost = make_cost(step, 4);
  cost.set_initial_state({(Vector(2) << 0.1, -0.3).finished(), Matrix::Zero(2, 2)});
  const std::vector<double> u{0.1, -0.2, 0.3, 0.0};
  const double J = cost.evaluate(u, {});
  double sum = 0;
  const Vector q = (Vector(2) << 3.0, 1.5).finished();
  for (int i = 0; i < 4; ++i) {
    const auto& s = cost.trajectory()[static_cast<std::size_t>(i)];
    const Vector r = (Vector(2) << 0.3 * std::sin(0.4 * i), -0.2 + 0.05 * i).finished();
    const Vector e = s.mean - r;
    sum += e.dot(q.cwiseProduct(e)) + q.dot(s.covariance.diagonal()) + 0.2 * (u[static_cast<std::size_t>(i)] - 0.1) * (u[static_cast<std::size_t>(i)] - 0.1);
    EXPECT_GT(s.covariance.trace(), 0.0);
  }
  EXPECT_NEAR(J, sum, 1e-13 * std::abs(sum));  // one formula summed in the same order
}

// V weighs the predicted variance alone: J(V) - J(0) is V . diag(Sigma) summed over the
// same trajectory (the means do not depend on V), a state with Q = 0 and V > 0 is
// costed through its variance only, and the adjoint gradient follows V.
TEST(ExpectedCost, VarianceWeightsEnterTheTraceAlone) {
  const Vector q = (Vector(2) << 0.0, 1.5).finished(), v = (Vector(2) << 4.0, 0.5).finished();
  const std::vector<double> u{0.1, -0.2, 0.3, 0.0};
  for (auto mode : {PropagationMode::exact, PropagationMode::taylor}) {
    const GpStepModel step(nonlinear_model(), mode, true);
    CostWeights plain{q, (Vector(1) << 0.2).finished(), (Vector(1) << 0.1).finished()};
    CostWeights weighted = plain;
    weighted.variance = v;
    ExpectedCost a(step, plain, 4), b(step, weighted, 4);
    const StateDistribution x0{(Vector(2) << 0.1, -0.3).finished(),
                               (Matrix(2, 2) << 0.01, 0.002, 0.002, 0.005).finished()};
    a.set_initial_state(x0);
    b.set_initial_state(x0);
    const double Ja = a.evaluate(u, {}), Jb = b.evaluate(u, {});
    double extra = 0;
    for (int i = 0; i < 4; ++i) {
      const auto& s = b.trajectory()[static_cast<std::size_t>(i)];
      EXPECT_EQ(s.mean, a.trajectory()[static_cast<std::size_t>(i)].mean) << name(mode);
      extra += v.dot(s.covariance.diagonal());
    }
    ASSERT_GT(extra, 1e-3) << name(mode);  // not vacuous: the variance term is there
    EXPECT_NEAR(Jb - Ja, extra, 1e-12 * std::abs(Jb));  // the same sums; round-off of J
    for (int H : {1, 3, 10}) {
      ExpectedCost c(step, weighted, H);
      c.set_initial_state(x0);
      expect_cost_gradient_matches_differences(c, H, std::string(name(mode)) + " V H=" + std::to_string(H));
    }
  }
  // The sizes and signs are checked where the weights are made.
  CostWeights wrong{q, (Vector(1) << 0.2).finished(), (Vector(1) << 0.1).finished(), Vector::Ones(3)};
  const GpStepModel step(nonlinear_model(), PropagationMode::exact, true);
  EXPECT_THROW(ExpectedCost(step, wrong, 2), Error);
  wrong.variance = (Vector(2) << 1.0, -1.0).finished();
  EXPECT_THROW(ExpectedCost(step, wrong, 2), Error);
}

// --- every solver against the LQ solution -----------------------------------------------

/// A sampled double integrator, p' = p + h v + h^2/2 a, v' = v + h a (h = 0.2), learned by
/// a GP from noise-free samples of its state differences over [-1, 1]^3.
struct LinearProblem {
  static constexpr double h = 0.2;
  GpModel model;
  Matrix A, B;
  LinearProblem() : model(train()), A(2, 2), B(2, 1) {
    A << 1, h, 0, 1;
    B << h * h / 2, h;
  }
  static GpModel train() {
    const Matrix X = uniform_inputs(120, 3, 91, -1.2, 1.2);
    Matrix Y(120, 2);
    for (Eigen::Index i = 0; i < 120; ++i) {
      Y(i, 0) = h * X(i, 1) + h * h / 2 * X(i, 2);
      Y(i, 1) = h * X(i, 2);
    }
    return GpModel::train({"p", "v", "a"}, {"d_p", "d_v"}, X, Y, gp::Scaling::standard, gp::TrainingOptions{});
  }
};

TEST(Solvers, EveryAlgorithmReachesTheLqSolution) {
  const LinearProblem lp;
  const int H = 3;
  const Vector q = (Vector(2) << 10.0, 1.0).finished();
  const double r = 0.5;
  const Vector x0 = (Vector(2) << 0.4, -0.2).finished();
  Matrix ref(H, 2);
  ref << 0.1, 0.0, 0.0, 0.0, -0.1, 0.0;

  // The LQ answer: stacked x = T x0 + S u; minimise (x - r)^T Q (x - r) + r |u|^2.
  Matrix S = Matrix::Zero(2 * H, H), T(2 * H, 2);
  Matrix Ak = Matrix::Identity(2, 2);
  for (int i = 0; i < H; ++i) {
    Ak = lp.A * Ak;
    T.middleRows(2 * i, 2) = Ak;
    for (int j = 0; j <= i; ++j) {
      Matrix Aij = Matrix::Identity(2, 2);
      for (int k = j; k < i; ++k) Aij = lp.A * Aij;
      S.block(2 * i, j, 2, 1) = Aij * lp.B;
    }
  }
  const Vector Qs = q.replicate(H, 1);
  const Vector rs = Eigen::Map<const Matrix>(Matrix(ref.transpose()).data(), 2 * H, 1);
  const Matrix lhs = S.transpose() * Qs.asDiagonal() * S + r * Matrix::Identity(H, H);
  const Vector u_lq = lhs.ldlt().solve(S.transpose() * Qs.asDiagonal() * (rs - T * x0));

  // The GP reproduces the linear map to about 1e-5 over the data's box (checked here);
  // with lhs's smallest eigenvalue that moves the minimiser by well under 1e-3.
  for (const Vector& x : {Vector((Vector(3) << 0.4, -0.2, u_lq(0)).finished()), Vector((Vector(3) << -0.5, 0.3, 0.2).finished())}) {
    const auto p = lp.model.predict(x, false);
    const Vector exact = (lp.A - Matrix::Identity(2, 2)) * x.head(2) + lp.B * x(2);
    EXPECT_NEAR(p.mean(0), exact(0), 1e-4);
    EXPECT_NEAR(p.mean(1), exact(1), 1e-4);
  }

  // Mean propagation, so that the cost is the LQ cost plus the GP's own (tiny, nearly
  // constant) predictive variances.
  const GpStepModel step(lp.model, PropagationMode::mean, false);
  ExpectedCost cost(step, {q, (Vector(1) << r).finished(), Vector::Zero(1)}, H);
  cost.set_initial_state({x0, Matrix::Zero(2, 2)});
  cost.set_reference(ref);
  const std::vector<double> lower(H, -1.0), upper(H, 1.0), start(H, 0.0);
  for (int k = 0; k < H; ++k) ASSERT_LT(std::abs(u_lq(k)), 0.9) << "the bounds must not be active";
  for (Algorithm a : {Algorithm::lbfgs, Algorithm::gauss_newton, Algorithm::slsqp, Algorithm::mma, Algorithm::steepest,
                      Algorithm::bobyqa, Algorithm::cobyla, Algorithm::sbplx, Algorithm::neldermead}) {
    SolverOptions o;
    o.algorithm = a;
    o.rtol = 1e-10;
    o.max_evaluations = 5000;
    o.step_size = 0.02;
    const auto result = solve(cost, lower, upper, start, o);
    ASSERT_TRUE(result.success) << to_string(a) << ": " << result.message;
    for (int k = 0; k < H; ++k) {
      // GP fit error (above) plus each method's stopping accuracy: 2e-3 on O(0.1..1).
      EXPECT_NEAR(result.controls[static_cast<std::size_t>(k)], u_lq(k), 2e-3) << to_string(a) << " u" << k;
    }
    EXPECT_GT(result.evaluations, 0);
  }
}

// The Gauss-Newton solver's curvature model. On the linear system it is the LQ
// problem's Hessian 2 (S^T Q S + r I), built independently here as in the LQ test.
TEST(GaussNewton, HessianOfALinearSystemIsTheLqHessian) {
  const LinearProblem lp;
  const int H = 4;
  const Vector q = (Vector(2) << 10.0, 1.0).finished();
  const double r = 0.5;
  Matrix S = Matrix::Zero(2 * H, H);
  for (int i = 0; i < H; ++i) {
    for (int j = 0; j <= i; ++j) {
      Matrix Aij = Matrix::Identity(2, 2);
      for (int k = j; k < i; ++k) Aij = lp.A * Aij;
      S.block(2 * i, j, 2, 1) = Aij * lp.B;
    }
  }
  const Matrix lq = 2 * (S.transpose() * q.replicate(H, 1).asDiagonal() * S + r * Matrix::Identity(H, H));
  for (PropagationMode mode : {PropagationMode::exact, PropagationMode::taylor, PropagationMode::mean}) {
    const GpStepModel step(lp.model, mode, false);
    ExpectedCost cost(step, {q, (Vector(1) << r).finished(), Vector::Zero(1)}, H);
    cost.set_initial_state({(Vector(2) << 0.4, -0.2).finished(), Matrix::Zero(2, 2)});
    cost.set_reference(Matrix::Zero(H, 2));
    std::vector<double> u{0.3, -0.2, 0.1, 0.0}, g(4);
    (void)cost.evaluate(u, g);
    const Matrix gn = cost.gauss_newton_hessian();
    // The GP's Jacobians match A and B to ~1e-4 (its fit, checked in the LQ test); the
    // entries are O(1..10).
    EXPECT_LT((gn - lq).cwiseAbs().maxCoeff(), 2e-3) << name(mode) << "\n" << gn << "\n\n" << lq;
    EXPECT_LT((gn - gn.transpose()).cwiseAbs().maxCoeff(), 1e-12) << "symmetric";
  }
}

// The step model's mean Jacobians: the GP's own (from the deterministic prediction) and
// the generic one by a reverse product per state agree, and both match central
// differences of the propagated mean at Sigma = 0.
TEST(GaussNewton, MeanJacobiansMatchTheReverseProductsAndCentralDifferences) {
  const GpStepModel step(nonlinear_model(), PropagationMode::exact, true);
  const StateDistribution x{(Vector(2) << 0.2, -0.4).finished(), Matrix::Zero(2, 2)};
  const Vector u = (Vector(1) << 0.3).finished();
  Matrix A, B, A_generic, B_generic;
  (void)step.step(x, u, Reverse::any);  // from the kept prediction
  step.mean_jacobians(x, u, A, B);
  step.StepModel::mean_jacobians(x, u, A_generic, B_generic);
  EXPECT_LT((A - A_generic).cwiseAbs().maxCoeff(), 1e-13);  // the same Jacobian, two routes
  EXPECT_LT((B - B_generic).cwiseAbs().maxCoeff(), 1e-13);
  Matrix A_fresh, B_fresh;  // without a kept prediction (another point was stepped last)
  (void)step.step({x.mean * 0.5, x.covariance}, u, Reverse::any);
  step.mean_jacobians(x, u, A_fresh, B_fresh);
  EXPECT_EQ(A_fresh, A);
  EXPECT_EQ(B_fresh, B);
  for (Eigen::Index i = 0; i < 2; ++i) {
    for (Eigen::Index j = 0; j < 3; ++j) {
      const double fd = richardson(
          [&](double e) {
            StateDistribution xe = x;
            Vector ue = u;
            if (j < 2) xe.mean(j) += e; else ue(0) += e;
            return step.step(xe, ue).mean(i);
          },
          1e-3);
      // Richardson: truncation ~e^4 |f^(5)| ~ 1e-12 on O(1) lengthscales; round-off 1e-13.
      EXPECT_NEAR(j < 2 ? A(i, j) : B(i, 0), fd, 1e-9) << i << j;
    }
  }
}

// On a nonlinear problem with an uncertain horizon the Gauss-Newton solver, whose
// Hessian is only a model, still reaches the minimiser L-BFGS finds at tight tolerance.
TEST(GaussNewton, ReachesTheMinimiserOfANonlinearProblem) {
  for (PropagationMode mode : {PropagationMode::exact, PropagationMode::taylor}) {
    const GpStepModel step(nonlinear_model(), mode, true);
    const int H = 5;
    ExpectedCost cost(step, {(Vector(2) << 30.0, 5.0).finished(), (Vector(1) << 0.1).finished(), Vector::Zero(1)}, H);
    cost.set_initial_state({(Vector(2) << 0.5, -0.3).finished(), Matrix::Zero(2, 2)});
    Matrix ref(H, 2);
    for (int i = 0; i < H; ++i) ref.row(i) << 0.1 * i, 0.0;
    cost.set_reference(ref);
    const std::vector<double> lower(H, -1.0), upper(H, 1.0), start(H, 0.0);
    SolverOptions o;
    o.rtol = 1e-12;
    o.max_evaluations = 2000;
    const auto reference = solve(cost, lower, upper, start, o);
    o.algorithm = Algorithm::gauss_newton;
    const auto gn = solve(cost, lower, upper, start, o);
    ASSERT_TRUE(reference.success && gn.success) << reference.message << gn.message;
    // Both stop at rtol 1e-12 of a cost of O(1): the costs agree to rounding of the
    // stopping rules; the minimiser to ~sqrt of that over the curvature.
    EXPECT_NEAR(gn.cost, reference.cost, 1e-9 * std::abs(reference.cost)) << name(mode);
    for (int k = 0; k < H; ++k) EXPECT_NEAR(gn.controls[static_cast<std::size_t>(k)], reference.controls[static_cast<std::size_t>(k)], 1e-4) << name(mode) << k;
    EXPECT_LT(gn.evaluations, 60) << name(mode);
  }
}

/// x' = x + sin(u): one state, one control, any reference within 1 reachable exactly.
class SineModel final : public StepModel {
 public:
  [[nodiscard]] Eigen::Index state_size() const override { return 1; }
  [[nodiscard]] Eigen::Index control_size() const override { return 1; }
  [[nodiscard]] StateDistribution step(const StateDistribution& s, const Vector& u, Reverse) const override {
    return {s.mean + u.array().sin().matrix(), s.covariance};
  }
  [[nodiscard]] StepAdjoint step_vjp(const StateDistribution&, const Vector& u, const Vector& mb,
                                     const Matrix& cb) const override {
    return {mb, cb, (mb.array() * u.array().cos()).matrix()};
  }
};

// A cost whose minimum is 0 (the reference reached exactly) with atol = 0, so only the
// relative tests can stop the solver: it converges quadratically to the minimiser and
// stops there, without a line search in rounding noise.
TEST(GaussNewton, ConvergesQuadraticallyToACostOfZeroAndStops) {
  const SineModel model;
  ExpectedCost cost(model, {Vector::Ones(1), Vector::Zero(1), Vector::Zero(1)}, 1);
  cost.set_initial_state({Vector::Zero(1), Matrix::Zero(1, 1)});
  for (const double reference : {0.3, 0.7, 1.0 / 3.0, 0.123456789, -0.55, 0.9}) {
    cost.set_reference(Matrix::Constant(1, 1, reference));
    SolverOptions o;
    o.algorithm = Algorithm::gauss_newton;
    o.atol = 0;
    o.rtol = 1e-12;
    const auto r = solve(cost, std::vector<double>{-1.5}, std::vector<double>{1.5}, std::vector<double>{0}, o);
    ASSERT_TRUE(r.success) << r.message;
    EXPECT_NEAR(r.controls[0], std::asin(reference), 1e-8) << reference;  // quadratic convergence
    EXPECT_LT(r.cost, 1e-16) << reference;
    // A start and a few Newton steps, no line search in the noise.
    EXPECT_LE(r.evaluations, 7) << reference;
  }
}

TEST(Solvers, ActiveBoundsAreHonoured) {
  const LinearProblem lp;
  const GpStepModel step(lp.model, PropagationMode::mean, false);
  // Far from the reference with no control penalty: the unconstrained answer lies far
  // outside |a| <= 0.3, so the solution sits on the bound.
  ExpectedCost cost(step, {(Vector(2) << 10.0, 0.0).finished(), Vector::Zero(1), Vector::Zero(1)}, 1);
  cost.set_initial_state({(Vector(2) << 0.0, 0.0).finished(), Matrix::Zero(2, 2)});
  cost.set_reference((Matrix(1, 2) << 1.0, 0.0).finished());
  for (Algorithm a : {Algorithm::lbfgs, Algorithm::gauss_newton, Algorithm::bobyqa}) {
    SolverOptions o;
    o.algorithm = a;
    const auto result = solve(cost, std::vector<double>{-0.3}, std::vector<double>{0.3}, std::vector<double>{0.0}, o);
    ASSERT_TRUE(result.success) << result.message;
    EXPECT_NEAR(result.controls[0], 0.3, 1e-9) << to_string(a);  // exactly on the bound, up to the map to [-1, 1]
  }
}

/// A step model that returns NaN from some control on: the solver must say so.
class NanModel final : public StepModel {
 public:
  [[nodiscard]] Eigen::Index state_size() const override { return 1; }
  [[nodiscard]] Eigen::Index control_size() const override { return 1; }
  [[nodiscard]] StateDistribution step(const StateDistribution& s, const Vector& u, Reverse) const override {
    StateDistribution n{s.mean + u, s.covariance};
    if (u(0) > 0.05) n.mean(0) = std::numeric_limits<double>::quiet_NaN();
    return n;
  }
  [[nodiscard]] StepAdjoint step_vjp(const StateDistribution&, const Vector&, const Vector& mb,
                                     const Matrix& cb) const override {
    return {mb, cb, mb};
  }
};

TEST(Solvers, ANonFiniteCostIsAFailureNotAResult) {
  const NanModel model;
  ExpectedCost cost(model, {Vector::Ones(1), Vector::Zero(1), Vector::Zero(1)}, 1);
  cost.set_reference(Matrix::Ones(1, 1));
  for (Algorithm a : {Algorithm::lbfgs, Algorithm::gauss_newton, Algorithm::bobyqa, Algorithm::steepest}) {
    SolverOptions o;
    o.algorithm = a;
    const auto result = solve(cost, std::vector<double>{-1}, std::vector<double>{1}, std::vector<double>{0}, o);
    EXPECT_FALSE(result.success) << to_string(a);
    EXPECT_NE(result.message.find("not finite"), std::string::npos) << result.message;
  }
}

TEST(Solvers, NamesRoundTripAndBadArgumentsAreRefused) {
  for (const char* n : {"lbfgs", "gauss_newton", "slsqp", "mma", "steepest", "bobyqa", "cobyla", "sbplx", "neldermead"}) {
    const auto a = parse_algorithm(n);
    ASSERT_TRUE(a.has_value()) << n;
    EXPECT_EQ(to_string(*a), n);
  }
  EXPECT_FALSE(parse_algorithm("newton").has_value());
  EXPECT_TRUE(uses_gradient(Algorithm::lbfgs));
  EXPECT_TRUE(uses_gradient(Algorithm::gauss_newton));
  EXPECT_FALSE(uses_gradient(Algorithm::bobyqa));
  const NanModel model;
  EXPECT_THROW(ExpectedCost(model, {Vector::Ones(1), Vector::Zero(1), Vector::Zero(1)}, 0), Error);
  ExpectedCost cost(model, {Vector::Ones(1), Vector::Zero(1), Vector::Zero(1)}, 1);
  EXPECT_THROW((void)solve(cost, std::vector<double>{1}, std::vector<double>{-1}, std::vector<double>{0}, {}), Error);
}

}  // namespace
}  // namespace gpmpc::mpc
