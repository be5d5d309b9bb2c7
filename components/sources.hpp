#pragma once
/// @file
/// Generic signal sources: seeded Gaussian white noise and a sine/step generator.
/// Neither knows what it drives; units are those of the connected input.

#include <array>
#include <cstdint>
#include <optional>

#include "components/component.hpp"
#include "components/random.hpp"

namespace gpmpc {

/// Six channels of Gaussian white noise w_k ~ N(mean_k, sigma_k^2), one independent
/// sample per step, held over the step (zero-order hold). Seeded by `seed`.
class GaussianNoise final : public Component {
 public:
  static constexpr int kChannels = 6;
  explicit GaussianNoise(std::string instance_name);
  [[nodiscard]] std::string_view type_name() const override { return "gaussian_noise"; }
  [[nodiscard]] bool can_save_state() const override { return true; }

 private:
  void save_internal(StateWriter& out) const override;
  void restore_internal(StateReader& in, LifecycleState restored) override;
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_enter_initialization() override;
  void on_do_step(double t, double h) override;
  void draw();

  std::array<double, kChannels> sigma_{};
  std::array<double, kChannels> mean_{};
  std::array<double, kChannels> w_{};
  std::int32_t seed_ = 1;
  std::optional<Random> random_;
};

/// y(t) = offset + amplitude * sin(2*pi*frequency*t + phase), plus a step of height
/// `step_height` from `step_time` on. Published at the end of each step.
class SignalSource final : public Component {
 public:
  explicit SignalSource(std::string instance_name);
  [[nodiscard]] std::string_view type_name() const override { return "signal"; }
  [[nodiscard]] bool can_save_state() const override { return true; }  // y(t) only
  [[nodiscard]] double value_at(double t) const noexcept;

 private:
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_enter_initialization() override { y_ = value_at(start_time()); }
  void on_do_step(double t, double h) override { y_ = value_at(t + h); }

  double offset_ = 0;
  double amplitude_ = 0;
  double frequency_hz_ = 1;
  double phase_rad_ = 0;
  double step_time_ = 0;
  double step_height_ = 0;
  double y_ = 0;
};

}  // namespace gpmpc
