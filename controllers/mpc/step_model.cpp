#include "controllers/mpc/step_model.hpp"

#include "components/error.hpp"

namespace gpmpc::mpc {

GpStepModel::GpStepModel(const gp::GpModel& model, gp::PropagationMode mode, bool with_noise)
    : model_(model),
      mode_(mode),
      with_noise_(with_noise),
      state_size_(static_cast<Eigen::Index>(model.target_names().size())),
      control_size_(static_cast<Eigen::Index>(model.input_names().size()) - state_size_) {
  require(control_size_ > 0, ErrorCode::bad_model_file,
          "a dynamics model needs more inputs (state and control) than targets (the state)");
}

namespace {
Vector stacked(const Vector& x, const Vector& u) {
  Vector v(x.size() + u.size());
  v << x, u;
  return v;
}
}  // namespace

StateDistribution GpStepModel::step(const StateDistribution& state, const Vector& control,
                                    bool will_differentiate) const {
  if (!will_differentiate || !gp::is_measured(state)) return gp::propagate(model_, state, control, mode_, with_noise_);
  // gp::propagate's deterministic path, with the Jacobians made in the same pass.
  kept_.input = stacked(state.mean, control);
  kept_.prediction = model_.predict(kept_.input, with_noise_, true);
  return gp::measured_step(state, kept_.prediction);
}

StepAdjoint GpStepModel::step_vjp(const StateDistribution& state, const Vector& control,
                                  const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint) const {
  if (kept_.input.size() == 0 || !gp::is_measured(state) || kept_.input != stacked(state.mean, control)) {
    return gp::propagate_vjp(model_, state, control, next_mean_adjoint, next_covariance_adjoint, mode_);
  }
  return gp::measured_step_vjp(kept_.prediction, next_mean_adjoint, next_covariance_adjoint);
}

}  // namespace gpmpc::mpc
