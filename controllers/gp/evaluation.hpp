#pragma once
/// @file
/// Judging a trained model on held-out data before flying it: per target, the error of
/// its predictive mean, the quality of its predictive variance, and the same error for
/// two baselines fitted on the model's own training rows.

#include <string>
#include <vector>

#include "controllers/gp/gp_model.hpp"

namespace gpmpc::gp {

struct TargetEvaluation {
  std::string target;
  double rmse = 0, mae = 0;  ///< of the predictive mean, physical units
  /// Mean negative log predictive density of the held-out targets under N(mean, var).
  double nlpd = 0;
  double coverage_1sd = 0, coverage_2sd = 0;  ///< share of |error| <= 1 and 2 predicted SD
  double rmse_zero = 0;    ///< predicting 0 (a difference target's "no change")
  double rmse_mean = 0;    ///< predicting the training targets' mean
  double rmse_linear = 0;  ///< least squares, affine in the inputs, on the training rows
  [[nodiscard]] double ratio_to_mean() const { return rmse / rmse_mean; }
  [[nodiscard]] double ratio_to_linear() const { return rmse / rmse_linear; }
};

struct ModelEvaluation {
  std::size_t rows = 0;
  bool with_noise = false;  ///< variances include the noise sn^2 (they should, for noisy targets)
  std::vector<TargetEvaluation> targets;
};

/// X: held-out inputs (rows x the model's inputs), Y: their targets (rows x targets), in
/// physical units. Throws Error(bad_argument) for mismatched sizes or no rows, and
/// Error(solver_error) for a prediction that is not finite or a variance <= 0.
ModelEvaluation evaluate_model(const GpModel& model, const Matrix& X, const Matrix& Y, bool with_noise);

}  // namespace gpmpc::gp
