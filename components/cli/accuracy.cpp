// `gpmpc accuracy`: the use case "accuracy tests on integrator settings".
//
// Every component with the integrator parameters `solver`, `rtol` and `atol` (the
// plant) is run under each (method, rtol) setting, with atol = rtol, and its
// continuous Real outputs (the state) are compared at every communication point with
// a reference run at rtol = atol = 1e-12 using BDF. All other inputs - the scenario,
// the --set overrides and the seed - are the same in every run.
#include <chrono>
#include <cmath>
#include <iomanip>
#include <optional>

#include "components/cli/cli.hpp"
#include "components/error.hpp"
#include "components/master.hpp"
#include "components/recorders.hpp"
#include "components/scenario.hpp"

namespace gpmpc {

namespace {

struct RunResult {
  std::vector<std::vector<double>> rows;
  std::optional<double> cvode_steps;  ///< absent when no component reports it (e.g. an FMU)
  std::optional<double> rhs_evaluations;
  double wall_seconds = 0;
};

/// A solver counter, or "n/a" when the components do not report it (FMUs do not).
std::string count_text(std::optional<double> value) {
  return value ? std::to_string(static_cast<long long>(*value)) : "n/a";
}

bool has_integrator_settings(const Component& c) {
  return c.find_variable("solver") && c.find_variable("rtol") && c.find_variable("atol");
}

RunResult run_once(const ScenarioSpec& spec, const Registry& registry, LoadOptions options,
                   const std::vector<std::string>& integrated, const std::string& method, double rtol) {
  for (const auto& name : integrated) {
    options.overrides.push_back({name + ".solver", method});
    options.overrides.push_back({name + ".rtol", format_real(rtol)});
    options.overrides.push_back({name + ".atol", format_real(rtol)});
  }
  auto scenario = build_scenario(spec, registry, options);
  std::vector<VariableRef> states;
  for (const auto& name : integrated) {
    const auto index = *scenario.system.find_component(name);
    for (const auto& d : scenario.system.component(index).variables()) {
      if (d.causality == Causality::output && d.type == ValueType::real &&
          d.variability == Variability::continuous) {
        states.push_back({index, d.value_reference});
      }
    }
  }
  Master master(scenario.system, scenario.experiment);
  MemoryRecorder recorder(states);
  master.add_observer(recorder);
  const auto report = master.run();
  if (!report.completed) {
    throw Error(ErrorCode::solver_error, "accuracy run with " + method + ", rtol = " +
                                             format_real(rtol) + ": " + report.failure);
  }
  RunResult result;
  result.rows = recorder.rows();
  result.wall_seconds = report.wall_seconds;
  for (const auto& name : integrated) {
    for (const auto& s : scenario.system.component(*scenario.system.find_component(name)).statistics()) {
      if (s.name == "cvode_steps") result.cvode_steps = result.cvode_steps.value_or(0) + s.value;
      if (s.name == "rhs_evaluations") result.rhs_evaluations = result.rhs_evaluations.value_or(0) + s.value;
    }
  }
  return result;
}

}  // namespace

int run_accuracy(const AccuracyOptions& options, const Registry& registry, std::ostream& out,
                 std::ostream& /*err*/) {
  require(!options.methods.empty(), ErrorCode::bad_argument, "--method: expected at least one of bdf, adams");
  for (const auto& m : options.methods) {
    require(m == "bdf" || m == "adams", ErrorCode::bad_argument,
            "--method: '" + m + "' is not a CVODE method; valid methods are: bdf, adams");
  }
  const auto spec = parse_scenario(options.scenario);
  const LoadOptions load = make_load_options(options.overrides, options.seed);

  std::vector<std::string> integrated;
  {
    const auto probe = build_scenario(spec, registry, load);
    for (std::size_t i = 0; i < probe.system.size(); ++i) {
      if (has_integrator_settings(probe.system.component(i))) {
        integrated.push_back(probe.system.component(i).instance_name());
      }
    }
  }
  require(!integrated.empty(), ErrorCode::bad_scenario,
          options.scenario + ": no component has the integrator parameters solver, rtol and atol");

  const auto reference = run_once(spec, registry, load, integrated, "bdf", options.reference_rtol);
  out << "accuracy of " << options.scenario << " (components:";
  for (const auto& n : integrated) out << " " << n;
  out << "); reference: bdf, rtol = atol = " << format_real(options.reference_rtol) << ", "
      << count_text(reference.cvode_steps) << " steps\n";
  out << "error = max/RMS over every communication point and every continuous output\n";
  out << std::left << std::setw(8) << "method" << std::right << std::setw(10) << "rtol"
      << std::setw(14) << "max error" << std::setw(14) << "RMS error" << std::setw(12)
      << "CVODE steps" << std::setw(12) << "RHS evals" << std::setw(12) << "wall [s]" << "\n";
  for (const auto& method : options.methods) {
    for (const double rtol : options.rtols) {
      const auto run = run_once(spec, registry, load, integrated, method, rtol);
      double max_error = 0, sum_sq = 0;
      std::size_t count = 0;
      for (std::size_t k = 0; k < run.rows.size(); ++k) {
        for (std::size_t j = 0; j < run.rows[k].size(); ++j) {
          const double e = std::abs(run.rows[k][j] - reference.rows[k][j]);
          max_error = std::max(max_error, e);
          sum_sq += e * e;
          ++count;
        }
      }
      out << std::left << std::setw(8) << method << std::right << std::setw(10) << format_real(rtol)
          << std::scientific << std::setprecision(3) << std::setw(14) << max_error << std::setw(14)
          << std::sqrt(sum_sq / static_cast<double>(std::max<std::size_t>(count, 1)))
          << std::setw(12) << count_text(run.cvode_steps) << std::setw(12) << count_text(run.rhs_evaluations)
          << std::fixed << std::setprecision(4) << std::setw(12)
          << run.wall_seconds << std::defaultfloat << "\n";
    }
  }
  return kExitSuccess;
}

}  // namespace gpmpc
