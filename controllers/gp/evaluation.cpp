#include "controllers/gp/evaluation.hpp"

#include <Eigen/QR>
#include <cmath>
#include <numbers>

#include "components/error.hpp"

namespace gpmpc::gp {

ModelEvaluation evaluate_model(const GpModel& model, const Matrix& X, const Matrix& Y, bool with_noise) {
  const auto D = static_cast<Eigen::Index>(model.input_names().size());
  const auto E = static_cast<Eigen::Index>(model.target_names().size());
  require(X.rows() > 0 && X.rows() == Y.rows() && X.cols() == D && Y.cols() == E, ErrorCode::bad_argument,
          "evaluate: expected rows x " + std::to_string(D) + " inputs and rows x " + std::to_string(E) +
              " targets, at least one row");
  const Eigen::Index n = X.rows();
  // Baselines on the model's own training rows: the mean, and least squares affine in
  // the inputs (through a column-pivoting QR, which copes with collinear inputs).
  const Matrix& Xt = model.training_inputs();
  const Matrix& Yt = model.training_targets();
  Matrix At(Xt.rows(), D + 1);
  At << Xt, Vector::Ones(Xt.rows());
  const Matrix coefficients = At.colPivHouseholderQr().solve(Yt);
  Matrix Ah(n, D + 1);
  Ah << X, Vector::Ones(n);
  const Matrix linear = Ah * coefficients;
  const Vector training_mean = Yt.colwise().mean().transpose();

  ModelEvaluation result;
  result.rows = static_cast<std::size_t>(n);
  result.with_noise = with_noise;
  for (Eigen::Index a = 0; a < E; ++a) {
    TargetEvaluation t;
    t.target = model.target_names()[static_cast<std::size_t>(a)];
    result.targets.push_back(t);
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto p = model.predict(X.row(i).transpose(), with_noise);
    for (Eigen::Index a = 0; a < E; ++a) {
      auto& t = result.targets[static_cast<std::size_t>(a)];
      const double m = p.mean(a), v = p.variance(a), y = Y(i, a);
      require(std::isfinite(m) && std::isfinite(v) && v > 0, ErrorCode::solver_error,
              "evaluate: row " + std::to_string(i + 1) + ", target '" + t.target + "': prediction mean " +
                  format_real(m) + ", variance " + format_real(v) + " (expected finite, variance > 0)");
      const double e = y - m, sd = std::sqrt(v);
      t.rmse += e * e;
      t.mae += std::abs(e);
      t.nlpd += 0.5 * std::log(2 * std::numbers::pi * v) + 0.5 * e * e / v;
      t.coverage_1sd += std::abs(e) <= sd ? 1 : 0;
      t.coverage_2sd += std::abs(e) <= 2 * sd ? 1 : 0;
      t.rmse_zero += y * y;
      t.rmse_mean += (y - training_mean(a)) * (y - training_mean(a));
      t.rmse_linear += (y - linear(i, a)) * (y - linear(i, a));
    }
  }
  const auto rows = static_cast<double>(n);
  for (auto& t : result.targets) {
    t.rmse = std::sqrt(t.rmse / rows);
    t.mae /= rows;
    t.nlpd /= rows;
    t.coverage_1sd /= rows;
    t.coverage_2sd /= rows;
    t.rmse_zero = std::sqrt(t.rmse_zero / rows);
    t.rmse_mean = std::sqrt(t.rmse_mean / rows);
    t.rmse_linear = std::sqrt(t.rmse_linear / rows);
  }
  return result;
}

}  // namespace gpmpc::gp
