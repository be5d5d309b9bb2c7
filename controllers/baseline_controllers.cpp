#include "controllers/baseline_controllers.hpp"

#include <algorithm>
#include <cmath>

#include "components/error.hpp"

namespace gpmpc::controllers {

namespace {
constexpr const char* kAxes[3] = {"x", "y", "z"};
constexpr const char* kAngles[3] = {"phi", "theta", "psi"};

void require_positive(std::vector<ParameterProblem>& problems, const char* name, double v,
                      const char* what) {
  if (!(v > 0)) problems.push_back({name, std::string(what) + " must be positive, got " + format_real(v)});
}
void require_non_negative(std::vector<ParameterProblem>& problems, const char* name, double v,
                          const char* what) {
  if (v < 0) problems.push_back({name, std::string(what) + " must be >= 0, got " + format_real(v)});
}
}  // namespace

BaselineTranslation::BaselineTranslation(std::string instance_name)
    : Component(std::move(instance_name)) {
  using C = Causality;
  using V = Variability;
  declare("m", &m_, C::parameter, V::fixed, "kg", "vehicle mass assumed by the controller");
  declare("g", &g_, C::parameter, V::fixed, "m/s2", "gravity assumed by the controller");
  declare("Kt_x", &Kt_[0], C::parameter, V::fixed, "N.s/m", "drag compensated along x");
  declare("Kt_y", &Kt_[1], C::parameter, V::fixed, "N.s/m", "drag compensated along y");
  declare("Kt_z", &Kt_[2], C::parameter, V::fixed, "N.s/m", "drag compensated along z");
  declare("kp_xy", &kp_xy_, C::parameter, V::fixed, "1/s2", "horizontal position gain");
  declare("kd_xy", &kd_xy_, C::parameter, V::fixed, "1/s", "horizontal velocity gain");
  declare("kp_z", &kp_z_, C::parameter, V::fixed, "1/s2", "vertical position gain");
  declare("kd_z", &kd_z_, C::parameter, V::fixed, "1/s", "vertical velocity gain");
  declare("max_tilt", &max_tilt_, C::parameter, V::fixed, "rad", "largest commanded tilt");
  declare("U1_max", &U1_max_, C::parameter, V::fixed, "N", "largest commanded thrust");
  for (int i = 0; i < 3; ++i) {
    const std::string a = kAxes[i];
    declare(a, &p_[i], C::input, V::continuous, "m", "measured position " + a);
    declare(a + "_dot", &v_[i], C::input, V::continuous, "m/s", "measured velocity " + a);
  }
  for (int i = 0; i < 3; ++i) {
    const std::string a = kAxes[i];
    declare(a + "_ref", &p_ref_[i], C::input, V::continuous, "m", "position reference " + a);
    declare(a + "_dot_ref", &v_ref_[i], C::input, V::continuous, "m/s", "velocity reference " + a);
    declare(a + "_ddot_ref", &a_ref_[i], C::input, V::continuous, "m/s2",
            "acceleration reference " + a);
  }
  declare("psi_d", &psi_d_, C::input, V::continuous, "rad", "desired yaw used in the inversion");
  declare("U1", &U1_, C::output, V::discrete, "N", "thrust command");
  declare("phi_d", &phi_d_, C::output, V::discrete, "rad", "desired roll");
  declare("theta_d", &theta_d_, C::output, V::discrete, "rad", "desired pitch");
  declare("ux", &ux_, C::output, V::discrete, "", "intermediate control cos(phi)sin(theta)cos(psi)+sin(phi)sin(psi)");
  declare("uy", &uy_, C::output, V::discrete, "", "intermediate control cos(phi)sin(theta)sin(psi)-sin(phi)cos(psi)");
  // Declared after the outputs, so that the value references of the variables above
  // stay what they were before these inputs existed.
  for (int i = 0; i < 3; ++i) {
    const std::string a(1, "xyz"[i]);
    declare("a" + a + "_excitation", &a_excitation_[i], C::input, V::continuous, "m/s2",
            "excitation added to the commanded " + a + " acceleration (system identification; 0 in flight)");
  }
  for (const char* out : {"U1", "phi_d", "theta_d", "ux", "uy"}) {
    declare_dependencies(out, {"x", "x_dot", "y", "y_dot", "z", "z_dot", "x_ref", "x_dot_ref",
                               "x_ddot_ref", "y_ref", "y_dot_ref", "y_ddot_ref", "z_ref",
                               "z_dot_ref", "z_ddot_ref", "psi_d", "ax_excitation", "ay_excitation",
                               "az_excitation"});
  }
}

void BaselineTranslation::validate(std::vector<ParameterProblem>& problems) const {
  require_positive(problems, "m", m_, "mass [kg]");
  require_non_negative(problems, "g", g_, "gravity [m/s^2]");
  require_positive(problems, "U1_max", U1_max_, "thrust limit [N]");
  if (!(max_tilt_ > 0 && max_tilt_ < 1.5)) {
    problems.push_back({"max_tilt", "tilt limit must be in (0, 1.5) rad, got " + format_real(max_tilt_)});
  }
  require_non_negative(problems, "kp_xy", kp_xy_, "gain");
  require_non_negative(problems, "kd_xy", kd_xy_, "gain");
  require_non_negative(problems, "kp_z", kp_z_, "gain");
  require_non_negative(problems, "kd_z", kd_z_, "gain");
}

void BaselineTranslation::compute() {
  std::array<double, 3> a{};
  for (int i = 0; i < 3; ++i) {
    const double kp = i < 2 ? kp_xy_ : kp_z_;
    const double kd = i < 2 ? kd_xy_ : kd_z_;
    a[i] = a_ref_[i] + kp * (p_ref_[i] - p_[i]) + kd * (v_ref_[i] - v_[i]) + Kt_[i] * v_[i] / m_ +
           a_excitation_[i];
  }
  // Thrust vector; keep it pointing up (at least 10 % of hover thrust) and inside the
  // tilt cone |T_h| <= T_z tan(max_tilt).
  double Tz = std::max(m_ * (a[2] + g_), 0.1 * m_ * g_);
  double Tx = m_ * a[0], Ty = m_ * a[1];
  const double horizontal = std::hypot(Tx, Ty);
  const double horizontal_max = Tz * std::tan(max_tilt_);
  if (horizontal > horizontal_max) {
    Tx *= horizontal_max / horizontal;
    Ty *= horizontal_max / horizontal;
  }
  const double T = std::sqrt(Tx * Tx + Ty * Ty + Tz * Tz);
  ux_ = Tx / T;
  uy_ = Ty / T;
  const double s = std::sin(psi_d_), c = std::cos(psi_d_);
  phi_d_ = std::asin(std::clamp(ux_ * s - uy_ * c, -1.0, 1.0));
  theta_d_ = std::atan2(ux_ * c + uy_ * s, Tz / T);
  U1_ = std::min(T, U1_max_);
}

BaselineAttitude::BaselineAttitude(std::string instance_name) : Component(std::move(instance_name)) {
  using C = Causality;
  using V = Variability;
  declare("Ixx", &Ixx_, C::parameter, V::fixed, "kg.m2", "roll inertia assumed");
  declare("Iyy", &Iyy_, C::parameter, V::fixed, "kg.m2", "pitch inertia assumed");
  declare("Izz", &Izz_, C::parameter, V::fixed, "kg.m2", "yaw inertia assumed");
  declare("l", &l_, C::parameter, V::fixed, "m", "arm length assumed");
  declare("Kr_phi", &Kr_[0], C::parameter, V::fixed, "N.m.s", "roll drag compensated");
  declare("Kr_theta", &Kr_[1], C::parameter, V::fixed, "N.m.s", "pitch drag compensated");
  declare("Kr_psi", &Kr_[2], C::parameter, V::fixed, "N.m.s", "yaw drag compensated");
  declare("kp_att", &kp_att_, C::parameter, V::fixed, "1/s2", "roll/pitch angle gain");
  declare("kd_att", &kd_att_, C::parameter, V::fixed, "1/s", "roll/pitch rate gain");
  declare("kp_yaw", &kp_yaw_, C::parameter, V::fixed, "1/s2", "yaw angle gain");
  declare("kd_yaw", &kd_yaw_, C::parameter, V::fixed, "1/s", "yaw rate gain");
  for (int i = 0; i < 3; ++i) {
    const std::string a = kAngles[i];
    declare(a, &angle_[i], C::input, V::continuous, "rad", "measured " + a);
    declare(a + "_dot", &rate_[i], C::input, V::continuous, "rad/s", "measured " + a + " rate");
  }
  for (int i = 0; i < 3; ++i) {
    const std::string a = kAngles[i];
    declare(a + "_d", &desired_[i], C::input, V::continuous, "rad", "desired " + a);
  }
  declare("U2", &U2_, C::output, V::discrete, "N", "roll force command");
  declare("U3", &U3_, C::output, V::discrete, "N", "pitch force command");
  declare("U4", &U4_, C::output, V::discrete, "N.m", "yaw torque command");
  for (int i = 0; i < 3; ++i) {
    const std::string a = i == 0 ? "phi" : i == 1 ? "theta" : "psi";
    declare(a + "_ddot_excitation", &alpha_excitation_[i], C::input, V::continuous, "rad/s2",
            "excitation added to the commanded " + a + " acceleration (system identification; 0 in flight)");
  }
  for (const char* out : {"U2", "U3", "U4"}) {
    declare_dependencies(out, {"phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot", "phi_d",
                               "theta_d", "psi_d", "phi_ddot_excitation", "theta_ddot_excitation",
                               "psi_ddot_excitation"});
  }
}

void BaselineAttitude::validate(std::vector<ParameterProblem>& problems) const {
  require_positive(problems, "Ixx", Ixx_, "inertia [kg m^2]");
  require_positive(problems, "Iyy", Iyy_, "inertia [kg m^2]");
  require_positive(problems, "Izz", Izz_, "inertia [kg m^2]");
  require_positive(problems, "l", l_, "arm length [m]");
}

void BaselineAttitude::compute() {
  const double phi_dot = rate_[0], theta_dot = rate_[1], psi_dot = rate_[2];
  const double e_phi = desired_[0] - angle_[0];
  const double e_theta = desired_[1] - angle_[1];
  // Wrap the yaw error so that a reference across +-pi turns the short way.
  const double e_psi = std::remainder(desired_[2] - angle_[2], 2 * M_PI);
  U2_ = (Ixx_ * (kp_att_ * e_phi - kd_att_ * phi_dot + alpha_excitation_[0]) - theta_dot * psi_dot * (Iyy_ - Izz_) +
         Kr_[0] * phi_dot) / l_;
  U3_ = (Iyy_ * (kp_att_ * e_theta - kd_att_ * theta_dot + alpha_excitation_[1]) -
         phi_dot * psi_dot * (Izz_ - Ixx_) + Kr_[1] * theta_dot) / l_;
  U4_ = Izz_ * (kp_yaw_ * e_psi - kd_yaw_ * psi_dot + alpha_excitation_[2]) - phi_dot * theta_dot * (Ixx_ - Iyy_) +
        Kr_[2] * psi_dot;
}

}  // namespace gpmpc::controllers
