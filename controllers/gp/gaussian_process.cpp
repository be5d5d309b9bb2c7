#include "controllers/gp/gaussian_process.hpp"

#include <cmath>
#include <numbers>

#include "components/error.hpp"

namespace gpmpc::gp {

Vector Hyperparameters::pack() const {
  Vector v(log_lengthscale.size() + 2);
  v << log_lengthscale, log_signal_std, log_noise_std;
  return v;
}

Hyperparameters Hyperparameters::unpack(const Vector& packed) {
  const auto D = packed.size() - 2;
  return {packed.head(D), packed(D), packed(D + 1)};
}

Matrix kernel_matrix(const Matrix& A, const Matrix& B, const Hyperparameters& hyper) {
  // Scale by 1/l, then ||a - b||^2 = |a|^2 + |b|^2 - 2 a.b as one matrix product.
  const Eigen::ArrayXd inv_l = (-hyper.log_lengthscale.array()).exp();
  const Matrix As = A.array().rowwise() * inv_l.transpose();
  const Matrix Bs = B.array().rowwise() * inv_l.transpose();
  Matrix sq = (-2.0 * As * Bs.transpose()).colwise() + As.rowwise().squaredNorm();
  sq.rowwise() += Bs.rowwise().squaredNorm().transpose();
  return (std::log(hyper.signal_variance()) - 0.5 * sq.array().max(0.0)).exp().matrix();
}

CholeskyResult factorise_with_jitter(Matrix K) {
  const auto n = K.rows();
  const double scale = n > 0 ? K.diagonal().mean() : 1.0;
  CholeskyResult result;
  result.llt.compute(K);
  if (result.llt.info() == Eigen::Success) return result;
  for (double relative = 1e-10; relative <= 1e-4 * 1.0001; relative *= 10) {
    const double jitter = relative * scale;
    K.diagonal().array() += jitter - result.jitter;
    result.jitter = jitter;
    result.llt.compute(K);
    if (result.llt.info() == Eigen::Success) return result;
  }
  throw not_positive_definite(n);
}

Error not_positive_definite(Eigen::Index n) {
  return Error(ErrorCode::bad_model_file,
               "the kernel matrix (" + std::to_string(n) + " x " + std::to_string(n) +
                   ") is not positive definite even with a jitter of 1e-4 of its mean diagonal; "
                   "duplicate training inputs without noise make it singular");
}

GaussianProcess::GaussianProcess(Matrix X, Vector y, Hyperparameters hyper)
    : X_(std::move(X)), y_(std::move(y)), hyper_(std::move(hyper)) {
  require(X_.rows() == y_.size() && X_.rows() > 0, ErrorCode::bad_argument,
          "GaussianProcess: inputs and targets must have the same, non-zero number of rows");
  require(hyper_.log_lengthscale.size() == X_.cols(), ErrorCode::bad_argument,
          "GaussianProcess: one lengthscale per input is needed");
  Matrix K = kernel_matrix(X_, X_, hyper_);
  K.diagonal().array() += hyper_.noise_variance();
  auto factor = factorise_with_jitter(std::move(K));
  llt_ = std::move(factor.llt);
  jitter_ = factor.jitter;
  beta_ = llt_.solve(y_);
  K_inv_ = llt_.solve(Matrix::Identity(X_.rows(), X_.rows()));
  const double log_det = 2.0 * llt_.matrixLLT().diagonal().array().log().sum();
  lml_ = -0.5 * y_.dot(beta_) - 0.5 * log_det -
         0.5 * static_cast<double>(X_.rows()) * std::log(2 * std::numbers::pi);
}

Vector GaussianProcess::kernel_vector(const Eigen::Ref<const Vector>& x) const {
  const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
  const Eigen::ArrayXd sq = ((X_.rowwise() - x.transpose()).array().square().rowwise() *
                             inv_l2.transpose()).rowwise().sum();
  return (std::log(hyper_.signal_variance()) - 0.5 * sq).exp().matrix();
}

double GaussianProcess::mean(const Eigen::Ref<const Vector>& x, Vector* gradient) const {
  const Vector k = kernel_vector(x);
  if (gradient != nullptr) {
    // d k_i / dx = -k_i Lambda^-1 (x - X_i)
    const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
    const Vector w = k.cwiseProduct(beta_);
    *gradient = -(inv_l2 * ((x.transpose() * w.sum()) - w.transpose() * X_).transpose().array()).matrix();
  }
  return k.dot(beta_);
}

double GaussianProcess::variance(const Eigen::Ref<const Vector>& x, bool with_noise,
                                 Vector* gradient) const {
  const Vector k = kernel_vector(x);
  // sf^2 - |L^-1 k|^2 through the triangular factor: better conditioned than k^T K^-1 k.
  const Vector half = llt_.matrixL().solve(k);
  if (gradient != nullptr) {
    const Vector v = llt_.matrixU().solve(half);  // K^-1 k
    // d/dx (sf^2 - k^T K^-1 k) = -2 (dk/dx)^T K^-1 k, with dk_i/dx = -k_i Lambda^-1 (x - X_i)
    const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
    const Vector w = k.cwiseProduct(v);
    *gradient = (2.0 * inv_l2 * ((x.transpose() * w.sum()) - w.transpose() * X_).transpose().array()).matrix();
  }
  const double latent = std::max(hyper_.signal_variance() - half.squaredNorm(), 0.0);
  return latent + (with_noise ? hyper_.noise_variance() : 0.0);
}

GaussianProcess::PointMoments GaussianProcess::moments(const Eigen::Ref<const Vector>& x, bool with_noise,
                                                       Vector* mean_gradient, Vector* variance_gradient) const {
  const Vector k = kernel_vector(x);
  PointMoments m;
  m.mean = k.dot(beta_);
  // sf^2 - |L^-1 k|^2 through the triangular factor, as variance() does: the stored
  // inverse would be cheaper, but loses the gradient's digits when K is ill conditioned
  // (sf/sn of hundreds, as the shipped models have).
  const Vector half = llt_.matrixL().solve(k);
  m.variance = std::max(hyper_.signal_variance() - half.squaredNorm(), 0.0) +
               (with_noise ? hyper_.noise_variance() : 0.0);
  Vector v;
  if (variance_gradient != nullptr) v = llt_.matrixU().solve(half);  // K^-1 k
  if (mean_gradient != nullptr || variance_gradient != nullptr) {
    // d k_i / dx = -k_i Lambda^-1 (x - X_i): both gradients are Lambda^-1 (x sum w - X^T w)
    // for a weight vector w, so one product with X^T serves both.
    const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
    Matrix W(k.size(), 2);
    W.col(0) = k.cwiseProduct(beta_);
    W.col(1) = variance_gradient != nullptr ? Vector(k.cwiseProduct(v)) : Vector::Zero(k.size());
    const Matrix XtW = X_.transpose() * W;
    if (mean_gradient != nullptr) {
      *mean_gradient = -(inv_l2 * (x.array() * W.col(0).sum() - XtW.col(0).array())).matrix();
    }
    if (variance_gradient != nullptr) {
      *variance_gradient = (2.0 * inv_l2 * (x.array() * W.col(1).sum() - XtW.col(1).array())).matrix();
    }
  }
  return m;
}

Vector GaussianProcess::mean_hessian_product(const Eigen::Ref<const Vector>& x, const Vector& p) const {
  // m(x) = sum_i beta_i k_i(x); with d_i = x - X_i,
  // H = sum_i beta_i k_i (Lambda^-1 d_i d_i^T Lambda^-1 - Lambda^-1), so
  // H p = Lambda^-1 (sum_i w_i (d_i^T Lambda^-1 p) d_i - (sum_i w_i) p), w = beta o k.
  const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
  const Vector w = kernel_vector(x).cwiseProduct(beta_);
  const Matrix d = (-X_).rowwise() + x.transpose();
  const Vector s = d * (inv_l2 * p.array()).matrix();
  return (inv_l2 * (d.transpose() * w.cwiseProduct(s) - w.sum() * p).array()).matrix();
}

}  // namespace gpmpc::gp
