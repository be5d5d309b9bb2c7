#include "controllers/gp/training.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <limits>
#include <nlopt.hpp>
#include <numbers>
#include <thread>

#include "components/error.hpp"
#include "components/random.hpp"
#include "controllers/gp/kernels/kernels.hpp"

namespace gpmpc::gp {

PairwiseDifferences::PairwiseDifferences(const Matrix& X) : n_(X.rows()) {
  squared_.reserve(static_cast<std::size_t>(X.cols()));
  for (Eigen::Index d = 0; d < X.cols(); ++d) {
    const Eigen::ArrayXd col = X.col(d).array();
    Matrix s(n_, n_);
    for (Eigen::Index j = 0; j < n_; ++j) s.col(j) = (col - col(j)).square().matrix();
    squared_.push_back(std::move(s));
  }
}

EvidenceWorkspace::EvidenceWorkspace(Eigen::Index n)
    : Kf_(n, n), K_(n, n), W_(n, n), scratch_(n, n), alpha_(n) {}

double EvidenceWorkspace::evaluate(const PairwiseDifferences& differences, const Vector& y,
                                   const Vector& theta, Vector* gradient) {
  const Eigen::Index n = differences.size();
  const Eigen::Index D = differences.dimensions();
  std::vector<const double*> squared(static_cast<std::size_t>(D));
  for (Eigen::Index d = 0; d < D; ++d) squared[static_cast<std::size_t>(d)] = differences.squared(d).data();
  if (gradient != nullptr) gradient->resize(D + 2);
  kernels::EvidenceArgs args;
  args.n = n;
  args.d = D;
  args.squared = squared.data();
  args.y = y.data();
  args.theta = theta.data();
  args.gradient = gradient != nullptr ? gradient->data() : nullptr;
  args.Kf = Kf_.data();
  args.K = K_.data();
  args.W = W_.data();
  args.scratch = scratch_.data();
  args.alpha = alpha_.data();
  const auto result = kernels::active().evidence(args);
  if (!result.factorised) throw not_positive_definite(n);
  return result.value;
}

double negative_log_marginal_likelihood(const PairwiseDifferences& differences, const Vector& y,
                                        const Vector& theta, Vector* gradient) {
  EvidenceWorkspace workspace(differences.size());
  return workspace.evaluate(differences, y, theta, gradient);
}

double training_penalty(const Vector& theta, const Vector& log_input_spread, const TrainingOptions& options,
                        Vector* gradient) {
  constexpr double p = 30;
  const Eigen::Index D = theta.size() - 2;
  double penalty = 0;
  auto term = [&](double ratio_log, double limit_log, Eigen::Index plus, Eigen::Index minus) {
    const double u = ratio_log / limit_log;
    penalty += std::pow(u, p);
    if (gradient != nullptr) {
      const double g = p * std::pow(u, p - 1) / limit_log;
      (*gradient)(plus) += g;
      if (minus >= 0) (*gradient)(minus) -= g;
    }
  };
  term(theta(D) - theta(D + 1), std::log(options.max_signal_to_noise), D, D + 1);
  for (Eigen::Index d = 0; d < D; ++d) {
    term(theta(d) - log_input_spread(d), std::log(options.max_lengthscale_ratio), d, -1);
  }
  if (options.lengthscale_prior_sd > 0) {
    const double mu = std::sqrt(2.0) + 0.5 * std::log(12.0 * static_cast<double>(D));
    const double precision = 1.0 / (options.lengthscale_prior_sd * options.lengthscale_prior_sd);
    for (Eigen::Index d = 0; d < D; ++d) {
      const double u = theta(d) - log_input_spread(d) - mu;
      penalty += 0.5 * precision * u * u;
      if (gradient != nullptr) (*gradient)(d) += precision * u;
    }
  }
  return penalty;
}

namespace {

struct Objective {
  const NegativeEvidence* evidence;
  const Vector* log_spread;
  const TrainingOptions* options;
  int evaluations = 0;
  std::exception_ptr error;
  // Per run: its evaluations so far, and the best value among its first `checkpoint`.
  int run_evaluations = 0;
  int checkpoint = 0;
  double best_by_checkpoint = std::numeric_limits<double>::infinity();
};

double penalised(Objective& o, const Vector& theta, Vector* gradient) {
  double value = (*o.evidence)(theta, gradient);
  value += training_penalty(theta, *o.log_spread, *o.options, gradient);
  return value;
}

double objective(unsigned n, const double* x, double* grad, void* data) {
  auto* o = static_cast<Objective*>(data);
  ++o->evaluations;
  try {
    const Vector theta = Eigen::Map<const Vector>(x, n);
    Vector g;
    const double value = penalised(*o, theta, grad != nullptr ? &g : nullptr);
    if (grad != nullptr) Eigen::Map<Vector>(grad, n) = g;
    if (++o->run_evaluations <= o->checkpoint && value < o->best_by_checkpoint) o->best_by_checkpoint = value;
    return value;
  } catch (...) {
    o->error = std::current_exception();
    throw nlopt::forced_stop();
  }
}

double spread(const Eigen::Ref<const Vector>& v) {
  const double mean = v.mean();
  const double sd = std::sqrt((v.array() - mean).square().sum() / std::max<double>(1, static_cast<double>(v.size() - 1)));
  return sd > 0 ? sd : 1.0;
}

}  // namespace

TrainingResult train_hyperparameters(const PairwiseDifferences& differences, const Matrix& X,
                                     const Vector& y, const TrainingOptions& options) {
  EvidenceWorkspace workspace(differences.size());
  const NegativeEvidence evidence = [&](const Vector& theta, Vector* gradient) {
    return workspace.evaluate(differences, y, theta, gradient);
  };
  return train_hyperparameters(evidence, X, y, options);
}

HyperparameterBox hyperparameter_box(const Matrix& X, const Vector& y, const TrainingOptions& options) {
  const Eigen::Index D = X.cols();
  const double y_sd = spread(y);
  HyperparameterBox box{Vector(D + 2), Vector(D + 2), Vector(D + 2), Vector(D)};
  for (Eigen::Index d = 0; d < D; ++d) {
    const double s = std::log(spread(X.col(d)));
    box.log_input_spread(d) = s;
    box.lower(d) = s + std::log(1 / options.max_lengthscale_ratio);  // 1 / 100 is the double 1e-2
    box.upper(d) = s + std::log(options.max_lengthscale_ratio);
    box.guess(d) = s;
  }
  // sf is capped at 10 std(y): beyond it the optimiser can trade ever longer
  // lengthscales for ever larger sf (a near-polynomial fit), where the mean becomes a
  // cancellation of terms ~sf^2 |beta| and loses every digit.
  box.lower(D) = std::log(1e-3 * y_sd);
  box.upper(D) = std::log(10 * y_sd);
  box.guess(D) = std::log(y_sd);
  box.lower(D + 1) = std::log(options.noise_floor * y_sd);
  box.upper(D + 1) = std::log(y_sd);
  box.guess(D + 1) = std::max(std::log(1e-2 * y_sd), box.lower(D + 1));
  return box;
}

namespace {

/// Where theta ended in its box, and the norm of the objective's gradient there with
/// the components that push against an active bound removed.
void record_end(const Eigen::Ref<const Vector>& theta, Vector gradient, const HyperparameterBox& box,
                TrainingResult& result) {
  constexpr double on_bound = 1e-6;  // log space: a relative 1e-6 of the parameter
  result.bounds.clear();
  for (Eigen::Index i = 0; i < theta.size(); ++i) {
    BoundState b = BoundState::inside;
    if (theta(i) <= box.lower(i) + on_bound) b = BoundState::lower;
    else if (theta(i) >= box.upper(i) - on_bound) b = BoundState::upper;
    result.bounds.push_back(b);
    if ((b == BoundState::lower && gradient(i) > 0) || (b == BoundState::upper && gradient(i) < 0)) gradient(i) = 0;
  }
  result.projected_gradient_norm = gradient.norm();
}

std::vector<double> to_std(const Vector& v) { return {v.data(), v.data() + v.size()}; }

}  // namespace

TrainingResult train_hyperparameters(const NegativeEvidence& evidence, const Matrix& X, const Vector& y,
                                     const TrainingOptions& options) {
  const Eigen::Index D = X.cols();
  const auto P = static_cast<unsigned>(D + 2);
  const HyperparameterBox box = hyperparameter_box(X, y, options);
  const std::vector<double> lower = to_std(box.lower), upper = to_std(box.upper), guess = to_std(box.guess);
  const Vector& log_spread = box.log_input_spread;

  Objective data{&evidence, &log_spread, &options, 0, nullptr, 0, 0, std::numeric_limits<double>::infinity()};
  Random random(options.seed);
  // One L-BFGS run from x, at most `evaluations` objective calls; returns the value
  // reached (x is updated), +inf when the start failed outright.
  auto run = [&](std::vector<double>& x, int evaluations) {
    nlopt::opt opt(nlopt::LD_LBFGS, P);
    opt.set_lower_bounds(lower);
    opt.set_upper_bounds(upper);
    opt.set_min_objective(objective, &data);
    opt.set_maxeval(evaluations);
    // Measured on the quadrotor data: tighter tolerances change log ML by < 1e-3.
    opt.set_ftol_rel(1e-8);
    opt.set_xtol_rel(1e-6);
    data.run_evaluations = 0;
    data.best_by_checkpoint = std::numeric_limits<double>::infinity();
    double value = std::numeric_limits<double>::infinity();
    try {
      opt.optimize(x, value);
    } catch (const nlopt::forced_stop&) {
      if (data.error) std::rethrow_exception(data.error);
    } catch (const std::runtime_error&) {
      // L-BFGS ends with "roundoff limited" or a generic failure when its line search
      // cannot progress near an optimum. NLopt has already stored the best point in x
      // and its value; keep it if it is finite.
      value = opt.last_optimum_value();
    }
    return std::isfinite(value) ? value : std::numeric_limits<double>::infinity();
  };
  // The multi-start (see TrainingOptions::converged_candidates). Start 0 is the
  // data-driven guess, run straight to convergence; its best value within the first
  // `screening_evaluations` is what a capped run of it would have returned, and ranks
  // it beside the other starts' screened values.
  TrainingResult best;
  const int starts = std::max(1, options.restarts);
  const int screen = std::max(1, options.screening_evaluations);
  const auto keep = static_cast<std::size_t>(std::max(1, options.converged_candidates));
  double best_value = std::numeric_limits<double>::infinity();
  double best_evidence = -std::numeric_limits<double>::infinity();
  std::vector<double> best_x;
  std::vector<double> screened;  // the screened values so far, for the ranking
  for (int start = 0; start < starts; ++start) {
    std::vector<double> x = guess;
    StartRecord record;
    if (start == 0) {
      data.checkpoint = screen;
      record.final_objective = run(x, options.max_evaluations);
      record.screened_objective = std::min(data.best_by_checkpoint, record.final_objective);
      record.converged = true;
      data.checkpoint = 0;
    } else {
      if (start == 1) {
        // The short start: every lengthscale at 1/10 of its input's spread. Evidence
        // landscapes have two typical basins, smooth-and-noisy (where the data-driven
        // guess leads) and wiggly-and-precise; this start aims at the second.
        for (Eigen::Index d = 0; d < D; ++d) x[static_cast<std::size_t>(d)] = std::max(guess[d] + std::log(0.1), lower[d]);
      } else if (start == 2) {
        // The long start: every lengthscale at 10 times its input's spread and sf at
        // 5 std(y), half its bound: the near-linear fit of a target that is almost a
        // linear function of its inputs (d_z = z_dot dt + ...). With centred targets
        // and the lengthscale prior, the guess and the short start both missed it on
        // d_z of the speed study's data, 400 points (9 % worse hold-out RMSE).
        for (Eigen::Index d = 0; d < D; ++d) x[static_cast<std::size_t>(d)] = std::min(guess[d] + std::log(10.0), upper[d]);
        x[static_cast<std::size_t>(D)] = upper[D] - std::log(2.0);
      } else {
        // Spread starts, deterministic from the seed: each lengthscale log-uniform over
        // its whole box (the basins of an evidence landscape differ mostly in the
        // lengthscales), sf and sn within +-1.5 of the guess in log space, clipped.
        for (unsigned i = 0; i < P; ++i) {
          const double u = random.uniform();
          x[i] = i < static_cast<unsigned>(D) ? lower[i] + (upper[i] - lower[i]) * u
                                              : std::clamp(guess[i] + 3.0 * (u - 0.5), lower[i], upper[i]);
        }
      }
      record.screened_objective = run(x, screen);
      record.final_objective = record.screened_objective;
      // Converged when fewer than `keep` earlier starts screened as well or better
      // (a tie goes to the earlier start).
      const auto better = static_cast<std::size_t>(std::count_if(
          screened.begin(), screened.end(), [&](double v) { return v <= record.screened_objective; }));
      if (better < keep && std::isfinite(record.screened_objective)) {
        record.final_objective = std::min(record.final_objective, run(x, options.max_evaluations));
        record.converged = true;
      }
    }
    screened.push_back(record.screened_objective);
    // The result is the converged start of highest evidence. Each converged start is an
    // optimum of the penalised objective, so each respects the curbs; choosing by the
    // evidence itself makes the reported evidence, not just the objective, monotone in R.
    // With the lengthscale prior the objective is the log posterior, and the start of
    // the highest posterior is chosen: the evidence alone would pick the very optimum
    // the prior is there to avoid. The posterior is then what is monotone in R.
    if (record.converged && std::isfinite(record.final_objective)) {
      record.log_evidence = -evidence(Eigen::Map<const Vector>(x.data(), P), nullptr);
      const bool better = options.lengthscale_prior_sd > 0 ? record.final_objective < best_value
                                                           : record.log_evidence > best_evidence;
      if (best_x.empty() || better) {
        best_evidence = record.log_evidence;
        best_value = record.final_objective;
        best_x = x;
      }
    }
    best.starts.push_back(record);
  }
  require(std::isfinite(best_value) && !best_x.empty(), ErrorCode::solver_error,
          "hyperparameter optimisation failed from every start");
  best.hyper = Hyperparameters::unpack(Eigen::Map<const Vector>(best_x.data(), P));
  best.log_marginal_likelihood = best_evidence;
  best.objective = best_value;
  best.evaluations = data.evaluations;
  // The end point's gradient, projected onto the box.
  Vector g;
  (void)penalised(data, best.hyper.pack(), &g);
  record_end(Eigen::Map<const Vector>(best_x.data(), P), g, box, best);
  return best;
}

void for_each_target(std::size_t count, int threads, const std::function<void(std::size_t)>& body) {
  std::vector<std::exception_ptr> errors(count);
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < count;) {
      try {
        body(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  const auto pool_size = std::min<std::size_t>(count, static_cast<std::size_t>(std::max(1, threads)));
  {
    std::vector<std::jthread> pool;
    for (std::size_t t = 1; t < pool_size; ++t) pool.emplace_back(work);
    work();
  }
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

namespace {

/// The joint objective of optimise_inducing_inputs over x = [vec(Z) column-major,
/// theta_0, theta_1, ...], with the best point it has evaluated.
struct JointObjective {
  const Matrix* X = nullptr;
  std::vector<Vector> targets;
  std::vector<HyperparameterBox> boxes;
  const TrainingOptions* options = nullptr;
  Eigen::Index M = 0;
  int evaluations = 0;
  double best = std::numeric_limits<double>::infinity();
  std::vector<double> best_x;
  std::exception_ptr error;
  bool fatal = false;  ///< the error was not one of the GP's numerical refusals

  double operator()(const double* x, double* grad) {
    const Eigen::Index D = X->cols(), P = D + 2, nz = M * D;
    const Matrix Z = Eigen::Map<const Matrix>(x, M, D);
    const std::size_t T = targets.size();
    std::vector<double> values(T);
    std::vector<Vector> g(T);
    std::vector<Matrix> gz(T);
    for_each_target(T, options->threads, [&](std::size_t t) {
      const Vector theta = Eigen::Map<const Vector>(x + nz + static_cast<Eigen::Index>(t) * P, P);
      const SparseEvidence bound(*X, targets[t], Z);
      const bool want = grad != nullptr;
      values[t] = bound.evaluate(theta, want ? &g[t] : nullptr, want ? &gz[t] : nullptr);
      values[t] += training_penalty(theta, boxes[t].log_input_spread, *options, want ? &g[t] : nullptr);
    });
    double value = 0;
    for (double v : values) value += v;
    if (grad != nullptr) {
      Eigen::Map<Matrix> gZ(grad, M, D);
      gZ.setZero();
      for (std::size_t t = 0; t < T; ++t) {
        gZ += gz[t];
        Eigen::Map<Vector>(grad + nz + static_cast<Eigen::Index>(t) * P, P) = g[t];
      }
    }
    ++evaluations;
    if (value < best) {
      best = value;
      best_x.assign(x, x + nz + static_cast<Eigen::Index>(T) * P);
    }
    return value;
  }
};

double joint_objective(unsigned, const double* x, double* grad, void* data) {
  auto* o = static_cast<JointObjective*>(data);
  try {
    return (*o)(x, grad);
  } catch (const Error&) {
    // An inducing configuration whose K_mm no jitter rescues (points run together):
    // the run stops at the best point so far.
    o->error = std::current_exception();
    throw nlopt::forced_stop();
  } catch (...) {
    o->error = std::current_exception();  // out of memory and the like: rethrown
    o->fatal = true;
    throw nlopt::forced_stop();
  }
}

}  // namespace

void optimise_inducing_inputs(const Matrix& X, const Matrix& Y, Matrix& Z, std::vector<TrainingResult>& results,
                              const TrainingOptions& options) {
  const Eigen::Index M = Z.rows(), D = X.cols(), P = D + 2, nz = M * D;
  const auto T = static_cast<std::size_t>(Y.cols());
  require(Z.cols() == D && X.rows() == Y.rows() && results.size() == T, ErrorCode::bad_argument,
          "optimise_inducing_inputs: inputs, targets, inducing inputs and results do not fit together");
  JointObjective objective;
  objective.X = &X;
  objective.options = &options;
  objective.M = M;
  const auto n = static_cast<std::size_t>(nz + static_cast<Eigen::Index>(T) * P);
  std::vector<double> lower(n), upper(n), x(n);
  for (Eigen::Index d = 0; d < D; ++d) {
    for (Eigen::Index i = 0; i < M; ++i) {
      const auto k = static_cast<std::size_t>(d * M + i);
      lower[k] = X.col(d).minCoeff();
      upper[k] = X.col(d).maxCoeff();
      x[k] = std::clamp(Z(i, d), lower[k], upper[k]);
    }
  }
  for (std::size_t t = 0; t < T; ++t) {
    objective.targets.emplace_back(Y.col(static_cast<Eigen::Index>(t)));
    objective.boxes.push_back(hyperparameter_box(X, objective.targets.back(), options));
    const Vector theta = results[t].hyper.pack();
    for (Eigen::Index i = 0; i < P; ++i) {
      const auto k = static_cast<std::size_t>(nz + static_cast<Eigen::Index>(t) * P + i);
      lower[k] = objective.boxes[t].lower(i);
      upper[k] = objective.boxes[t].upper(i);
      x[k] = std::clamp(theta(i), lower[k], upper[k]);
    }
  }
  nlopt::opt opt(nlopt::LD_LBFGS, static_cast<unsigned>(n));
  opt.set_lower_bounds(lower);
  opt.set_upper_bounds(upper);
  opt.set_min_objective(joint_objective, &objective);
  opt.set_maxeval(std::max(1, options.max_evaluations));
  opt.set_ftol_rel(1e-8);  // as train_hyperparameters
  opt.set_xtol_rel(1e-6);
  double value = 0;
  try {
    opt.optimize(x, value);
  } catch (const nlopt::forced_stop&) {
    // a failed evaluation: keep the best point evaluated before it
  } catch (const std::runtime_error&) {
    // roundoff-limited line search near the optimum, as in train_hyperparameters
  }
  if (objective.fatal || objective.best_x.empty()) {
    if (objective.error) std::rethrow_exception(objective.error);
    throw Error(ErrorCode::solver_error, "optimise_inducing_inputs: no evaluation succeeded");
  }
  const std::vector<double>& best = objective.best_x;
  Z = Eigen::Map<const Matrix>(best.data(), M, D);
  for (std::size_t t = 0; t < T; ++t) {
    const Vector theta = Eigen::Map<const Vector>(best.data() + nz + static_cast<Eigen::Index>(t) * P, P);
    Vector g;
    const double negative_bound = SparseEvidence(X, objective.targets[t], Z).evaluate(theta, &g);
    const double penalty = training_penalty(theta, objective.boxes[t].log_input_spread, options, &g);
    results[t].hyper = Hyperparameters::unpack(theta);
    results[t].log_marginal_likelihood = -negative_bound;
    results[t].objective = negative_bound + penalty;
    results[t].evaluations += objective.evaluations;
    record_end(theta, g, objective.boxes[t], results[t]);
  }
}

}  // namespace gpmpc::gp
