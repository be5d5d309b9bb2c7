#pragma once
/// @file
/// Prediction of several GPs (one per target, sharing the training inputs) at a
/// Gaussian input x ~ N(mu, Sigma), in the GPs' own units:
///  - exact moment matching (Girard; Quinonero-Candela; Deisenroth's PILCO): the exact
///    mean and covariance of f(x), all cross-covariances included, and Cov[x, f];
///  - first-order Taylor linearisation about mu;
///  - mean-equivalent: the deterministic prediction at mu, input uncertainty ignored.
/// Sigma may be singular (deterministic controls among the inputs): no formula here
/// inverts it.

#include <optional>
#include <span>
#include <vector>
#include <string_view>

#include "controllers/gp/gaussian_process.hpp"

namespace gpmpc::gp {

enum class PropagationMode { exact, taylor, mean };
/// "exact", "taylor" or "mean"; nullopt otherwise.
std::optional<PropagationMode> parse_propagation_mode(std::string_view text) noexcept;

struct GaussianPrediction {
  Vector mean;        ///< E[f], one entry per target
  Matrix covariance;  ///< Cov[f], targets x targets
  Matrix input_output_covariance;  ///< Cov[x, f], inputs x targets
};

/// What a reverse pass needs from its forward pass at the same input, kept by
/// predict_gaussian when asked and used by predict_gaussian_vjp at that same input
/// instead of evaluating it again.
///  - `taylor` and `mean`: per target, the kernel vector and the mean's and variance's
///    input gradients (the same numbers: the reverse pass would compute them alike).
///  - `exact`: per output pair (a, b), b <= a, at index a (a + 1) / 2 + b, the adjoint
///    of (mu, Sigma) that a unit adjoint of E[f_a f_b] gives through the pair's n x n
///    part. It is linear in that adjoint, so the reverse pass scales and sums them, and
///    the pair kernel's exponentials are taken once, in the forward step. The caller
///    sets `sigma_inputs` before the forward step, as it will pass it to the reverse one.
struct Linearisation {
  Vector mu;                 ///< where it was made (empty: not made)
  Matrix mean_jacobian;      ///< targets x inputs
  Matrix variance_jacobian;  ///< targets x inputs
  std::vector<Vector> kernels;
  Matrix Sigma;                       ///< exact: where it was made
  Eigen::Index sigma_inputs = -1;     ///< exact: moment_match_vjp's sigma_inputs
  /// exact: keep the pairs a = b only, for a diagonal covariance adjoint (the reverse
  /// pass forms any other pair whose adjoint is not zero itself).
  bool diagonal_pairs_only = false;
  std::vector<Vector> pair_mu;        ///< exact: D each (empty: not kept)
  std::vector<Matrix> pair_Sigma;     ///< exact: D x D each, not yet symmetrised
};

/// `gps` must share their training inputs. With `with_noise` each target's noise
/// variance is added to the diagonal of the covariance. `keep`: filled for
/// predict_gaussian_vjp at this mu (and Sigma); the results are the same bits either way.
GaussianPrediction predict_gaussian(std::span<const GaussianProcess> gps, const Vector& mu,
                                    const Matrix& Sigma, PropagationMode mode, bool with_noise,
                                    Linearisation* keep = nullptr);

/// `keep`: its pair terms filled for moment_match_vjp (see Linearisation), at about the
/// cost of that pass's pair loop; the prediction is the same bits as without.
GaussianPrediction moment_match(std::span<const GaussianProcess> gps, const Vector& mu,
                                const Matrix& Sigma, bool with_noise, Linearisation* keep = nullptr);

/// Adjoints (gradients of a scalar loss) with respect to the outputs of moment_match,
/// or to its inputs. Covariance adjoints are symmetric: for a symmetric perturbation
/// dSigma, dloss = sum_ij Sigma_adjoint_ij dSigma_ij.
struct PredictionAdjoint {
  Vector mean;                     ///< d loss / d E[f]
  Matrix covariance;               ///< d loss / d Cov[f] (symmetrised)
  Matrix input_output_covariance;  ///< d loss / d Cov[x, f]
};
struct InputAdjoint {
  Vector mu;
  Matrix Sigma;
};

/// Reverse mode (vector-Jacobian product) through one exact moment-matching step:
/// given the adjoints of (mean, covariance, input-output covariance), the adjoints of
/// (mu, Sigma). Costs about one more forward step.
/// `sigma_inputs` >= 0: the adjoint of Sigma is wanted on its leading sigma_inputs rows
/// and columns only (a propagation step's states, its controls being deterministic), and
/// is zero elsewhere; the pass then skips the n x n x D products of the other inputs.
/// -1: all of it.
/// `kept`: from moment_match at this mu and Sigma with this sigma_inputs, whose pair
/// terms are then used (ignored otherwise).
InputAdjoint moment_match_vjp(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma,
                              const PredictionAdjoint& adjoint, Eigen::Index sigma_inputs = -1,
                              const Linearisation* kept = nullptr);

/// Reverse mode through predict_gaussian in any mode. For `taylor` (cov = J Sigma J^T +
/// diag var, cross = Sigma J^T, J the mean's input Jacobian at mu) the pass needs the
/// mean's Hessian, applied as Hessian-vector products; for `mean` (cov = diag var,
/// cross = 0) only the mean and variance gradients. `exact` is moment_match_vjp.
/// `kept`: a Linearisation of the forward pass, used when made at this same mu.
/// `sigma_inputs` as for moment_match_vjp (the other modes compute all of Sigma's
/// adjoint, which costs them little, and then zero it outside that block alike).
InputAdjoint predict_gaussian_vjp(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma,
                                  PropagationMode mode, const PredictionAdjoint& adjoint,
                                  const Linearisation* kept = nullptr, Eigen::Index sigma_inputs = -1);

/// The full Jacobians of exact moment matching (PILCO style; for tests and clarity),
/// with vec() taken column-major: d mean / d mu (E x D), d mean / d vec(Sigma)
/// (E x D^2), d vec(cov) / d mu (E^2 x D), d vec(cov) / d vec(Sigma) (E^2 x D^2),
/// d vec(cross) / d mu (DE x D), d vec(cross) / d vec(Sigma) (DE x D^2). The Sigma
/// columns are the symmetric-perturbation derivatives (as the adjoints above).
struct MomentJacobians {
  Matrix dmean_dmu, dmean_dSigma, dcov_dmu, dcov_dSigma, dcross_dmu, dcross_dSigma;
};
MomentJacobians moment_match_jacobians(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma);

}  // namespace gpmpc::gp
