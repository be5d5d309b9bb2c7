#include "controllers/mpc/step_model.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>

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

GpStepModel::GpStepModel(const gp::GpModel& model, gp::PropagationMode mode, bool with_noise,
                         std::vector<Eigen::Index> state_inputs)
    : model_(model),
      mode_(mode),
      with_noise_(with_noise),
      state_size_(static_cast<Eigen::Index>(model.target_names().size())),
      control_size_(static_cast<Eigen::Index>(model.input_names().size()) -
                    static_cast<Eigen::Index>(state_inputs.size())) {
  require(control_size_ > 0, ErrorCode::bad_model_file,
          "a dynamics model needs inputs for the control after those for the state");
  std::vector<bool> seen(static_cast<std::size_t>(state_size_), false);
  for (const auto i : state_inputs) {
    require(i >= 0 && i < state_size_ && !seen[static_cast<std::size_t>(i)], ErrorCode::bad_argument,
            "GpStepModel: state input index " + std::to_string(i) + " is out of range or repeated");
    seen[static_cast<std::size_t>(i)] = true;
  }
  bool identity = static_cast<Eigen::Index>(state_inputs.size()) == state_size_;
  for (std::size_t j = 0; identity && j < state_inputs.size(); ++j) identity = state_inputs[j] == static_cast<Eigen::Index>(j);
  if (!identity) state_inputs_ = std::move(state_inputs);
}

namespace {

Vector stacked(const Vector& x, const Vector& u) {
  Vector v(x.size() + u.size());
  v << x, u;
  return v;
}

/// The inverse of the covariance block of the states a model reads; its
/// pseudo-inverse when singular (a state known exactly while others are not).
Matrix inverse_of_block(const Matrix& block) {
  const Eigen::LLT<Matrix> llt(block);
  if (llt.info() == Eigen::Success) return llt.solve(Matrix::Identity(block.rows(), block.cols()));
  return block.completeOrthogonalDecomposition().pseudoInverse();
}

}  // namespace

Vector GpStepModel::model_input(const Vector& x, const Vector& u) const {
  if (state_inputs_.empty()) return stacked(x, u);
  const auto k = static_cast<Eigen::Index>(state_inputs_.size());
  Vector v(k + u.size());
  for (Eigen::Index j = 0; j < k; ++j) v(j) = x(state_inputs_[static_cast<std::size_t>(j)]);
  v.tail(u.size()) = u;
  return v;
}

gp::GpModel::PointPrediction GpStepModel::scattered(gp::GpModel::PointPrediction p) const {
  if (state_inputs_.empty() || p.mean_jacobian.size() == 0) return p;
  const auto k = static_cast<Eigen::Index>(state_inputs_.size());
  const auto E = state_size_, U = control_size_;
  auto scatter = [&](const Matrix& J) {
    Matrix full = Matrix::Zero(J.rows(), E + U);
    for (Eigen::Index j = 0; j < k; ++j) full.col(state_inputs_[static_cast<std::size_t>(j)]) = J.col(j);
    full.rightCols(U) = J.rightCols(U);
    return full;
  };
  p.mean_jacobian = scatter(p.mean_jacobian);
  p.variance_jacobian = scatter(p.variance_jacobian);
  return p;
}

GpStepModel::KeptLinearisation& GpStepModel::keep_entry(const Vector& input, Reverse reverse) const {
  // A horizon holds a few dozen at most, so a longer list is one whose reverse sweeps
  // never came (a cost without gradient).
  if (kept_linear_.size() >= 256) kept_linear_.clear();
  kept_linear_.push_back({input, {}, {}, std::nullopt});
  kept_linear_.back().linearisation.diagonal_pairs_only = reverse == Reverse::diagonal;
  return kept_linear_.back();
}

std::optional<GpStepModel::KeptLinearisation> GpStepModel::take_entry(const Vector& input,
                                                                      const Matrix* input_covariance) const {
  std::optional<KeptLinearisation> entry;
  for (auto it = kept_linear_.rbegin(); it != kept_linear_.rend(); ++it) {
    if (it->input != input) continue;
    if (input_covariance != nullptr && (!it->prediction || it->input_covariance != *input_covariance)) continue;
    entry = std::move(*it);
    kept_linear_.erase(std::next(it).base());
    break;
  }
  return entry;
}

StateDistribution GpStepModel::step(const StateDistribution& state, const Vector& control,
                                    Reverse reverse) const {
  const bool will_differentiate = reverse != Reverse::none;
  if (state_inputs_.empty() && (!will_differentiate || !gp::is_measured(state))) {
    if (!will_differentiate) return gp::propagate(model_, state, control, mode_, with_noise_);
    // Keep what step_vjp needs: the linearisation, or exact mode's pair terms.
    auto& entry = keep_entry(stacked(state.mean, control), reverse);
    return gp::propagate(model_, state, control, mode_, with_noise_, &entry.linearisation);
  }
  if (!gp::is_measured(state)) {
    if (!will_differentiate) return partial_step(state, control);
    return partial_step(state, control, &keep_entry(stacked(state.mean, control), reverse));
  }
  if (!will_differentiate) return gp::measured_step(state, model_.predict(model_input(state.mean, control), with_noise_));
  // The deterministic path, with the Jacobians made in the same pass.
  kept_.input = stacked(state.mean, control);
  kept_.prediction = scattered(model_.predict(model_input(state.mean, control), with_noise_, true));
  return gp::measured_step(state, kept_.prediction);
}

StepAdjoint GpStepModel::step_vjp(const StateDistribution& state, const Vector& control,
                                  const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint) const {
  const bool measured = gp::is_measured(state);
  if (measured && kept_.input.size() != 0 && kept_.input == stacked(state.mean, control)) {
    return gp::measured_step_vjp(kept_.prediction, next_mean_adjoint, next_covariance_adjoint);
  }
  if (state_inputs_.empty()) {
    const auto kept = take_entry(stacked(state.mean, control));
    return gp::propagate_vjp(model_, state, control, next_mean_adjoint, next_covariance_adjoint, mode_,
                             kept ? &kept->linearisation : nullptr);
  }
  if (measured) {
    return gp::measured_step_vjp(scattered(model_.predict(model_input(state.mean, control), false, true)),
                                 next_mean_adjoint, next_covariance_adjoint);
  }
  return partial_step_vjp(state, control, next_mean_adjoint, next_covariance_adjoint);
}

void StepModel::mean_jacobians(const StateDistribution& state, const Vector& control, Matrix& A, Matrix& B) const {
  const Eigen::Index n = state_size(), m = control_size();
  A.resize(n, n);
  B.resize(n, m);
  const Matrix zero = Matrix::Zero(n, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    (void)step(state, control, Reverse::any);
    const auto adjoint = step_vjp(state, control, Vector::Unit(n, j), zero);
    A.row(j) = adjoint.mean.transpose();
    B.row(j) = adjoint.control.transpose();
  }
}

void GpStepModel::mean_jacobians(const StateDistribution& state, const Vector& control, Matrix& A, Matrix& B) const {
  const bool kept = gp::is_measured(state) && kept_.input.size() != 0 && kept_.input == stacked(state.mean, control);
  const auto p = kept ? kept_.prediction : scattered(model_.predict(model_input(state.mean, control), false, true));
  // mu_{k+1} = mu_k + m(mu_k, u_k)
  A = Matrix::Identity(state_size_, state_size_) + p.mean_jacobian.leftCols(state_size_);
  B = p.mean_jacobian.rightCols(control_size_);
}

// --- a model that reads part of the state ------------------------------------------------
//
// x_s = the states the model reads (indices s), u the control, delta = f(x_s, u):
//   mu' = mu + E[delta],  Sigma' = Sigma + Cov[delta] + C + C^T,
//   C = Cov[x, delta] = A Cov[x_s, delta],  A = Sigma_{:,s} W,  W = Sigma_{s,s}^-1.

StateDistribution GpStepModel::partial_step(const StateDistribution& state, const Vector& control,
                                            KeptLinearisation* keep) const {
  const auto k = static_cast<Eigen::Index>(state_inputs_.size());
  const auto E = state_size_, Dm = k + control_size_;
  const Vector mu = model_input(state.mean, control);
  Matrix S = Matrix::Zero(Dm, Dm);  // the control is deterministic
  for (Eigen::Index a = 0; a < k; ++a) {
    for (Eigen::Index b = 0; b < k; ++b) {
      S(a, b) = state.covariance(state_inputs_[static_cast<std::size_t>(a)], state_inputs_[static_cast<std::size_t>(b)]);
    }
  }
  gp::Linearisation* linearisation = nullptr;
  if (keep != nullptr) {
    linearisation = &keep->linearisation;
    linearisation->sigma_inputs = k;  // as partial_step_vjp asks
  }
  const auto delta = model_.predict(mu, S, mode_, with_noise_, linearisation);
  if (keep != nullptr) {
    keep->input_covariance = S;
    keep->prediction = delta;
  }
  StateDistribution next;
  next.mean = state.mean + delta.mean;
  next.covariance = state.covariance + delta.covariance;
  if (k > 0) {
    Matrix Sfs(E, k);
    for (Eigen::Index a = 0; a < k; ++a) Sfs.col(a) = state.covariance.col(state_inputs_[static_cast<std::size_t>(a)]);
    const Matrix C = Sfs * inverse_of_block(S.topLeftCorner(k, k)) * delta.input_output_covariance.topRows(k);
    next.covariance += C + C.transpose();
  }
  return next;
}

StepAdjoint GpStepModel::partial_step_vjp(const StateDistribution& state, const Vector& control,
                                          const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint) const {
  const auto k = static_cast<Eigen::Index>(state_inputs_.size());
  const auto E = state_size_, Dm = k + control_size_;
  require(next_mean_adjoint.size() == E && next_covariance_adjoint.rows() == E && next_covariance_adjoint.cols() == E,
          ErrorCode::bad_argument, "GpStepModel::step_vjp: sizes do not match the model");
  auto at = [&](Eigen::Index a) { return state_inputs_[static_cast<std::size_t>(a)]; };
  const Vector mu = model_input(state.mean, control);
  Matrix S = Matrix::Zero(Dm, Dm);
  for (Eigen::Index a = 0; a < k; ++a) {
    for (Eigen::Index b = 0; b < k; ++b) S(a, b) = state.covariance(at(a), at(b));
  }
  // The forward step's prediction and terms when it kept them.
  const auto kept = take_entry(stacked(state.mean, control), &S);
  const auto delta = kept ? *kept->prediction : model_.predict(mu, S, mode_, with_noise_);
  const Matrix cov_bar = 0.5 * (next_covariance_adjoint + next_covariance_adjoint.transpose());
  Matrix Sigma_bar = cov_bar;  // Sigma' = Sigma + ...
  gp::PredictionAdjoint adjoint{next_mean_adjoint, cov_bar, Matrix::Zero(Dm, E)};
  if (k > 0) {
    Matrix Sfs(E, k);
    for (Eigen::Index a = 0; a < k; ++a) Sfs.col(a) = state.covariance.col(at(a));
    const Matrix W = inverse_of_block(S.topLeftCorner(k, k));
    const Matrix A = Sfs * W;
    const Matrix Cs = delta.input_output_covariance.topRows(k);
    const Matrix C_bar = 2 * cov_bar;  // C + C^T with a symmetric adjoint
    adjoint.input_output_covariance.topRows(k) = A.transpose() * C_bar;
    const Matrix A_bar = C_bar * Cs.transpose();
    const Matrix Sfs_bar = A_bar * W;
    const Matrix Sss_bar = -W * (Sfs.transpose() * A_bar) * W;
    for (Eigen::Index a = 0; a < k; ++a) {
      Sigma_bar.col(at(a)) += Sfs_bar.col(a);
      for (Eigen::Index b = 0; b < k; ++b) Sigma_bar(at(a), at(b)) += Sss_bar(a, b);
    }
  }
  // Only the read states' block of Sigma's adjoint is used: the control is deterministic.
  const auto g = model_.predict_vjp(mu, S, adjoint, mode_, kept ? &kept->linearisation : nullptr, k);
  StepAdjoint out;
  out.mean = next_mean_adjoint;
  for (Eigen::Index a = 0; a < k; ++a) {
    out.mean(at(a)) += g.mu(a);
    for (Eigen::Index b = 0; b < k; ++b) Sigma_bar(at(a), at(b)) += g.Sigma(a, b);
  }
  out.control = g.mu.tail(control_size_);
  out.covariance = 0.5 * (Sigma_bar + Sigma_bar.transpose());
  return out;
}

}  // namespace gpmpc::mpc
