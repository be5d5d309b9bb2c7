#pragma once
/// @file
/// The baseline hierarchical controller of the paper's structure, as two discrete-time
/// components. Each samples its inputs at the start of its step and holds its outputs
/// over the step (its sample period is the period the scenario gives it).
///
///  - "baseline_translation": PD with acceleration feed-forward and drag compensation.
///    a = a_ref + kp (p_ref - p) + kd (v_ref - v) + Kt v / m; the thrust vector
///    T = m (a_x, a_y, a_z + g) is tilt-limited, U1 = |T|, and the intermediate controls
///    ux = T_x/|T|, uy = T_y/|T| are inverted with psi_d for the desired attitude:
///    phi_d = asin(ux sin psi_d - uy cos psi_d), theta_d = atan2(ux cos psi_d + uy sin psi_d, T_z/|T|).
///  - "baseline_attitude": PD on the Euler angles with the gyroscopic-coupling and drag
///    terms of the model cancelled, giving U2..U4.

#include <array>

#include "components/component.hpp"

namespace gpmpc::controllers {

class BaselineTranslation final : public Component {
 public:
  explicit BaselineTranslation(std::string instance_name);
  [[nodiscard]] std::string_view type_name() const override { return "baseline_translation"; }
  /// Memoryless: its variables are its whole state.
  [[nodiscard]] bool can_save_state() const override { return true; }

 private:
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_exit_initialization() override { compute(); }
  void on_do_step(double /*t*/, double /*h*/) override { compute(); }
  void compute();

  // parameters
  double m_ = 0.65;                       // [kg]
  double g_ = 9.81;                       // [m/s^2]
  std::array<double, 3> Kt_{0.1, 0.1, 0.1};  // [N s/m]
  double kp_xy_ = 6.25, kd_xy_ = 5.0;     // [1/s^2], [1/s]
  double kp_z_ = 9.0, kd_z_ = 6.0;        // [1/s^2], [1/s]
  double max_tilt_ = 0.5;                 // [rad]
  double U1_max_ = 25.0;                  // [N]
  // inputs
  std::array<double, 3> p_{}, v_{};       // measured position [m], velocity [m/s]
  std::array<double, 3> p_ref_{}, v_ref_{}, a_ref_{};
  std::array<double, 3> a_excitation_{};  // added to the commanded acceleration [m/s^2]
  double psi_d_ = 0;                      // [rad]
  // outputs
  double U1_ = 0, phi_d_ = 0, theta_d_ = 0, ux_ = 0, uy_ = 0;
};

class BaselineAttitude final : public Component {
 public:
  explicit BaselineAttitude(std::string instance_name);
  [[nodiscard]] std::string_view type_name() const override { return "baseline_attitude"; }
  /// Memoryless: its variables are its whole state.
  [[nodiscard]] bool can_save_state() const override { return true; }

 private:
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_exit_initialization() override { compute(); }
  void on_do_step(double /*t*/, double /*h*/) override { compute(); }
  void compute();

  // parameters
  double Ixx_ = 7.5e-3, Iyy_ = 7.5e-3, Izz_ = 1.3e-2;  // [kg m^2]
  double l_ = 0.23;                                    // [m]
  std::array<double, 3> Kr_{0.1, 0.1, 0.1};            // [N m s]
  double kp_att_ = 225.0, kd_att_ = 27.0;              // roll/pitch [1/s^2], [1/s]
  double kp_yaw_ = 64.0, kd_yaw_ = 16.0;               // yaw [1/s^2], [1/s]
  // inputs: angles [rad] and rates [rad/s], desired angles [rad]
  std::array<double, 3> angle_{}, rate_{}, desired_{};
  std::array<double, 3> alpha_excitation_{};  // added to the commanded angular acceleration [rad/s^2]
  // outputs
  double U2_ = 0, U3_ = 0, U4_ = 0;
};

}  // namespace gpmpc::controllers
