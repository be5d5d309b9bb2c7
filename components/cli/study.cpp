#include "components/cli/study.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "components/error.hpp"
#include "components/master.hpp"
#include "components/recorders.hpp"
#include "components/scenario.hpp"

namespace gpmpc {

namespace {

/// One run's numbers: deterministic columns and timing columns, by name, in order.
struct RunRow {
  std::uint64_t seed = 0;
  bool completed = false;
  std::string failure;
  std::vector<std::pair<std::string, double>> values;
  std::vector<std::pair<std::string, double>> timing;
};

/// Statistics that measure wall time go to timing.csv: they differ between runs.
bool is_timing(const std::string& name) { return name.find("_ms_") != std::string::npos || name.find("wall") != std::string::npos; }

RunRow run_once(const ScenarioSpec& spec, const Registry& registry, const std::vector<std::string>& sets,
                std::uint64_t seed) {
  RunRow row;
  row.seed = seed;
  try {
    auto scenario = build_scenario(spec, registry, make_load_options(sets, seed));
    Master master(scenario.system, scenario.experiment);
    RunSummary summary(scenario.metrics, nullptr);
    master.add_observer(summary);
    const auto report = master.run();
    row.completed = report.completed;
    row.failure = report.failure;
    for (const auto& m : summary.results()) {
      row.values.emplace_back(m.label + "_mse", m.mse);
      row.values.emplace_back(m.label + "_rms", std::sqrt(m.mse));
      row.values.emplace_back(m.label + "_max", m.max_abs);
    }
    for (std::size_t i = 0; i < scenario.system.size(); ++i) {
      const auto& c = scenario.system.component(i);
      for (const auto& s : c.statistics()) {
        (is_timing(s.name) ? row.timing : row.values).emplace_back(c.instance_name() + "." + s.name, s.value);
      }
    }
    for (const auto& t : report.timings) {
      row.timing.emplace_back(t.component + ".wall_us_per_step",
                              t.steps > 0 ? 1e6 * t.seconds / static_cast<double>(t.steps) : 0.0);
    }
    row.timing.emplace_back("run.wall_s", report.wall_seconds);
  } catch (const Error& e) {
    row.completed = false;
    row.failure = e.what();
  }
  return row;
}

std::string csv_row(const std::vector<std::pair<std::string, double>>& values, std::size_t run, std::uint64_t seed) {
  std::string line = std::to_string(run) + "," + std::to_string(seed);
  for (const auto& [name, v] : values) {
    line += ',';
    append_real(line, v);
  }
  return line + "\n";
}

std::string header(const std::vector<std::pair<std::string, double>>& values) {
  std::string line = "run,seed";
  for (const auto& [name, v] : values) line += "," + name;
  return line + "\n";
}

struct ColumnStats {
  double mean = 0, std = 0, min = 0, median = 0, max = 0;
};
ColumnStats stats_of(std::vector<double> v) {
  ColumnStats s;
  if (v.empty()) return s;
  const auto n = static_cast<double>(v.size());
  for (double x : v) s.mean += x / n;
  for (double x : v) s.std += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(s.std / (n - 1)) : 0.0;
  std::sort(v.begin(), v.end());
  s.min = v.front();
  s.max = v.back();
  s.median = v.size() % 2 == 1 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  return s;
}

}  // namespace

int run_study(const StudyOptions& o, const Registry& registry, std::ostream& out, std::ostream& err) {
  require(o.runs >= 1, ErrorCode::bad_argument, "--runs " + std::to_string(o.runs) + ": expected at least 1 run");
  require(o.jobs >= 1, ErrorCode::bad_argument, "--jobs " + std::to_string(o.jobs) + ": expected at least 1 job");
  require(!o.directory.empty(), ErrorCode::bad_argument, "--runs needs -o DIRECTORY for its results");
  // Parsed once on this thread (which also initialises libxml2 before any worker
  // reads a model file); each run builds its own components from the spec.
  const ScenarioSpec spec = parse_scenario(o.scenario);
  const std::uint64_t first_seed = o.seed.value_or(spec.seed);
  (void)make_load_options(o.sets, first_seed);  // a malformed --set is bad input before any run
  std::filesystem::create_directories(o.directory);

  std::vector<RunRow> rows(static_cast<std::size_t>(o.runs));
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t r = next++; r < rows.size(); r = next++) {
      rows[r] = run_once(spec, registry, o.sets, first_seed + r);
    }
  };
  const auto threads = std::min<std::size_t>(static_cast<std::size_t>(o.jobs), rows.size());
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();

  // The columns are those of the first completed run; every completed run of one
  // scenario has the same.
  const auto first = std::find_if(rows.begin(), rows.end(), [](const RunRow& r) { return r.completed; });
  std::size_t failed = 0;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (!rows[r].completed) {
      ++failed;
      err << "gpmpc run: run " << r << " (seed " << rows[r].seed << ") failed: " << rows[r].failure << "\n";
    }
  }
  if (first == rows.end()) {
    err << "gpmpc run: no run completed\n";
    return kExitRunFailed;
  }
  const auto dir = std::filesystem::path(o.directory);
  PartialFile runs_csv(dir / "runs.csv", "study results"), timing_csv(dir / "timing.csv", "study timings"),
      summary_csv(dir / "summary.csv", "study summary");
  runs_csv.write(header(first->values));
  timing_csv.write(header(first->timing));
  std::map<std::string, std::vector<double>> columns;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (!rows[r].completed) continue;
    runs_csv.write(csv_row(rows[r].values, r, rows[r].seed));
    timing_csv.write(csv_row(rows[r].timing, r, rows[r].seed));
    for (const auto& [name, v] : rows[r].values) columns[name].push_back(v);
  }
  summary_csv.write("column,mean,std,min,median,max\n");
  for (const auto& [name, v0] : first->values) {
    const auto s = stats_of(columns[name]);
    std::string line = name;
    for (double x : {s.mean, s.std, s.min, s.median, s.max}) {
      line += ',';
      append_real(line, x);
    }
    summary_csv.write(line + "\n");
  }
  runs_csv.finish(true);
  timing_csv.finish(true);
  summary_csv.finish(true);

  // The Table-I block: each metric's MSE, mean +- std over the completed runs.
  out << "study of " << spec.name << ": " << rows.size() - failed << " of " << rows.size() << " runs completed (seeds "
      << first_seed << ".." << first_seed + rows.size() - 1 << ", " << threads << " jobs)\n";
  out << "  metric          MSE mean +- std          RMS mean\n";
  for (const auto& [name, v0] : first->values) {
    if (name.size() < 4 || name.substr(name.size() - 4) != "_mse") continue;
    const auto mse = stats_of(columns[name]);
    const auto rms = stats_of(columns[name.substr(0, name.size() - 4) + "_rms"]);
    std::ostringstream line;
    line << "  " << std::left << std::setw(10) << name.substr(0, name.size() - 4) << std::right << std::scientific
         << std::setprecision(4) << std::setw(12) << mse.mean << " +- " << std::setw(10) << mse.std << std::setw(14)
         << rms.mean;
    out << line.str() << "\n";
  }
  out << "wrote " << (dir / "runs.csv").string() << ", " << (dir / "summary.csv").string() << " and "
      << (dir / "timing.csv").string() << "\n";
  return failed == 0 ? kExitSuccess : kExitRunFailed;
}

}  // namespace gpmpc
