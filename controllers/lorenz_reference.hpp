#pragma once
/// @file
/// Lorenz-attractor position reference (type "lorenz_reference").
///
/// The Lorenz system dX/dtau = (sigma(Y - X), X(rho - Z) - Y, XY - beta Z) is integrated
/// by CVODE (Adams, rtol 1e-10) in its own dimensionless time tau, from X(0) = X0; the
/// first `transient` units of tau are discarded so that the reference starts on the
/// attractor. The reference is
///     p_ref(t) = p0 + s (X(tau) - c),   tau = transient + (t - t0) / alpha,
/// with velocity s/alpha * f(X) and acceleration s/alpha^2 * (df/dX) f(X), exact for the
/// integrated X. The defaults keep the speed below about 1 m/s.
///
/// Preview (P > 0): CVODE runs P samples ahead of the current time and the samples
/// in between are kept, so the reference must step every preview_step (its `period`
/// in the scenario, or the communication step); a step of another size is an error.
/// CVODE's steps do not depend on where it is sampled, so the current outputs are the
/// same with or without preview.

#include <array>
#include <deque>
#include <optional>

#include "controllers/position_reference.hpp"
#include "plant/cvode_integrator.hpp"

namespace gpmpc::controllers {

class LorenzReference final : public PositionReference, private plant::OdeSystem {
 public:
  explicit LorenzReference(std::string instance_name, const StructuralValues& structural = {});
  [[nodiscard]] std::string_view type_name() const override { return "lorenz_reference"; }
  [[nodiscard]] std::vector<Statistic> statistics() const override;

 private:
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_enter_initialization() override;
  void on_do_step(double t, double h) override;
  void rhs(double t, const double* x, double* x_dot) override;
  /// dX/dtau of the Lorenz system.
  [[nodiscard]] std::array<double, 3> field(const double* X) const;
  void publish();
  [[nodiscard]] ReferenceSample sample_of(const std::array<double, 3>& X) const;
  [[nodiscard]] double lorenz_time(double t) const { return transient_ + (t - start_time()) / alpha_s_; }

  double sigma_ = 10;
  double rho_ = 28;
  double beta_ = 8.0 / 3.0;
  std::array<double, 3> X0_{1, 1, 1};
  double transient_ = 10;  // tau units
  double scale_m_ = 0.05;
  double alpha_s_ = 20;
  std::array<double, 3> centre_{0, 0, 25};
  std::array<double, 3> offset_m_{0, 0, 2};
  double rtol_ = 1e-10;

  std::array<double, 3> X_{};
  std::optional<plant::CvodeIntegrator> integrator_;
  std::deque<std::array<double, 3>> ahead_;  ///< X at the next P preview samples
  std::int64_t next_sample_ = 0;             ///< preview-grid index of the next sample to compute
};

}  // namespace gpmpc::controllers
