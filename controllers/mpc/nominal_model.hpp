#pragma once
/// @file
/// The deterministic subsystem models of eqs. (5) and (7), as an MPC step model: the
/// nominal-MPC baseline, and the paper's data-collection controller. Conventions and
/// parameters are those of plant/quadrotor_model.hpp.
///
///  - translation, x = [x, x_dot, y, y_dot, z, z_dot], u = [U1, ux, uy]:
///      x_ddot = (ux U1 - Kt_x x_dot) / m,  y_ddot = (uy U1 - Kt_y y_dot) / m,
///      z_ddot = -g + (c U1 - Kt_z z_dot) / m,  c = cos(phi) cos(theta) = sqrt(1 - ux^2 - uy^2)
///    (the last identity follows from eq. (6) for |phi|, |theta| < pi/2, whatever psi);
///  - rotation, x = [phi, phi_dot, theta, theta_dot, psi, psi_dot], u = [U2, U3, U4]:
///      eq. (7) with drag and with the rotor gyroscopic term at its hover value
///      Omega_R = 0 (equal rotor speeds); the torques are l U2, l U3 and U4.
///
/// One sample is `substeps` classical RK4 steps over the period, with the control held.
/// The state stays deterministic: the model propagates a measured state (zero
/// covariance) and refuses any other.

#include "controllers/mpc/step_model.hpp"
#include "plant/quadrotor_model.hpp"

namespace gpmpc::mpc {

enum class Subsystem { translation, rotation };

class NominalStepModel final : public StepModel {
 public:
  /// Throws bad_argument for a non-positive period or substep count.
  NominalStepModel(Subsystem subsystem, plant::QuadrotorParameters parameters, double period_s, int substeps);

  [[nodiscard]] Eigen::Index state_size() const override { return 6; }
  [[nodiscard]] Eigen::Index control_size() const override { return 3; }
  [[nodiscard]] StateDistribution step(const StateDistribution& state, const Vector& control,
                                       Reverse reverse = Reverse::none) const override;
  [[nodiscard]] StepAdjoint step_vjp(const StateDistribution& state, const Vector& control,
                                     const Vector& next_mean_adjoint,
                                     const Matrix& next_covariance_adjoint) const override;
  void mean_jacobians(const StateDistribution& state, const Vector& control, Matrix& A, Matrix& B) const override;

  /// dx/dt of the subsystem, and its Jacobians when `dfdx` / `dfdu` are given.
  void derivative(const Vector& x, const Vector& u, Vector& f, Matrix* dfdx, Matrix* dfdu) const;

  /// One sample: x_{k+1}, with A = dx_{k+1}/dx_k and B = dx_{k+1}/du_k when asked.
  [[nodiscard]] Vector sample(const Vector& x, const Vector& u, Matrix* A, Matrix* B) const;

 private:
  Subsystem subsystem_;
  plant::QuadrotorParameters p_;
  double period_s_;
  int substeps_;
};

}  // namespace gpmpc::mpc
