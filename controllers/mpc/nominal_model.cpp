#include "controllers/mpc/nominal_model.hpp"

#include <cmath>

#include "components/error.hpp"

namespace gpmpc::mpc {

NominalStepModel::NominalStepModel(Subsystem subsystem, plant::QuadrotorParameters parameters, double period_s,
                                   int substeps)
    : subsystem_(subsystem), p_(parameters), period_s_(period_s), substeps_(substeps) {
  require(std::isfinite(period_s) && period_s > 0, ErrorCode::bad_argument,
          "nominal model: the sample period must be positive, got " + format_real(period_s));
  require(substeps >= 1, ErrorCode::bad_argument,
          "nominal model: at least one RK4 substep is needed, got " + std::to_string(substeps));
}

void NominalStepModel::derivative(const Vector& x, const Vector& u, Vector& f, Matrix* dfdx, Matrix* dfdu) const {
  f.resize(6);
  if (dfdx != nullptr) dfdx->setZero(6, 6);
  if (dfdu != nullptr) dfdu->setZero(6, 3);
  for (int i = 0; i < 3; ++i) {
    f(2 * i) = x(2 * i + 1);
    if (dfdx != nullptr) (*dfdx)(2 * i, 2 * i + 1) = 1;
  }
  if (subsystem_ == Subsystem::translation) {
    const double U1 = u(0), ux = u(1), uy = u(2), m = p_.m;
    // c = sqrt(1 - s), s = ux^2 + uy^2. The box bounds |ux|, |uy| <= sin(max_tilt) reach
    // past the disc that attitudes can give (s <= 1) in their corners, where a solver's
    // trial points land at high tilt. Beyond s0 (a tilt of 78 degrees, more than any
    // bound allows) c continues along its tangent in s, so cost and gradient stay finite
    // and smooth and the vertical thrust keeps falling: the solver turns back. (A clamp
    // at c = 0 made dc/du blow up there and the line searches fail.)
    constexpr double s0 = 0.96, c0 = 0.2;  // c0 = sqrt(1 - s0)
    const double s = ux * ux + uy * uy;
    const bool inside = s <= s0;
    const double c = inside ? std::sqrt(1.0 - s) : c0 - (s - s0) / (2 * c0);
    const double dc_ds_times_2 = inside ? -1.0 / c : -1.0 / c0;  // dc/dux = ux * this
    f(1) = (ux * U1 - p_.Kt[0] * x(1)) / m;
    f(3) = (uy * U1 - p_.Kt[1] * x(3)) / m;
    f(5) = -p_.g + (c * U1 - p_.Kt[2] * x(5)) / m;
    if (dfdx != nullptr) {
      (*dfdx)(1, 1) = -p_.Kt[0] / m;
      (*dfdx)(3, 3) = -p_.Kt[1] / m;
      (*dfdx)(5, 5) = -p_.Kt[2] / m;
    }
    if (dfdu != nullptr) {
      auto& B = *dfdu;
      B(1, 0) = ux / m;
      B(1, 1) = U1 / m;
      B(3, 0) = uy / m;
      B(3, 2) = U1 / m;
      B(5, 0) = c / m;
      B(5, 1) = dc_ds_times_2 * ux * U1 / m;
      B(5, 2) = dc_ds_times_2 * uy * U1 / m;
    }
    return;
  }
  const double phid = x(1), thetad = x(3), psid = x(5);
  const double a = (p_.Iyy - p_.Izz) / p_.Ixx, b = (p_.Izz - p_.Ixx) / p_.Iyy, c = (p_.Ixx - p_.Iyy) / p_.Izz;
  f(1) = thetad * psid * a + (p_.l * u(0) - p_.Kr[0] * phid) / p_.Ixx;
  f(3) = phid * psid * b + (p_.l * u(1) - p_.Kr[1] * thetad) / p_.Iyy;
  f(5) = phid * thetad * c + (u(2) - p_.Kr[2] * psid) / p_.Izz;
  if (dfdx != nullptr) {
    auto& A = *dfdx;
    A(1, 1) = -p_.Kr[0] / p_.Ixx;
    A(1, 3) = psid * a;
    A(1, 5) = thetad * a;
    A(3, 1) = psid * b;
    A(3, 3) = -p_.Kr[1] / p_.Iyy;
    A(3, 5) = phid * b;
    A(5, 1) = thetad * c;
    A(5, 3) = phid * c;
    A(5, 5) = -p_.Kr[2] / p_.Izz;
  }
  if (dfdu != nullptr) {
    (*dfdu)(1, 0) = p_.l / p_.Ixx;
    (*dfdu)(3, 1) = p_.l / p_.Iyy;
    (*dfdu)(5, 2) = 1 / p_.Izz;
  }
}

Vector NominalStepModel::sample(const Vector& x0, const Vector& u, Matrix* A, Matrix* B) const {
  const double h = period_s_ / substeps_;
  const bool sens = A != nullptr || B != nullptr;
  Vector x = x0;
  // Forward sensitivities S_x = dx/dx0 and S_u = dx/du through every RK4 stage.
  Matrix Sx = Matrix::Identity(6, 6), Su = Matrix::Zero(6, 3);
  Vector k[4];
  Matrix Jx, Ju, Kx[4], Ku[4];
  for (int s = 0; s < substeps_; ++s) {
    const double w[4] = {0, 0.5 * h, 0.5 * h, h};
    for (int i = 0; i < 4; ++i) {
      const Vector xi = i == 0 ? x : Vector(x + w[i] * k[i - 1]);
      derivative(xi, u, k[i], sens ? &Jx : nullptr, sens ? &Ju : nullptr);
      if (sens) {
        // d k_i = Jx (dx + w_i d k_{i-1}) + Ju du
        Kx[i] = i == 0 ? Matrix(Jx * Sx) : Matrix(Jx * (Sx + w[i] * Kx[i - 1]));
        Ku[i] = i == 0 ? Matrix(Jx * Su + Ju) : Matrix(Jx * (Su + w[i] * Ku[i - 1]) + Ju);
      }
    }
    x += h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3]);
    if (sens) {
      Sx += h / 6 * (Kx[0] + 2 * Kx[1] + 2 * Kx[2] + Kx[3]);
      Su += h / 6 * (Ku[0] + 2 * Ku[1] + 2 * Ku[2] + Ku[3]);
    }
  }
  if (A != nullptr) *A = Sx;
  if (B != nullptr) *B = Su;
  return x;
}

namespace {
void require_measured(const StateDistribution& state) {
  require(gp::is_measured(state), ErrorCode::bad_argument,
          "the nominal model is deterministic: it propagates a measured state (zero covariance) only");
}
}  // namespace

StateDistribution NominalStepModel::step(const StateDistribution& state, const Vector& control,
                                         Reverse /*reverse*/) const {
  require_measured(state);
  return {sample(state.mean, control, nullptr, nullptr), Matrix::Zero(6, 6)};
}

StepAdjoint NominalStepModel::step_vjp(const StateDistribution& state, const Vector& control,
                                       const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint) const {
  require_measured(state);
  Matrix A, B;
  (void)sample(state.mean, control, &A, &B);
  // The covariance stays zero whatever the state and control: its adjoint does not
  // reach them.
  return {A.transpose() * next_mean_adjoint, 0.5 * (next_covariance_adjoint + next_covariance_adjoint.transpose()),
          B.transpose() * next_mean_adjoint};
}

void NominalStepModel::mean_jacobians(const StateDistribution& state, const Vector& control, Matrix& A,
                                      Matrix& B) const {
  require_measured(state);
  (void)sample(state.mean, control, &A, &B);
}

}  // namespace gpmpc::mpc
