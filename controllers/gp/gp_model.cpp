#include "controllers/gp/gp_model.hpp"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>

#include "components/error.hpp"

namespace gpmpc::gp {

std::string_view to_string(Scaling scaling) noexcept {
  switch (scaling) {
    case Scaling::none: return "none";
    case Scaling::standard: return "standard";
    case Scaling::minmax: return "minmax";
  }
  return "?";
}

Scaling parse_scaling(std::string_view text) {
  if (text == "none") return Scaling::none;
  if (text == "standard") return Scaling::standard;
  if (text == "minmax") return Scaling::minmax;
  throw Error(ErrorCode::bad_argument,
              "scaling '" + std::string(text) + "' is not known; valid scalings are: none, standard, minmax");
}

AffineScaling AffineScaling::fit(const Matrix& data, Scaling scaling,
                                 const std::vector<std::string>& column_names) {
  const auto m = data.cols();
  AffineScaling s{Vector::Zero(m), Vector::Ones(m)};
  if (scaling == Scaling::none) return s;
  for (Eigen::Index j = 0; j < m; ++j) {
    const auto col = data.col(j);
    const std::string name = static_cast<std::size_t>(j) < column_names.size()
                                 ? column_names[static_cast<std::size_t>(j)]
                                 : "column " + std::to_string(j + 1);
    if (scaling == Scaling::standard) {
      const double mean = col.mean();
      const double sd = std::sqrt((col.array() - mean).square().sum() / std::max<double>(1, static_cast<double>(col.size() - 1)));
      require(sd > 0, ErrorCode::bad_argument,
              "column '" + name + "' is constant (" + format_real(mean) + "); standard scaling needs a spread");
      s.offset(j) = mean;
      s.scale(j) = sd;
    } else {
      const double lo = col.minCoeff(), hi = col.maxCoeff();
      require(hi > lo, ErrorCode::bad_argument,
              "column '" + name + "' is constant (" + format_real(lo) + "); minmax scaling needs max > min");
      // [lo, hi] -> [0.1, 0.9]
      s.scale(j) = (hi - lo) / 0.8;
      s.offset(j) = lo - 0.1 * s.scale(j);
    }
  }
  return s;
}

AffineScaling AffineScaling::fit_targets(const Matrix& data, Scaling scaling,
                                         const std::vector<std::string>& column_names) {
  AffineScaling s = fit(data, scaling, column_names);
  // The GP's zero prior mean is the training mean, whatever the spread's scaling.
  s.offset = data.colwise().mean().transpose();
  return s;
}

Matrix AffineScaling::to_scaled(const Matrix& physical) const {
  return ((physical.rowwise() - offset.transpose()).array().rowwise() / scale.transpose().array()).matrix();
}

GpModel::GpModel(std::vector<std::string> input_names, std::vector<std::string> target_names, Scaling scaling,
                 AffineScaling input_scaling, AffineScaling target_scaling, Matrix X, Matrix Y,
                 std::vector<Hyperparameters> hyperparameters, std::optional<Matrix> inducing_inputs,
                 std::optional<Matrix> linear_mean)
    : input_names_(std::move(input_names)),
      target_names_(std::move(target_names)),
      scaling_(scaling),
      input_scaling_(std::move(input_scaling)),
      target_scaling_(std::move(target_scaling)),
      X_(std::move(X)),
      Y_(std::move(Y)),
      inducing_(std::move(inducing_inputs)),
      linear_mean_(std::move(linear_mean)) {
  require(static_cast<Eigen::Index>(input_names_.size()) == X_.cols() &&
              static_cast<Eigen::Index>(target_names_.size()) == Y_.cols() && X_.rows() == Y_.rows() &&
              hyperparameters.size() == target_names_.size(),
          ErrorCode::bad_model_file, "GP model: inconsistent sizes of names, data and hyperparameters");
  // Every number a prediction uses must be finite, and the logarithms small enough that
  // their exponentials neither overflow nor vanish (|log| <= 30: exp(60) is 1e26).
  auto check = [](bool ok, const std::string& what) {
    require(ok, ErrorCode::bad_model_file, what);
  };
  auto check_scaling = [&](const AffineScaling& s, const std::vector<std::string>& names, const char* kind) {
    require(s.offset.size() == static_cast<Eigen::Index>(names.size()) && s.scale.size() == s.offset.size(),
            ErrorCode::bad_model_file, std::string("GP model: one ") + kind + " scaling per " + kind + " is needed");
    for (Eigen::Index j = 0; j < s.scale.size(); ++j) {
      const auto& name = names[static_cast<std::size_t>(j)];
      check(std::isfinite(s.offset(j)), std::string(kind) + " '" + name + "': offset " + format_real(s.offset(j)) +
                                            " is not a finite number");
      check(std::isfinite(s.scale(j)) && s.scale(j) != 0,
            std::string(kind) + " '" + name + "': scale " + format_real(s.scale(j)) + " must be finite and non-zero");
    }
  };
  check_scaling(input_scaling_, input_names_, "input");
  check_scaling(target_scaling_, target_names_, "target");
  check(X_.allFinite(), "the training inputs hold a value that is not a finite number");
  check(Y_.allFinite(), "the training targets hold a value that is not a finite number");
  constexpr double kMaxLog = 30;
  for (std::size_t a = 0; a < hyperparameters.size(); ++a) {
    const auto& h = hyperparameters[a];
    const std::string target = "target '" + target_names_[a] + "': ";
    auto in_range = [&](double v) { return std::isfinite(v) && std::abs(v) <= kMaxLog; };
    check(in_range(h.log_signal_std), target + "log_signal_std = " + format_real(h.log_signal_std) +
                                          " is outside [-30, 30] (its exponential would overflow or vanish)");
    check(in_range(h.log_noise_std), target + "log_noise_std = " + format_real(h.log_noise_std) +
                                         " is outside [-30, 30] (its exponential would overflow or vanish)");
    for (Eigen::Index d = 0; d < h.log_lengthscale.size(); ++d) {
      check(in_range(h.log_lengthscale(d)),
            target + "the log lengthscale of input '" +
                (d < static_cast<Eigen::Index>(input_names_.size()) ? input_names_[static_cast<std::size_t>(d)] : "?") +
                "' = " + format_real(h.log_lengthscale(d)) + " is outside [-30, 30]");
    }
  }
  if (inducing_) {
    check(inducing_->cols() == X_.cols(), "inducing_inputs: " + std::to_string(inducing_->cols()) +
                                              " columns; expected one per input (" + std::to_string(X_.cols()) + ")");
    check(inducing_->rows() >= 1 && inducing_->rows() <= X_.rows(),
          "inducing_inputs: " + std::to_string(inducing_->rows()) +
              " rows; expected 1 to the number of training points (" + std::to_string(X_.rows()) + ")");
    check(inducing_->allFinite(), "inducing_inputs: a value that is not a finite number");
  }
  if (linear_mean_) {
    check(linear_mean_->rows() == Y_.cols() && linear_mean_->cols() == X_.cols(),
          "linear_mean: " + std::to_string(linear_mean_->rows()) + " x " + std::to_string(linear_mean_->cols()) +
              " coefficients; expected one per input (" + std::to_string(X_.cols()) + ") for each target (" +
              std::to_string(Y_.cols()) + ")");
    check(linear_mean_->allFinite(), "linear_mean: a coefficient that is not a finite number");
  }
  const Matrix Xs = input_scaling_.to_scaled(X_);
  Matrix Ys = target_scaling_.to_scaled(Y_);
  if (linear_mean_) Ys -= Xs * linear_mean_->transpose();  // the GPs model what the plane leaves
  gps_.reserve(target_names_.size());
  const Matrix Zs = inducing_ ? input_scaling_.to_scaled(*inducing_) : Matrix();
  for (std::size_t a = 0; a < target_names_.size(); ++a) {
    if (inducing_) {
      gps_.push_back(make_sparse_gp(Xs, Ys.col(static_cast<Eigen::Index>(a)), Zs, hyperparameters[a]));
    } else {
      gps_.emplace_back(Xs, Ys.col(static_cast<Eigen::Index>(a)), std::move(hyperparameters[a]));
    }
  }
}

GpModel GpModel::train(std::vector<std::string> input_names, std::vector<std::string> target_names,
                       const Matrix& X, const Matrix& Y, Scaling scaling, const TrainingOptions& options,
                       std::vector<TrainingResult>* results) {
  auto input_scaling = AffineScaling::fit(X, scaling, input_names);
  const Matrix Xs = input_scaling.to_scaled(X);
  // The linear mean: least squares of Y on [1, Xs] (physical targets, scaled inputs);
  // the targets' scaling is then fitted to the residual R = Y - Xs B^T, so that the
  // GP sees the residual scaled as any target would be, and W = B / scale.
  const bool linear = std::find(options.linear_mean.begin(), options.linear_mean.end(), true) != options.linear_mean.end();
  require(options.linear_mean.empty() || options.linear_mean.size() == target_names.size(), ErrorCode::bad_argument,
          "linear_mean: " + std::to_string(options.linear_mean.size()) + " flags for " +
              std::to_string(target_names.size()) + " targets");
  Matrix B;
  if (linear) {
    Matrix A(Xs.rows(), Xs.cols() + 1);
    A << Matrix::Ones(Xs.rows(), 1), Xs;
    B = A.colPivHouseholderQr().solve(Y).bottomRows(Xs.cols()).transpose();
    for (Eigen::Index a = 0; a < B.rows(); ++a) {
      if (!options.linear_mean[static_cast<std::size_t>(a)]) B.row(a).setZero();
    }
  }
  const Matrix R = linear ? Matrix(Y - Xs * B.transpose()) : Y;
  auto target_scaling = options.centre_targets ? AffineScaling::fit_targets(R, scaling, target_names)
                                               : AffineScaling::fit(R, scaling, target_names);
  const Matrix Ys = target_scaling.to_scaled(R);
  std::optional<Matrix> linear_mean;
  if (linear) linear_mean = Matrix(target_scaling.scale.cwiseInverse().asDiagonal() * B);
  // Shared by every target, read only: the pairwise input differences of the full GP
  // (N^2 per input), or a sparse model's inducing inputs.
  const bool sparse = options.sparse_points > 0;
  const std::optional<PairwiseDifferences> differences =
      sparse ? std::nullopt : std::optional<PairwiseDifferences>(std::in_place, Xs);
  Matrix Zs = sparse ? select_inducing_inputs(Xs, options.sparse_points, options.inducing, options.seed) : Matrix();
  const auto E = static_cast<std::size_t>(Y.cols());
  // The targets are independent: each has its own seed and, for every optimiser run, its
  // own workspace, so the result does not depend on the thread count.
  std::vector<Vector> ys(E);
  std::vector<std::optional<SparseEvidence>> bounds(E);
  std::vector<TrainingProblem> problems(E);
  for (std::size_t a = 0; a < E; ++a) {
    ys[a] = Ys.col(static_cast<Eigen::Index>(a));
    TrainingProblem& p = problems[a];
    p.X = &Xs;
    p.y = &ys[a];
    p.options = options;
    p.options.seed = options.seed + static_cast<std::uint64_t>(a);
    p.options.restarts = effective_restarts(options);
    if (sparse) {
      // The bound reads its data only and allocates per call: one serves every run.
      const SparseEvidence& bound = bounds[a].emplace(Xs, ys[a], Zs);
      p.make_evidence = [&bound] {
        return NegativeEvidence(
            [&bound](const Vector& theta, Vector* gradient) { return bound.evaluate(theta, gradient); });
      };
    } else {
      const Vector& y = ys[a];
      const PairwiseDifferences& d = *differences;
      p.make_evidence = [&d, &y] {
        auto workspace = std::make_shared<EvidenceWorkspace>(d.size());
        return NegativeEvidence([workspace, &d, &y](const Vector& theta, Vector* gradient) {
          return workspace->evaluate(d, y, theta, gradient);
        });
      };
    }
  }
  std::vector<TrainingResult> trained = train_hyperparameters(problems, options.threads);
  if (sparse && options.inducing == InducingSelection::optimised) {
    optimise_inducing_inputs(Xs, Ys, Zs, trained, options);
  }
  std::vector<Hyperparameters> hyper;
  std::vector<TrainingReport> reports;
  for (const auto& r : trained) {
    hyper.push_back(r.hyper);
    TrainingReport report;
    report.log_evidence = r.log_marginal_likelihood;
    report.gradient_norm = r.projected_gradient_norm;
    report.starts = static_cast<int>(r.starts.size());
    report.converged_starts = static_cast<int>(std::count_if(r.starts.begin(), r.starts.end(),
                                                             [](const StartRecord& s) { return s.converged; }));
    const auto Di = static_cast<std::size_t>(X.cols());
    for (std::size_t i = 0; i < r.bounds.size(); ++i) {
      if (r.bounds[i] == BoundState::inside) continue;
      const std::string name = i < Di ? "l[" + input_names[i] + "]" : (i == Di ? "sf" : "sn");
      report.active_bounds.push_back(name + (r.bounds[i] == BoundState::lower ? "=lower" : "=upper"));
    }
    reports.push_back(std::move(report));
  }
  if (results != nullptr) *results = std::move(trained);
  std::optional<Matrix> inducing;
  if (sparse) {  // back to physical units: offset + scale * scaled
    inducing = ((Zs.array().rowwise() * input_scaling.scale.transpose().array()).rowwise() +
                input_scaling.offset.transpose().array())
                   .matrix();
  }
  GpModel model(std::move(input_names), std::move(target_names), scaling, std::move(input_scaling),
                std::move(target_scaling), X, Y, std::move(hyper), std::move(inducing), std::move(linear_mean));
  model.set_training_reports(std::move(reports));
  return model;
}

void GpModel::set_training_reports(std::vector<TrainingReport> reports) {
  require(reports.empty() || reports.size() == target_names_.size(), ErrorCode::bad_argument,
          "training reports: " + std::to_string(reports.size()) + " for " + std::to_string(target_names_.size()) +
              " targets");
  training_reports_ = std::move(reports);
}

GpModel::PointPrediction GpModel::predict(const Vector& x, bool with_noise, bool derivatives) const {
  const auto E = static_cast<Eigen::Index>(gps_.size());
  const Eigen::Index D = X_.cols();
  require(x.size() == D, ErrorCode::bad_argument, "predict: expected " + std::to_string(D) + " inputs");
  const Vector xs = (x - input_scaling_.offset).cwiseQuotient(input_scaling_.scale);
  PointPrediction p;
  p.mean.resize(E);
  p.variance.resize(E);
  if (derivatives) {
    p.mean_jacobian.resize(E, D);
    p.variance_jacobian.resize(E, D);
  }
  for (Eigen::Index a = 0; a < E; ++a) {
    const auto& gp = gps_[static_cast<std::size_t>(a)];
    const double sy = target_scaling_.scale(a);
    Vector gm, gv;
    auto m = gp.moments(xs, with_noise, derivatives ? &gm : nullptr, derivatives ? &gv : nullptr);
    if (linear_mean_) {
      m.mean += linear_mean_->row(a).dot(xs);
      if (derivatives) gm += linear_mean_->row(a).transpose();
    }
    p.mean(a) = target_scaling_.offset(a) + sy * m.mean;
    p.variance(a) = sy * sy * m.variance;
    if (derivatives) {
      // d/dx = d/dxs * dxs/dx, dxs/dx = 1/scale
      p.mean_jacobian.row(a) = (sy * gm.cwiseQuotient(input_scaling_.scale)).transpose();
      p.variance_jacobian.row(a) = (sy * sy * gv.cwiseQuotient(input_scaling_.scale)).transpose();
    }
  }
  return p;
}

namespace {
/// Adds the linear mean W x_s to a scaled prediction at x_s ~ N(mu_s, Sigma_s): its
/// mean W mu_s and, unless `mean` mode (which propagates no input uncertainty), its
/// share of the covariance and of the input-output covariance, exactly.
void add_linear_mean(const Matrix& W, const Vector& mu_s, const Matrix& Sigma_s, PropagationMode mode,
                     GaussianPrediction& s) {
  s.mean += W * mu_s;
  if (mode == PropagationMode::mean) return;
  const Matrix WC = W * s.input_output_covariance;  // Cov[W x, f]
  s.covariance += W * Sigma_s * W.transpose() + WC + WC.transpose();
  s.input_output_covariance += Sigma_s * W.transpose();
}
}  // namespace

GaussianPrediction GpModel::predict(const Vector& mu, const Matrix& Sigma, PropagationMode mode,
                                    bool with_noise, Linearisation* keep) const {
  const Eigen::Index D = X_.cols();
  require(mu.size() == D && Sigma.rows() == D && Sigma.cols() == D, ErrorCode::bad_argument,
          "predict: expected a mean of " + std::to_string(D) + " inputs and a " + std::to_string(D) + " x " +
              std::to_string(D) + " covariance");
  const Vector inv_sx = input_scaling_.scale.cwiseInverse();
  const Vector mu_s = (mu - input_scaling_.offset).cwiseProduct(inv_sx);
  const Matrix Sigma_s = inv_sx.asDiagonal() * Sigma * inv_sx.asDiagonal();
  GaussianPrediction s = predict_gaussian(gps_, mu_s, Sigma_s, mode, with_noise, keep);
  if (linear_mean_) add_linear_mean(*linear_mean_, mu_s, Sigma_s, mode, s);
  const Vector& sy = target_scaling_.scale;
  s.mean = target_scaling_.offset + sy.cwiseProduct(s.mean);
  s.covariance = sy.asDiagonal() * s.covariance * sy.asDiagonal();
  s.input_output_covariance = input_scaling_.scale.asDiagonal() * s.input_output_covariance * sy.asDiagonal();
  return s;
}

InputAdjoint GpModel::predict_vjp(const Vector& mu, const Matrix& Sigma, const PredictionAdjoint& adjoint,
                                  PropagationMode mode, const Linearisation* kept, Eigen::Index sigma_inputs) const {
  // Scaled quantities: mu_s = (mu - o) / s, Sigma_s = S^-1 Sigma S^-1, and on the way
  // out mean = o_y + s_y mean_s, cov = S_y cov_s S_y, cross = S cross_s S_y.
  const Vector inv_sx = input_scaling_.scale.cwiseInverse();
  const Vector& sx = input_scaling_.scale;
  const Vector& sy = target_scaling_.scale;
  const Vector mu_s = (mu - input_scaling_.offset).cwiseProduct(inv_sx);
  const Matrix Sigma_s = inv_sx.asDiagonal() * Sigma * inv_sx.asDiagonal();
  PredictionAdjoint scaled;
  scaled.mean = adjoint.mean.cwiseProduct(sy);
  scaled.covariance = sy.asDiagonal() * adjoint.covariance * sy.asDiagonal();
  scaled.input_output_covariance = sx.asDiagonal() * adjoint.input_output_covariance * sy.asDiagonal();
  // Through the linear mean (scaled units): mean += W mu_s; unless `mean` mode,
  // cov += W Sigma_s W^T + W C + C^T W^T and cross += Sigma_s W^T, C the GP's cross.
  Matrix W_bar_cov;  // W^T cov-bar W + cross-bar W, Sigma_s's share
  if (linear_mean_ && mode != PropagationMode::mean) {
    const Matrix& W = *linear_mean_;
    const Matrix S = scaled.covariance + scaled.covariance.transpose();
    W_bar_cov = W.transpose() * scaled.covariance * W + scaled.input_output_covariance * W;
    scaled.input_output_covariance += W.transpose() * S;
  }
  auto g = predict_gaussian_vjp(gps_, mu_s, Sigma_s, mode, scaled, kept, sigma_inputs);
  if (linear_mean_) {
    g.mu += linear_mean_->transpose() * scaled.mean;
    if (W_bar_cov.size() != 0) {
      Matrix share = 0.5 * (W_bar_cov + W_bar_cov.transpose());
      if (sigma_inputs >= 0 && sigma_inputs < share.rows()) {
        share.bottomRows(share.rows() - sigma_inputs).setZero();
        share.rightCols(share.cols() - sigma_inputs).setZero();
      }
      g.Sigma += share;
    }
  }
  g.mu = g.mu.cwiseProduct(inv_sx);
  g.Sigma = inv_sx.asDiagonal() * g.Sigma * inv_sx.asDiagonal();
  return g;
}

namespace {
/// The model input [mu; u] of a propagation step, checked against the model's sizes.
Vector model_input(const GpModel& model, const StateDistribution& state, const Vector& control,
                   std::string_view call) {
  const auto E = static_cast<Eigen::Index>(model.target_names().size());
  const auto D = static_cast<Eigen::Index>(model.input_names().size());
  require(state.mean.size() == E && state.covariance.rows() == E && state.covariance.cols() == E &&
              control.size() == D - E,
          ErrorCode::bad_argument,
          std::string(call) + ": the state must have one entry per target and the control the remaining inputs");
  Vector mu(D);
  mu << state.mean, control;
  return mu;
}
}  // namespace

bool is_measured(const StateDistribution& state) { return (state.covariance.array() == 0.0).all(); }

StateDistribution measured_step(const StateDistribution& state, const GpModel::PointPrediction& prediction) {
  return {state.mean + prediction.mean, prediction.variance.asDiagonal()};
}

StepAdjoint measured_step_vjp(const GpModel::PointPrediction& prediction, const Vector& next_mean_adjoint,
                              const Matrix& next_covariance_adjoint) {
  // mu' = x + m(x, u), Sigma' = diag var(x, u): only the mean and variance gradients.
  const Matrix cov_bar = 0.5 * (next_covariance_adjoint + next_covariance_adjoint.transpose());
  const Vector g = prediction.mean_jacobian.transpose() * next_mean_adjoint +
                   prediction.variance_jacobian.transpose() * cov_bar.diagonal();
  const auto E = next_mean_adjoint.size();
  return {next_mean_adjoint + g.head(E), cov_bar, g.tail(g.size() - E)};
}

StateDistribution propagate(const GpModel& model, const StateDistribution& state, const Vector& control,
                            PropagationMode mode, bool with_noise, Linearisation* keep) {
  const auto E = state.mean.size();
  const Vector mu = model_input(model, state, control, "propagate");
  if (is_measured(state)) return measured_step(state, model.predict(mu, with_noise));
  const auto D = mu.size();
  Matrix Sigma = Matrix::Zero(D, D);
  Sigma.topLeftCorner(E, E) = state.covariance;  // the control is deterministic
  if (keep != nullptr) keep->sigma_inputs = E;   // as propagate_vjp asks
  const auto delta = model.predict(mu, Sigma, mode, with_noise, keep);
  const Matrix C = delta.input_output_covariance.topRows(E);  // Cov[x_k, delta]
  StateDistribution next;
  next.mean = state.mean + delta.mean;
  next.covariance = state.covariance + delta.covariance + C + C.transpose();
  return next;
}

StepAdjoint propagate_vjp(const GpModel& model, const StateDistribution& state, const Vector& control,
                          const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint,
                          PropagationMode mode, const Linearisation* kept) {
  const auto E = state.mean.size();
  const Vector mu = model_input(model, state, control, "propagate_vjp");
  const auto D = mu.size();
  require(next_mean_adjoint.size() == E && next_covariance_adjoint.rows() == E && next_covariance_adjoint.cols() == E,
          ErrorCode::bad_argument, "propagate_vjp: sizes do not match the model");
  if (is_measured(state)) return measured_step_vjp(model.predict(mu, false, true), next_mean_adjoint, next_covariance_adjoint);
  const Matrix cov_bar = 0.5 * (next_covariance_adjoint + next_covariance_adjoint.transpose());
  Matrix Sigma = Matrix::Zero(D, D);
  Sigma.topLeftCorner(E, E) = state.covariance;
  // mu' = mu + mu_delta; Sigma' = Sigma + Sigma_delta + C + C^T with C the top rows of Cov[x, delta].
  PredictionAdjoint delta{next_mean_adjoint, cov_bar, Matrix::Zero(D, E)};
  delta.input_output_covariance.topRows(E) = 2 * cov_bar;
  // Only the states' block of Sigma's adjoint is read: the control is deterministic.
  const auto g = model.predict_vjp(mu, Sigma, delta, mode, kept, E);
  StepAdjoint out;
  out.mean = next_mean_adjoint + g.mu.head(E);
  out.control = g.mu.tail(D - E);
  out.covariance = cov_bar + g.Sigma.topLeftCorner(E, E);
  return out;
}

}  // namespace gpmpc::gp
