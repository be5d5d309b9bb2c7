#pragma once
/// @file
/// One sample of a subsystem's stochastic dynamics, as the MPC sees it: from the state
/// distribution N(mu_k, Sigma_k) and a deterministic control u_k to N(mu_{k+1},
/// Sigma_{k+1}), with its reverse-mode product for the gradient of the expected cost.
/// Plain C++ and Eigen: no component or FMI notions.

#include <optional>
#include <vector>

#include "controllers/gp/gp_model.hpp"

namespace gpmpc::mpc {

using gp::Matrix;
using gp::StateDistribution;
using gp::StepAdjoint;
using gp::Vector;

/// What follows a step at the same point: nothing, or step_vjp, with any covariance
/// adjoint or with a diagonal one (the horizon's last state, whose covariance adjoint is
/// the cost's diagonal Q alone). A model may keep what that step_vjp needs.
enum class Reverse : unsigned char { none, any, diagonal };

class StepModel {
 public:
  virtual ~StepModel() = default;
  [[nodiscard]] virtual Eigen::Index state_size() const = 0;
  [[nodiscard]] virtual Eigen::Index control_size() const = 0;
  /// The state distribution one sample later; `reverse`: what follows (a model may keep
  /// what it needs; it need not, and a step_vjp whose adjoint the hint did not foresee
  /// is still right).
  [[nodiscard]] virtual StateDistribution step(const StateDistribution& state, const Vector& control,
                                               Reverse reverse = Reverse::none) const = 0;
  /// From the adjoints of (mu_{k+1}, Sigma_{k+1}) to those of (mu_k, Sigma_k, u_k).
  [[nodiscard]] virtual StepAdjoint step_vjp(const StateDistribution& state, const Vector& control,
                                             const Vector& next_mean_adjoint,
                                             const Matrix& next_covariance_adjoint) const = 0;
  /// The mean's Jacobians, A = d mu_{k+1} / d mu_k and B = d mu_{k+1} / d u_k, for a
  /// Gauss-Newton model of the cost's curvature. Exact at Sigma = 0; a model may
  /// approximate them elsewhere (it only shapes the step, not the gradient). The
  /// default: one step_vjp per state, exact for every model.
  virtual void mean_jacobians(const StateDistribution& state, const Vector& control, Matrix& A, Matrix& B) const;
};

/// A GP dynamics model whose targets are the state differences over one sample and
/// whose inputs are the state and then the control; propagated in the chosen mode
/// (gp::propagate, with its deterministic path at Sigma = 0). The model must outlive
/// this object.
///
/// The model may read only some of the state (`state_inputs`: for each of its leading
/// inputs, which state it is), e.g. a translation model on velocities and controls,
/// since drag does not depend on where the vehicle is. The state it leaves out still
/// moves its mean and covariance. Its cross-covariance with the step follows from
/// Gaussianity (Stein's lemma): Cov[x, delta] = Sigma_{x,s} Sigma_{s,s}^-1 Cov[x_s, delta],
/// with s the states the model reads.
class GpStepModel final : public StepModel {
 public:
  GpStepModel(const gp::GpModel& model, gp::PropagationMode mode, bool with_noise);
  /// `state_inputs[j]`: the state index of the model's input j; the model's remaining
  /// inputs are the control. Throws bad_argument for an index out of range or repeated.
  GpStepModel(const gp::GpModel& model, gp::PropagationMode mode, bool with_noise,
              std::vector<Eigen::Index> state_inputs);
  [[nodiscard]] Eigen::Index state_size() const override { return state_size_; }
  [[nodiscard]] Eigen::Index control_size() const override { return control_size_; }
  /// At Sigma = 0 with a `reverse` to come, the deterministic prediction is made with
  /// its input Jacobians and kept for the step_vjp that follows (one per model: use one
  /// GpStepModel per thread); elsewhere the linearisation or exact mode's pair terms
  /// (gp::Linearisation; with Reverse::diagonal, the diagonal pairs' only).
  [[nodiscard]] StateDistribution step(const StateDistribution& state, const Vector& control,
                                       Reverse reverse = Reverse::none) const override;
  [[nodiscard]] StepAdjoint step_vjp(const StateDistribution& state, const Vector& control,
                                     const Vector& next_mean_adjoint,
                                     const Matrix& next_covariance_adjoint) const override;
  /// Those of the deterministic prediction at the mean: exact at Sigma = 0 (from the
  /// kept prediction when step was asked to keep it), the mean path's elsewhere.
  void mean_jacobians(const StateDistribution& state, const Vector& control, Matrix& A, Matrix& B) const override;

 private:
  struct Kept {
    Vector input;  ///< [x; u] of the kept prediction (empty: none)
    gp::GpModel::PointPrediction prediction;
  };
  /// The model's input at [x; u].
  [[nodiscard]] Vector model_input(const Vector& x, const Vector& u) const;
  /// A prediction's Jacobians, w.r.t. the model's inputs, as w.r.t. [x; u].
  [[nodiscard]] gp::GpModel::PointPrediction scattered(gp::GpModel::PointPrediction p) const;
  mutable Kept kept_;
  /// The forward passes of the current horizon (Sigma != 0; their linearisation or pair
  /// terms), in step order, each with its [x; u], for the reverse sweep that follows.
  struct KeptLinearisation {
    Vector input;
    gp::Linearisation linearisation;
    /// A model that reads part of the state: its input covariance and prediction.
    Matrix input_covariance;
    std::optional<gp::GaussianPrediction> prediction;
  };
  /// A new entry of kept_linear_ for a step at [x; u] followed by `reverse`.
  KeptLinearisation& keep_entry(const Vector& input, Reverse reverse) const;
  /// The entry kept at [x; u] (with `input_covariance`: one with a prediction at that
  /// input covariance), taken out of kept_linear_; nullopt when there is none. The
  /// reverse sweep meets the steps last first, so the search starts from the back.
  std::optional<KeptLinearisation> take_entry(const Vector& input, const Matrix* input_covariance = nullptr) const;
  /// `keep`: filled for partial_step_vjp.
  [[nodiscard]] StateDistribution partial_step(const StateDistribution& state, const Vector& control,
                                               KeptLinearisation* keep = nullptr) const;
  [[nodiscard]] StepAdjoint partial_step_vjp(const StateDistribution& state, const Vector& control,
                                             const Vector& next_mean_adjoint,
                                             const Matrix& next_covariance_adjoint) const;

  mutable std::vector<KeptLinearisation> kept_linear_;
  const gp::GpModel& model_;
  std::vector<Eigen::Index> state_inputs_;  ///< empty: the model reads the whole state
  gp::PropagationMode mode_;
  bool with_noise_;
  Eigen::Index state_size_;
  Eigen::Index control_size_;
};

}  // namespace gpmpc::mpc
