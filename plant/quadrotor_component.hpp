#pragma once
/// @file
/// The quadrotor plant as a co-simulation component (type "quadrotor"): the model of
/// quadrotor_model.hpp integrated by CVODE inside do_step.
///
/// Inputs are held over each communication step (zero-order hold). The commanded U is
/// turned into rotor speeds, clamped to [0, Omega_max]; the U those speeds give is what
/// acts, and is published as U*_applied (computed from the inputs at the start of the
/// step, like a discrete controller's output). The solver restarts whenever a held
/// input changes at a communication point, since the right-hand side jumps there.

#include <optional>
#include <string>

#include "components/component.hpp"
#include "plant/cvode_integrator.hpp"
#include "plant/quadrotor_model.hpp"

namespace gpmpc::plant {

class QuadrotorComponent final : public Component, private OdeSystem {
 public:
  explicit QuadrotorComponent(std::string instance_name);
  [[nodiscard]] std::string_view type_name() const override { return "quadrotor"; }
  [[nodiscard]] std::vector<Statistic> statistics() const override;
  /// A restored plant restarts its solver at the restored point, with the restart
  /// hint the original had there: identical to the original whenever the original
  /// restarted there too (whenever an input changed), else equal to the solver's
  /// tolerance. The solver statistics keep counting.
  [[nodiscard]] bool can_save_state() const override { return true; }
  /// Tolerance: the integrator's rtol; step: the 10 ms of the shipped scenarios.
  [[nodiscard]] DefaultExperiment default_experiment() const override {
    return {0.0, std::nullopt, rtol_, 0.01};
  }

 private:
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_enter_initialization() override;
  void on_exit_initialization() override;
  void on_do_step(double t, double h) override;
  void save_internal(StateWriter& out) const override;
  void restore_internal(StateReader& in, LifecycleState restored) override;

  void rhs(double t, const double* x, double* x_dot) override;
  [[nodiscard]] bool has_jacobian() const override { return true; }
  void jacobian(double t, const double* x, double* df_dx) override;

  IntegratorSettings integrator_settings() const;
  void apply_inputs();
  /// ux_, uy_ from the attitude in x_.
  void publish_thrust_direction();

  QuadrotorParameters p_;
  State x_start_{};
  // Adams by default: the plant is not stiff (its fastest mode, rotational drag
  // Kr/Ixx, is about 13 1/s against a 10 ms step), and BDF's dense LU costs ~3x more.
  std::string method_ = "adams";
  double rtol_ = 1e-6;
  double atol_ = 1e-6;  // rtol times the unit scale of every state (m, m/s, rad, rad/s)
  std::int32_t max_order_ = 0;  // 0: the method's own maximum (5 for BDF, 12 for Adams)
  double max_step_ = 0;
  std::int32_t max_num_steps_ = 5000;

  Controls command_{};     // inputs U1..U4
  Disturbance eps_{};      // inputs eps_*
  State x_{};              // outputs: the state
  RotorOutput rotors_{};   // what acts during the current step
  Controls applied_{};     // outputs U*_applied (copy of rotors_.applied)
  std::array<double, 4> Omega_{};
  double Omega_R_ = 0;
  bool saturated_ = false;
  double ux_ = 0, uy_ = 0;  // outputs: the thrust direction of the attitude x_ (eq. 6)

  Controls held_applied_{};
  Disturbance held_eps_{};
  bool solver_started_ = false;
  std::optional<CvodeIntegrator> integrator_;
};

}  // namespace gpmpc::plant
