#pragma once
/// @file
/// The reference generators: position, velocity and acceleration references along x, y,
/// z plus a yaw reference, all in the E-frame. A reference published after do_step(t, h)
/// is the value at t + h.
///
/// Preview. With the structural parameter `preview` = P > 0 (default 0) a reference also
/// publishes, for j = 1..P, x_ref_j, y_ref_j, z_ref_j and x_dot_ref_j, y_dot_ref_j,
/// z_dot_ref_j: the reference at t + j * preview_step, the next P samples of a
/// controller whose period is preview_step. An MPC of horizon H reads r_{k+1}..r_{k+H},
/// so it needs P >= H.

#include <array>
#include <string>
#include <vector>

#include "components/component.hpp"
#include "components/registry.hpp"

namespace gpmpc::controllers {

/// Position [m], velocity [m/s], acceleration [m/s^2] along x, y, z.
struct ReferenceSample {
  std::array<double, 3> position{};
  std::array<double, 3> velocity{};
  std::array<double, 3> acceleration{};
};

class PositionReference : public Component {
 public:
  /// Reads the structural parameter `preview` (0..1000).
  PositionReference(std::string instance_name, const StructuralValues& structural);

  [[nodiscard]] int preview() const noexcept { return static_cast<int>(preview_samples_.size()); }
  [[nodiscard]] std::string missing_variable_hint(std::string_view name) const override;

 protected:
  /// Declares the outputs, then `preview`, `preview_step` and the preview outputs: call
  /// at the end of the derived constructor, after its own parameters.
  void declare_reference_outputs(const std::string& psi_description);
  void validate(std::vector<ParameterProblem>& problems) const override;
  /// Sets the current outputs.
  void publish_current(const ReferenceSample& s, double psi);
  /// Sets preview sample j (1-based).
  void publish_preview(int j, const ReferenceSample& s);
  [[nodiscard]] double preview_step() const noexcept { return preview_step_s_; }

  std::array<double, 3> position_{};
  std::array<double, 3> velocity_{};
  std::array<double, 3> acceleration_{};
  double psi_ref_ = 0;  ///< yaw reference [rad]

 private:
  std::int32_t preview_parameter_;  ///< the declared parameter; must stay at preview()
  double preview_step_s_ = 0.01;
  /// Per preview sample: x, y, z, x_dot, y_dot, z_dot. Sized once, so the declared
  /// variables' storage never moves.
  std::vector<std::array<double, 6>> preview_samples_;
};

/// A reference that is a closed-form function of time: current value and preview are
/// sample(t) and sample(t + j T).
class FunctionReference : public PositionReference {
 public:
  using PositionReference::PositionReference;
  [[nodiscard]] bool can_save_state() const override { return true; }  // a function of t only

 protected:
  [[nodiscard]] virtual ReferenceSample sample(double t) const = 0;
  [[nodiscard]] virtual double yaw(double /*t*/) const { return 0; }

 private:
  void on_enter_initialization() override { publish(start_time()); }
  void on_do_step(double t, double h) override { publish(t + h); }
  void publish(double t);
};

/// A position step from `initial` to `final` at `step_time` (velocity and acceleration
/// references zero). With equal ends it is a hover set point.
class StepReference final : public FunctionReference {
 public:
  explicit StepReference(std::string instance_name, const StructuralValues& structural = {});
  [[nodiscard]] std::string_view type_name() const override { return "step_reference"; }

 private:
  [[nodiscard]] ReferenceSample sample(double t) const override;
  [[nodiscard]] double yaw(double /*t*/) const override { return psi_; }

  std::array<double, 3> initial_{0, 0, 1};
  std::array<double, 3> final_{0, 0, 1};
  double step_time_ = 1;
  double psi_ = 0;
};

/// The closed curves other learning-based quadrotor MPC work reports on, flown at a
/// top speed after a smooth start. The path parameter theta(t) accelerates uniformly
/// from rest over `ramp_time`, then runs at the rate that gives the top speed:
///  - circle:     (cx + R cos theta, cy + R sin theta, z0), speed R theta_dot;
///  - lemniscate: Gerono's figure-8 (cx + R sin theta, cy + R sin theta cos theta, z0),
///                fastest at the crossing, sqrt(2) R theta_dot;
///  - helix:      the circle climbing `climb` metres per turn, speed
///                theta_dot sqrt(R^2 + (climb / 2 pi)^2).
/// The curve starts at theta = 0: (cx + R, cy, z0) for the circle and helix, the
/// crossing (cx, cy, z0) for the lemniscate.
class CurveReference final : public FunctionReference {
 public:
  enum class Shape { circle, lemniscate, helix };
  CurveReference(Shape shape, std::string instance_name, const StructuralValues& structural = {});
  [[nodiscard]] std::string_view type_name() const override;

 private:
  void validate(std::vector<ParameterProblem>& problems) const override;
  [[nodiscard]] ReferenceSample sample(double t) const override;
  /// d|p|/dtheta at its largest: top speed = theta_dot * this.
  [[nodiscard]] double peak_path_speed() const;

  Shape shape_;
  double radius_m_ = 1;
  double height_m_ = 1;
  double speed_mps_ = 1;
  double ramp_time_s_ = 2;
  double climb_m_ = 0.5;  // per turn (helix)
  std::array<double, 2> centre_m_{0, 0};
};

}  // namespace gpmpc::controllers
