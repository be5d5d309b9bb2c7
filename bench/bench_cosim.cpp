// Benchmarks of the co-simulation core. Run: build/bench/bench_cosim
// (add --benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#ifdef GPMPC_FOREIGN_FMI2
#include <zip.h>
#endif

#include "components/fmi/fmu_archive.hpp"
#include "components/fmi/fmu_export.hpp"
#include "components/fmi/fmu_import.hpp"
#include "components/master.hpp"
#include "components/recorders.hpp"
#include "components/scenario.hpp"
#include "controllers/builtin_components.hpp"
#include "plant/quadrotor_component.hpp"

namespace {

using namespace gpmpc;

// One plant do_step at h = 10 ms, rtol = 1e-6, with the inputs changing every step as
// they do in closed loop (so CVODE restarts each time). Arg: 0 = adams, 1 = bdf.
void BM_PlantDoStep(benchmark::State& state) {
  plant::QuadrotorComponent plant("plant");
  plant.set_string(plant.value_reference("solver"), state.range(0) == 0 ? "adams" : "bdf");
  plant.set_real(plant.value_reference("rtol"), 1e-6);
  plant.set_real(plant.value_reference("z_start"), 1.0);
  const auto U1 = plant.value_reference("U1"), U2 = plant.value_reference("U2");
  plant.setup_experiment(0, std::nullopt, std::nullopt);
  plant.enter_initialization_mode();
  plant.exit_initialization_mode();
  const double h = 0.01;
  std::int64_t n = 0;
  for (auto _ : state) {
    const double t = static_cast<double>(n) * h;
    plant.set_real(U1, 0.65 * 9.81 * (1 + 0.1 * std::sin(t)));
    plant.set_real(U2, 0.01 * std::sin(3 * t));
    plant.do_step(t, h);
    ++n;
  }
  state.SetLabel(state.range(0) == 0 ? "adams" : "bdf");
}
BENCHMARK(BM_PlantDoStep)->Arg(0)->Arg(1);

/// Runs a loaded scenario once (with `csv` when given) and returns the simulated time [s].
double run_once(LoadedScenario& scenario, benchmark::State& state, const std::filesystem::path* csv = nullptr) {
  Master master(scenario.system, scenario.experiment);
  std::optional<CsvWriter> writer;
  if (csv != nullptr) {
    writer.emplace(*csv, scenario.recorded);
    master.add_observer(*writer);
  }
  RunSummary summary(scenario.metrics, nullptr);
  master.add_observer(summary);
  const auto report = master.run();
  if (!report.completed) state.SkipWithError(report.failure.c_str());
  return scenario.experiment.stop_time - scenario.experiment.start_time;
}

// The whole scenarios/lorenz_cascade.xml run (100 s simulated): loading, initialising,
// stepping, the summary and - with Arg 1 - writing the CSV, as `gpmpc run` does.
// Counter x_realtime = simulated seconds per wall second.
void BM_LorenzCascadeRun(benchmark::State& state) {
  Registry registry;
  register_builtin_components(registry);
  const auto path = std::filesystem::path(GPMPC_SOURCE_DIR) / "scenarios" / "lorenz_cascade.xml";
  const auto csv = std::filesystem::temp_directory_path() / "gpmpc_bench_lorenz.csv";
  double simulated = 0;
  for (auto _ : state) {
    auto scenario = load_scenario(path, registry);
    simulated += run_once(scenario, state, state.range(0) == 1 ? &csv : nullptr);
  }
  state.counters["x_realtime"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
  state.SetLabel(state.range(0) == 1 ? "with CSV" : "no CSV");
  std::filesystem::remove(csv);
}
BENCHMARK(BM_LorenzCascadeRun)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

// --- FMUs ------------------------------------------------------------------------------

/// `type` exported once per process as an FMI `version` FMU.
std::filesystem::path exported(const std::string& type, int version) {
  static const fmi::TemporaryDirectory dir("gpmpc-bench-");
  static std::map<std::pair<std::string, int>, std::filesystem::path> cache;
  auto& path = cache[{type, version}];
  if (path.empty()) {
    Registry registry;
    register_builtin_components(registry);
    fmi::ExportRequest request;
    request.type = type;
    request.output = dir.path() / (type + "_v" + std::to_string(version) + ".fmu");
    request.fmi_version = version;
    request.binary = std::filesystem::path(GPMPC_FMU_DIR) / ("gpmpc_fmi" + std::to_string(version) + ".so");
    fmi::export_fmu(request, registry);
    path = request.output;
  }
  return path;
}

// BM_PlantDoStep through an FMU (exported by gpmpc, driven by gpmpc's importer): the
// same step plus the FMI calls that move 10 inputs and 22 outputs. Arg: FMI version.
void BM_PlantDoStepFmu(benchmark::State& state) {
  const int version = static_cast<int>(state.range(0));
  auto plant = fmi::load_fmu(exported("quadrotor", version), "plant");
  plant->set_real(plant->value_reference("z_start"), 1.0);
  const auto U1 = plant->value_reference("U1"), U2 = plant->value_reference("U2");
  plant->setup_experiment(0, std::nullopt, std::nullopt);
  plant->enter_initialization_mode();
  plant->exit_initialization_mode();
  const double h = 0.01;
  std::int64_t n = 0;
  for (auto _ : state) {
    const double t = static_cast<double>(n) * h;
    plant->set_real(U1, 0.65 * 9.81 * (1 + 0.1 * std::sin(t)));
    plant->set_real(U2, 0.01 * std::sin(3 * t));
    plant->do_step(t, h);
    ++n;
  }
  state.SetLabel("adams, FMI " + std::to_string(version));
}
BENCHMARK(BM_PlantDoStepFmu)->Arg(2)->Arg(3);

// Loading an FMU: unzip (the 2.4 MB binary), parse modelDescription.xml, dlopen,
// instantiate. Arg: FMI version.
void BM_FmuLoad(benchmark::State& state) {
  const int version = static_cast<int>(state.range(0));
  const auto fmu = exported("quadrotor", version);
  for (auto _ : state) benchmark::DoNotOptimize(fmi::load_fmu(fmu, "plant"));
  state.SetLabel("quadrotor, FMI " + std::to_string(version));
}
BENCHMARK(BM_FmuLoad)->Arg(2)->Arg(3)->Unit(benchmark::kMillisecond);

// The lorenz_cascade run (no CSV) with all five components as FMUs. Arg: FMI version.
void BM_LorenzCascadeRunAllFmu(benchmark::State& state) {
  const int version = static_cast<int>(state.range(0));
  Registry registry;
  register_builtin_components(registry);
  auto spec = parse_scenario(std::filesystem::path(GPMPC_SOURCE_DIR) / "scenarios" / "lorenz_cascade.xml");
  for (auto& c : spec.components) {
    c.fmu = exported(c.type, version).string();
    c.type.clear();
  }
  double simulated = 0;
  for (auto _ : state) {
    auto scenario = build_scenario(spec, registry);
    simulated += run_once(scenario, state);
  }
  state.counters["x_realtime"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
  state.SetLabel("all FMUs, FMI " + std::to_string(version) + ", no CSV");
}
BENCHMARK(BM_LorenzCascadeRunAllFmu)->Arg(2)->Arg(3)->Unit(benchmark::kMillisecond);

/// The resident set size [MB], from /proc/self/statm.
double resident_mb() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0, resident = 0;
  statm >> pages >> resident;
  return static_cast<double>(resident) * static_cast<double>(sysconf(_SC_PAGESIZE)) / (1024.0 * 1024.0);
}

/// Samples the RSS at two steps of a run.
class ResidentSampler final : public Observer {
 public:
  void on_sample(std::int64_t step, double, const System&) override {
    if (step == 100'000) early_mb = resident_mb();
    if (step == 1'000'000) late_mb = resident_mb();
  }
  double early_mb = 0, late_mb = 0;
};

// Soak: scenarios/hover.xml for 1e6 communication steps (10,000 s simulated), with every
// recorded variable written to the CSV. Counters: the RSS at step 1e5 and at step 1e6
// [MB]; flat means nothing grows with the run (the CSV streams to disk).
void BM_SoakMillionStepsWithCsv(benchmark::State& state) {
  Registry registry;
  register_builtin_components(registry);
  std::ifstream in(std::filesystem::path(GPMPC_SOURCE_DIR) / "scenarios" / "hover.xml");
  std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto at = xml.find("stop=\"");
  xml.replace(at, xml.find('"', at + 6) + 1 - at, "stop=\"10000\"");
  const auto dir = std::filesystem::temp_directory_path();
  const auto path = dir / "gpmpc-bench-soak.xml";
  const auto csv = dir / "gpmpc-bench-soak.csv";
  std::ofstream(path) << xml;
  ResidentSampler sampler;
  for (auto _ : state) {
    auto scenario = load_scenario(path, registry);
    Master master(scenario.system, scenario.experiment);
    CsvWriter writer(csv, scenario.recorded);
    master.add_observer(writer);
    master.add_observer(sampler);
    const auto report = master.run();
    if (!report.completed || report.steps_done != 1'000'000) state.SkipWithError("the soak run did not complete 1e6 steps");
  }
  state.counters["rss_MB_at_1e5"] = sampler.early_mb;
  state.counters["rss_MB_at_1e6"] = sampler.late_mb;
  std::filesystem::remove(path);
  std::filesystem::remove(csv);
}
BENCHMARK(BM_SoakMillionStepsWithCsv)->Unit(benchmark::kSecond)->Iterations(1);

// validate at scale: N components (N/2 signal sources each driving a PD attitude
// controller), N/2 connections; loading, the step order and the unconnected inputs,
// as `gpmpc validate` does. Linear in N: the system indexes names and drivers, and the
// step order is a heap-based topological sort.
void BM_ValidateScenario(benchmark::State& state) {
  const auto pairs = state.range(0) / 2;
  const auto path = std::filesystem::temp_directory_path() / ("gpmpc-bench-validate-" + std::to_string(pairs) + ".xml");
  {
    std::ofstream out(path);
    out << "<scenario name=\"big\">\n  <experiment stop=\"0.1\" step=\"0.01\"/>\n";
    for (long i = 0; i < pairs; ++i) {
      out << "  <component name=\"s" << i << "\" type=\"signal\"/>\n  <component name=\"a" << i
          << "\" type=\"baseline_attitude\" period=\"0.01\"/>\n";
    }
    for (long i = 0; i < pairs; ++i) out << "  <connection from=\"s" << i << ".y\" to=\"a" << i << ".phi_d\"/>\n";
    out << "</scenario>\n";
  }
  Registry registry;
  register_builtin_components(registry);
  for (auto _ : state) {
    auto scenario = load_scenario(path, registry, {});
    Master master(scenario.system, scenario.experiment);
    benchmark::DoNotOptimize(scenario.system.unconnected_inputs().size() + master.step_order().size());
  }
  std::filesystem::remove(path);
  state.counters["components"] = static_cast<double>(2 * pairs);
}
BENCHMARK(BM_ValidateScenario)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond)->Iterations(1);

#ifdef GPMPC_FOREIGN_FMI2
// Importing an FMU of N variables (N - 3 locals beside a parameter, an input and an
// output): unpacking, parsing modelDescription.xml, declaring the variables and
// instantiating. Linear in N: declaring a variable no longer walks the others.
void BM_FmuLoadManyVariables(benchmark::State& state) {
  const auto n = state.range(0);
  std::ostringstream md;
  md << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription fmiVersion=\"2.0\" modelName=\"integrator\" "
        "guid=\"{f0f0f0f0-0000-0000-0000-000000000001}\">\n  <CoSimulation modelIdentifier=\"integrator\"/>\n"
        "  <ModelVariables>\n"
        "    <ScalarVariable name=\"gain\" valueReference=\"100\" causality=\"parameter\" variability=\"fixed\"><Real start=\"2\"/></ScalarVariable>\n"
        "    <ScalarVariable name=\"u\" valueReference=\"7\" causality=\"input\"><Real start=\"0\"/></ScalarVariable>\n"
        "    <ScalarVariable name=\"y\" valueReference=\"3\" causality=\"output\"><Real/></ScalarVariable>\n";
  for (long i = 0; i + 3 < n; ++i) {
    md << "    <ScalarVariable name=\"l" << i << "\" valueReference=\"" << 1000 + i
       << "\" causality=\"local\"><Real start=\"0\"/></ScalarVariable>\n";
  }
  md << "  </ModelVariables>\n  <ModelStructure><Outputs><Unknown index=\"3\" dependencies=\"\"/></Outputs></ModelStructure>\n"
        "</fmiModelDescription>\n";
  const std::string text = md.str();
  std::ifstream so(GPMPC_FOREIGN_FMI2, std::ios::binary);
  const std::string binary((std::istreambuf_iterator<char>(so)), std::istreambuf_iterator<char>());
  const auto path = std::filesystem::temp_directory_path() / ("gpmpc-bench-many-" + std::to_string(n) + ".fmu");
  int error = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &error);
  zip_file_add(z, "modelDescription.xml", zip_source_buffer(z, text.data(), text.size(), 0), 0);
  zip_file_add(z, "binaries/linux64/integrator.so", zip_source_buffer(z, binary.data(), binary.size(), 0), 0);
  zip_close(z);
  for (auto _ : state) {
    auto c = fmi::load_fmu(path, "big");
    benchmark::DoNotOptimize(c->variables().size());
  }
  std::filesystem::remove(path);
  state.counters["variables"] = static_cast<double>(n);
}
BENCHMARK(BM_FmuLoadManyVariables)->Arg(1000)->Arg(20000)->Arg(200000)->Unit(benchmark::kMillisecond)->Iterations(1);
#endif

}  // namespace
