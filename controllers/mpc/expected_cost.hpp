#pragma once
/// @file
/// The expected cost of a control sequence over the horizon, eq. (18) of Cao, Lai and
/// Alam with its typo in eq. (21) corrected (tr(Q Sigma_{k+i}), not tr(Q Sigma_k)):
///
///   J(u_k..u_{k+H-1}) = sum_{i=1..H} (mu_{k+i} - r_{k+i})^T Q (mu_{k+i} - r_{k+i})
///                                    + tr((Q + V) Sigma_{k+i})
///                                    + (u_{k+i-1} - u_trim)^T R (u_{k+i-1} - u_trim),
///
/// where N(mu_{k+i}, Sigma_{k+i}) is propagated from N(mu_k, Sigma_k) through the step
/// model with the controls held deterministic (eq. 17). The gradient with respect to
/// every control is one reverse (adjoint) sweep through the propagation: the chain rule
/// of eqs. (22)-(24) accumulated backwards, not H forward sensitivity passes.
///
/// V (default 0, the paper's cost) weighs the predicted variance alone: a state with no
/// reference, such as the attitude of gpmpc_translation's cascade model, can so be kept
/// where the model is sure of it without being pulled towards a value.

#include <span>
#include <vector>

#include "controllers/mpc/step_model.hpp"

namespace gpmpc::mpc {

/// Diagonal weights; every entry >= 0.
struct CostWeights {
  Vector state;         ///< diag Q, one per state
  Vector control;       ///< diag R, one per control
  Vector control_trim;  ///< u_trim, one per control (hover thrust for U1, 0 otherwise)
  Vector variance = {};  ///< diag V, on the variance only: one per state, or empty for none
};

class ExpectedCost {
 public:
  /// `model` must outlive this object. Throws bad_argument for sizes that do not match
  /// the model or a horizon below 1.
  ExpectedCost(const StepModel& model, CostWeights weights, int horizon);

  [[nodiscard]] int horizon() const noexcept { return horizon_; }
  [[nodiscard]] Eigen::Index state_size() const noexcept { return n_; }
  [[nodiscard]] Eigen::Index control_size() const noexcept { return m_; }
  /// H * m: the stacked controls [u_k; u_{k+1}; ...; u_{k+H-1}].
  [[nodiscard]] Eigen::Index decision_size() const noexcept { return horizon_ * m_; }

  /// The state at time k (covariance zero for a measured state).
  void set_initial_state(StateDistribution state);
  /// Row i is r_{k+i+1}, i = 0..H-1.
  void set_reference(Matrix reference);

  /// The expected cost of the stacked controls `u`; with a non-empty `gradient` (of
  /// size decision_size()) also dJ/du. Counts one evaluation.
  double evaluate(std::span<const double> u, std::span<double> gradient);

  /// The Gauss-Newton Hessian of the cost at the last evaluation's controls,
  /// 2 sum_i S_i^T Q S_i + 2 blkdiag(R), S_i = d mu_{k+i} / du from the step model's mean
  /// Jacobians (step_model.hpp) by forward recursion. It leaves out the curvature of
  /// tr(Q Sigma) and of the mean itself, so it is a model of the Hessian for a step, not
  /// the Hessian; positive semi-definite by construction. decision_size() square.
  [[nodiscard]] Matrix gauss_newton_hessian() const;

  /// The predicted distributions at k+1..k+H of the last evaluation.
  [[nodiscard]] const std::vector<StateDistribution>& trajectory() const noexcept { return trajectory_; }
  [[nodiscard]] long evaluations() const noexcept { return evaluations_; }
  void reset_evaluations() noexcept { evaluations_ = 0; }

 private:
  const StepModel& model_;
  CostWeights weights_;
  Vector trace_weight_;  ///< diag(Q + V), the weight of the predicted variance
  int horizon_;
  Eigen::Index n_, m_;
  StateDistribution initial_;
  Matrix reference_;
  std::vector<StateDistribution> trajectory_;
  std::vector<Vector> controls_;
  long evaluations_ = 0;
};

}  // namespace gpmpc::mpc
