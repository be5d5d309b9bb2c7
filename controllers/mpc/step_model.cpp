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

StateDistribution GpStepModel::step(const StateDistribution& state, const Vector& control) const {
  return gp::propagate(model_, state, control, mode_, with_noise_);
}

StepAdjoint GpStepModel::step_vjp(const StateDistribution& state, const Vector& control,
                                  const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint) const {
  return gp::propagate_vjp(model_, state, control, next_mean_adjoint, next_covariance_adjoint, mode_);
}

}  // namespace gpmpc::mpc
