#include "controllers/mpc/expected_cost.hpp"

#include "components/error.hpp"

namespace gpmpc::mpc {

ExpectedCost::ExpectedCost(const StepModel& model, CostWeights weights, int horizon)
    : model_(model),
      weights_(std::move(weights)),
      horizon_(horizon),
      n_(model.state_size()),
      m_(model.control_size()) {
  require(horizon_ >= 1, ErrorCode::bad_argument, "the horizon must be at least 1, got " + std::to_string(horizon_));
  require(weights_.state.size() == n_ && weights_.control.size() == m_ && weights_.control_trim.size() == m_,
          ErrorCode::bad_argument,
          "cost weights: expected " + std::to_string(n_) + " state weights and " + std::to_string(m_) +
              " control weights and trims");
  if (weights_.variance.size() == 0) weights_.variance = Vector::Zero(n_);
  require(weights_.variance.size() == n_, ErrorCode::bad_argument,
          "cost weights: expected " + std::to_string(n_) + " variance weights, or none");
  require((weights_.state.array() >= 0).all() && (weights_.control.array() >= 0).all() &&
              (weights_.variance.array() >= 0).all(),
          ErrorCode::bad_argument, "cost weights: every weight must be >= 0");
  trace_weight_ = weights_.state + weights_.variance;
  initial_ = {Vector::Zero(n_), Matrix::Zero(n_, n_)};
  reference_ = Matrix::Zero(horizon_, n_);
  trajectory_.resize(static_cast<std::size_t>(horizon_));
  controls_.assign(static_cast<std::size_t>(horizon_), Vector::Zero(m_));
}

void ExpectedCost::set_initial_state(StateDistribution state) {
  require(state.mean.size() == n_ && state.covariance.rows() == n_ && state.covariance.cols() == n_,
          ErrorCode::bad_argument, "initial state: expected " + std::to_string(n_) + " states");
  initial_ = std::move(state);
}

void ExpectedCost::set_reference(Matrix reference) {
  require(reference.rows() == horizon_ && reference.cols() == n_, ErrorCode::bad_argument,
          "reference: expected " + std::to_string(horizon_) + " x " + std::to_string(n_));
  reference_ = std::move(reference);
}

double ExpectedCost::evaluate(std::span<const double> u, std::span<double> gradient) {
  require(static_cast<Eigen::Index>(u.size()) == decision_size() &&
              (gradient.empty() || gradient.size() == u.size()),
          ErrorCode::bad_argument, "expected cost: expected " + std::to_string(decision_size()) + " controls");
  ++evaluations_;
  const auto H = static_cast<std::size_t>(horizon_);
  const Vector& q = weights_.state;
  const Vector& r = weights_.control;
  double cost = 0;
  for (std::size_t i = 0; i < H; ++i) {
    controls_[i] = Eigen::Map<const Vector>(u.data() + static_cast<Eigen::Index>(i) * m_, m_);
    // The last state's covariance adjoint is Q alone (diagonal): see the reverse sweep.
    const Reverse reverse = gradient.empty() ? Reverse::none : i + 1 == H ? Reverse::diagonal : Reverse::any;
    trajectory_[i] = model_.step(i == 0 ? initial_ : trajectory_[i - 1], controls_[i], reverse);
    const Vector e = trajectory_[i].mean - reference_.row(static_cast<Eigen::Index>(i)).transpose();
    const Vector du = controls_[i] - weights_.control_trim;
    cost += e.dot(q.cwiseProduct(e)) + trace_weight_.dot(trajectory_[i].covariance.diagonal()) +
            du.dot(r.cwiseProduct(du));
  }
  if (gradient.empty()) return cost;

  // Reverse sweep: (mu-bar, Sigma-bar) of the stage costs at k+i+1 plus what flows back
  // from the later steps, pushed through step i to u_{k+i} and to the state at k+i.
  Vector mean_bar = Vector::Zero(n_);
  Matrix cov_bar = Matrix::Zero(n_, n_);
  for (std::size_t i = H; i-- > 0;) {
    const Vector e = trajectory_[i].mean - reference_.row(static_cast<Eigen::Index>(i)).transpose();
    mean_bar += 2.0 * q.cwiseProduct(e);
    cov_bar.diagonal() += trace_weight_;  // d tr((Q + V) Sigma) / d Sigma = Q + V
    const auto adjoint = model_.step_vjp(i == 0 ? initial_ : trajectory_[i - 1], controls_[i], mean_bar, cov_bar);
    Eigen::Map<Vector>(gradient.data() + static_cast<Eigen::Index>(i) * m_, m_) =
        adjoint.control + 2.0 * r.cwiseProduct(controls_[i] - weights_.control_trim);
    mean_bar = adjoint.mean;
    cov_bar = adjoint.covariance;
  }
  return cost;
}

Matrix ExpectedCost::gauss_newton_hessian() const {
  require(evaluations_ > 0, ErrorCode::bad_argument, "gauss_newton_hessian: no evaluation yet");
  const Eigen::Index N = decision_size();
  Matrix hessian = Matrix::Zero(N, N);
  Matrix S = Matrix::Zero(n_, N);  // d mu_{k+i} / du, i = 0 first
  Matrix A, B;
  for (std::size_t i = 0; i < static_cast<std::size_t>(horizon_); ++i) {
    model_.mean_jacobians(i == 0 ? initial_ : trajectory_[i - 1], controls_[i], A, B);
    const auto block = static_cast<Eigen::Index>(i) * m_;
    // Only the columns of u_k..u_{k+i} are non-zero.
    S.leftCols(block + m_) = (A * S.leftCols(block + m_)).eval();
    S.middleCols(block, m_) += B;
    const Eigen::Index k = block + m_;
    hessian.topLeftCorner(k, k).noalias() += 2.0 * S.leftCols(k).transpose() * weights_.state.asDiagonal() * S.leftCols(k);
    hessian.diagonal().segment(block, m_) += 2.0 * weights_.control;
  }
  return hessian;
}

}  // namespace gpmpc::mpc
