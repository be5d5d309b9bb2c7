#include "components/master.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>

namespace gpmpc {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

bool is_feedthrough(const System& system, const Connection& c) {
  return !system.description(c.from).dependencies.empty();
}

/// Kahn's algorithm over the feedthrough connections, ties broken by declaration
/// order (the ready component of lowest index goes first) so that the order is
/// deterministic. Components caught in a cycle are left out. O((n + c) log n).
std::vector<std::size_t> topological_order(const System& system) {
  const std::size_t n = system.size();
  std::vector<std::vector<std::size_t>> successors(n);
  std::vector<std::size_t> in_degree(n, 0);
  for (const auto& c : system.connections()) {
    if (!is_feedthrough(system, c)) continue;
    successors[c.from.component].push_back(c.to.component);
    ++in_degree[c.to.component];
  }
  std::priority_queue<std::size_t, std::vector<std::size_t>, std::greater<>> ready;
  for (std::size_t i = 0; i < n; ++i) {
    if (in_degree[i] == 0) ready.push(i);
  }
  std::vector<std::size_t> order;
  order.reserve(n);
  while (!ready.empty()) {
    const std::size_t next = ready.top();
    ready.pop();
    order.push_back(next);
    for (auto s : successors[next]) {
      if (--in_degree[s] == 0) ready.push(s);
    }
  }
  return order;
}

}  // namespace

std::vector<std::size_t> find_algebraic_loop(const System& system) {
  const auto order = topological_order(system);
  if (order.size() == system.size()) return {};
  std::vector<bool> ordered(system.size(), false);
  for (auto i : order) ordered[i] = true;
  // Every component left out has a feedthrough predecessor that is also left out, so
  // walking predecessors from any of them must revisit one: that closes the loop.
  const auto& connections = system.connections();
  // Each left-out component's first feedthrough connection from another left-out one.
  std::vector<std::size_t> first_driver(system.size(), connections.size());
  for (std::size_t c = 0; c < connections.size(); ++c) {
    const auto to = connections[c].to.component;
    if (first_driver[to] == connections.size() && !ordered[to] && !ordered[connections[c].from.component] &&
        is_feedthrough(system, connections[c])) {
      first_driver[to] = c;
    }
  }
  std::size_t here = 0;
  while (ordered[here]) ++here;
  std::vector<std::size_t> path_components{here};
  std::vector<std::size_t> position(system.size(), system.size());  // in path_components
  position[here] = 0;
  std::vector<std::size_t> path_edges;  // path_edges[i] drives path_components[i]
  while (true) {
    const std::size_t edge = first_driver[here];
    here = connections[edge].from.component;
    path_edges.push_back(edge);
    if (position[here] != system.size()) {
      const auto first = position[here];
      std::vector<std::size_t> loop(path_edges.begin() + static_cast<std::ptrdiff_t>(first),
                                    path_edges.end());
      std::reverse(loop.begin(), loop.end());  // in the direction of the signal flow
      return loop;
    }
    position[here] = path_components.size();
    path_components.push_back(here);
  }
}

std::string describe_algebraic_loop(const System& system, const std::vector<std::size_t>& loop) {
  std::string cycle;
  for (auto c : loop) {
    const auto& connection = system.connections()[c];
    cycle += (cycle.empty() ? "" : ", ") + system.name_of(connection.from) + " -> " +
             system.name_of(connection.to);
  }
  return "algebraic loop among direct-feedthrough outputs: " + cycle +
         " (each of these outputs depends directly on its component's inputs)";
}

std::optional<std::int64_t> whole_steps(double span, double step) {
  if (!(std::isfinite(span) && std::isfinite(step) && step > 0 && span > 0)) return std::nullopt;
  const double ratio = span / step;
  if (!(ratio >= 0.5 && ratio <= kMaxSteps)) return std::nullopt;
  const double rounded = std::round(ratio);
  const double allowance = 1e-6 + 8 * std::numeric_limits<double>::epsilon() * ratio;
  if (std::abs(ratio - rounded) > allowance) return std::nullopt;
  return static_cast<std::int64_t>(rounded);  // 1 .. 1e12: exact in both types
}

std::int64_t step_count(const Experiment& e) {
  require(std::isfinite(e.step_size) && e.step_size > 0, ErrorCode::bad_scenario,
          "communication step " + format_real(e.step_size) + " must be positive");
  require(std::isfinite(e.start_time) && std::isfinite(e.stop_time) && e.stop_time > e.start_time,
          ErrorCode::bad_scenario,
          "stop time " + format_real(e.stop_time) + " must be after start time " +
              format_real(e.start_time));
  const double span = e.stop_time - e.start_time, ratio = span / e.step_size;
  require(ratio >= 0.5, ErrorCode::bad_scenario,
          "stop - start = " + format_real(span) + " s is less than one communication step of " +
              format_real(e.step_size) + " s");
  require(ratio <= kMaxSteps, ErrorCode::bad_scenario,
          "stop - start = " + format_real(span) + " s is " + format_real(ratio) + " communication steps of " +
              format_real(e.step_size) + " s; at most 1e12 are allowed");
  const auto steps = whole_steps(span, e.step_size);
  require(steps.has_value(), ErrorCode::bad_scenario,
          "stop - start = " + format_real(span) + " s is not a whole number of communication steps of " +
              format_real(e.step_size) + " s (it is " + format_real(ratio) + " steps)");
  return *steps;
}

Master::Master(System& system, Experiment experiment)
    : system_(system), experiment_(experiment), steps_(step_count(experiment)) {
  const auto& connections = system_.connections();
  inputs_of_.assign(system_.size(), {});
  feedthrough_.assign(connections.size(), false);
  for (std::size_t c = 0; c < connections.size(); ++c) {
    inputs_of_[connections[c].to.component].push_back(c);
    feedthrough_[c] = is_feedthrough(system_, connections[c]);
  }
  for (std::size_t i = 0; i < system_.size(); ++i) {
    const auto period = system_.period_steps(i);
    require(steps_ % period == 0, ErrorCode::bad_scenario,
            system_.component(i).instance_name() + ": the run of " + std::to_string(steps_) +
                " steps is not a whole number of its periods of " + std::to_string(period) +
                " steps");
  }
  if (experiment_.coupling == CouplingScheme::gauss_seidel) {
    const auto loop = find_algebraic_loop(system_);
    if (!loop.empty()) {
      throw Error(ErrorCode::invalid_connection, describe_algebraic_loop(system_, loop));
    }
    order_ = topological_order(system_);
  } else {
    order_.resize(system_.size());
    for (std::size_t i = 0; i < order_.size(); ++i) order_[i] = i;
  }
}

void Master::transfer(const Connection& c) {
  const Component& source = system_.component(c.from.component);
  Component& target = system_.component(c.to.component);
  switch (source.variable(c.from.vr).type) {
    case ValueType::real: target.set_real(c.to.vr, source.get_real(c.from.vr)); break;
    case ValueType::integer: target.set_integer(c.to.vr, source.get_integer(c.from.vr)); break;
    case ValueType::boolean: target.set_boolean(c.to.vr, source.get_boolean(c.from.vr)); break;
    case ValueType::string: target.set_string(c.to.vr, source.get_string(c.from.vr)); break;
  }
}

void Master::initialize() {
  const std::optional<double> stop = experiment_.stop_time;
  for (std::size_t i = 0; i < system_.size(); ++i) {
    current_ = i;
    auto& c = system_.component(i);
    c.setup_experiment(experiment_.start_time, stop, experiment_.tolerance);
    c.enter_initialization_mode();
  }
  // Entering initialisation computed every output that does not depend on inputs;
  // the rest follow in step order, each after its feedthrough sources.
  for (auto i : order_) {
    current_ = i;
    for (auto k : inputs_of_[i]) transfer(system_.connections()[k]);
    system_.component(i).exit_initialization_mode();
  }
  current_ = kNoComponent;
}

RunReport Master::run() {
  RunReport report;
  report.steps_planned = steps_;
  report.time_reached = experiment_.start_time;
  report.timings.resize(system_.size());
  for (std::size_t i = 0; i < system_.size(); ++i) {
    report.timings[i].component = system_.component(i).instance_name();
  }
  const auto run_start = Clock::now();

  const auto& connections = system_.connections();
  // Values at t_n, taken before anything steps (all of them under Jacobi; under
  // Gauss–Seidel the feedthrough ones are re-read after their source has stepped).
  // Reals, nearly every connection, take a path free of variants.
  std::vector<double> snapshot_real(connections.size());
  std::vector<Value> snapshot(connections.size());
  std::vector<bool> is_real(connections.size());
  for (std::size_t c = 0; c < connections.size(); ++c) {
    is_real[c] = system_.description(connections[c].from).type == ValueType::real;
  }
  std::int64_t n = 0;
  bool initialised = false;
  try {
    initialize();
    initialised = true;
    for (auto* o : observers_) o->on_start(system_, experiment_);
    for (auto* o : observers_) o->on_sample(0, experiment_.start_time, system_);
    for (; n < steps_; ++n) {
      const double t = time_at(n);
      for (std::size_t c = 0; c < connections.size(); ++c) {
        const auto& source = system_.component(connections[c].from.component);
        if (is_real[c]) snapshot_real[c] = source.get_real(connections[c].from.vr);
        else snapshot[c] = source.get_value(connections[c].from.vr);
      }
      for (auto i : order_) {
        const auto period = system_.period_steps(i);
        if (n % period != 0) continue;
        current_ = i;
        auto& component = system_.component(i);
        for (auto k : inputs_of_[i]) {
          if (experiment_.coupling == CouplingScheme::gauss_seidel && feedthrough_[k]) {
            transfer(connections[k]);
          } else if (is_real[k]) {
            component.set_real(connections[k].to.vr, snapshot_real[k]);
          } else {
            component.set_value(connections[k].to.vr, snapshot[k]);
          }
        }
        const auto step_start = Clock::now();
        // The step is computed from integers too: the period ends at t_{n+period}.
        component.do_step(t, time_at(n + period) - t);
        report.timings[i].seconds += seconds_since(step_start);
        ++report.timings[i].steps;
      }
      current_ = kNoComponent;
      report.steps_done = n + 1;
      report.time_reached = time_at(n + 1);
      for (auto* o : observers_) o->on_sample(n + 1, report.time_reached, system_);
    }
    for (std::size_t i = 0; i < system_.size(); ++i) {
      current_ = i;
      system_.component(i).terminate();
    }
    current_ = kNoComponent;
    report.completed = true;
  } catch (const std::exception& e) {
    report.completed = false;
    report.failure_code = ErrorCode::component_error;
    if (const auto* error = dynamic_cast<const Error*>(&e)) report.failure_code = error->code();
    const std::string where = current_ == kNoComponent
                                  ? std::string("while recording")
                                  : "in component '" + system_.component(current_).instance_name() + "'";
    report.failure = (initialised ? "run stopped at t = " + format_real(time_at(n)) + " s (step " +
                                        std::to_string(n) + " of " + std::to_string(steps_) + ")"
                                  : std::string("initialisation failed")) +
                     " " + where + ": " + e.what();
    for (std::size_t i = 0; i < system_.size(); ++i) {
      auto& c = system_.component(i);
      if (c.state() == LifecycleState::stepping) c.terminate();
    }
  }
  report.wall_seconds = seconds_since(run_start);
  for (auto* o : observers_) o->on_finish(report, system_);
  return report;
}

}  // namespace gpmpc
