#pragma once
// Shared by the GP tests: random inputs, a smooth test function, a plain dense GP
// written independently of the library, and Monte Carlo moments of a GP prediction at
// a Gaussian input.

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <vector>

#include "components/random.hpp"
#include "controllers/gp/gaussian_process.hpp"

namespace gpmpc::gp::fixtures {

inline Matrix random_inputs(Eigen::Index n, Eigen::Index D, std::uint64_t seed, double lo = -2, double hi = 2) {
  Random r(seed);
  Matrix X(n, D);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index d = 0; d < D; ++d) X(i, d) = lo + (hi - lo) * r.uniform();
  }
  return X;
}

inline double smooth_function(const Eigen::Ref<const Vector>& x, int which) {
  return which == 0 ? std::sin(1.5 * x(0)) + 0.3 * x(1) * x(2) : std::cos(x(1)) * std::exp(-0.2 * x(0) * x(0)) + 0.1 * x(2);
}

inline Hyperparameters some_hyper(Eigen::Index D) {
  Hyperparameters h;
  h.log_lengthscale = Vector::LinSpaced(D, std::log(0.7), std::log(1.8));
  h.log_signal_std = std::log(1.3);
  h.log_noise_std = std::log(0.05);
  return h;
}

// --- a plain dense implementation, written independently of the library ----------
struct DenseGp {
  Matrix X;
  Vector y;
  Hyperparameters h;
  double k(const Vector& a, const Vector& b) const {
    double s = 0;
    for (Eigen::Index d = 0; d < a.size(); ++d) {
      const double l = std::exp(h.log_lengthscale(d));
      s += (a(d) - b(d)) * (a(d) - b(d)) / (l * l);
    }
    return std::exp(2 * h.log_signal_std) * std::exp(-0.5 * s);
  }
  Matrix K() const {
    Matrix K(X.rows(), X.rows());
    for (Eigen::Index i = 0; i < X.rows(); ++i) {
      for (Eigen::Index j = 0; j < X.rows(); ++j) K(i, j) = k(X.row(i), X.row(j));
    }
    K.diagonal().array() += std::exp(2 * h.log_noise_std);
    return K;
  }
  Vector kstar(const Vector& x) const {
    Vector v(X.rows());
    for (Eigen::Index i = 0; i < X.rows(); ++i) v(i) = k(X.row(i), x);
    return v;
  }
  double mean(const Vector& x) const { return kstar(x).dot(K().inverse() * y); }
  double var(const Vector& x) const { return k(x, x) - kstar(x).dot(K().inverse() * kstar(x)); }
  double lml() const {
    const Matrix KK = K();
    return -0.5 * y.dot(KK.inverse() * y) - 0.5 * std::log(KK.determinant()) -
           0.5 * static_cast<double>(X.rows()) * std::log(2 * std::numbers::pi);
  }
};

struct MonteCarlo {
  Vector mean, mean_se;
  Matrix cov, cov_se, cross, cross_se;
};

/// f(x) for x ~ N(mu, Sigma) with f ~ GP posterior: E[f_a] = E[m_a],
/// Cov[f_a, f_b] = Cov[m_a, m_b] + delta_ab E[v_a], Cov[x, f_a] = Cov[x, m_a].
inline MonteCarlo monte_carlo(const std::vector<GaussianProcess>& gps, const Vector& mu, const Matrix& Sigma, int N) {
  const auto E = static_cast<Eigen::Index>(gps.size());
  const Eigen::Index D = mu.size();
  const Matrix L = Sigma.llt().matrixL();
  Random r(99);
  Matrix m(N, E), v(N, E), xs(N, D);
  for (int s = 0; s < N; ++s) {
    Vector z(D);
    for (Eigen::Index d = 0; d < D; ++d) z(d) = r.normal();
    const Vector x = mu + L * z;
    xs.row(s) = x.transpose();
    for (Eigen::Index a = 0; a < E; ++a) {
      m(s, a) = gps[static_cast<std::size_t>(a)].mean(x);
      v(s, a) = gps[static_cast<std::size_t>(a)].variance(x, false);
    }
  }
  MonteCarlo mc;
  const double n = N;
  mc.mean = m.colwise().mean().transpose();
  const Matrix mc_m = m.rowwise() - mc.mean.transpose();
  const Matrix mc_x = xs.rowwise() - xs.colwise().mean();
  mc.mean_se = (mc_m.array().square().colwise().sum() / (n - 1)).sqrt().transpose() / std::sqrt(n);
  mc.cov.resize(E, E);
  mc.cov_se.resize(E, E);
  for (Eigen::Index a = 0; a < E; ++a) {
    for (Eigen::Index b = 0; b < E; ++b) {
      Eigen::ArrayXd sample = mc_m.col(a).array() * mc_m.col(b).array();
      if (a == b) sample += v.col(a).array();
      mc.cov(a, b) = sample.sum() / (n - 1);
      mc.cov_se(a, b) = std::sqrt((sample - sample.mean()).square().sum() / (n - 1) / n);
    }
  }
  mc.cross.resize(D, E);
  mc.cross_se.resize(D, E);
  for (Eigen::Index d = 0; d < D; ++d) {
    for (Eigen::Index a = 0; a < E; ++a) {
      const Eigen::ArrayXd sample = mc_x.col(d).array() * mc_m.col(a).array();
      mc.cross(d, a) = sample.sum() / (n - 1);
      mc.cross_se(d, a) = std::sqrt((sample - sample.mean()).square().sum() / (n - 1) / n);
    }
  }
  return mc;
}

}  // namespace gpmpc::gp::fixtures
