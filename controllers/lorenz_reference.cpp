#include "controllers/lorenz_reference.hpp"

#include <algorithm>
#include <cmath>

#include "components/error.hpp"

namespace gpmpc::controllers {

namespace {
constexpr const char* kAxes[3] = {"x", "y", "z"};
}

LorenzReference::LorenzReference(std::string instance_name, const StructuralValues& structural)
    : PositionReference(std::move(instance_name), structural) {
  using C = Causality;
  using V = Variability;
  declare("sigma", &sigma_, C::parameter, V::fixed, "", "Lorenz sigma");
  declare("rho", &rho_, C::parameter, V::fixed, "", "Lorenz rho");
  declare("beta", &beta_, C::parameter, V::fixed, "", "Lorenz beta");
  for (int i = 0; i < 3; ++i) {
    declare(std::string("X0_") + kAxes[i], &X0_[i], C::parameter, V::fixed, "",
            std::string("Lorenz initial point, component ") + kAxes[i]);
  }
  declare("transient", &transient_, C::parameter, V::fixed, "",
          "Lorenz time (tau units) discarded before t0");
  declare("scale", &scale_m_, C::parameter, V::fixed, "m", "metres per Lorenz unit (s)");
  declare("alpha", &alpha_s_, C::parameter, V::fixed, "s", "seconds per Lorenz time unit");
  for (int i = 0; i < 3; ++i) {
    declare(std::string("c_") + kAxes[i], &centre_[i], C::parameter, V::fixed, "",
            std::string("Lorenz centre c, component ") + kAxes[i]);
  }
  for (int i = 0; i < 3; ++i) {
    declare(std::string("p0_") + kAxes[i], &offset_m_[i], C::parameter, V::fixed, "m",
            std::string("position of the Lorenz centre, ") + kAxes[i]);
  }
  declare("rtol", &rtol_, C::parameter, V::fixed, "", "CVODE tolerance for the Lorenz system");
  declare_reference_outputs("yaw reference (0)");
}

void LorenzReference::validate(std::vector<ParameterProblem>& problems) const {
  PositionReference::validate(problems);
  if (!(alpha_s_ > 0)) problems.push_back({"alpha", "time stretch must be positive, got " + format_real(alpha_s_)});
  if (transient_ < 0) problems.push_back({"transient", "must be >= 0, got " + format_real(transient_)});
  if (!(rtol_ > 0)) problems.push_back({"rtol", "must be positive, got " + format_real(rtol_)});
}

std::array<double, 3> LorenzReference::field(const double* X) const {
  return {sigma_ * (X[1] - X[0]), X[0] * (rho_ - X[2]) - X[1], X[0] * X[1] - beta_ * X[2]};
}

void LorenzReference::rhs(double /*tau*/, const double* X, double* dX) {
  const auto f = field(X);
  std::copy(f.begin(), f.end(), dX);
}

void LorenzReference::on_enter_initialization() {
  plant::IntegratorSettings s;
  s.method = plant::IntegrationMethod::adams;
  s.max_order = 12;
  s.rtol = rtol_;
  s.atol = rtol_;
  s.max_num_steps = 1000000;
  integrator_.emplace(static_cast<plant::OdeSystem&>(*this), std::size_t{3}, s, instance_name());
  X_ = X0_;
  integrator_->reset(0.0, X_);
  if (transient_ > 0) integrator_->advance(transient_, X_);
  ahead_.clear();
  for (next_sample_ = 1; next_sample_ <= preview(); ++next_sample_) {
    std::array<double, 3> X{};
    integrator_->advance(lorenz_time(start_time() + static_cast<double>(next_sample_) * preview_step()), X, false);
    ahead_.push_back(X);
  }
  publish();
}

void LorenzReference::on_do_step(double t, double h) {
  // The Lorenz system is smooth and autonomous: CVODE may step past the output point
  // and interpolate, instead of stopping at every communication point.
  if (preview() == 0) {
    integrator_->advance(lorenz_time(t + h), X_, false);
  } else {
    require(std::abs(h - preview_step()) <= 1e-9 * preview_step(), ErrorCode::component_error,
            instance_name() + ": with a preview it must step every preview_step = " + format_real(preview_step()) +
                " s, but it was stepped by " + format_real(h) +
                " s; give it that period in the scenario, or set preview_step to its step");
    X_ = ahead_.front();
    ahead_.pop_front();
    std::array<double, 3> X{};
    integrator_->advance(lorenz_time(start_time() + static_cast<double>(next_sample_) * preview_step()), X, false);
    ahead_.push_back(X);
    ++next_sample_;
  }
  publish();
}

ReferenceSample LorenzReference::sample_of(const std::array<double, 3>& X) const {
  const auto f = field(X.data());
  // (df/dX) f, with df/dX = [[-sigma, sigma, 0], [rho - Z, -1, -X], [Y, X, -beta]].
  const std::array<double, 3> Jf{
      -sigma_ * f[0] + sigma_ * f[1],
      (rho_ - X[2]) * f[0] - f[1] - X[0] * f[2],
      X[1] * f[0] + X[0] * f[1] - beta_ * f[2]};
  ReferenceSample s;
  for (std::size_t i = 0; i < 3; ++i) {
    s.position[i] = offset_m_[i] + scale_m_ * (X[i] - centre_[i]);
    s.velocity[i] = scale_m_ / alpha_s_ * f[i];
    s.acceleration[i] = scale_m_ / (alpha_s_ * alpha_s_) * Jf[i];
  }
  return s;
}

void LorenzReference::publish() {
  publish_current(sample_of(X_), 0.0);
  for (int j = 1; j <= preview(); ++j) publish_preview(j, sample_of(ahead_[static_cast<std::size_t>(j - 1)]));
}

std::vector<Statistic> LorenzReference::statistics() const {
  if (!integrator_) return {};
  const auto s = integrator_->statistics();
  return {{"cvode_steps", static_cast<double>(s.steps)},
          {"rhs_evaluations", static_cast<double>(s.rhs_evaluations)}};
}

}  // namespace gpmpc::controllers
