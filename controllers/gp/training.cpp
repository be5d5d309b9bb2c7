#include "controllers/gp/training.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <limits>
#include <mutex>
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

namespace {

/// One target's multi-start, shared by the tasks that run its starts. The start points
/// are drawn up front, in start order, so the draws do not depend on the schedule; each
/// run writes only its own start's slots, and the decisions read them only after the
/// runs they depend on have finished (see train_hyperparameters).
struct MultiStart {
  const TrainingProblem* problem = nullptr;
  HyperparameterBox box;
  std::vector<double> lower, upper;
  std::vector<std::vector<double>> x;  ///< per start: its start point, then its end point
  std::vector<StartRecord> records;
  std::vector<int> evaluations;        ///< per start, over its runs
  std::atomic<int> pending{0};         ///< runs of the current phase still to finish
  std::atomic<bool> failed{false};
  std::exception_ptr error;            ///< written by the one task that sets `failed`
  TrainingResult result;
};

/// The start points of train_hyperparameters: the data-driven guess, the short start,
/// the long start, then spread starts deterministic from the seed.
std::vector<std::vector<double>> start_points(const HyperparameterBox& box, const TrainingOptions& options,
                                              int starts) {
  const Eigen::Index D = box.log_input_spread.size();
  const auto P = static_cast<unsigned>(D + 2);
  const std::vector<double> lower = to_std(box.lower), upper = to_std(box.upper), guess = to_std(box.guess);
  Random random(options.seed);
  std::vector<std::vector<double>> points;
  for (int start = 0; start < starts; ++start) {
    std::vector<double> x = guess;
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
    } else if (start > 2) {
      // Spread starts: each lengthscale log-uniform over its whole box (the basins of
      // an evidence landscape differ mostly in the lengthscales), sf and sn within
      // +-1.5 of the guess in log space, clipped.
      for (unsigned i = 0; i < P; ++i) {
        const double u = random.uniform();
        x[i] = i < static_cast<unsigned>(D) ? lower[i] + (upper[i] - lower[i]) * u
                                            : std::clamp(guess[i] + 3.0 * (u - 0.5), lower[i], upper[i]);
      }
    }
    points.push_back(std::move(x));
  }
  return points;
}

/// One L-BFGS run of start `start` from its point (updated in place), at most
/// `evaluations` objective calls, on an objective of its own. Returns the value reached,
/// +inf when the start failed outright; `best_by_checkpoint`, when given, receives the
/// best value among the first `checkpoint` evaluations.
double run_start(MultiStart& m, std::size_t start, int evaluations, int checkpoint = 0,
                 double* best_by_checkpoint = nullptr) {
  const TrainingProblem& p = *m.problem;
  const NegativeEvidence evidence = p.make_evidence();
  Objective data{&evidence, &m.box.log_input_spread, &p.options, 0, nullptr, 0, checkpoint,
                 std::numeric_limits<double>::infinity()};
  std::vector<double>& x = m.x[start];
  nlopt::opt opt(nlopt::LD_LBFGS, static_cast<unsigned>(x.size()));
  opt.set_lower_bounds(m.lower);
  opt.set_upper_bounds(m.upper);
  opt.set_min_objective(objective, &data);
  opt.set_maxeval(evaluations);
  // Measured on the quadrotor data: tighter tolerances change log ML by < 1e-3.
  opt.set_ftol_rel(1e-8);
  opt.set_xtol_rel(1e-6);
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
  m.evaluations[start] += data.evaluations;
  if (best_by_checkpoint != nullptr) *best_by_checkpoint = data.best_by_checkpoint;
  return std::isfinite(value) ? value : std::numeric_limits<double>::infinity();
}

/// The result: the converged start of highest evidence (with the lengthscale prior, of
/// highest posterior), a tie going to the earlier start. Each converged start is an
/// optimum of the penalised objective, so each respects the curbs; choosing by the
/// evidence itself makes the reported evidence, not just the objective, monotone in R.
/// With the prior the evidence alone would pick the very optimum the prior is there to
/// avoid; the posterior is then what is monotone in R.
void finish(MultiStart& m) {
  const TrainingProblem& p = *m.problem;
  const NegativeEvidence evidence = p.make_evidence();
  const auto P = static_cast<Eigen::Index>(m.lower.size());
  double best_value = std::numeric_limits<double>::infinity();
  double best_evidence = -std::numeric_limits<double>::infinity();
  const std::vector<double>* best_x = nullptr;
  for (std::size_t start = 0; start < m.records.size(); ++start) {
    StartRecord& record = m.records[start];
    if (!record.converged || !std::isfinite(record.final_objective)) continue;
    record.log_evidence = -evidence(Eigen::Map<const Vector>(m.x[start].data(), P), nullptr);
    const bool better = p.options.lengthscale_prior_sd > 0 ? record.final_objective < best_value
                                                           : record.log_evidence > best_evidence;
    if (best_x == nullptr || better) {
      best_evidence = record.log_evidence;
      best_value = record.final_objective;
      best_x = &m.x[start];
    }
  }
  require(std::isfinite(best_value) && best_x != nullptr, ErrorCode::solver_error,
          "hyperparameter optimisation failed from every start");
  TrainingResult& best = m.result;
  best.hyper = Hyperparameters::unpack(Eigen::Map<const Vector>(best_x->data(), P));
  best.log_marginal_likelihood = best_evidence;
  best.objective = best_value;
  best.evaluations = 0;
  for (const int e : m.evaluations) best.evaluations += e;
  best.starts = m.records;
  // The end point's gradient, projected onto the box.
  Objective data{&evidence, &m.box.log_input_spread, &p.options, 0, nullptr, 0, 0,
                 std::numeric_limits<double>::infinity()};
  Vector g;
  (void)penalised(data, best.hyper.pack(), &g);
  record_end(Eigen::Map<const Vector>(best_x->data(), P), g, m.box, best);
}

/// A queue of tasks run by a fixed pool; a task may queue more. run() returns when the
/// queue is empty and no task is running.
class TaskPool {
 public:
  using Task = std::function<void()>;
  void push(Task task) {
    {
      const std::lock_guard lock(mutex_);
      tasks_.push_back(std::move(task));
    }
    ready_.notify_one();
  }
  void run(int threads) {
    auto work = [this] {
      std::unique_lock lock(mutex_);
      for (;;) {
        ready_.wait(lock, [this] { return !tasks_.empty() || running_ == 0; });
        if (tasks_.empty()) break;
        Task task = std::move(tasks_.front());
        tasks_.pop_front();
        ++running_;
        lock.unlock();
        task();  // tasks do not throw (they keep their errors)
        lock.lock();
        --running_;
        ready_.notify_all();
      }
    };
    std::vector<std::jthread> pool;
    for (int t = 1; t < std::max(1, threads); ++t) pool.emplace_back(work);
    work();
  }

 private:
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<Task> tasks_;
  int running_ = 0;
};

}  // namespace

std::vector<TrainingResult> train_hyperparameters(const std::vector<TrainingProblem>& problems, int threads) {
  std::vector<MultiStart> targets(problems.size());
  TaskPool pool;
  // A task of target m: runs `body`, keeps its first error, and calls `then` after the
  // last run of the phase (pending reaching 0) unless the target has failed.
  auto task = [&pool](MultiStart& m, std::function<void()> body, std::function<void()> then) {
    pool.push([&m, body = std::move(body), then = std::move(then)] {
      if (!m.failed.load()) {
        try {
          body();
        } catch (...) {
          if (!m.failed.exchange(true)) m.error = std::current_exception();
        }
      }
      if (m.pending.fetch_sub(1) == 1 && !m.failed.load()) {
        try {
          then();
        } catch (...) {
          if (!m.failed.exchange(true)) m.error = std::current_exception();
        }
      }
    });
  };
  for (std::size_t t = 0; t < problems.size(); ++t) {
    MultiStart& m = targets[t];
    const TrainingProblem& p = problems[t];
    m.problem = &p;
    m.box = hyperparameter_box(*p.X, *p.y, p.options);
    m.lower = to_std(m.box.lower);
    m.upper = to_std(m.box.upper);
    const int starts = p.options.restarts > 0 ? p.options.restarts : kDefaultRestarts;
    m.x = start_points(m.box, p.options, starts);
    m.records.assign(static_cast<std::size_t>(starts), StartRecord{});
    m.evaluations.assign(static_cast<std::size_t>(starts), 0);
    const int screen = std::max(1, p.options.screening_evaluations);
    const auto keep = static_cast<std::size_t>(std::max(1, p.options.converged_candidates));
    // The multi-start (see TrainingOptions::converged_candidates), in two phases.
    // Phase 1, every start at once: start 0, the data-driven guess, runs straight to
    // convergence, and its best value within the first `screening_evaluations` (what a
    // capped run of it would have returned) ranks it beside the others; every other
    // start is screened.
    // Phase 2, after the last of them: in start order, a start is converged when fewer
    // than `keep` earlier starts screened as well or better (a tie goes to the earlier
    // start). The decision for start r reads starts 0..r only, so R restarts converge
    // every start R - 1 did, and the result never falls as R grows. Every run is
    // deterministic from its start point, so neither the thread count nor the order in
    // which the runs finish changes the result.
    auto phase2 = [&m, &task, keep] {
      std::vector<std::size_t> chosen;
      for (std::size_t r = 1; r < m.records.size(); ++r) {
        const double s = m.records[r].screened_objective;
        const auto better = static_cast<std::size_t>(
            std::count_if(m.records.begin(), m.records.begin() + static_cast<std::ptrdiff_t>(r),
                          [s](const StartRecord& e) { return e.screened_objective <= s; }));
        if (better < keep && std::isfinite(s)) chosen.push_back(r);
      }
      if (chosen.empty()) {
        finish(m);
        return;
      }
      m.pending.store(static_cast<int>(chosen.size()));
      for (const std::size_t r : chosen) {
        task(
            m,
            [&m, r] {
              StartRecord& record = m.records[r];
              record.final_objective =
                  std::min(record.final_objective, run_start(m, r, m.problem->options.max_evaluations));
              record.converged = true;
            },
            [&m] { finish(m); });
      }
    };
    m.pending.store(starts);
    task(
        m,
        [&m, screen] {
          StartRecord& record = m.records[0];
          double screened = std::numeric_limits<double>::infinity();
          record.final_objective = run_start(m, 0, m.problem->options.max_evaluations, screen, &screened);
          record.screened_objective = std::min(screened, record.final_objective);
          record.converged = true;
        },
        phase2);
    for (int r = 1; r < starts; ++r) {
      task(
          m,
          [&m, r, screen] {
            StartRecord& record = m.records[static_cast<std::size_t>(r)];
            record.screened_objective = run_start(m, static_cast<std::size_t>(r), screen);
            record.final_objective = record.screened_objective;
          },
          phase2);
    }
  }
  pool.run(threads);
  std::vector<TrainingResult> results;
  for (auto& m : targets) {
    if (m.error) std::rethrow_exception(m.error);
    results.push_back(std::move(m.result));
  }
  return results;
}

TrainingResult train_hyperparameters(const NegativeEvidence& evidence, const Matrix& X, const Vector& y,
                                     const TrainingOptions& options) {
  // One thread: the runs share `evidence`, which may hold one workspace.
  const TrainingProblem problem{[&evidence] { return evidence; }, &X, &y, options};
  return std::move(train_hyperparameters({problem}, 1).front());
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
