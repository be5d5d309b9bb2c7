#pragma once
/// @file
/// Sparse GPs: the variational free-energy (VFE) approximation of Titsias (2009) with M
/// inducing inputs Z shared by every target of a model.
///
/// With K_mm = k(Z, Z), K_mn = k(Z, X), Q = K_nm K_mm^-1 K_mn, the hyperparameters
/// maximise the evidence lower bound
///     F = log N(y | 0, Q + sn^2 I) - tr(K_nn - Q) / (2 sn^2),
/// and the predictive distribution at x, with k = k(Z, x), is
///     mean = k^T beta,            beta = sn^-2 (K_mm + sn^-2 K_mn K_nm)^-1 K_mn y,
///     var  = sf^2 - k^T S k,      S = K_mm^-1 - (K_mm + sn^-2 K_mn K_nm)^-1.
/// That is the full GP's form with the D training points replaced by the M inducing
/// points, beta by its sparse counterpart and (K + sn^2 I)^-1 by S: a GaussianProcess
/// built by make_sparse_gp goes through the same prediction, moment matching, VJP,
/// Taylor and mean code. With Z = X and no jitter (below), F is the exact log evidence
/// and the prediction is the full GP's.
///
/// K_mm always carries a jitter of at least kSparseJitter sf^2 on its diagonal, in the
/// bound and in the posterior alike: the inducing values are then observed with that
/// small noise, and F stays a lower bound of the evidence. Without it, k^T S k cancels
/// against sf^2 with a round-off of about eps cond(K_mm) sf^2. On the speed study's
/// d_x (sf^2 / sn^2 = 1e6, M = 100) cond(K_mm) reached 9e13, and the predicted latent
/// variance was 3 to 9 sn^2 where a long-double evaluation gives 0.003 sn^2: the model
/// looked unsure of a target it fits to the noise (98.6 % of held-out errors within
/// +-2 SD). At 1e-7 the two agree to within 15 %, and the bound gives up 0.4 %.
///
/// Everything here costs O(N M^2) time and O(N M) memory for N training points.

#include <cstdint>
#include <string_view>
#include <optional>

#include "controllers/gp/gaussian_process.hpp"

namespace gpmpc::gp {

/// The smallest jitter on K_mm, relative to sf^2 (see the file comment).
inline constexpr double kSparseJitter = 1e-7;

/// How the inducing inputs are chosen from the training inputs.
enum class InducingSelection {
  kmeans,  ///< k-means++ seeding, then Lloyd iterations: the cluster centres
  greedy,  ///< farthest-point selection: each next point the training input farthest from those chosen
  /// k-means, then moved together with every target's hyperparameters to maximise the
  /// sum of the targets' bounds (optimise_inducing_inputs in training.hpp); "optimise"
  optimised,
};
std::string_view to_string(InducingSelection selection) noexcept;
std::optional<InducingSelection> parse_inducing_selection(std::string_view text) noexcept;

/// M inducing inputs from the rows of X (scaled units), deterministic from `seed`;
/// `optimised` gives the k-means start.
/// Throws bad_argument unless 1 <= M <= X.rows().
Matrix select_inducing_inputs(const Matrix& X, Eigen::Index M, InducingSelection selection, std::uint64_t seed);

/// -F for packed log hyperparameters theta = [log l, log sf, log sn], with its analytic
/// gradient with respect to theta and, when asked, with respect to the inducing inputs
/// Z (M x D, the units of X).
class SparseEvidence {
 public:
  SparseEvidence(const Matrix& X, const Vector& y, const Matrix& Z);
  double evaluate(const Vector& theta, Vector* gradient, Matrix* z_gradient = nullptr) const;

 private:
  const Matrix& X_;
  const Vector& y_;
  const Matrix& Z_;
};

/// The sparse GP of inducing inputs Z conditioned on X, y with `hyper`. Its inputs()
/// are Z, its beta() and inverse_kernel() the sparse beta and S above, and its
/// log_marginal_likelihood() the bound F.
/// `jitter_relative`: the smallest jitter on K_mm relative to sf^2; 0 only to check
/// the formulas (with Z = X and no jitter the model is the full GP).
GaussianProcess make_sparse_gp(const Matrix& X, const Vector& y, const Matrix& Z, const Hyperparameters& hyper,
                               double jitter_relative = kSparseJitter);

}  // namespace gpmpc::gp
