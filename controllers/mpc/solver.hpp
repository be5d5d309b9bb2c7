#pragma once
/// @file
/// Bound-constrained minimisation of the expected cost over the stacked controls.
///
///  - With the analytic gradient (G-PMPC): NLopt's LD_LBFGS, LD_SLSQP or LD_MMA, or the
///    paper's fixed-step steepest descent, eq. (20) with its sign corrected:
///    z <- proj(z - alpha grad h(z)); or Gauss-Newton (`gauss_newton`): the exact
///    gradient with the Hessian model 2 S^T Q S + 2R of the mean path (S: the means'
///    sensitivities to the controls), each step a box-constrained quadratic program
///    followed by an Armijo backtracking search. The real-time MPC codes' choice: a few
///    evaluations where a quasi-Newton method must first learn the curvature.
///  - Without gradients (PMPC): NLopt's LN_BOBYQA, LN_COBYLA, LN_SBPLX or LN_NELDERMEAD.
///
/// Every algorithm works on the controls mapped onto [-1, 1] by their bounds, so that
/// thrusts of newtons and torques of millinewton-metres are equally well conditioned;
/// the cost and the result are in physical units. All are deterministic.

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "controllers/mpc/expected_cost.hpp"

namespace gpmpc::mpc {

enum class Algorithm { lbfgs, gauss_newton, slsqp, mma, steepest, bobyqa, cobyla, sbplx, neldermead };

std::string_view to_string(Algorithm algorithm) noexcept;
/// "lbfgs", "gauss_newton", "slsqp", "mma", "steepest", "bobyqa", "cobyla", "sbplx" or
/// "neldermead";
/// nullopt otherwise.
std::optional<Algorithm> parse_algorithm(std::string_view text) noexcept;
/// The names, for messages: "lbfgs, slsqp, ...".
std::string algorithm_names();
[[nodiscard]] bool uses_gradient(Algorithm algorithm) noexcept;

struct SolverOptions {
  Algorithm algorithm = Algorithm::lbfgs;
  double rtol = 1e-6;       ///< relative tolerance on the scaled controls and on the cost
  double atol = 0;          ///< absolute tolerance on the cost (0: off)
  int max_evaluations = 200;
  double step_size = 0.05;  ///< alpha of the steepest descent, in scaled controls per unit gradient
  /// Wall-time budget per solve [s]; 0 is off (the default: a budget makes the result
  /// depend on the machine's speed, and so breaks byte-identical runs).
  double max_seconds = 0;
};

struct SolveResult {
  std::vector<double> controls;  ///< the best point found, physical units
  double cost = 0;
  long evaluations = 0;
  /// False when no finite cost was found, a cost was not finite, or the solver failed
  /// before any progress; `message` says why.
  bool success = false;
  /// NLopt ended in a generic failure (L-BFGS's line search, now and then) after it had
  /// lowered the cost: the best point found is the result, and `message` says so.
  bool stopped_early = false;
  /// The cost's trajectory() is that of `controls` (the last evaluation was the best).
  bool trajectory_is_solution = false;
  std::string message;
};

/// Minimises `cost` over lower <= u <= upper (each of size decision_size(), finite,
/// lower < upper) from `initial` (clamped into the bounds).
SolveResult solve(ExpectedCost& cost, std::span<const double> lower, std::span<const double> upper,
                  std::span<const double> initial, const SolverOptions& options);

}  // namespace gpmpc::mpc
