#include "controllers/cli/gp_commands.hpp"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <thread>

#include "components/csv.hpp"
#include <Eigen/Eigenvalues>

#include "components/cli/cli_checks.hpp"
#include "components/error.hpp"
#include "components/recorders.hpp"
#include "controllers/gp/evaluation.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/model_file.hpp"

namespace gpmpc::gp {

namespace {

std::vector<std::string> split_names(const std::string& text) {
  std::vector<std::string> names;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');) {
    if (!item.empty()) names.push_back(item);
  }
  return names;
}

Matrix columns(const CsvTable& table, const std::vector<std::string>& names, const std::vector<std::size_t>& rows) {
  Matrix m(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(names.size()));
  for (std::size_t j = 0; j < names.size(); ++j) {
    const auto c = table.column(names[j]);
    for (std::size_t i = 0; i < rows.size(); ++i) {
      m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = table.rows[rows[i]][c];
    }
  }
  return m;
}

struct TrainArgs {
  std::string data, output, inputs, targets, scale = "minmax";
  std::optional<std::size_t> points;
  std::optional<std::size_t> hyper_points;  ///< rows the hyperparameters are fitted on, if not `points`
  int restarts = 0;  ///< 0: the default for the model's kind
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::uint64_t seed = 1;
  double noise_floor = 1e-6;
  double lengthscale_prior = TrainingOptions{}.lengthscale_prior_sd;
  double max_lengthscale_ratio = TrainingOptions{}.max_lengthscale_ratio;
  bool centre_targets = TrainingOptions{}.centre_targets;
  std::optional<double> period;
  std::optional<std::size_t> sparse;  ///< inducing points of a sparse (VFE) model
  std::string inducing = "kmeans";
  std::string mean = "zero";  ///< the GPs' prior mean: zero (a constant) or linear
  std::string mean_targets;   ///< with linear: the targets that get it (empty: all)
};

/// The sample period of the training data: --period, else the constant `period` column
/// that `gpmpc collect` writes; nullopt when neither is there.
std::optional<double> data_period(const CsvTable& table, const TrainArgs& a) {
  if (a.period) {
    require(std::isfinite(*a.period) && *a.period > 0, ErrorCode::bad_argument,
            "--period " + format_real(*a.period) + ": expected a positive sample period [s]");
    return a.period;
  }
  const auto it = std::find(table.header.begin(), table.header.end(), "period");
  if (it == table.header.end() || table.rows.empty()) return std::nullopt;
  const auto c = static_cast<std::size_t>(it - table.header.begin());
  const double p = table.rows.front()[c];
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    require(table.rows[i][c] == p && p > 0, ErrorCode::bad_model_file,
            a.data + ":" + std::to_string(i + 2) + ": column 'period' must hold one positive sample period [s] in every row, got " +
                format_real(table.rows[i][c]) + " after " + format_real(p));
  }
  return p;
}

/// Two columns of one name: which one a reader takes is a guess, so it is an error.
void refuse_duplicate_names(const CsvTable& table) {
  for (std::size_t j = 0; j < table.header.size(); ++j) {
    for (std::size_t k = 0; k < j; ++k) {
      require(table.header[j] != table.header[k], ErrorCode::bad_model_file,
              table.path + ":1: the column name '" + table.header[j] + "' appears twice (columns " +
                  std::to_string(k + 1) + " and " + std::to_string(j + 1) + ")");
    }
  }
}

/// No prediction that is not a finite number is written: it is an error naming the row.
std::string finite_or_throw(double v, Eigen::Index row, const std::string& what, const std::string& points) {
  require(std::isfinite(v), ErrorCode::solver_error,
          points + ":" + std::to_string(row + 2) + ": the prediction of " + what + " is " + format_real(v) +
              ", not a finite number");
  return format_real(v);
}

int train(const TrainArgs& a, std::ostream& out) {
  require(std::isfinite(a.noise_floor) && a.noise_floor >= 0 && a.noise_floor < 1, ErrorCode::bad_argument,
          "--noise-floor " + format_real(a.noise_floor) +
              ": expected the smallest noise std relative to std(target), in [0, 1)");
  require(std::isfinite(a.lengthscale_prior) && a.lengthscale_prior >= 0, ErrorCode::bad_argument,
          "--lengthscale-prior " + format_real(a.lengthscale_prior) +
              ": expected the prior's standard deviation in log lengthscale, > 0 (or 0 for the evidence alone)");
  require(std::isfinite(a.max_lengthscale_ratio) && a.max_lengthscale_ratio > 1, ErrorCode::bad_argument,
          "--max-lengthscale-ratio " + format_real(a.max_lengthscale_ratio) +
              ": expected the largest lengthscale relative to std(input), a finite number > 1");
  (void)check_output_path(a.output, "model file", {a.data});  // before the training, not after
  const auto table = read_csv(a.data);
  refuse_duplicate_names(table);
  const auto period = data_period(table, a);
  const auto inputs = split_names(a.inputs);
  const auto targets = split_names(a.targets);
  require(!inputs.empty() && !targets.empty(), ErrorCode::bad_argument, "--inputs and --targets need at least one column each");
  for (const auto& n : inputs) (void)table.column(n);
  for (const auto& n : targets) (void)table.column(n);
  const std::size_t total = table.rows.size();
  const std::size_t n = std::min(a.points.value_or(total), total);
  require(n > inputs.size(), ErrorCode::bad_model_file,
          a.data + ": " + std::to_string(n) + " rows for " + std::to_string(inputs.size()) +
              " inputs; a GP needs more observations than inputs");
  if (a.hyper_points) {
    require(*a.hyper_points >= n && *a.hyper_points <= total, ErrorCode::bad_argument,
            "--hyper-points " + std::to_string(*a.hyper_points) + ": expected from the " + std::to_string(n) +
                " rows the model is conditioned on (--points) to the " + std::to_string(total) + " rows of " + a.data);
    require(!a.sparse, ErrorCode::bad_argument,
            "--hyper-points with --sparse: a sparse model is conditioned on the rows its hyperparameters are fitted "
            "on; give it more --points instead");
  }
  // Deterministic selection: n rows evenly spread over the file (and as many as
  // --hyper-points for the hyperparameters). Held out: the rows neither uses.
  std::vector<bool> used(total, false);
  const auto spread = [&](std::size_t count) {
    std::vector<std::size_t> rows;
    for (std::size_t k = 0; k < count; ++k) {
      rows.push_back(k * total / count);
      used[rows.back()] = true;
    }
    return rows;
  };
  const std::vector<std::size_t> chosen = spread(n);
  const std::vector<std::size_t> fitted_rows = a.hyper_points ? spread(*a.hyper_points) : chosen;
  std::vector<std::size_t> held_out;
  for (std::size_t i = 0; i < total; ++i) {
    if (!used[i]) held_out.push_back(i);
  }
  const auto inducing = parse_inducing_selection(a.inducing);
  require(inducing.has_value(), ErrorCode::bad_argument, "--inducing " + a.inducing + ": expected kmeans, greedy or optimise");
  if (a.sparse) {
    require(*a.sparse <= n, ErrorCode::bad_argument,
            "--sparse " + std::to_string(*a.sparse) + ": more inducing points than the " + std::to_string(n) +
                " training rows; expected 1 to " + std::to_string(n));
    require(a.noise_floor > 0, ErrorCode::bad_argument,
            "--sparse needs a noise floor above 0 (--noise-floor): the VFE bound divides by the noise variance");
  }
  const Matrix X = columns(table, inputs, chosen);
  const Matrix Y = columns(table, targets, chosen);
  // The rows the hyperparameters are fitted on, when they are not the n.
  const Matrix X_fitted = a.hyper_points ? columns(table, inputs, fitted_rows) : Matrix();
  if (a.noise_floor == 0) {
    // Without noise, identical inputs make K singular: name the rows.
    const auto refuse_repeats = [&](const std::vector<std::size_t>& rows, const Matrix& Xr) {
      for (std::size_t i = 0; i < rows.size(); ++i) {
        for (std::size_t j = 0; j < i; ++j) {
          if (Xr.row(static_cast<Eigen::Index>(i)) == Xr.row(static_cast<Eigen::Index>(j))) {
            throw Error(ErrorCode::bad_model_file,
                        a.data + ":" + std::to_string(rows[i] + 2) + ": the inputs (" + a.inputs + ") repeat row " +
                            std::to_string(rows[j] + 2) +
                            "; without noise (--noise-floor 0) the kernel matrix is singular");
          }
        }
      }
    };
    refuse_repeats(chosen, X);
    if (a.hyper_points) refuse_repeats(fitted_rows, X_fitted);
  }
  TrainingOptions options;
  options.restarts = a.restarts;
  options.threads = a.jobs;
  options.seed = a.seed;
  options.noise_floor = a.noise_floor;
  options.lengthscale_prior_sd = a.lengthscale_prior;
  options.max_lengthscale_ratio = a.max_lengthscale_ratio;
  options.centre_targets = a.centre_targets;
  options.sparse_points = a.sparse ? static_cast<Eigen::Index>(*a.sparse) : 0;
  options.inducing = *inducing;
  require(a.mean == "zero" || a.mean == "linear", ErrorCode::bad_argument,
          "--mean " + a.mean + ": expected zero or linear");
  require(a.mean_targets.empty() || a.mean == "linear", ErrorCode::bad_argument,
          "--mean-targets " + a.mean_targets + ": only with --mean linear");
  if (a.mean == "linear") {
    options.linear_mean.assign(targets.size(), a.mean_targets.empty());
    for (const auto& name : split_names(a.mean_targets)) {
      const auto it = std::find(targets.begin(), targets.end(), name);
      require(it != targets.end(), ErrorCode::bad_argument,
              "--mean-targets: '" + name + "' is not one of the --targets (" + a.targets + ")");
      options.linear_mean[static_cast<std::size_t>(it - targets.begin())] = true;
    }
  }
  std::vector<TrainingResult> results;
  const auto start = std::chrono::steady_clock::now();
  GpModel model = [&] {
    try {
      if (!a.hyper_points) return GpModel::train(inputs, targets, X, Y, parse_scaling(a.scale), options, &results);
      // The scaling and the hyperparameters from the larger set of rows, the GP
      // conditioned on the n: the noise estimate of many rows for a model of few.
      const GpModel fitted = GpModel::train(inputs, targets, X_fitted, columns(table, targets, fitted_rows),
                                            parse_scaling(a.scale), options, &results);
      std::vector<Hyperparameters> hyper;
      for (const auto& gp : fitted.gps()) hyper.push_back(gp.hyperparameters());
      GpModel conditioned(inputs, targets, fitted.scaling(), fitted.input_scaling(), fitted.target_scaling(), X, Y,
                          std::move(hyper), std::nullopt, fitted.linear_mean());
      auto reports = fitted.training_reports();
      for (auto& r : reports) r.evidence_rows = static_cast<int>(fitted_rows.size());
      conditioned.set_training_reports(std::move(reports));
      return conditioned;
    } catch (const Error& e) {
      throw Error(e.code(), a.data + ": " + e.what());
    }
  }();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  model.set_sample_period(period);
  // What a user needs to train it again, by train's own option names (not --jobs: the
  // model does not depend on it).
  GpModel::TrainingOptionList given = {{"data-rows", std::to_string(total)}, {"points", std::to_string(n)}};
  if (a.hyper_points) given.emplace_back("hyper-points", std::to_string(*a.hyper_points));
  given.insert(given.end(), {{"scale", a.scale},
                             {"restarts", std::to_string(effective_restarts(options))},
                             {"seed", std::to_string(a.seed)},
                             {"noise-floor", format_real(a.noise_floor)},
                             {"lengthscale-prior", format_real(a.lengthscale_prior)},
                             {"max-lengthscale-ratio", format_real(a.max_lengthscale_ratio)},
                             {"centre-targets", a.centre_targets ? "true" : "false"},
                             {"mean", a.mean}});
  if (!a.mean_targets.empty()) given.emplace_back("mean-targets", a.mean_targets);
  if (a.sparse) {
    given.emplace_back("sparse", std::to_string(*a.sparse));
    given.emplace_back("inducing", a.inducing);
  }
  if (a.period) given.emplace_back("period", format_real(*a.period));
  model.set_training_options(std::move(given));

  out << "trained " << targets.size() << (a.sparse ? " sparse" : "") << " GPs on " << n << " of " << total << " rows of "
      << a.data << " (" << inputs.size() << " inputs, scaling " << a.scale;
  if (a.sparse) out << ", " << *a.sparse << " inducing points by " << a.inducing << ", VFE bound";
  if (a.hyper_points) out << ", scaling and hyperparameters fitted on " << fitted_rows.size() << " rows";
  if (!options.linear_mean.empty()) {
    out << ", linear prior mean on";
    for (std::size_t t = 0; t < targets.size(); ++t) {
      if (options.linear_mean[t]) out << ' ' << targets[t];
    }
  }
  out << ") in " << std::fixed << std::setprecision(3) << seconds << " s\n";
  const Matrix Xh = columns(table, inputs, held_out);
  const Matrix Yh = columns(table, targets, held_out);
  // Training and hold-out errors in physical units, through the scaled GPs' means.
  const Matrix scaled_X = model.input_scaling().to_scaled(X);
  const Matrix scaled_Xh = model.input_scaling().to_scaled(Xh);
  for (std::size_t t = 0; t < targets.size(); ++t) {
    const auto ti = static_cast<Eigen::Index>(t);
    const double sy = model.target_scaling().scale(ti);
    double train_se = 0, hold_se = 0;
    // The scaled mean at a scaled row: the GP's, plus the linear mean's plane.
    const auto scaled_mean = [&](const Matrix& Xs, Eigen::Index i) {
      const Vector x = Xs.row(i).transpose();
      return model.gps()[t].mean(x) + (model.linear_mean() ? model.linear_mean()->row(ti).dot(x) : 0.0);
    };
    for (Eigen::Index i = 0; i < X.rows(); ++i) {
      const double e = scaled_mean(scaled_X, i) * sy + model.target_scaling().offset(ti) - Y(i, ti);
      train_se += e * e;
    }
    for (Eigen::Index i = 0; i < Xh.rows(); ++i) {
      const double e = scaled_mean(scaled_Xh, i) * sy + model.target_scaling().offset(ti) - Yh(i, ti);
      hold_se += e * e;
    }
    const auto& h = model.gps()[t].hyperparameters();
    out << "  " << targets[t] << (a.sparse ? ": log ML bound" : ": log ML")
        << (a.hyper_points ? " (of the " + std::to_string(fitted_rows.size()) + " rows)" : "") << " = "
        << std::setprecision(4)
        << results[t].log_marginal_likelihood
        << std::scientific << std::setprecision(3) << ", sf = " << sy * std::exp(h.log_signal_std)
        << ", sn = " << sy * std::exp(h.log_noise_std) << ", training MSE = " << train_se / static_cast<double>(X.rows())
        << ", hold-out MSE = ";
    if (Xh.rows() > 0) out << hold_se / static_cast<double>(Xh.rows());
    else out << "(no rows held out)";
    if (a.lengthscale_prior > 0) {
      out << std::fixed << std::setprecision(4) << (a.sparse ? ", log posterior bound" : ", log posterior")
          << " (evidence + log prior, up to its constant) = " << -results[t].objective << std::scientific
          << std::setprecision(3);
    }
    const auto& report = model.training_reports()[t];
    out << ", " << results[t].evaluations << " evaluations, " << report.converged_starts << " of " << report.starts
        << " starts converged, |projected gradient| = " << std::setprecision(2) << report.gradient_norm
        << ", on a bound: ";
    if (report.active_bounds.empty()) out << "none";
    for (std::size_t b = 0; b < report.active_bounds.size(); ++b) out << (b ? " " : "") << report.active_bounds[b];
    out << std::fixed << "\n    lengthscales:";
    for (std::size_t d = 0; d < inputs.size(); ++d) {
      out << " " << inputs[d] << "=" << std::scientific << std::setprecision(3)
          << std::exp(h.log_lengthscale(static_cast<Eigen::Index>(d))) * model.input_scaling().scale(static_cast<Eigen::Index>(d));
    }
    out << std::fixed << "\n";
  }
  write_model(model, a.output);
  out << "wrote " << a.output;
  if (model.sample_period()) out << " (sample period " << format_real(*model.sample_period()) << " s)";
  else out << " (no sample period: give --period for a model a controller can use)";
  out << "\n";
  return 0;
}

struct PredictArgs {
  std::string model, points, covariance, output, mode = "exact";
  bool noise = false;
};

int predict(const PredictArgs& a, std::ostream& out) {
  (void)check_output_path(a.output, "predictions", {a.model, a.points, a.covariance});
  const auto model = read_model_file(a.model);
  const auto table = read_csv(a.points);
  refuse_duplicate_names(table);
  const auto& inputs = model.input_names();
  const auto& targets = model.target_names();
  std::vector<std::size_t> rows(table.rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = i;
  Matrix P;
  try {
    P = columns(table, inputs, rows);
  } catch (const Error& e) {
    std::string names;
    for (const auto& n : inputs) names += (names.empty() ? "" : ", ") + n;
    throw Error(ErrorCode::bad_model_file, std::string(e.what()) + " (the model " + a.model + " has the inputs " + names + ")");
  }
  const auto D = static_cast<Eigen::Index>(inputs.size());
  const auto E = static_cast<Eigen::Index>(targets.size());
  std::optional<Matrix> Sigma;
  if (!a.covariance.empty()) {
    const auto cov = read_csv(a.covariance);
    refuse_duplicate_names(cov);
    require(cov.rows.size() == cov.header.size(), ErrorCode::bad_model_file,
            a.covariance + ": a covariance needs as many rows (" + std::to_string(cov.rows.size()) +
                ") as named columns (" + std::to_string(cov.header.size()) + ")");
    Sigma = Matrix::Zero(D, D);
    std::vector<Eigen::Index> index;
    for (const auto& name : cov.header) {
      const auto it = std::find(inputs.begin(), inputs.end(), name);
      require(it != inputs.end(), ErrorCode::bad_model_file,
              a.covariance + ":1: '" + name + "' is not an input of the model " + a.model);
      index.push_back(static_cast<Eigen::Index>(it - inputs.begin()));
    }
    for (std::size_t i = 0; i < cov.rows.size(); ++i) {
      for (std::size_t j = 0; j < cov.header.size(); ++j) {
        const double v = cov.rows[i][j], w = cov.rows[j][i];
        require(std::abs(v - w) <= 1e-12 * std::max(std::abs(v), std::abs(w)), ErrorCode::bad_model_file,
                a.covariance + ":" + std::to_string(i + 2) + ": column '" + cov.header[j] +
                    "': the matrix is not symmetric (" + format_real(v) + " vs " + format_real(w) + ")");
        (*Sigma)(index[i], index[j]) = v;
      }
    }
    // Positive semi-definite up to round-off: a matrix with a clearly negative
    // eigenvalue is no covariance, and gives negative variances.
    const Eigen::SelfAdjointEigenSolver<Matrix> eigen(*Sigma, Eigen::EigenvaluesOnly);
    const double largest = eigen.eigenvalues().cwiseAbs().maxCoeff();
    const double smallest = eigen.eigenvalues().minCoeff();
    require(smallest >= -1e-12 * std::max(largest, 1e-300), ErrorCode::bad_model_file,
            a.covariance + ": the matrix is not positive semi-definite (its smallest eigenvalue is " +
                format_real(smallest) + ", below -1e-12 of its largest, " + format_real(largest) + ")");
  }
  const auto parsed_mode = parse_propagation_mode(a.mode);
  require(parsed_mode.has_value(), ErrorCode::bad_argument,
          "--mode '" + a.mode + "': valid modes are exact, taylor, mean");
  const PropagationMode mode = *parsed_mode;
  PartialFile file(a.output, "predictions", {a.model, a.points, a.covariance});
  std::string line;
  for (const auto& t : targets) line += (line.empty() ? "" : ",") + t + "_mean," + t + "_var";
  if (Sigma) {
    for (Eigen::Index i = 0; i < E; ++i) {
      for (Eigen::Index j = i + 1; j < E; ++j) line += ",cov_" + targets[static_cast<std::size_t>(i)] + "_" + targets[static_cast<std::size_t>(j)];
    }
  }
  file.write(line + "\n");
  for (Eigen::Index r = 0; r < P.rows(); ++r) {
    const Vector x = P.row(r).transpose();
    line.clear();
    if (Sigma) {
      const auto g = model.predict(x, *Sigma, mode, a.noise);
      for (Eigen::Index t = 0; t < E; ++t) {
        const auto& name = targets[static_cast<std::size_t>(t)];
        line += (t ? "," : "") + finite_or_throw(g.mean(t), r, name + " (mean)", a.points) + "," +
                finite_or_throw(g.covariance(t, t), r, name + " (variance)", a.points);
      }
      for (Eigen::Index i = 0; i < E; ++i) {
        for (Eigen::Index j = i + 1; j < E; ++j) line += "," + finite_or_throw(g.covariance(i, j), r, "a covariance", a.points);
      }
    } else {
      const auto p = model.predict(x, a.noise);
      for (Eigen::Index t = 0; t < E; ++t) {
        const auto& name = targets[static_cast<std::size_t>(t)];
        line += (t ? "," : "") + finite_or_throw(p.mean(t), r, name + " (mean)", a.points) + "," +
                finite_or_throw(p.variance(t), r, name + " (variance)", a.points);
      }
    }
    file.write(line + "\n");
  }
  file.finish(true);
  out << "wrote " << P.rows() << " predictions to " << a.output << "\n";
  return 0;
}

struct EvaluateArgs {
  std::string model, data, output;
  bool noise = false;
};

/// Held-out columns of `model`'s inputs and targets from a CSV, naming what is missing.
std::pair<Matrix, Matrix> held_out_columns(const GpModel& model, const CsvTable& table, const std::string& model_file) {
  std::vector<std::size_t> rows(table.rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = i;
  try {
    return {columns(table, model.input_names(), rows), columns(table, model.target_names(), rows)};
  } catch (const Error& e) {
    std::string names;
    for (const auto& n : model.input_names()) names += (names.empty() ? "" : ", ") + n;
    for (const auto& n : model.target_names()) names += ", " + n;
    throw Error(ErrorCode::bad_model_file, std::string(e.what()) + " (the model " + model_file + " has the columns " + names + ")");
  }
}

int evaluate(const EvaluateArgs& a, std::ostream& out) {
  if (!a.output.empty()) (void)check_output_path(a.output, "evaluation report", {a.model, a.data});
  const auto model = read_model_file(a.model);
  const auto table = read_csv(a.data);
  refuse_duplicate_names(table);
  require(!table.rows.empty(), ErrorCode::bad_model_file, a.data + ": no data rows to evaluate on");
  const auto [X, Y] = held_out_columns(model, table, a.model);
  const auto r = evaluate_model(model, X, Y, a.noise);

  // The table, each column as wide as its widest entry.
  const std::vector<std::string> header = {"target", "RMSE", "MAE", "NLPD", "in 1 SD", "in 2 SD", "RMSE zero",
                                           "RMSE mean", "RMSE linear", "vs mean", "vs linear"};
  std::vector<std::vector<std::string>> cells;
  auto fixed = [](double v, int digits) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(digits) << v;
    return s.str();
  };
  auto sci = [](double v) {
    std::ostringstream s;
    s << std::scientific << std::setprecision(3) << v;
    return s.str();
  };
  for (const auto& t : r.targets) {
    cells.push_back({t.target, sci(t.rmse), sci(t.mae), fixed(t.nlpd, 3), fixed(100 * t.coverage_1sd, 1) + " %",
                     fixed(100 * t.coverage_2sd, 1) + " %", sci(t.rmse_zero), sci(t.rmse_mean), sci(t.rmse_linear),
                     fixed(t.ratio_to_mean(), 3), fixed(t.ratio_to_linear(), 3)});
  }
  std::vector<std::size_t> width(header.size());
  for (std::size_t c = 0; c < header.size(); ++c) {
    width[c] = header[c].size();
    for (const auto& row : cells) width[c] = std::max(width[c], row[c].size());
  }
  out << a.model << " on " << r.rows << " rows of " << a.data << ", variances "
      << (r.with_noise ? "with" : "without (--noise adds)") << " the noise; baselines fitted on the model's "
      << model.training_inputs().rows() << " training rows\n";
  auto print_row = [&](const std::vector<std::string>& row) {
    out << std::left << std::setw(static_cast<int>(width[0])) << row[0] << std::right;
    for (std::size_t c = 1; c < row.size(); ++c) out << "  " << std::setw(static_cast<int>(width[c])) << row[c];
    out << "\n";
  };
  print_row(header);
  for (const auto& row : cells) print_row(row);
  for (const auto& t : r.targets) {
    if (t.rmse > t.rmse_linear) {
      out << t.target << ": worse than the linear baseline (RMSE " << sci(t.rmse) << " against " << sci(t.rmse_linear)
          << ")\n";
    }
  }
  if (!a.output.empty()) {
    std::string csv = "target,rows,rmse,mae,nlpd,coverage_1sd,coverage_2sd,rmse_zero,rmse_mean,rmse_linear,"
                      "ratio_to_mean,ratio_to_linear,with_noise\n";
    for (const auto& t : r.targets) {
      csv += t.target + "," + std::to_string(r.rows) + "," + format_real(t.rmse) + "," + format_real(t.mae) + "," +
             format_real(t.nlpd) + "," + format_real(t.coverage_1sd) + "," + format_real(t.coverage_2sd) + "," +
             format_real(t.rmse_zero) + "," + format_real(t.rmse_mean) + "," + format_real(t.rmse_linear) + "," +
             format_real(t.ratio_to_mean()) + "," + format_real(t.ratio_to_linear()) + "," + (r.with_noise ? "1" : "0") +
             "\n";
    }
    write_output_file(a.output, "evaluation report", csv, {a.model, a.data});
    out << "wrote " << a.output << "\n";
  }
  return 0;
}

}  // namespace

std::vector<CommandExtension> gp_commands() {
  std::vector<CommandExtension> commands;
  commands.push_back({"train", "train one SE-ARD GP per target column by evidence maximisation",
                      [](CLI::App& c) {
                        auto args = std::make_shared<TrainArgs>();
                        c.add_option("data", args->data, "CSV with a header of column names")->required();
                        c.add_option("--inputs", args->inputs, "comma-separated input columns")->required();
                        c.add_option("--targets", args->targets, "comma-separated target columns")->required();
                        c.add_option("--points", args->points, "use N rows, evenly spread; the rest is held out")
                            ->check(unsigned_in(1, 10'000'000));
                        c.add_option("--hyper-points", args->hyper_points,
                                     "fit the scaling and the hyperparameters on N rows, evenly spread, and "
                                     "condition the GP on the --points rows: the noise estimate of many rows "
                                     "for a model of few")
                            ->check(unsigned_in(1, 10'000'000));
                        c.add_option("--scale", args->scale, "none, standard or minmax")->capture_default_str();
                        c.add_option("--restarts", args->restarts,
                                     "optimiser starts per target (default: " + std::to_string(kDefaultRestarts) +
                                         "; " + std::to_string(kDefaultSparseRestarts) + " with --sparse)")
                            ->check(unsigned_in(1, 1000));
                        c.add_option("--jobs", args->jobs,
                                     "threads, one optimiser run each (default: the number of cores); "
                                     "the model does not depend on it")
                            ->check(unsigned_in(1, 4096));
                        c.add_option("--seed", args->seed, "seed of the spread starts")->capture_default_str()->check(seed_check());
                        c.add_option("--noise-floor", args->noise_floor, "smallest noise std relative to std(target)")
                            ->capture_default_str();
                        c.add_option("--lengthscale-prior", args->lengthscale_prior,
                                     "MAP training: a log-normal prior of this sd on every lengthscale, "
                                     "scaled to the input count (0: the evidence alone)")
                            ->capture_default_str();
                        c.add_option("--max-lengthscale-ratio", args->max_lengthscale_ratio,
                                     "lengthscales stay within [1/R, R] std(input) (a box and a soft curb); "
                                     "at a high signal-to-noise ratio 100 can bind")
                            ->capture_default_str();
                        c.add_flag("--centre-targets,!--no-centre-targets", args->centre_targets,
                                   "offset the targets by their training mean under every --scale, so "
                                   "that far from the data the model predicts that mean (the default); "
                                   "--no-centre-targets scales them as the inputs are")
                            ->capture_default_str();
                        c.add_option("--period", args->period,
                                     "sample period [s] of the data (default: its 'period' column)");
                        c.add_option("--sparse", args->sparse,
                                     "a sparse (VFE) GP on M inducing points, for large data and fast moment matching")
                            ->check(unsigned_in(1, 10'000'000));
                        c.add_option("--mean", args->mean,
                                     "the GPs' prior mean: zero (a constant, the targets' offset) or linear "
                                     "(least squares in the inputs, for targets that are mostly linear in them)")
                            ->capture_default_str();
                        c.add_option("--mean-targets", args->mean_targets,
                                     "with --mean linear: the comma-separated targets that get the linear "
                                     "mean (default: all); the others keep the zero mean");
                        c.add_option("--inducing", args->inducing, "how the inducing points are chosen: kmeans, greedy, or optimise (k-means, then moved with the hyperparameters)")
                            ->capture_default_str();
                        c.add_option("-o,--output", args->output, "model file to write")->required();
                        return [args](std::ostream& out, std::ostream&) { return train(*args, out); };
                      }});
  commands.push_back({"predict", "predict with a GP model at the points of a CSV",
                      [](CLI::App& c) {
                        auto args = std::make_shared<PredictArgs>();
                        c.add_option("model", args->model, "model file")->required();
                        c.add_option("points", args->points, "CSV with a header of input names")->required();
                        c.add_option("--input-cov", args->covariance, "CSV: header of input names, then the covariance rows");
                        c.add_option("--mode", args->mode, "exact, taylor or mean")->capture_default_str();
                        c.add_flag("--noise", args->noise, "include the noise variance");
                        c.add_option("-o,--output", args->output, "CSV to write")->required();
                        return [args](std::ostream& out, std::ostream&) { return predict(*args, out); };
                      }});
  commands.push_back({"evaluate", "judge a GP model on held-out data: errors, calibration and baselines",
                      [](CLI::App& c) {
                        auto args = std::make_shared<EvaluateArgs>();
                        c.add_option("model", args->model, "model file")->required();
                        c.add_option("data", args->data, "CSV with the model's input and target columns")->required();
                        c.add_flag("--noise", args->noise, "include the noise variance (for noisy targets, as they are)");
                        c.add_option("-o,--output", args->output, "CSV report to write");
                        return [args](std::ostream& out, std::ostream&) { return evaluate(*args, out); };
                      }});
  return commands;
}

}  // namespace gpmpc::gp
