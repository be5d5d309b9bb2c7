#pragma once
/// @file
/// A multi-target GP dynamics model in physical units: named inputs and targets, one
/// SE-ARD GP per target on shared training inputs, and the input/target scaling that
/// is applied transparently. Every prediction and derivative is in physical units.

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "controllers/gp/gaussian_process.hpp"
#include "controllers/gp/moment_matching.hpp"
#include "controllers/gp/training.hpp"

namespace gpmpc::gp {

/// none: as is; standard: zero mean, unit standard deviation; minmax: onto [0.1, 0.9]
/// as in the paper.
enum class Scaling { none, standard, minmax };
std::string_view to_string(Scaling scaling) noexcept;
/// "none", "standard" or "minmax"; throws bad_argument listing them otherwise.
Scaling parse_scaling(std::string_view text);

/// physical = offset + scale * scaled, per column.
struct AffineScaling {
  Vector offset;
  Vector scale;
  /// Fits the scaling to the columns of `data`; a constant column under standard or
  /// minmax scaling throws bad_argument naming column_names[j].
  static AffineScaling fit(const Matrix& data, Scaling scaling, const std::vector<std::string>& column_names);
  /// As fit, for targets: the offset is the column's mean under every scaling, so that
  /// the GP's zero prior mean stands for the training mean.
  static AffineScaling fit_targets(const Matrix& data, Scaling scaling, const std::vector<std::string>& column_names);
  [[nodiscard]] Matrix to_scaled(const Matrix& physical) const;  // rows are observations
};

class GpModel {
 public:
  /// Conditions one GP per target column of Y (physical units) on X with the given
  /// hyperparameters (scaled units).
  /// With `inducing_inputs` (M x inputs, physical units) every target is a sparse VFE
  /// GP on them (sparse.hpp), conditioned on the same X and Y.
  /// With `linear_mean` (targets x inputs, scaled units) target a's scaled value is
  /// w_a^T x_s + f_a(x_s): the GP f_a models what the linear mean leaves, and its prior
  /// reverts to that plane, not to a constant (TrainingOptions::linear_mean).
  GpModel(std::vector<std::string> input_names, std::vector<std::string> target_names, Scaling scaling,
          AffineScaling input_scaling, AffineScaling target_scaling, Matrix X, Matrix Y,
          std::vector<Hyperparameters> hyperparameters, std::optional<Matrix> inducing_inputs = std::nullopt,
          std::optional<Matrix> linear_mean = std::nullopt);

  /// Fits the scaling, trains every target's hyperparameters by evidence
  /// maximisation (sharing the pairwise input differences) and conditions the model.
  static GpModel train(std::vector<std::string> input_names, std::vector<std::string> target_names,
                       const Matrix& X, const Matrix& Y, Scaling scaling, const TrainingOptions& options,
                       std::vector<TrainingResult>* results = nullptr);

  [[nodiscard]] const std::vector<std::string>& input_names() const noexcept { return input_names_; }
  [[nodiscard]] const std::vector<std::string>& target_names() const noexcept { return target_names_; }
  [[nodiscard]] Scaling scaling() const noexcept { return scaling_; }
  [[nodiscard]] const AffineScaling& input_scaling() const noexcept { return input_scaling_; }
  [[nodiscard]] const AffineScaling& target_scaling() const noexcept { return target_scaling_; }
  [[nodiscard]] const Matrix& training_inputs() const noexcept { return X_; }   ///< physical
  [[nodiscard]] const Matrix& training_targets() const noexcept { return Y_; }  ///< physical
  [[nodiscard]] const std::vector<GaussianProcess>& gps() const noexcept { return gps_; }  ///< scaled
  /// A sparse model's inducing inputs (physical units); nullopt for the full GP.
  [[nodiscard]] const std::optional<Matrix>& inducing_inputs() const noexcept { return inducing_; }
  /// The linear prior mean's coefficients W (targets x inputs, scaled units: the scaled
  /// target's mean is W x_s); nullopt for the zero prior mean.
  [[nodiscard]] const std::optional<Matrix>& linear_mean() const noexcept { return linear_mean_; }

  /// The sample period [s] the targets are differences over, when known: a controller
  /// of another period must not use the model.
  [[nodiscard]] std::optional<double> sample_period() const noexcept { return sample_period_; }
  void set_sample_period(std::optional<double> seconds) noexcept { sample_period_ = seconds; }

  /// How each target's training ended, when known (train sets it, the XML model file
  /// keeps it); empty otherwise. One per target.
  struct TrainingReport {
    double log_evidence = 0;   ///< log p(y | X, theta) of the scaled targets
    double gradient_norm = 0;  ///< TrainingResult::projected_gradient_norm
    int starts = 0, converged_starts = 0;
    /// The hyperparameters on a bound, as "l[NAME]=lower", "sf=upper", "sn=lower".
    std::vector<std::string> active_bounds;
    /// The rows the evidence (and the scaling) were fitted on, when they are not the
    /// rows the model is conditioned on (`train --hyper-points`); 0 when they are.
    int evidence_rows = 0;
  };
  [[nodiscard]] const std::vector<TrainingReport>& training_reports() const noexcept { return training_reports_; }
  /// Throws bad_argument unless there is one report per target (or none).
  void set_training_reports(std::vector<TrainingReport> reports);

  /// The options the model was trained with, as `train` names them ("points" = "170",
  /// "restarts" = "3", ...), in its order; metadata that no prediction reads. Empty
  /// when unknown (a model made in code, or a file from before they were recorded).
  using TrainingOptionList = std::vector<std::pair<std::string, std::string>>;
  [[nodiscard]] const TrainingOptionList& training_options() const noexcept { return training_options_; }
  void set_training_options(TrainingOptionList options) { training_options_ = std::move(options); }

  struct PointPrediction {
    Vector mean;
    Vector variance;
    Matrix mean_jacobian;      ///< d mean / dx, targets x inputs (when asked for)
    Matrix variance_jacobian;  ///< d variance / dx
  };
  /// Deterministic prediction at physical x; Jacobians only when `derivatives`.
  [[nodiscard]] PointPrediction predict(const Vector& x, bool with_noise, bool derivatives = false) const;

  /// Prediction at x ~ N(mu, Sigma), physical units. `keep`: see predict_gaussian (it
  /// holds scaled quantities, for predict_vjp at the same mu only).
  [[nodiscard]] GaussianPrediction predict(const Vector& mu, const Matrix& Sigma, PropagationMode mode,
                                           bool with_noise, Linearisation* keep = nullptr) const;

  /// Reverse mode through predict(mu, Sigma, mode, ...), physical units (see
  /// predict_gaussian_vjp); `kept` from predict at this mu. `sigma_inputs` >= 0: the
  /// adjoint of Sigma on its leading sigma_inputs rows and columns only, zero elsewhere
  /// (moment_match_vjp).
  [[nodiscard]] InputAdjoint predict_vjp(const Vector& mu, const Matrix& Sigma, const PredictionAdjoint& adjoint,
                                         PropagationMode mode = PropagationMode::exact,
                                         const Linearisation* kept = nullptr, Eigen::Index sigma_inputs = -1) const;

 private:
  std::vector<std::string> input_names_;
  std::vector<std::string> target_names_;
  Scaling scaling_;
  AffineScaling input_scaling_;
  AffineScaling target_scaling_;
  Matrix X_;
  Matrix Y_;
  std::vector<GaussianProcess> gps_;
  std::optional<Matrix> inducing_;
  std::optional<Matrix> linear_mean_;
  std::optional<double> sample_period_;
  std::vector<TrainingReport> training_reports_;
  TrainingOptionList training_options_;
};

/// One step of state propagation through a model whose first E inputs are the state,
/// in the order of its E targets (the state differences), and whose remaining inputs
/// are a deterministic control u:
///   mu_{k+1} = mu_k + mu_delta,  Sigma_{k+1} = Sigma_k + Sigma_delta + C + C^T,
/// with C = Cov[x_k, delta].
/// When Sigma_k is exactly zero (a measured state: the first step of every horizon)
/// every mode reduces to the deterministic prediction, mu_delta = m(x, u) and
/// Sigma_delta = diag(var(x, u)) with C = 0, and that is what is computed: the same
/// numbers as exact moment matching at a small fraction of its cost.
struct StateDistribution {
  Vector mean;
  Matrix covariance;
};
/// `keep`: what propagate_vjp at this same point reuses (any mode; see Linearisation).
StateDistribution propagate(const GpModel& model, const StateDistribution& state, const Vector& control,
                            PropagationMode mode, bool with_noise, Linearisation* keep = nullptr);

/// Reverse mode through one propagation step in `mode`: from the adjoints of
/// (mu_{k+1}, Sigma_{k+1}) to those of (mu_k, Sigma_k) and of the control u_k. At
/// Sigma_k = 0 it takes the deterministic path too; the covariance adjoint it returns
/// there is that of the deterministic prediction (the Sigma_k-direction is not
/// differentiated, as nothing upstream of a measured state depends on it).
struct StepAdjoint {
  Vector mean;        ///< d loss / d mu_k
  Matrix covariance;  ///< d loss / d Sigma_k (symmetric)
  Vector control;     ///< d loss / d u_k
};

StepAdjoint propagate_vjp(const GpModel& model, const StateDistribution& state, const Vector& control,
                          const Vector& next_mean_adjoint, const Matrix& next_covariance_adjoint,
                          PropagationMode mode = PropagationMode::exact, const Linearisation* kept = nullptr);

/// A measured state: its covariance is exactly zero, so a step is the deterministic
/// prediction (see propagate).
[[nodiscard]] bool is_measured(const StateDistribution& state);
/// The deterministic step from a measured state, given the prediction at [x; u]:
/// mu' = x + m, Sigma' = diag var.
StateDistribution measured_step(const StateDistribution& state, const GpModel::PointPrediction& prediction);
/// Its reverse mode, from a prediction made with its Jacobians (`derivatives`): only
/// the mean and variance gradients; the covariance adjoint is passed on symmetrised.
StepAdjoint measured_step_vjp(const GpModel::PointPrediction& prediction, const Vector& next_mean_adjoint,
                              const Matrix& next_covariance_adjoint);

}  // namespace gpmpc::gp
