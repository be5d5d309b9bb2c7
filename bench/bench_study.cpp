// The study machinery (gpmpc run --runs): 50 runs of lorenz_cascade.xml on 1 and 2
// threads, its overhead over the runs themselves, and the peak resident memory for
// N = 10 and 200 runs (it must stay flat: no trajectories are kept).

#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "components/cli/study.hpp"
#include "controllers/builtin_components.hpp"

namespace {

const gpmpc::Registry& registry() {
  static const gpmpc::Registry r = [] {
    gpmpc::Registry reg;
    gpmpc::register_builtin_components(reg);
    return reg;
  }();
  return r;
}

/// The sum of the runs' own wall times (timing.csv's run.wall_s column).
double sum_of_run_walls(const std::filesystem::path& timing) {
  std::ifstream in(timing);
  std::string line;
  while (std::getline(in, line) && line.rfind('#', 0) == 0) {
  }  // the provenance comments, then the header
  std::size_t column = 0;
  {
    std::istringstream h(line);
    for (std::string f; std::getline(h, f, ',') && f != "run.wall_s";) ++column;
  }
  double sum = 0;
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::string cell;
    for (std::size_t c = 0; c <= column; ++c) std::getline(f, cell, ',');
    sum += std::stod(cell);
  }
  return sum;
}

void BM_LorenzCascadeStudy(benchmark::State& state) {
  gpmpc::StudyOptions o;
  o.scenario = std::string(GPMPC_SOURCE_DIR) + "/scenarios/lorenz_cascade.xml";
  o.runs = state.range(0);
  o.jobs = state.range(1);
  o.directory = (std::filesystem::temp_directory_path() / "gpmpc-bench-study").string();
  double overhead = 0;
  for (auto _ : state) {
    std::ostringstream out, err;
    const auto start = std::chrono::steady_clock::now();
    if (gpmpc::run_study(o, registry(), out, err) != 0) state.SkipWithError(err.str().c_str());
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    // On one thread the runs follow each other: what the study adds is the rest.
    if (o.jobs == 1) overhead = 1 - sum_of_run_walls(std::filesystem::path(o.directory) / "timing.csv") / wall;
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  state.counters["peak_rss_MB"] = static_cast<double>(usage.ru_maxrss) / 1024.0;
  if (o.jobs == 1) state.counters["overhead_fraction"] = overhead;
  state.SetLabel(std::to_string(o.runs) + " runs of 100 s, " + std::to_string(o.jobs) + " jobs");
  std::filesystem::remove_all(o.directory);
}
// Peak RSS is the process's: run the N = 10 and N = 200 cases as separate processes
// (--benchmark_filter) to read each one's own.
BENCHMARK(BM_LorenzCascadeStudy)->Args({50, 1})->Args({50, 2})->Args({10, 2})->Args({200, 2})
    ->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
