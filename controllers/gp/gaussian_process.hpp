#pragma once
/// @file
/// One zero-mean Gaussian process with the squared-exponential ARD kernel
///     k(a, b) = sf^2 exp(-1/2 (a - b)^T Lambda^-1 (a - b)),  Lambda = diag(l_1^2 .. l_D^2),
/// and i.i.d. noise sn^2, conditioned on training data. Plain numerics in whatever
/// units its inputs and targets are (the model layer handles scaling). Every
/// hyperparameter is held in log space.

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "components/error.hpp"

namespace gpmpc::gp {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

struct Hyperparameters {
  Vector log_lengthscale;     ///< log l_d, one per input
  double log_signal_std = 0;  ///< log sf
  double log_noise_std = -3;  ///< log sn

  [[nodiscard]] Vector lengthscale() const { return log_lengthscale.array().exp(); }
  [[nodiscard]] double signal_variance() const { return std::exp(2 * log_signal_std); }
  [[nodiscard]] double noise_variance() const { return std::exp(2 * log_noise_std); }
  /// Packed as [log l_1 .. log l_D, log sf, log sn], the optimiser's vector.
  [[nodiscard]] Vector pack() const;
  static Hyperparameters unpack(const Vector& packed);
};

/// K + sn^2 I factorised by Cholesky, escalating a diagonal jitter from 1e-10 to 1e-4
/// of the mean diagonal when needed. Throws Error(bad_model_file) when no jitter makes
/// the matrix positive definite.
struct CholeskyResult {
  Eigen::LLT<Matrix> llt;
  double jitter = 0;  ///< added to the diagonal
};
CholeskyResult factorise_with_jitter(Matrix K, double first_relative = 0);
/// The error for an n x n kernel matrix that no jitter makes positive definite.
Error not_positive_definite(Eigen::Index n);

class GaussianProcess {
 public:
  /// Conditions on inputs X (n x D, one row per observation) and targets y (n).
  GaussianProcess(Matrix X, Vector y, Hyperparameters hyper);

  [[nodiscard]] Eigen::Index input_size() const noexcept { return X_.cols(); }
  [[nodiscard]] Eigen::Index training_size() const noexcept { return X_.rows(); }
  [[nodiscard]] const Matrix& inputs() const noexcept { return X_; }
  [[nodiscard]] const Vector& targets() const noexcept { return y_; }
  [[nodiscard]] const Hyperparameters& hyperparameters() const noexcept { return hyper_; }
  /// beta = (K + sn^2 I)^-1 y
  [[nodiscard]] const Vector& beta() const noexcept { return beta_; }
  /// (K + sn^2 I + jitter I)^-1, kept for the moment-matching trace term.
  [[nodiscard]] const Matrix& inverse_kernel() const noexcept { return K_inv_; }
  [[nodiscard]] double jitter() const noexcept { return jitter_; }
  /// log p(y | X, hyper); for a sparse GP the VFE bound F (sparse.hpp).
  [[nodiscard]] double log_marginal_likelihood() const noexcept { return lml_; }
  /// A sparse GP (made by make_sparse_gp): inputs() are its M inducing inputs, beta()
  /// and inverse_kernel() their sparse counterparts, targets() empty.
  [[nodiscard]] bool is_sparse() const noexcept { return sparse_; }

  /// v^T (K + sn^2 I)^-1 v (the sparse S for a sparse GP): for the full GP as |L^-1 v|^2
  /// through the stored inverse factor, whose round-off grows with cond(L), not cond(K).
  [[nodiscard]] double inverse_quadratic(const Vector& v) const;

  /// k(X_i, x) for every training row.
  [[nodiscard]] Vector kernel_vector(const Eigen::Ref<const Vector>& x) const;
  /// Predictive mean at a deterministic x; with `gradient`, d mean / dx.
  double mean(const Eigen::Ref<const Vector>& x, Vector* gradient = nullptr) const;
  /// Predictive variance of the latent f(x), plus sn^2 `with_noise`; with
  /// `gradient`, d variance / dx.
  double variance(const Eigen::Ref<const Vector>& x, bool with_noise, Vector* gradient = nullptr) const;

  /// Mean and variance at a deterministic x from one kernel vector, with their input
  /// gradients when `mean_gradient` / `variance_gradient` are given (either may be
  /// null): the fast path of a horizon's first step. variance() is this.
  struct PointMoments {
    double mean = 0;
    double variance = 0;
  };
  /// With `kernel`, also the kernel vector k(X, x) it was made from.
  PointMoments moments(const Eigen::Ref<const Vector>& x, bool with_noise, Vector* mean_gradient,
                       Vector* variance_gradient, Vector* kernel = nullptr) const;

  /// H p, with H the Hessian of the mean at x (for the Taylor mode's reverse pass);
  /// `kernel`: k(X, x) when the caller has it.
  [[nodiscard]] Vector mean_hessian_product(const Eigen::Ref<const Vector>& x, const Vector& p,
                                            const Vector* kernel = nullptr) const;

 private:
  GaussianProcess() = default;
  friend GaussianProcess make_sparse_gp(const Matrix& X, const Vector& y, const Matrix& Z,
                                        const Hyperparameters& hyper, double jitter_relative);
  Matrix X_;
  Vector y_;
  Hyperparameters hyper_;
  Vector beta_;
  Matrix K_inv_;
  Vector L_inv_panels_;  ///< L^-1 (lower triangular) in the kernels' panel form
  double jitter_ = 0;
  double lml_ = 0;
  bool sparse_ = false;  ///< moments() from K_inv_ (the sparse S), not L_inv_panels_
};

/// Kernel matrix of rows of A against rows of B (no noise).
Matrix kernel_matrix(const Matrix& A, const Matrix& B, const Hyperparameters& hyper);

}  // namespace gpmpc::gp
