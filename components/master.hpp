#pragma once
/// @file
/// The master algorithm: fixed communication step, integer time, Gauss–Seidel or Jacobi.
///
/// Time. Communication point n is t_n = t0 + n*h, computed from the integer n; time is
/// never accumulated. A component with period k*h is stepped at every n divisible by k,
/// with step size k*h.
///
/// Coupling. At the start of step n every output describes t_n (or, for an output with
/// dependencies, the command held since the component's last step).
///  - jacobi: every input is set from the outputs as they stand at t_n, then every
///    component steps. A command therefore reaches its sink one step late.
///  - gauss_seidel (default): components step in a topological order of the connections
///    whose source output has dependencies (direct feedthrough), sources before sinks.
///    Such an input is set from the value its source produced in this same step; every
///    other input is set from the value at t_n. So a discrete controller samples the
///    plant at t_n and the plant integrates over [t_n, t_n+1] with that very command.
///    A cycle among direct-feedthrough connections is an algebraic loop and an error.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "components/observer.hpp"
#include "components/system.hpp"

namespace gpmpc {

enum class CouplingScheme { gauss_seidel, jacobi };

struct Experiment {
  double start_time = 0;                 ///< t0 [s]
  double stop_time = 1;                  ///< [s], a whole number of steps after t0
  double step_size = 0.01;               ///< communication step h [s]
  std::optional<double> tolerance;       ///< passed to setup_experiment
  CouplingScheme coupling = CouplingScheme::gauss_seidel;
};

/// Number of communication steps in [t0, t_stop]; throws bad_scenario when h is not
/// positive and finite or t_stop - t0 is not a whole number of steps (whole_steps).
std::int64_t step_count(const Experiment& experiment);

/// The most communication steps a run may have (10^12: at 1 us of work per step, 11 days).
inline constexpr double kMaxSteps = 1e12;

/// span / step as a whole number of steps, or nullopt when it is not one: fewer than
/// one, more than kMaxSteps, or off a whole number by more than 1e-6 of a step (judged
/// against the step, so that a long run cannot hide a remainder in the count's
/// round-off; the allowance grows only with the division's own rounding).
std::optional<std::int64_t> whole_steps(double span, double step);

/// Indices of the connections around one algebraic loop, in signal-flow order; empty
/// when there is none. The loop is found among variables: each output depends on the
/// inputs it declares, so two components that feed each other are no loop unless the
/// outputs fed back depend on the inputs they drive.
std::vector<std::size_t> find_algebraic_loop(const System& system);
std::string describe_algebraic_loop(const System& system, const std::vector<std::size_t>& loop);

class Master {
 public:
  /// Validates the experiment and derives the step order. Throws bad_scenario for a
  /// bad experiment and invalid_connection naming the cycle for an algebraic loop.
  Master(System& system, Experiment experiment);

  /// Observers must outlive run().
  void add_observer(Observer& observer) { observers_.push_back(&observer); }

  /// Initialises every component, steps to the stop time and terminates. A failure of
  /// a component (in initialisation or in a step) or of an observer ends the run early
  /// with report.completed == false; nothing is thrown for it.
  RunReport run();

  /// Component indices in the order they step under the chosen coupling.
  [[nodiscard]] const std::vector<std::size_t>& step_order() const noexcept { return order_; }
  /// Under Gauss-Seidel, the feedthrough connections whose source steps after their
  /// target (two components feeding each other without an algebraic loop): the target
  /// reads the source's value from before that step.
  [[nodiscard]] const std::vector<std::size_t>& delayed_connections() const noexcept { return delayed_; }
  [[nodiscard]] std::int64_t steps() const noexcept { return steps_; }
  [[nodiscard]] double time_at(std::int64_t n) const noexcept {
    return experiment_.start_time + static_cast<double>(n) * experiment_.step_size;
  }

 private:
  void transfer(const Connection& connection);
  void initialize();
  static constexpr std::size_t kNoComponent = static_cast<std::size_t>(-1);
  std::size_t current_ = kNoComponent;  ///< the component being called, for failure reports

  System& system_;
  Experiment experiment_;
  std::int64_t steps_ = 0;
  std::vector<std::size_t> order_;
  std::vector<std::size_t> delayed_;
  /// For each component, the connections that drive its inputs.
  std::vector<std::vector<std::size_t>> inputs_of_;
  /// Per connection: does its source output have dependencies (direct feedthrough)?
  std::vector<bool> feedthrough_;
  std::vector<Observer*> observers_;
};

}  // namespace gpmpc
