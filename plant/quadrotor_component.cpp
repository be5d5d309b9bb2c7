#include "plant/quadrotor_component.hpp"

#include <cmath>

#include "components/error.hpp"
#include "components/state_bytes.hpp"

namespace gpmpc::plant {

namespace {
constexpr const char* kStateNames[kStateSize] = {"x",     "x_dot",     "y",   "y_dot",
                                                 "z",     "z_dot",     "phi", "phi_dot",
                                                 "theta", "theta_dot", "psi", "psi_dot"};
constexpr const char* kStateUnits[kStateSize] = {"m",   "m/s",   "m",   "m/s",   "m",   "m/s",
                                                 "rad", "rad/s", "rad", "rad/s", "rad", "rad/s"};
constexpr const char* kStateText[kStateSize] = {
    "E-frame position x",      "E-frame velocity along x", "E-frame position y",
    "E-frame velocity along y", "E-frame position z (up)",  "E-frame velocity along z",
    "roll angle",              "roll rate",                "pitch angle",
    "pitch rate",              "yaw angle",                "yaw rate"};
}  // namespace

QuadrotorComponent::QuadrotorComponent(std::string instance_name)
    : Component(std::move(instance_name)) {
  using C = Causality;
  using V = Variability;
  declare("m", &p_.m, C::parameter, V::fixed, "kg", "mass");
  declare("g", &p_.g, C::parameter, V::fixed, "m/s2", "gravitational acceleration");
  declare("Ixx", &p_.Ixx, C::parameter, V::fixed, "kg.m2", "roll moment of inertia");
  declare("Iyy", &p_.Iyy, C::parameter, V::fixed, "kg.m2", "pitch moment of inertia");
  declare("Izz", &p_.Izz, C::parameter, V::fixed, "kg.m2", "yaw moment of inertia");
  declare("l", &p_.l, C::parameter, V::fixed, "m", "arm length, centre to rotor axis");
  declare("Jr", &p_.Jr, C::parameter, V::fixed, "kg.m2", "rotor moment of inertia");
  declare("b", &p_.b, C::parameter, V::fixed, "N.s2", "rotor thrust factor");
  declare("d", &p_.d, C::parameter, V::fixed, "N.m.s2", "rotor drag-torque factor");
  declare("Omega_max", &p_.Omega_max, C::parameter, V::fixed, "rad/s", "maximum rotor speed");
  declare("Kt_x", &p_.Kt[0], C::parameter, V::fixed, "N.s/m", "translational drag along x");
  declare("Kt_y", &p_.Kt[1], C::parameter, V::fixed, "N.s/m", "translational drag along y");
  declare("Kt_z", &p_.Kt[2], C::parameter, V::fixed, "N.s/m", "translational drag along z");
  declare("Kr_phi", &p_.Kr[0], C::parameter, V::fixed, "N.m.s", "rotational drag in roll");
  declare("Kr_theta", &p_.Kr[1], C::parameter, V::fixed, "N.m.s", "rotational drag in pitch");
  declare("Kr_psi", &p_.Kr[2], C::parameter, V::fixed, "N.m.s", "rotational drag in yaw");
  for (int i = 0; i < kStateSize; ++i) {
    declare(std::string(kStateNames[i]) + "_start", &x_start_[i], C::parameter, V::fixed,
            kStateUnits[i], std::string("initial ") + kStateText[i]);
  }
  declare("solver", &method_, C::parameter, V::fixed,
          "CVODE method: bdf (Newton, dense LU, analytic Jacobian) or adams (fixed point)");
  declare("rtol", &rtol_, C::parameter, V::fixed, "", "CVODE relative tolerance");
  declare("atol", &atol_, C::parameter, V::fixed, "", "CVODE absolute tolerance (state units)");
  declare("max_order", &max_order_, C::parameter, V::fixed,
          "CVODE maximum order: 1..5 for bdf, 1..12 for adams, 0 for the method's maximum");
  declare("max_step", &max_step_, C::parameter, V::fixed, "s",
          "CVODE maximum internal step; 0 for no limit");
  declare("max_num_steps", &max_num_steps_, C::parameter, V::fixed,
          "CVODE maximum internal steps per communication step");

  declare("U1", &command_[0], C::input, V::continuous, "N", "commanded total thrust");
  declare("U2", &command_[1], C::input, V::continuous, "N", "commanded roll force b(w4-w2)");
  declare("U3", &command_[2], C::input, V::continuous, "N", "commanded pitch force b(w3-w1)");
  declare("U4", &command_[3], C::input, V::continuous, "N.m", "commanded yaw torque");
  declare("eps_x", &eps_[0], C::input, V::continuous, "m/s2", "disturbance acceleration along x");
  declare("eps_y", &eps_[1], C::input, V::continuous, "m/s2", "disturbance acceleration along y");
  declare("eps_z", &eps_[2], C::input, V::continuous, "m/s2", "disturbance acceleration along z");
  declare("eps_phi", &eps_[3], C::input, V::continuous, "rad/s2", "disturbance roll acceleration");
  declare("eps_theta", &eps_[4], C::input, V::continuous, "rad/s2", "disturbance pitch acceleration");
  declare("eps_psi", &eps_[5], C::input, V::continuous, "rad/s2", "disturbance yaw acceleration");

  for (int i = 0; i < kStateSize; ++i) {
    declare(kStateNames[i], &x_[i], C::output, V::continuous, kStateUnits[i], kStateText[i]);
  }
  declare("U1_applied", &applied_[0], C::output, V::discrete, "N", "thrust the rotors deliver");
  declare("U2_applied", &applied_[1], C::output, V::discrete, "N", "roll force the rotors deliver");
  declare("U3_applied", &applied_[2], C::output, V::discrete, "N", "pitch force the rotors deliver");
  declare("U4_applied", &applied_[3], C::output, V::discrete, "N.m", "yaw torque the rotors deliver");
  for (int i = 0; i < 4; ++i) {
    declare("Omega" + std::to_string(i + 1), &Omega_[i], C::output, V::discrete, "rad/s",
            "speed of rotor " + std::to_string(i + 1));
  }
  declare("Omega_R", &Omega_R_, C::output, V::discrete, "rad/s", "-Omega1+Omega2-Omega3+Omega4");
  declare("saturated", &saturated_, C::output, V::discrete,
          "true when a rotor speed was clamped to [0, Omega_max] in this step");
  // Declared last, so that the value references above stay what they were before.
  declare("ux", &ux_, C::output, V::continuous, "",
          "horizontal thrust direction of the attitude, cos(phi)sin(theta)cos(psi)+sin(phi)sin(psi) (eq. 6)");
  declare("uy", &uy_, C::output, V::continuous, "",
          "horizontal thrust direction of the attitude, cos(phi)sin(theta)sin(psi)-sin(phi)cos(psi) (eq. 6)");
  for (const char* out : {"U1_applied", "U2_applied", "U3_applied", "U4_applied", "Omega1",
                          "Omega2", "Omega3", "Omega4", "Omega_R", "saturated"}) {
    declare_dependencies(out, {"U1", "U2", "U3", "U4"});
  }
}

void QuadrotorComponent::validate(std::vector<ParameterProblem>& problems) const {
  auto positive = [&](const char* name, double v, const char* what) {
    if (!(v > 0)) problems.push_back({name, what + std::string(" must be positive, got ") + format_real(v)});
  };
  auto non_negative = [&](const char* name, double v, const char* what) {
    if (v < 0) problems.push_back({name, what + std::string(" must be >= 0, got ") + format_real(v)});
  };
  positive("m", p_.m, "mass [kg]");
  positive("Ixx", p_.Ixx, "inertia [kg m^2]");
  positive("Iyy", p_.Iyy, "inertia [kg m^2]");
  positive("Izz", p_.Izz, "inertia [kg m^2]");
  positive("l", p_.l, "arm length [m]");
  positive("b", p_.b, "thrust factor [N s^2]");
  positive("d", p_.d, "drag-torque factor [N m s^2]");
  positive("Omega_max", p_.Omega_max, "maximum rotor speed [rad/s]");
  non_negative("g", p_.g, "gravity [m/s^2]");
  non_negative("Jr", p_.Jr, "rotor inertia [kg m^2]");
  non_negative("Kt_x", p_.Kt[0], "drag coefficient");
  non_negative("Kt_y", p_.Kt[1], "drag coefficient");
  non_negative("Kt_z", p_.Kt[2], "drag coefficient");
  non_negative("Kr_phi", p_.Kr[0], "drag coefficient");
  non_negative("Kr_theta", p_.Kr[1], "drag coefficient");
  non_negative("Kr_psi", p_.Kr[2], "drag coefficient");
  positive("rtol", rtol_, "relative tolerance");
  positive("atol", atol_, "absolute tolerance");
  non_negative("max_step", max_step_, "maximum step [s]");
  if (method_ != "bdf" && method_ != "adams") {
    problems.push_back({"solver", "'" + method_ + "' is not a CVODE method; valid methods are: bdf, adams"});
  } else {
    const int limit = method_ == "bdf" ? 5 : 12;
    if (max_order_ < 0 || max_order_ > limit) {
      problems.push_back({"max_order", "order " + std::to_string(max_order_) + " is out of range 0.." +
                                           std::to_string(limit) + " for " + method_});
    }
  }
  if (max_num_steps_ < 1) {
    problems.push_back({"max_num_steps", "must be at least 1, got " + std::to_string(max_num_steps_)});
  }
}

IntegratorSettings QuadrotorComponent::integrator_settings() const {
  IntegratorSettings s;
  s.method = CvodeIntegrator::parse_method(method_);
  s.rtol = rtol_;
  s.atol = atol_;
  s.max_order = max_order_ != 0 ? max_order_ : (s.method == IntegrationMethod::bdf ? 5 : 12);
  s.max_step = max_step_;
  s.max_num_steps = max_num_steps_;
  return s;
}

void QuadrotorComponent::apply_inputs() {
  rotors_ = allocate_rotors(p_, command_);
  applied_ = rotors_.applied;
  Omega_ = rotors_.Omega;
  Omega_R_ = rotors_.Omega_R;
  saturated_ = rotors_.saturated;
}

void QuadrotorComponent::publish_thrust_direction() {
  const double cphi = std::cos(x_[kPhi]), sphi = std::sin(x_[kPhi]);
  const double stheta = std::sin(x_[kTheta]);
  const double cpsi = std::cos(x_[kPsi]), spsi = std::sin(x_[kPsi]);
  ux_ = cphi * stheta * cpsi + sphi * spsi;
  uy_ = cphi * stheta * spsi - sphi * cpsi;
}

void QuadrotorComponent::on_enter_initialization() {
  x_ = x_start_;
  publish_thrust_direction();
  integrator_.emplace(static_cast<OdeSystem&>(*this), std::size_t{kStateSize}, integrator_settings(),
                      instance_name());
  solver_started_ = false;
}

void QuadrotorComponent::on_exit_initialization() { apply_inputs(); }

void QuadrotorComponent::on_do_step(double t, double h) {
  apply_inputs();
  // The held inputs make the right-hand side jump at t; CVODE's history is only valid
  // while they stay the same.
  if (!solver_started_ || rotors_.applied != held_applied_ || eps_ != held_eps_) {
    integrator_->reset(t, x_);
    held_applied_ = rotors_.applied;
    held_eps_ = eps_;
    solver_started_ = true;
  }
  integrator_->advance(t + h, x_);
  publish_thrust_direction();
}

void QuadrotorComponent::rhs(double /*t*/, const double* x, double* x_dot) {
  quadrotor_rhs(p_, x, rotors_.applied, rotors_.Omega_R, eps_, x_dot);
}

void QuadrotorComponent::jacobian(double /*t*/, const double* x, double* df_dx) {
  quadrotor_jacobian(p_, x, rotors_.applied, rotors_.Omega_R, df_dx);
}

std::vector<Statistic> QuadrotorComponent::statistics() const {
  if (!integrator_) return {};
  const auto s = integrator_->statistics();
  return {{"cvode_steps", static_cast<double>(s.steps)},
          {"rhs_evaluations", static_cast<double>(s.rhs_evaluations)},
          {"error_test_failures", static_cast<double>(s.error_test_failures)},
          {"nonlinear_iterations", static_cast<double>(s.nonlinear_iterations)},
          {"jacobian_evaluations", static_cast<double>(s.jacobian_evaluations)},
          {"solver_restarts", static_cast<double>(s.resets)}};
}

void QuadrotorComponent::save_internal(StateWriter& out) const {
  // Field by field: a struct's padding bytes would make the state differ from save to save.
  out.pod(rotors_.Omega);
  out.pod(rotors_.applied);
  out.pod(rotors_.Omega_R);
  out.pod(rotors_.saturated);
  out.pod(held_applied_);
  out.pod(held_eps_);
  out.pod(integrator_.has_value());
  if (integrator_) {
    const auto hint = integrator_->restart_hint();
    out.pod(hint.first_step);
    out.pod(hint.error_test_failures);
    out.pod(hint.last_interval);
  }
}

void QuadrotorComponent::restore_internal(StateReader& in, LifecycleState restored) {
  RotorOutput rotors;
  rotors.Omega = in.pod<decltype(rotors.Omega)>();
  rotors.applied = in.pod<Controls>();
  rotors.Omega_R = in.pod<double>();
  rotors.saturated = in.pod<bool>();
  const auto held_applied = in.pod<Controls>();
  const auto held_eps = in.pod<Disturbance>();
  std::optional<CvodeIntegrator::RestartHint> hint;
  if (in.pod<bool>()) {
    CvodeIntegrator::RestartHint h;
    h.first_step = in.pod<double>();
    h.error_test_failures = in.pod<long>();
    h.last_interval = in.pod<double>();
    hint = h;
  }
  in.expect_end();
  if (!hint && past_instantiation(restored)) in.fail("an initialised plant's state without its solver's");
  if (hint && !integrator_) in.fail("a running plant's state needs an initialised plant to restore into");
  rotors_ = rotors;
  held_applied_ = held_applied;
  held_eps_ = held_eps;
  // CVODE's history belongs to wherever the solver went after the save: restart.
  solver_started_ = false;
  if (integrator_ && hint) integrator_->set_restart_hint(*hint);
}

}  // namespace gpmpc::plant
