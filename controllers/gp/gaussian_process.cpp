#include "controllers/gp/gaussian_process.hpp"

#include <cmath>
#include <numbers>

#include "components/error.hpp"
#include "controllers/gp/kernels/kernels.hpp"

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

CholeskyResult factorise_with_jitter(Matrix K, double first_relative) {
  const auto n = K.rows();
  require(K.allFinite(), ErrorCode::bad_model_file,
          "the kernel matrix (" + std::to_string(n) + " x " + std::to_string(n) +
              ") has entries that are not finite numbers; the hyperparameters or data are out of range");
  const double scale = n > 0 ? K.diagonal().mean() : 1.0;
  CholeskyResult result;
  if (first_relative > 0) {
    result.jitter = first_relative * scale;
    K.diagonal().array() += result.jitter;
  }
  result.llt.compute(K);
  if (result.llt.info() == Eigen::Success) return result;
  for (double relative = std::max(1e-10, 10 * first_relative); relative <= 1e-4 * 1.0001; relative *= 10) {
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
  const auto& llt = factor.llt;  // needed here only: beta, K^-1 and L^-1 are kept
  jitter_ = factor.jitter;
  beta_ = llt.solve(y_);
  K_inv_ = llt.solve(Matrix::Identity(X_.rows(), X_.rows()));
  const Matrix L_inv = llt.matrixL().solve(Matrix::Identity(X_.rows(), X_.rows()));
  L_inv_panels_.resize(static_cast<Eigen::Index>(kernels::panel_storage_size(X_.rows())));
  kernels::pack_triangle_panels(X_.rows(), L_inv.data(), L_inv_panels_.data());
  const double log_det = 2.0 * llt.matrixLLT().diagonal().array().log().sum();
  lml_ = -0.5 * y_.dot(beta_) - 0.5 * log_det -
         0.5 * static_cast<double>(X_.rows()) * std::log(2 * std::numbers::pi);
}

double GaussianProcess::inverse_quadratic(const Vector& v) const {
  const Eigen::Index n = X_.rows();
  require(v.size() == n, ErrorCode::bad_argument, "inverse_quadratic: one entry per training row is needed");
  if (sparse_) return v.dot(K_inv_ * v);
  thread_local Vector work;
  work.resize(kernels::panel_padded(n));
  kernels::InverseQuadraticArgs args;
  args.n = n;
  args.L_inv_panels = L_inv_panels_.data();
  args.v = v.data();
  args.work = work.data();
  return kernels::active().inverse_quadratic(args);
}

Vector GaussianProcess::kernel_vector(const Eigen::Ref<const Vector>& x) const {
  const Vector xv = x;
  const Vector inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
  Vector k(X_.rows());
  kernels::KernelVectorArgs args;
  args.n = X_.rows();
  args.d = X_.cols();
  args.X = X_.data();
  args.x = xv.data();
  args.inv_l2 = inv_l2.data();
  args.log_sf2 = 2 * hyper_.log_signal_std;
  args.out = k.data();
  kernels::active().kernel_vector(args);
  return k;
}

double GaussianProcess::mean(const Eigen::Ref<const Vector>& x, Vector* gradient) const {
  return moments(x, false, gradient, nullptr).mean;
}

double GaussianProcess::variance(const Eigen::Ref<const Vector>& x, bool with_noise,
                                 Vector* gradient) const {
  return moments(x, with_noise, nullptr, gradient).variance;
}

GaussianProcess::PointMoments GaussianProcess::moments(const Eigen::Ref<const Vector>& x, bool with_noise,
                                                       Vector* mean_gradient, Vector* variance_gradient,
                                                       Vector* kernel) const {
  // sf^2 - |L^-1 k|^2 with the stored inverse factor, in the dispatched kernel: one pass
  // over its triangle instead of two triangular solves. Its round-off
  // grows with cond(L) = sqrt(cond(K)), not with cond(K) as k^T K^-1 k through the
  // stored K^-1 would (that loses the gradient's digits when sf/sn is in the hundreds).
  const Eigen::Index n = X_.rows(), d = X_.cols();
  if (sparse_) {
    // var = sf^2 - k^T S k with the sparse S (no triangular factor: S is a difference
    // of two inverses); d k_i / dx = k_i Lambda^-1 (z_i - x).
    const Vector k = kernel_vector(x);
    const Vector Sk = K_inv_ * k;
    const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
    const Matrix diff = (-(X_.rowwise() - x.transpose())).transpose();  // d x n: x - z_i
    if (mean_gradient != nullptr) *mean_gradient = -(inv_l2 * (diff * k.cwiseProduct(beta_)).array()).matrix();
    if (variance_gradient != nullptr) *variance_gradient = 2.0 * (inv_l2 * (diff * k.cwiseProduct(Sk)).array()).matrix();
    if (kernel != nullptr) *kernel = k;
    const double variance = std::max(0.0, hyper_.signal_variance() - k.dot(Sk));
    return {k.dot(beta_), variance + (with_noise ? hyper_.noise_variance() : 0.0)};
  }
  thread_local Vector work;
  work.resize(4 * kernels::panel_padded(n));
  const Vector xv = x;
  const Vector inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
  if (mean_gradient != nullptr) mean_gradient->resize(d);
  if (variance_gradient != nullptr) variance_gradient->resize(d);
  kernels::PointArgs args;
  args.n = n;
  args.d = d;
  args.X = X_.data();
  args.x = xv.data();
  args.inv_l2 = inv_l2.data();
  args.log_sf2 = 2 * hyper_.log_signal_std;
  args.beta = beta_.data();
  args.L_inv_panels = L_inv_panels_.data();
  args.mean_gradient = mean_gradient != nullptr ? mean_gradient->data() : nullptr;
  args.variance_gradient = variance_gradient != nullptr ? variance_gradient->data() : nullptr;
  args.work = work.data();
  const auto r = kernels::active().point_moments(args);
  if (kernel != nullptr) *kernel = work.head(n);  // the kernel leaves k at the start of its workspace
  return {r.mean, r.variance + (with_noise ? hyper_.noise_variance() : 0.0)};
}

Vector GaussianProcess::mean_hessian_product(const Eigen::Ref<const Vector>& x, const Vector& p,
                                             const Vector* kernel) const {
  // m(x) = sum_i beta_i k_i(x); with d_i = x - X_i,
  // H = sum_i beta_i k_i (Lambda^-1 d_i d_i^T Lambda^-1 - Lambda^-1), so
  // H p = Lambda^-1 (sum_i w_i (d_i^T Lambda^-1 p) d_i - (sum_i w_i) p), w = beta o k.
  // Column by column, without forming the n x D differences.
  const Eigen::Index D = X_.cols();
  const Eigen::ArrayXd inv_l2 = (-2.0 * hyper_.log_lengthscale.array()).exp();
  const Eigen::ArrayXd w = (kernel != nullptr ? *kernel : kernel_vector(x)).cwiseProduct(beta_).array();
  Eigen::ArrayXd s = Eigen::ArrayXd::Zero(X_.rows());  // s_i = d_i^T Lambda^-1 p
  for (Eigen::Index c = 0; c < D; ++c) s += (inv_l2(c) * p(c)) * (x(c) - X_.col(c).array());
  const Eigen::ArrayXd ws = w * s;
  const double sum_ws = ws.sum(), sum_w = w.sum();
  Vector out(D);
  for (Eigen::Index c = 0; c < D; ++c)
    out(c) = inv_l2(c) * (x(c) * sum_ws - X_.col(c).dot(ws.matrix()) - sum_w * p(c));
  return out;
}

}  // namespace gpmpc::gp
