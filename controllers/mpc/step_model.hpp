#pragma once
/// @file
/// One sample of a subsystem's stochastic dynamics, as the MPC sees it: from the state
/// distribution N(mu_k, Sigma_k) and a deterministic control u_k to N(mu_{k+1},
/// Sigma_{k+1}), with its reverse-mode product for the gradient of the expected cost.
/// Plain C++ and Eigen: no component or FMI notions.

#include "controllers/gp/gp_model.hpp"

namespace gpmpc::mpc {

using gp::Matrix;
using gp::StateDistribution;
using gp::StepAdjoint;
using gp::Vector;

class StepModel {
 public:
  virtual ~StepModel() = default;
  [[nodiscard]] virtual Eigen::Index state_size() const = 0;
  [[nodiscard]] virtual Eigen::Index control_size() const = 0;
  /// The state distribution one sample later. `will_differentiate`: step_vjp at this
  /// same point follows, so a model may keep what it needs (it need not).
  [[nodiscard]] virtual StateDistribution step(const StateDistribution& state, const Vector& control,
                                               bool will_differentiate = false) const = 0;
  /// From the adjoints of (mu_{k+1}, Sigma_{k+1}) to those of (mu_k, Sigma_k, u_k).
  [[nodiscard]] virtual StepAdjoint step_vjp(const StateDistribution& state, const Vector& control,
                                             const Vector& next_mean_adjoint,
                                             const Matrix& next_covariance_adjoint) const = 0;
};

/// A GP dynamics model whose first inputs are the state, in the order of its targets
/// (the state differences over one sample), and whose remaining inputs are the control;
/// propagated in the chosen mode (gp::propagate, with its deterministic path at
/// Sigma = 0). The model must outlive this object.
class GpStepModel final : public StepModel {
 public:
  GpStepModel(const gp::GpModel& model, gp::PropagationMode mode, bool with_noise);
  [[nodiscard]] Eigen::Index state_size() const override { return state_size_; }
  [[nodiscard]] Eigen::Index control_size() const override { return control_size_; }
  /// At Sigma = 0 with `will_differentiate`, the deterministic prediction is made with
  /// its input Jacobians and kept for the step_vjp that follows (one per model: use one
  /// GpStepModel per thread).
  [[nodiscard]] StateDistribution step(const StateDistribution& state, const Vector& control,
                                       bool will_differentiate = false) const override;
  [[nodiscard]] StepAdjoint step_vjp(const StateDistribution& state, const Vector& control,
                                     const Vector& next_mean_adjoint,
                                     const Matrix& next_covariance_adjoint) const override;

 private:
  struct Kept {
    Vector input;  ///< [x; u] of the kept prediction (empty: none)
    gp::GpModel::PointPrediction prediction;
  };
  mutable Kept kept_;
  const gp::GpModel& model_;
  gp::PropagationMode mode_;
  bool with_noise_;
  Eigen::Index state_size_;
  Eigen::Index control_size_;
};

}  // namespace gpmpc::mpc
