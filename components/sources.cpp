#include "components/sources.hpp"

#include <cmath>
#include <numbers>
#include <string>
#include <type_traits>

#include "components/error.hpp"
#include "components/state_bytes.hpp"

namespace gpmpc {

GaussianNoise::GaussianNoise(std::string instance_name) : Component(std::move(instance_name)) {
  for (int k = 0; k < kChannels; ++k) {
    const auto n = std::to_string(k + 1);
    declare("sigma" + n, &sigma_[k], Causality::parameter, Variability::fixed, "",
            "standard deviation of channel " + n + " (units of the driven input)");
  }
  for (int k = 0; k < kChannels; ++k) {
    const auto n = std::to_string(k + 1);
    declare("mean" + n, &mean_[k], Causality::parameter, Variability::fixed, "",
            "mean of channel " + n);
  }
  declare("seed", &seed_, Causality::parameter, Variability::fixed,
          "random seed; when the scenario does not set it, derived from the run seed and the instance name");
  for (int k = 0; k < kChannels; ++k) {
    const auto n = std::to_string(k + 1);
    declare("w" + n, &w_[k], Causality::output, Variability::discrete, "",
            "noise sample of channel " + n + ", held over the step");
  }
}

void GaussianNoise::validate(std::vector<ParameterProblem>& problems) const {
  for (int k = 0; k < kChannels; ++k) {
    if (sigma_[k] < 0) {
      problems.push_back({"sigma" + std::to_string(k + 1),
                          "standard deviation " + format_real(sigma_[k]) + " must be >= 0"});
    }
  }
  if (seed_ < 0) problems.push_back({"seed", "seed " + std::to_string(seed_) + " must be >= 0"});
}

void GaussianNoise::draw() {
  for (int k = 0; k < kChannels; ++k) w_[k] = mean_[k] + sigma_[k] * random_->normal();
}

void GaussianNoise::on_enter_initialization() {
  random_.emplace(static_cast<std::uint64_t>(seed_));
  draw();
}

void GaussianNoise::on_do_step(double /*t*/, double /*h*/) { draw(); }

SignalSource::SignalSource(std::string instance_name) : Component(std::move(instance_name)) {
  declare("offset", &offset_, Causality::parameter, Variability::fixed, "", "constant part");
  declare("amplitude", &amplitude_, Causality::parameter, Variability::fixed, "", "sine amplitude");
  declare("frequency", &frequency_hz_, Causality::parameter, Variability::fixed, "Hz",
          "sine frequency");
  declare("phase", &phase_rad_, Causality::parameter, Variability::fixed, "rad", "sine phase");
  declare("step_time", &step_time_, Causality::parameter, Variability::fixed, "s",
          "time of the step");
  declare("step_height", &step_height_, Causality::parameter, Variability::fixed, "",
          "height of the step (0: no step)");
  declare("y", &y_, Causality::output, Variability::continuous, "", "signal value");
}

double SignalSource::value_at(double t) const noexcept {
  double y = offset_ + amplitude_ * std::sin(2 * std::numbers::pi * frequency_hz_ * t + phase_rad_);
  if (t >= step_time_) y += step_height_;
  return y;
}

void SignalSource::validate(std::vector<ParameterProblem>& problems) const {
  if (frequency_hz_ < 0) {
    problems.push_back({"frequency", "frequency " + format_real(frequency_hz_) + " Hz must be >= 0"});
  }
}

void GaussianNoise::save_internal(StateWriter& out) const {
  static_assert(std::is_trivially_copyable_v<Random>);
  out.pod(random_.has_value());
  if (random_) {
    const auto state = random_->state();
    out.pod(state.words);
    out.pod(state.spare);
    out.pod(state.has_spare);
  }
}

void GaussianNoise::restore_internal(StateReader& in, LifecycleState restored) {
  std::optional<Random> random;
  if (in.pod<bool>()) {
    Random::State state;
    state.words = in.pod<decltype(state.words)>();
    state.spare = in.pod<double>();
    state.has_spare = in.pod<bool>();
    random = Random::from_state(state);
    if (!random) in.fail("a random generator state of all zeros");
  }
  in.expect_end();
  if (!random && past_instantiation(restored)) {
    in.fail("an initialised noise source's state without its random generator");
  }
  random_ = random;
}

}  // namespace gpmpc
