#include "controllers/mpc/solver.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <limits>
#include <nlopt.hpp>

#include "components/error.hpp"

namespace gpmpc::mpc {

namespace {

struct AlgorithmName {
  Algorithm algorithm;
  std::string_view name;
};
constexpr std::array<AlgorithmName, 9> kAlgorithms{{{Algorithm::lbfgs, "lbfgs"},
                                                     {Algorithm::gauss_newton, "gauss_newton"},
                                                     {Algorithm::slsqp, "slsqp"},
                                                     {Algorithm::mma, "mma"},
                                                     {Algorithm::steepest, "steepest"},
                                                     {Algorithm::bobyqa, "bobyqa"},
                                                     {Algorithm::cobyla, "cobyla"},
                                                     {Algorithm::sbplx, "sbplx"},
                                                     {Algorithm::neldermead, "neldermead"}}};

nlopt::algorithm nlopt_algorithm(Algorithm a) {
  switch (a) {
    case Algorithm::lbfgs: return nlopt::LD_LBFGS;
    case Algorithm::slsqp: return nlopt::LD_SLSQP;
    case Algorithm::mma: return nlopt::LD_MMA;
    case Algorithm::bobyqa: return nlopt::LN_BOBYQA;
    case Algorithm::cobyla: return nlopt::LN_COBYLA;
    case Algorithm::sbplx: return nlopt::LN_SBPLX;
    case Algorithm::neldermead: return nlopt::LN_NELDERMEAD;
    case Algorithm::steepest:
    case Algorithm::gauss_newton: break;
  }
  throw Error(ErrorCode::bad_argument, std::string(to_string(a)) + " is not an NLopt algorithm");
}

/// The cost on scaled controls z in [-1, 1]: u = centre + half_width * z. Keeps the
/// best finite point seen, and the first exception thrown inside a callback.
class ScaledProblem {
 public:
  ScaledProblem(ExpectedCost& cost, std::span<const double> lower, std::span<const double> upper)
      : cost_(cost), centre_(lower.size()), half_(lower.size()), u_(lower.size()), grad_u_(lower.size()) {
    for (std::size_t j = 0; j < lower.size(); ++j) {
      centre_[j] = 0.5 * (lower[j] + upper[j]);
      half_[j] = 0.5 * (upper[j] - lower[j]);
    }
  }

  double operator()(std::span<const double> z, std::span<double> grad_z) {
    for (std::size_t j = 0; j < z.size(); ++j) u_[j] = centre_[j] + half_[j] * z[j];
    const double J = cost_.evaluate(u_, grad_z.empty() ? std::span<double>() : std::span<double>(grad_u_));
    for (std::size_t j = 0; j < grad_z.size(); ++j) grad_z[j] = grad_u_[j] * half_[j];
    if (cost_.evaluations() == 1) first_cost_ = J;  // the count restarts with each solve
    last_is_best_ = std::isfinite(J) && J < best_cost_;
    if (last_is_best_) {
      best_cost_ = J;
      best_u_ = u_;
    }
    return J;
  }
  [[nodiscard]] std::vector<double> to_scaled(std::span<const double> u) const {
    std::vector<double> z(u.size());
    for (std::size_t j = 0; j < u.size(); ++j) z[j] = std::clamp((u[j] - centre_[j]) / half_[j], -1.0, 1.0);
    return z;
  }
  /// The cost's Gauss-Newton Hessian at the last evaluation, in scaled controls.
  [[nodiscard]] Matrix scaled_hessian() const {
    const Eigen::Map<const Vector> h(half_.data(), static_cast<Eigen::Index>(half_.size()));
    return h.asDiagonal() * cost_.gauss_newton_hessian() * h.asDiagonal();
  }
  [[nodiscard]] long evaluations() const noexcept { return cost_.evaluations(); }
  [[nodiscard]] bool found() const noexcept { return !best_u_.empty(); }
  /// The cost at the starting point (the first evaluation).
  [[nodiscard]] double first_cost() const noexcept { return first_cost_; }
  [[nodiscard]] double best_cost() const noexcept { return best_cost_; }
  [[nodiscard]] const std::vector<double>& best_controls() const noexcept { return best_u_; }
  /// Whether the last evaluation was at the best point (its trajectory is the solution's).
  [[nodiscard]] bool last_is_best() const noexcept { return last_is_best_; }

  std::exception_ptr error;
  bool saw_non_finite = false;

 private:
  ExpectedCost& cost_;
  std::vector<double> centre_, half_, u_, grad_u_;
  double best_cost_ = std::numeric_limits<double>::infinity();
  double first_cost_ = std::numeric_limits<double>::quiet_NaN();
  bool last_is_best_ = false;
  std::vector<double> best_u_;
};

double nlopt_callback(unsigned n, const double* z, double* grad, void* data) {
  auto& p = *static_cast<ScaledProblem*>(data);
  try {
    const double J = p(std::span<const double>(z, n), grad != nullptr ? std::span<double>(grad, n) : std::span<double>());
    if (!std::isfinite(J)) {
      // NaN or Inf: no algorithm can make progress from here; stop and let the caller
      // fall back.
      p.saw_non_finite = true;
      throw nlopt::forced_stop();
    }
    return J;
  } catch (const nlopt::forced_stop&) {
    throw;
  } catch (...) {
    p.error = std::current_exception();
    throw nlopt::forced_stop();
  }
}

void run_steepest_descent(ScaledProblem& problem, std::vector<double> z, const SolverOptions& o) {
  std::vector<double> g(z.size());
  double J = problem(z, g);
  for (int evaluation = 1; evaluation < o.max_evaluations && std::isfinite(J); ++evaluation) {
    std::vector<double> next(z.size());
    for (std::size_t j = 0; j < z.size(); ++j) next[j] = std::clamp(z[j] - o.step_size * g[j], -1.0, 1.0);
    std::vector<double> g_next(z.size());
    const double J_next = problem(next, g_next);
    if (!std::isfinite(J_next)) {
      problem.saw_non_finite = true;
      return;
    }
    // Eq. (20) takes fixed steps; one that no longer lowers the cost ends the search.
    if (!(J_next < J)) break;
    const bool converged = J - J_next <= o.atol + o.rtol * std::abs(J_next);
    z = std::move(next);
    g = std::move(g_next);
    J = J_next;
    if (converged) break;
  }
  if (!std::isfinite(J)) problem.saw_non_finite = true;
}

/// min g^T d + d^T H d / 2 over lo <= d <= hi (lo <= 0 <= hi), H symmetric positive
/// semi-definite: a primal active-set method. The working set holds variables fixed on
/// a bound. Each pass takes the Newton step of the others as far as the box allows,
/// fixing the variable that blocks it; at the minimiser over the free variables it
/// releases the fixed one whose multiplier has the wrong sign, or stops.
Vector box_qp(const Matrix& H, const Vector& g, const Vector& lo, const Vector& hi) {
  const Eigen::Index n = g.size();
  Vector d = Vector::Zero(n);
  // A relative ridge keeps the free block positive definite when R leaves a control
  // free of cost and the model of it flat.
  const double ridge = 1e-12 * std::max(1.0, H.diagonal().cwiseAbs().maxCoeff());
  std::vector<int> fixed(static_cast<std::size_t>(n), 0);  // -1 on lo, +1 on hi, 0 free
  for (Eigen::Index j = 0; j < n; ++j) {
    if (lo(j) >= 0 && g(j) > 0) fixed[static_cast<std::size_t>(j)] = -1;
    if (hi(j) <= 0 && g(j) < 0) fixed[static_cast<std::size_t>(j)] = 1;
  }
  for (Eigen::Index pass = 0; pass < 6 * n + 10; ++pass) {
    const Vector q = g + H * d;
    std::vector<Eigen::Index> index;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (fixed[static_cast<std::size_t>(j)] == 0) index.push_back(j);
    }
    const auto f = static_cast<Eigen::Index>(index.size());
    Vector step = Vector::Zero(f);
    if (f > 0) {
      Matrix Hf(f, f);
      Vector qf(f);
      for (Eigen::Index a = 0; a < f; ++a) {
        qf(a) = q(index[static_cast<std::size_t>(a)]);
        for (Eigen::Index b = 0; b < f; ++b) Hf(a, b) = H(index[static_cast<std::size_t>(a)], index[static_cast<std::size_t>(b)]);
      }
      Hf.diagonal().array() += ridge;
      step = -Hf.ldlt().solve(qf);
      if (!step.allFinite()) break;
    }
    double t = 1;
    Eigen::Index blocking = -1;
    for (Eigen::Index a = 0; a < f; ++a) {
      const Eigen::Index j = index[static_cast<std::size_t>(a)];
      const double room = step(a) < 0 ? (lo(j) - d(j)) / step(a) : step(a) > 0 ? (hi(j) - d(j)) / step(a) : 1.0;
      if (room < t) {
        t = std::max(room, 0.0);
        blocking = j;
      }
    }
    for (Eigen::Index a = 0; a < f; ++a) {
      const Eigen::Index j = index[static_cast<std::size_t>(a)];
      d(j) = std::clamp(d(j) + t * step(a), lo(j), hi(j));
    }
    if (blocking >= 0) {
      fixed[static_cast<std::size_t>(blocking)] = step(static_cast<Eigen::Index>(
                                                       std::find(index.begin(), index.end(), blocking) - index.begin())) < 0
                                                      ? -1
                                                      : 1;
      d(blocking) = fixed[static_cast<std::size_t>(blocking)] < 0 ? lo(blocking) : hi(blocking);
      continue;
    }
    // The minimiser over the free variables: release the fixed variable whose
    // multiplier most wants it inside, if any.
    const Vector q_new = g + H * d;
    Eigen::Index release = -1;
    double worst = 0;
    for (Eigen::Index j = 0; j < n; ++j) {
      const int side = fixed[static_cast<std::size_t>(j)];
      const double inward = side < 0 ? -q_new(j) : side > 0 ? q_new(j) : 0.0;  // > 0: wants in
      if (inward > worst) {
        worst = inward;
        release = j;
      }
    }
    if (release < 0) break;
    fixed[static_cast<std::size_t>(release)] = 0;
  }
  return d;
}

/// Gauss-Newton with the exact gradient: each step minimises the cost's quadratic
/// model g^T d + d^T H d / 2 (H from ExpectedCost::gauss_newton_hessian) within the
/// box, then backtracks until the Armijo condition holds. It stops when the model
/// predicts, or a step gives, a decrease within the tolerances.
void run_gauss_newton(ScaledProblem& problem, std::vector<double> z_start, const SolverOptions& o) {
  const auto n = static_cast<Eigen::Index>(z_start.size());
  Vector z = Eigen::Map<const Vector>(z_start.data(), n);
  std::vector<double> trial(z_start.size()), g_trial(z_start.size()), g_now(z_start.size());
  double J = problem(z_start, g_now);
  if (!std::isfinite(J)) {
    problem.saw_non_finite = true;
    return;
  }
  while (problem.evaluations() < o.max_evaluations) {
    const Vector g = Eigen::Map<const Vector>(g_now.data(), n);
    const Matrix H = problem.scaled_hessian();
    const Vector d = box_qp(H, g, Vector::Constant(n, -1.0) - z, Vector::Constant(n, 1.0) - z);
    const double slope = g.dot(d);
    const double predicted = -(slope + 0.5 * d.dot(H * d));
    const double tolerance = o.atol + o.rtol * std::abs(J);
    if (!(slope < 0) || predicted <= tolerance) return;  // the model sees no decrease left
    bool accepted = false;
    double alpha = 1;
    // Twelve halvings (a step of 1/4096): a Gauss-Newton step that far off is no step.
    for (int halving = 0; halving < 12 && problem.evaluations() < o.max_evaluations; ++halving, alpha *= 0.5) {
      for (Eigen::Index j = 0; j < n; ++j) trial[static_cast<std::size_t>(j)] = std::clamp(z(j) + alpha * d(j), -1.0, 1.0);
      const double J_trial = problem(trial, g_trial);
      if (!std::isfinite(J_trial)) {
        problem.saw_non_finite = true;
        return;
      }
      if (J_trial <= J + 1e-4 * alpha * slope) {
        accepted = true;
        const bool converged = J - J_trial <= tolerance || alpha * d.cwiseAbs().maxCoeff() <= o.rtol;
        z = Eigen::Map<const Vector>(trial.data(), n);
        std::swap(g_now, g_trial);
        J = J_trial;
        if (converged) return;
        break;
      }
    }
    if (!accepted) return;  // no decrease along the step: rounding level
  }
}

}  // namespace

std::string_view to_string(Algorithm algorithm) noexcept {
  for (const auto& a : kAlgorithms) {
    if (a.algorithm == algorithm) return a.name;
  }
  return "?";
}

std::optional<Algorithm> parse_algorithm(std::string_view text) noexcept {
  for (const auto& a : kAlgorithms) {
    if (a.name == text) return a.algorithm;
  }
  return std::nullopt;
}

std::string algorithm_names() {
  std::string s;
  for (const auto& a : kAlgorithms) s += (s.empty() ? "" : ", ") + std::string(a.name);
  return s;
}

bool uses_gradient(Algorithm algorithm) noexcept {
  return algorithm == Algorithm::lbfgs || algorithm == Algorithm::slsqp || algorithm == Algorithm::mma ||
         algorithm == Algorithm::steepest || algorithm == Algorithm::gauss_newton;
}

SolveResult solve(ExpectedCost& cost, std::span<const double> lower, std::span<const double> upper,
                  std::span<const double> initial, const SolverOptions& options) {
  const auto n = static_cast<std::size_t>(cost.decision_size());
  require(lower.size() == n && upper.size() == n && initial.size() == n, ErrorCode::bad_argument,
          "solve: expected " + std::to_string(n) + " bounds and initial controls");
  for (std::size_t j = 0; j < n; ++j) {
    require(std::isfinite(lower[j]) && std::isfinite(upper[j]) && lower[j] < upper[j], ErrorCode::bad_argument,
            "solve: control bound " + std::to_string(j) + " must be finite with lower < upper");
  }
  require(options.max_evaluations >= 1, ErrorCode::bad_argument, "solve: the evaluation cap must be at least 1");
  cost.reset_evaluations();
  ScaledProblem problem(cost, lower, upper);
  std::vector<double> z = problem.to_scaled(initial);
  SolveResult result;

  if (options.algorithm == Algorithm::steepest) {
    run_steepest_descent(problem, std::move(z), options);
  } else if (options.algorithm == Algorithm::gauss_newton) {
    run_gauss_newton(problem, std::move(z), options);
  } else {
    nlopt::opt opt(nlopt_algorithm(options.algorithm), static_cast<unsigned>(n));
    opt.set_lower_bounds(std::vector<double>(n, -1.0));
    opt.set_upper_bounds(std::vector<double>(n, 1.0));
    opt.set_min_objective(nlopt_callback, &problem);
    opt.set_xtol_rel(options.rtol);
    opt.set_ftol_rel(options.rtol);
    if (options.atol > 0) opt.set_ftol_abs(options.atol);
    opt.set_maxeval(options.max_evaluations);
    if (options.max_seconds > 0) opt.set_maxtime(options.max_seconds);
    if (!uses_gradient(options.algorithm)) {
      // The derivative-free methods' first trust region or simplex: a tenth of the box.
      opt.set_initial_step(std::vector<double>(n, 0.1));
    }
    double value = 0;
    try {
      (void)opt.optimize(z, value);
    } catch (const nlopt::roundoff_limited&) {
      // Progress stopped at rounding level: the best point so far stands.
    } catch (const nlopt::forced_stop&) {
      if (problem.error) std::rethrow_exception(problem.error);
    } catch (const std::exception& e) {
      result.message = std::string("NLopt ") + std::string(to_string(options.algorithm)) + " failed: " + e.what();
      if (problem.found() && problem.best_cost() < problem.first_cost()) {
        result.stopped_early = true;
        result.message += "; the best point found, which lowered the cost, is used";
      }
    }
  }
  result.evaluations = cost.evaluations();
  if (problem.saw_non_finite) {
    result.message = "the expected cost was not finite (NaN or Inf)";
  } else if (!problem.found()) {
    if (result.message.empty()) result.message = "no finite cost was found";
  } else if (result.message.empty() || result.stopped_early) {
    result.success = true;
  }
  if (problem.found()) {
    result.controls = problem.best_controls();
    result.cost = problem.best_cost();
    result.trajectory_is_solution = problem.last_is_best();
  }
  return result;
}

}  // namespace gpmpc::mpc
