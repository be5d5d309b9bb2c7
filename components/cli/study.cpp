#include "components/cli/study.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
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
  std::size_t point = 0;  ///< index of its sweep point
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

/// A sweep point: the swept variables' values, as --set texts and as values.
struct SweepPoint {
  std::vector<std::string> sets;    ///< "component.variable=value"
  std::vector<std::string> values;  ///< the values alone, in the order of the sweeps
};

/// The Cartesian product of the sweeps (the first varies slowest); one empty point
/// without sweeps. Returns the swept variables' names through `names`.
std::vector<SweepPoint> sweep_points(const std::vector<std::string>& sweeps, std::vector<std::string>& names) {
  std::vector<SweepPoint> points(1);
  for (const auto& text : sweeps) {
    const auto eq = text.find('=');
    const std::string target = eq == std::string::npos ? "" : text.substr(0, eq);
    require(eq != std::string::npos && target.find('.') != std::string::npos && target.front() != '.' &&
                target.back() != '.',
            ErrorCode::bad_argument, "--sweep " + text + ": expected component.variable=value1,value2,...");
    require(std::find(names.begin(), names.end(), target) == names.end(), ErrorCode::bad_argument,
            "--sweep " + text + ": " + target + " is already swept");
    std::vector<std::string> values;
    std::string rest = text.substr(eq + 1);
    for (std::size_t at = 0;;) {
      const auto comma = rest.find(',', at);
      values.push_back(rest.substr(at, comma == std::string::npos ? std::string::npos : comma - at));
      require(!values.back().empty(), ErrorCode::bad_argument,
              "--sweep " + text + ": an empty value; expected component.variable=value1,value2,...");
      if (comma == std::string::npos) break;
      at = comma + 1;
    }
    names.push_back(target);
    std::vector<SweepPoint> product;
    for (const auto& p : points) {
      for (const auto& v : values) {
        auto q = p;
        q.sets.push_back(target + "=" + v);
        q.values.push_back(v);
        product.push_back(std::move(q));
      }
    }
    points = std::move(product);
  }
  return points;
}

std::vector<std::string> joined(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

/// The columns of every completed row, in the order they first appear.
std::vector<std::string> column_names(const std::vector<RunRow>& rows, bool timing) {
  std::vector<std::string> names;
  for (const auto& r : rows) {
    if (!r.completed) continue;
    for (const auto& [name, v] : timing ? r.timing : r.values) {
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
    }
  }
  return names;
}

std::string csv_row(const std::vector<std::string>& columns, const std::vector<std::pair<std::string, double>>& values,
                    std::size_t run, std::uint64_t seed, const std::vector<std::string>& swept) {
  std::string line = std::to_string(run) + "," + std::to_string(seed);
  for (const auto& v : swept) line += "," + v;
  for (const auto& name : columns) {
    line += ',';
    const auto it = std::find_if(values.begin(), values.end(), [&](const auto& p) { return p.first == name; });
    if (it != values.end()) append_real(line, it->second);  // empty: this run has no such statistic
  }
  return line + "\n";
}

std::string header(const std::vector<std::string>& columns, const std::vector<std::string>& swept) {
  std::string line = "run,seed";
  for (const auto& name : swept) line += "," + name;
  for (const auto& name : columns) line += "," + name;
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
  std::vector<std::string> swept;
  const auto points = sweep_points(o.sweeps, swept);
  // Parsed once on this thread (which also initialises libxml2 before any worker
  // reads a model file); each run builds its own components from the spec.
  const ScenarioSpec spec = parse_scenario(o.scenario);
  const std::uint64_t first_seed = o.seed.value_or(spec.seed);
  // Every point is checked before any run: a bad value is bad input, not N failed runs.
  for (const auto& p : points) {
    try {
      (void)build_scenario(spec, registry, make_load_options(joined(o.sets, p.sets), first_seed));
    } catch (const Error& e) {
      if (p.sets.empty()) throw;
      std::string where;
      for (const auto& set : p.sets) where += (where.empty() ? "" : " ") + set;
      throw Error(e.code(), "sweep point " + where + ": " + e.what());
    }
  }
  std::filesystem::create_directories(o.directory);

  const auto n = static_cast<std::size_t>(o.runs);
  std::vector<RunRow> rows(points.size() * n);
  std::atomic<std::size_t> next{0};
  std::mutex progress_mutex;
  std::size_t finished = 0, failures = 0;
  const auto started = std::chrono::steady_clock::now();
  auto report_progress = [&](bool completed) {
    const std::lock_guard<std::mutex> lock(progress_mutex);
    ++finished;
    failures += completed ? 0 : 1;
    if (!o.progress) return;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const double left = elapsed / static_cast<double>(finished) * static_cast<double>(rows.size() - finished);
    err << "\r" << finished << " of " << rows.size() << " runs done";
    if (failures > 0) err << ", " << failures << " failed";
    err << ", about " << static_cast<long>(std::ceil(left)) << " s left   " << (finished == rows.size() ? "\n" : "")
        << std::flush;
  };
  auto worker = [&] {
    for (std::size_t r = next++; r < rows.size(); r = next++) {
      rows[r] = run_once(spec, registry, joined(o.sets, points[r / n].sets), first_seed + r % n);
      rows[r].point = r / n;
      report_progress(rows[r].completed);
    }
  };
  const auto threads = std::min<std::size_t>(static_cast<std::size_t>(o.jobs), rows.size());
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();

  auto point_text = [&](std::size_t p) {
    std::string t;
    for (const auto& set : points[p].sets) t += (t.empty() ? "" : " ") + set;
    return t;
  };
  std::size_t failed = 0;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (!rows[r].completed) {
      ++failed;
      err << "gpmpc run: run " << r << " (seed " << rows[r].seed << (swept.empty() ? "" : ", " + point_text(rows[r].point))
          << ") failed: " << rows[r].failure << "\n";
    }
  }
  if (failed == rows.size()) {
    err << "gpmpc run: no run completed\n";
    return kExitRunFailed;
  }
  const auto values = column_names(rows, false), timings = column_names(rows, true);
  const auto dir = std::filesystem::path(o.directory);
  PartialFile runs_csv(dir / "runs.csv", "study results"), timing_csv(dir / "timing.csv", "study timings"),
      summary_csv(dir / "summary.csv", "study summary");
  runs_csv.write(header(values, swept));
  timing_csv.write(header(timings, swept));
  // columns[point][name]: the completed runs' values.
  std::vector<std::map<std::string, std::vector<double>>> columns(points.size());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (!rows[r].completed) continue;
    const auto& swept_values = points[rows[r].point].values;
    runs_csv.write(csv_row(values, rows[r].values, r, rows[r].seed, swept_values));
    timing_csv.write(csv_row(timings, rows[r].timing, r, rows[r].seed, swept_values));
    for (const auto& [name, v] : rows[r].values) columns[rows[r].point][name].push_back(v);
  }
  std::string summary_header;
  for (const auto& name : swept) summary_header += name + ",";
  summary_csv.write(summary_header + "column,mean,std,min,median,max\n");
  for (std::size_t p = 0; p < points.size(); ++p) {
    std::string lead;
    for (const auto& v : points[p].values) lead += v + ",";
    for (const auto& name : values) {
      const auto it = columns[p].find(name);
      if (it == columns[p].end()) continue;  // no completed run of this point has it
      const auto s = stats_of(it->second);
      std::string line = lead + name;
      for (double x : {s.mean, s.std, s.min, s.median, s.max}) {
        line += ',';
        append_real(line, x);
      }
      summary_csv.write(line + "\n");
    }
  }
  runs_csv.finish(true);
  timing_csv.finish(true);
  summary_csv.finish(true);

  // The Table-I block, per point: each metric's MSE, mean +- std over the completed runs.
  out << "study of " << spec.name << ": " << rows.size() - failed << " of " << rows.size() << " runs completed (seeds "
      << first_seed << ".." << first_seed + n - 1;
  if (points.size() > 1) out << " at each of " << points.size() << " sweep points";
  out << ", " << threads << " jobs)\n";
  for (std::size_t p = 0; p < points.size(); ++p) {
    std::size_t done = 0;
    for (std::size_t k = 0; k < n; ++k) done += rows[p * n + k].completed ? 1 : 0;
    if (!swept.empty()) out << point_text(p) << ": " << done << " of " << n << " runs\n";
    if (done == 0) continue;
    out << "  metric          MSE mean +- std          RMS mean\n";
    for (const auto& name : values) {
      if (name.size() < 4 || name.substr(name.size() - 4) != "_mse" || columns[p].count(name) == 0) continue;
      const auto mse = stats_of(columns[p][name]);
      const auto rms = stats_of(columns[p][name.substr(0, name.size() - 4) + "_rms"]);
      std::ostringstream line;
      line << "  " << std::left << std::setw(10) << name.substr(0, name.size() - 4) << std::right << std::scientific
           << std::setprecision(4) << std::setw(12) << mse.mean << " +- " << std::setw(10) << mse.std << std::setw(14)
           << rms.mean;
      out << line.str() << "\n";
    }
  }
  out << "wrote " << (dir / "runs.csv").string() << ", " << (dir / "summary.csv").string() << " and "
      << (dir / "timing.csv").string() << "\n";
  return failed == 0 ? kExitSuccess : kExitRunFailed;
}

}  // namespace gpmpc
