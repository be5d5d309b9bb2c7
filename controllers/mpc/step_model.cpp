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
bool is_zero(const Matrix& m) { return (m.array() == 0.0).all(); }
Vector stacked(const Vector& x, const Vector& u) {
  Vector v(x.size() + u.size());
  v << x, u;
  return v;
}
}  // namespace

StateDistribution GpStepModel::step(const StateDistribution& state, const Vector& control,
                                    bool will_differentiate) const {
  if (!will_differentiate || !is_zero(state.covariance)) return gp::propagate(model_, state, control, mode_, with_noise_);
  // gp::propagate's deterministic path, with the Jacobians made in the same pass.
  kept_.input = stacked(state.mean, control);
  kept_.prediction = model_.predict(kept_.input, with_noise_, true);
  return {state.mean + kept_.prediction.mean, kept_.prediction.variance.asDiagonal()};
}

StepAdjoint GpStepModel::step_vjp(const StateDistribution& state, const Vector& control,
                                  const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint) const {
  if (kept_.input.size() == 0 || !is_zero(state.covariance) || kept_.input != stacked(state.mean, control)) {
    return gp::propagate_vjp(model_, state, control, next_mean_adjoint, next_covariance_adjoint, mode_);
  }
  // As gp::propagate_vjp's deterministic path, from the kept Jacobians.
  const Matrix cov_bar = 0.5 * (next_covariance_adjoint + next_covariance_adjoint.transpose());
  const auto& p = kept_.prediction;
  const Vector g = p.mean_jacobian.transpose() * next_mean_adjoint + p.variance_jacobian.transpose() * cov_bar.diagonal();
  return {next_mean_adjoint + g.head(state_size_), cov_bar, g.tail(control_size_)};
}

}  // namespace gpmpc::mpc
