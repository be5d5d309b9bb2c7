#include "controllers/position_reference.hpp"

#include <charconv>
#include <cmath>
#include <numbers>

#include "components/error.hpp"

namespace gpmpc::controllers {

namespace {
constexpr const char* kAxes[3] = {"x", "y", "z"};
constexpr std::int32_t kMaxPreview = 1000;

/// The preview index of a preview output name ("x_ref_12" -> 12), or 0.
int preview_index(std::string_view name) {
  for (const char* a : kAxes) {
    for (const std::string& stem : {std::string(a) + "_ref_", std::string(a) + "_dot_ref_"}) {
      if (name.substr(0, stem.size()) != stem) continue;
      int j = 0;
      const auto rest = name.substr(stem.size());
      const auto r = std::from_chars(rest.data(), rest.data() + rest.size(), j);
      if (r.ec == std::errc{} && r.ptr == rest.data() + rest.size() && j > 0) return j;
    }
  }
  return 0;
}
}  // namespace

PositionReference::PositionReference(std::string instance_name, const StructuralValues& structural)
    : Component(std::move(instance_name)),
      preview_parameter_(structural_integer(structural, "preview", 0, 0, kMaxPreview)) {
  preview_samples_.resize(static_cast<std::size_t>(preview_parameter_));
}

void PositionReference::declare_reference_outputs(const std::string& psi_description) {
  using C = Causality;
  using V = Variability;
  for (int i = 0; i < 3; ++i) {
    const std::string a = kAxes[i];
    declare(a + "_ref", &position_[i], C::output, V::continuous, "m", "position reference " + a);
    declare(a + "_dot_ref", &velocity_[i], C::output, V::continuous, "m/s", "velocity reference " + a);
    declare(a + "_ddot_ref", &acceleration_[i], C::output, V::continuous, "m/s2", "acceleration reference " + a);
  }
  declare("psi_ref", &psi_ref_, C::output, V::continuous, "rad", psi_description);
  declare("preview", &preview_parameter_, C::parameter, V::fixed,
          "structural: number of preview samples P (outputs *_ref_1 .. *_ref_P)");
  declare("preview_step", &preview_step_s_, C::parameter, V::fixed, "s",
          "spacing of the preview samples (the controller's period)");
  for (std::size_t j = 0; j < preview_samples_.size(); ++j) {
    const std::string k = std::to_string(j + 1);
    const std::string when = " at t + " + k + " preview steps";
    for (int i = 0; i < 3; ++i) {
      const std::string a = kAxes[i];
      declare(a + "_ref_" + k, &preview_samples_[j][static_cast<std::size_t>(i)], C::output, V::continuous, "m",
              "position reference " + a + when);
    }
    for (int i = 0; i < 3; ++i) {
      const std::string a = kAxes[i];
      declare(a + "_dot_ref_" + k, &preview_samples_[j][static_cast<std::size_t>(3 + i)], C::output,
              V::continuous, "m/s", "velocity reference " + a + when);
    }
  }
}

void PositionReference::validate(std::vector<ParameterProblem>& problems) const {
  if (preview_parameter_ != preview()) {
    problems.push_back({"preview", "is structural: it was " + std::to_string(preview()) +
                                       " when the component was made and cannot change to " +
                                       std::to_string(preview_parameter_)});
  }
  if (!(preview_step_s_ > 0) || !std::isfinite(preview_step_s_)) {
    problems.push_back({"preview_step", "must be a positive time [s], got " + format_real(preview_step_s_)});
  }
}

std::string PositionReference::missing_variable_hint(std::string_view name) const {
  const int j = preview_index(name);
  if (j == 0 || j <= preview()) return {};
  return instance_name() + " previews " + std::to_string(preview()) + " samples: set its parameter preview to at least " +
         std::to_string(j) + " (an MPC of horizon H needs preview >= H)";
}

void PositionReference::publish_current(const ReferenceSample& s, double psi) {
  position_ = s.position;
  velocity_ = s.velocity;
  acceleration_ = s.acceleration;
  psi_ref_ = psi;
}

void PositionReference::publish_preview(int j, const ReferenceSample& s) {
  auto& p = preview_samples_[static_cast<std::size_t>(j - 1)];
  for (std::size_t i = 0; i < 3; ++i) {
    p[i] = s.position[i];
    p[3 + i] = s.velocity[i];
  }
}

void FunctionReference::publish(double t) {
  // On the preview grid, times are t0 + k T from the integer k, so that preview sample j
  // published now is, to the bit, the value published j samples later.
  const double T = preview_step();
  const double k = std::round((t - start_time()) / T);
  const bool on_grid = std::abs((t - start_time()) / T - k) < 1e-9;
  const double now = on_grid ? start_time() + k * T : t;
  publish_current(sample(now), yaw(now));
  for (int j = 1; j <= preview(); ++j) {
    const double when = on_grid ? start_time() + (k + j) * T : t + j * T;
    publish_preview(j, sample(when));
  }
}

// --- step ---------------------------------------------------------------------------------

StepReference::StepReference(std::string instance_name, const StructuralValues& structural)
    : FunctionReference(std::move(instance_name), structural) {
  using C = Causality;
  using V = Variability;
  for (int i = 0; i < 3; ++i) {
    declare(std::string(kAxes[i]) + "_initial", &initial_[i], C::parameter, V::fixed, "m",
            std::string("position ") + kAxes[i] + " before the step");
  }
  for (int i = 0; i < 3; ++i) {
    declare(std::string(kAxes[i]) + "_final", &final_[i], C::parameter, V::fixed, "m",
            std::string("position ") + kAxes[i] + " from the step on");
  }
  declare("step_time", &step_time_, C::parameter, V::fixed, "s", "time of the step");
  declare("psi", &psi_, C::parameter, V::fixed, "rad", "yaw reference");
  declare_reference_outputs("yaw reference");
}

ReferenceSample StepReference::sample(double t) const {
  ReferenceSample s;
  s.position = t >= step_time_ ? final_ : initial_;
  return s;
}

// --- curves -------------------------------------------------------------------------------

CurveReference::CurveReference(Shape shape, std::string instance_name, const StructuralValues& structural)
    : FunctionReference(std::move(instance_name), structural), shape_(shape) {
  using C = Causality;
  using V = Variability;
  declare("radius", &radius_m_, C::parameter, V::fixed, "m",
          shape == Shape::lemniscate ? "half width R of the figure-8 (it is R wide by R/2 deep each way)"
                                     : "radius of the circle");
  declare("height", &height_m_, C::parameter, V::fixed, "m",
          shape == Shape::helix ? "altitude at the start" : "altitude of the curve");
  declare("speed", &speed_mps_, C::parameter, V::fixed, "m/s", "top speed along the curve, after the ramp");
  declare("ramp_time", &ramp_time_s_, C::parameter, V::fixed, "s",
          "time to reach the top rate from rest (0: at once)");
  declare("climb", &climb_m_, C::parameter, V::fixed, "m", "height gained per turn (helix only)");
  declare("cx", &centre_m_[0], C::parameter, V::fixed, "m", "centre x");
  declare("cy", &centre_m_[1], C::parameter, V::fixed, "m", "centre y");
  declare_reference_outputs("yaw reference (0)");
}

std::string_view CurveReference::type_name() const {
  switch (shape_) {
    case Shape::circle: return "circle_reference";
    case Shape::lemniscate: return "lemniscate_reference";
    case Shape::helix: return "helix_reference";
  }
  return "?";
}

void CurveReference::validate(std::vector<ParameterProblem>& problems) const {
  FunctionReference::validate(problems);
  if (!(radius_m_ > 0)) problems.push_back({"radius", "must be positive [m], got " + format_real(radius_m_)});
  if (!(speed_mps_ >= 0)) problems.push_back({"speed", "must be >= 0 [m/s], got " + format_real(speed_mps_)});
  if (!(ramp_time_s_ >= 0)) problems.push_back({"ramp_time", "must be >= 0 [s], got " + format_real(ramp_time_s_)});
}

double CurveReference::peak_path_speed() const {
  switch (shape_) {
    case Shape::circle: return radius_m_;
    // |(R cos th, R cos 2th)| is largest at th = 0.
    case Shape::lemniscate: return std::numbers::sqrt2 * radius_m_;
    case Shape::helix: return std::hypot(radius_m_, climb_m_ / (2 * std::numbers::pi));
  }
  return 1;
}

ReferenceSample CurveReference::sample(double t) const {
  // theta(t): uniform angular acceleration w / T_r over [t0, t0 + T_r], then rate w.
  const double w = speed_mps_ / peak_path_speed();
  const double tau = t - start_time();
  double th = 0, th_dot = 0, th_ddot = 0;
  if (tau <= 0) {
  } else if (tau < ramp_time_s_) {
    th_ddot = w / ramp_time_s_;
    th_dot = th_ddot * tau;
    th = 0.5 * th_ddot * tau * tau;
  } else {
    th_dot = w;
    th = w * (tau - 0.5 * ramp_time_s_);
  }
  // p(theta), p'(theta), p''(theta); v = p' th_dot, a = p'' th_dot^2 + p' th_ddot.
  std::array<double, 3> p{}, d1{}, d2{};
  const double R = radius_m_, c = std::cos(th), s = std::sin(th);
  switch (shape_) {
    case Shape::circle:
    case Shape::helix: {
      const double k = shape_ == Shape::helix ? climb_m_ / (2 * std::numbers::pi) : 0.0;
      p = {R * c, R * s, k * th};
      d1 = {-R * s, R * c, k};
      d2 = {-R * c, -R * s, 0};
      break;
    }
    case Shape::lemniscate: {
      const double c2 = std::cos(2 * th), s2 = std::sin(2 * th);
      p = {R * s, 0.5 * R * s2, 0};
      d1 = {R * c, R * c2, 0};
      d2 = {-R * s, -2 * R * s2, 0};
      break;
    }
  }
  ReferenceSample out;
  const std::array<double, 3> origin{centre_m_[0], centre_m_[1], height_m_};
  for (std::size_t i = 0; i < 3; ++i) {
    out.position[i] = origin[i] + p[i];
    out.velocity[i] = d1[i] * th_dot;
    out.acceleration[i] = d2[i] * th_dot * th_dot + d1[i] * th_ddot;
  }
  return out;
}

}  // namespace gpmpc::controllers
