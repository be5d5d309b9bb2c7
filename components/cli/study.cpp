#include "components/cli/study.hpp"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include "components/cli/study_mpi.hpp"
#include "components/csv.hpp"
#include "components/error.hpp"
#include "components/input_file.hpp"
#include "components/master.hpp"
#include "components/recorders.hpp"
#include "components/scenario.hpp"
#include "components/variable.hpp"

namespace gpmpc {

namespace {

/// One run's numbers: deterministic columns and timing columns, by name, in order.
struct RunRow {
  std::size_t run = 0;    ///< index in the whole study (points x seeds)
  std::size_t point = 0;  ///< index of its sweep point
  std::uint64_t seed = 0;
  bool completed = false;
  /// Why the run failed; for a completed run that a component ended before the stop
  /// time (an FMU's own end), that note instead, and its values hold run.ended_at_s.
  std::string failure;
  std::vector<std::pair<std::string, double>> values;
  std::vector<std::pair<std::string, double>> timing;
};

/// Statistics that measure wall time go to timing.csv: they differ between runs.
bool is_timing(const std::string& name) { return name.find("_ms_") != std::string::npos || name.find("wall") != std::string::npos; }

RunRow run_once(const ScenarioSpec& spec, const Registry& registry, const std::vector<std::string>& sets,
                std::uint64_t seed, const std::filesystem::path& trajectory = {}) {
  RunRow row;
  row.seed = seed;
  try {
    auto scenario = build_scenario(spec, registry, make_load_options(sets, seed));
    Master master(scenario.system, scenario.experiment);
    RunSummary summary(scenario.metrics, nullptr);
    master.add_observer(summary);
    std::optional<CsvWriter> csv;  // the single run's CSV writer, on this run's file
    if (!trajectory.empty()) {
      csv.emplace(trajectory, scenario.recorded, scenario_inputs(scenario));
      master.add_observer(*csv);
    }
    const auto report = master.run();
    row.completed = report.completed;
    row.failure = report.failure;
    if (report.completed && !report.ended_by.empty()) {
      // Its metrics cover a shorter flight than the others': say so in runs.csv.
      row.values.emplace_back("run.ended_at_s", report.time_reached);
      row.failure = "component '" + report.ended_by + "' ended the simulation at t = " +
                    format_real(report.time_reached) + " s, before the stop time (" +
                    std::to_string(report.steps_done) + " of " + std::to_string(report.steps_planned) + " steps)";
    }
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

/// Calls work(i) for i = 0..count-1 on up to `jobs` threads (this one included), the
/// items handed out one at a time; returns the number of threads used.
template <class Work>
std::size_t parallel_for(std::size_t count, long jobs, Work&& work) {
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < count; i = next++) work(i);
  };
  const auto threads = std::min<std::size_t>(static_cast<std::size_t>(jobs), std::max<std::size_t>(count, 1));
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  return threads;
}

/// What a study (or one shard of it) is: everything merge needs to put shards together.
struct StudyLayout {
  std::string name;
  std::string fingerprint;  ///< a hash of the scenario file's bytes and the --set overrides
  /// The command that defines the study (scenario, --runs, --seed, --sweep, --set; not
  /// --jobs, -o or --shard, which do not change a result), shell-quoted.
  std::string command;
  std::uint64_t first_seed = 0;
  std::size_t runs_per_point = 1;
  std::vector<std::string> swept;
  std::vector<std::vector<std::string>> points;  ///< the swept values of each point
  std::size_t shard = 0, shards = 1;
  [[nodiscard]] std::size_t total() const { return points.size() * runs_per_point; }
  [[nodiscard]] std::string point_text(std::size_t p) const {
    std::string t;
    for (std::size_t i = 0; i < swept.size(); ++i) t += (t.empty() ? "" : " ") + swept[i] + "=" + points[p][i];
    return t;
  }
};

constexpr const char* kLayoutFile = "study.txt";

/// FNV-1a (64 bit) of the scenario file's bytes and the overrides, in hex: shards of
/// one study share it; another scenario, or the same with another --set, does not.
std::string fingerprint(const std::string& scenario, const std::vector<std::string>& sets) {
  std::string text = read_input_file(scenario, "scenario file", kMaxScenarioBytes, ErrorCode::bad_scenario);
  for (const auto& set : sets) text += "\n--set " + set;
  std::uint64_t h = 14695981039346656037ull;
  for (const unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  std::ostringstream hex;
  hex << std::hex << std::setw(16) << std::setfill('0') << h;
  return hex.str();
}

/// An argument as a POSIX shell reads it back: bare when it holds only safe characters,
/// otherwise in single quotes.
std::string shell_quoted(const std::string& arg) {
  const bool safe = !arg.empty() && std::all_of(arg.begin(), arg.end(), [](unsigned char c) {
    return std::isalnum(c) != 0 || std::string_view("_-./=,:+@%").find(static_cast<char>(c)) != std::string_view::npos;
  });
  if (safe) return arg;
  std::string q = "'";
  for (const char c : arg) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string study_command(const StudyOptions& o, std::uint64_t first_seed) {
  std::string c = "gpmpc run " + shell_quoted(o.scenario) + " --runs " + std::to_string(o.runs) + " --seed " +
                  std::to_string(first_seed);
  for (const auto& s : o.sweeps) c += " --sweep " + shell_quoted(s);
  for (const auto& s : o.sets) c += " --set " + shell_quoted(s);
  return c;
}

/// The comment lines that open runs.csv, timing.csv and summary.csv: what made them.
std::string provenance(const StudyLayout& l) {
  return "# " + l.command + "\n# scenario " + l.name + ", fingerprint " + l.fingerprint +
         " (FNV-1a of the scenario file and the --set values)\n";
}

std::string layout_text(const StudyLayout& l) {
  std::string t = "gpmpc-study 1\nscenario\t" + l.name + "\nfingerprint\t" + l.fingerprint + "\ncommand\t" + l.command +
                  "\nfirst_seed\t" + std::to_string(l.first_seed) +
                  "\nruns_per_point\t" + std::to_string(l.runs_per_point) + "\nswept";
  for (const auto& s : l.swept) t += "\t" + s;
  t += "\n";
  for (const auto& p : l.points) {
    t += "point";
    for (const auto& v : p) t += "\t" + v;
    t += "\n";
  }
  return t + "shard\t" + std::to_string(l.shard) + "/" + std::to_string(l.shards) + "\n";
}

/// The project's one unsigned parser (components/variable.hpp), under the name used here.
std::optional<std::uint64_t> parse_count(std::string_view text) { return parse_unsigned(text); }

/// A row as bytes, for the MPI ranks: every number in the shortest text that reads
/// back to the same double, so rank 0 writes exactly what a single process would.
///   run point seed completed failure_size \n failure \n
///   n \n (name value \n)^n   for the values, then the same for the timings
std::string serialise(const RunRow& row) {
  std::string out = std::to_string(row.run) + " " + std::to_string(row.point) + " " + std::to_string(row.seed) + " " +
                    (row.completed ? "1" : "0") + " " + std::to_string(row.failure.size()) + "\n" + row.failure + "\n";
  for (const auto* list : {&row.values, &row.timing}) {
    out += std::to_string(list->size()) + "\n";
    for (const auto& [name, value] : *list) {
      out += name + " ";
      append_real(out, value);
      out += "\n";
    }
  }
  return out;
}

RunRow deserialise(const std::string& text) {
  auto bad = [] { return Error(ErrorCode::io_error, "MPI: a study row arrived damaged"); };
  RunRow row;
  std::size_t at = 0;
  auto word = [&](char end) {
    const auto stop = text.find(end, at);
    if (stop == std::string::npos) throw bad();
    std::string w = text.substr(at, stop - at);
    at = stop + 1;
    return w;
  };
  auto count = [&](char end) {
    const auto v = parse_count(word(end));
    if (!v) throw bad();
    return *v;
  };
  row.run = count(' ');
  row.point = count(' ');
  row.seed = count(' ');
  row.completed = word(' ') == "1";
  const auto failure_size = count('\n');
  if (failure_size >= text.size() - at) throw bad();  // the failure and its newline must fit
  row.failure = text.substr(at, failure_size);
  at += failure_size + 1;
  for (auto* list : {&row.values, &row.timing}) {
    const auto n = count('\n');
    for (std::uint64_t k = 0; k < n; ++k) {
      const auto name = word(' ');
      const auto v = parse_value(ValueType::real, word('\n'));
      if (!v) throw bad();
      list->emplace_back(name, std::get<double>(*v));
    }
  }
  if (at != text.size()) throw bad();
  return row;
}

StudyLayout parse_layout(const std::filesystem::path& file) {
  std::error_code ec;
  require(std::filesystem::exists(file, ec), ErrorCode::bad_argument,
          "cannot read '" + file.string() + "' (is this a directory written by gpmpc run --runs?)");
  std::istringstream in(read_input_file(file, "study description", kMaxScenarioBytes, ErrorCode::io_error));
  StudyLayout l;
  l.runs_per_point = 0;
  int line_number = 0;
  bool header = false, shard = false;
  auto fail = [&](const std::string& m) {
    throw Error(ErrorCode::bad_argument, file.string() + ":" + std::to_string(line_number) + ": " + m);
  };
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    std::vector<std::string> f;
    std::istringstream fields(line);
    for (std::string x; std::getline(fields, x, '\t');) f.push_back(x);
    if (f.empty()) continue;
    if (!header) {
      if (line != "gpmpc-study 1") fail("expected the header 'gpmpc-study 1'");
      header = true;
    } else if (f[0] == "scenario" && f.size() == 2) {
      l.name = f[1];
    } else if (f[0] == "fingerprint" && f.size() == 2) {
      l.fingerprint = f[1];
    } else if (f[0] == "command" && f.size() == 2) {
      l.command = f[1];
    } else if (f[0] == "first_seed" && f.size() == 2 && parse_count(f[1])) {
      l.first_seed = *parse_count(f[1]);
    } else if (f[0] == "runs_per_point" && f.size() == 2 && parse_count(f[1]).value_or(0) > 0) {
      l.runs_per_point = *parse_count(f[1]);
    } else if (f[0] == "swept") {
      l.swept.assign(f.begin() + 1, f.end());
    } else if (f[0] == "point" && f.size() == l.swept.size() + 1) {
      l.points.emplace_back(f.begin() + 1, f.end());
    } else if (f[0] == "shard" && f.size() == 2 && f[1].find('/') != std::string::npos) {
      const auto k = parse_count(f[1].substr(0, f[1].find('/'))), m = parse_count(f[1].substr(f[1].find('/') + 1));
      if (!k || !m || *m == 0 || *k >= *m) fail("bad shard '" + f[1] + "'");
      l.shard = *k;
      l.shards = *m;
      shard = true;
    } else {
      fail("unexpected line '" + line + "'");
    }
  }
  if (!header || !shard || l.points.empty() || l.runs_per_point == 0) fail("incomplete study description");
  return l;
}

/// Writes runs.csv, timing.csv, summary.csv and study.txt for `rows` (this study's or
/// shard's runs, in run order; failed ones reported) and prints the Table-I block.
int write_results(const StudyLayout& layout, const std::vector<RunRow>& rows, const std::filesystem::path& dir,
                  std::size_t threads, std::ostream& out, std::ostream& err) {
  std::size_t failed = 0, ended_early = 0;
  for (const auto& row : rows) {
    const std::string which = "run " + std::to_string(row.run) + " (seed " + std::to_string(row.seed) +
                              (layout.swept.empty() ? "" : ", " + layout.point_text(row.point)) + ")";
    if (!row.completed) {
      ++failed;
      err << "gpmpc run: " << which << " failed: " << row.failure << "\n";
    } else if (!row.failure.empty()) {
      ++ended_early;
      err << "gpmpc run: " << which << " ended early: " << row.failure
          << "; its metrics cover that shorter flight (run.ended_at_s in runs.csv)\n";
    }
  }
  std::filesystem::create_directories(dir);
  PartialFile layout_file(dir / kLayoutFile, "study description");
  layout_file.write(layout_text(layout));
  layout_file.finish(true);
  if (rows.empty()) {  // a shard beyond the study's runs
    out << "study of " << layout.name << ": shard " << layout.shard << " of " << layout.shards << " has no runs\n";
    return kExitSuccess;
  }
  if (failed == rows.size()) {
    err << "gpmpc run: no run completed\n";
    return kExitRunFailed;
  }
  const auto values = column_names(rows, false), timings = column_names(rows, true);
  PartialFile runs_csv(dir / "runs.csv", "study results"), timing_csv(dir / "timing.csv", "study timings"),
      summary_csv(dir / "summary.csv", "study summary");
  runs_csv.write(provenance(layout) + header(values, layout.swept));
  timing_csv.write(provenance(layout) + header(timings, layout.swept));
  // columns[point][name]: the completed runs' values.
  std::vector<std::map<std::string, std::vector<double>>> columns(layout.points.size());
  std::vector<std::size_t> expected(layout.points.size(), 0), done(layout.points.size(), 0);
  for (const auto& row : rows) {
    ++expected[row.point];
    if (!row.completed) continue;
    ++done[row.point];
    const auto& swept_values = layout.points[row.point];
    runs_csv.write(csv_row(values, row.values, row.run, row.seed, swept_values));
    timing_csv.write(csv_row(timings, row.timing, row.run, row.seed, swept_values));
    for (const auto& [name, v] : row.values) columns[row.point][name].push_back(v);
  }
  std::string summary_header;
  for (const auto& name : layout.swept) summary_header += name + ",";
  summary_csv.write(provenance(layout) + summary_header + "column,mean,std,min,median,max\n");
  for (std::size_t p = 0; p < layout.points.size(); ++p) {
    std::string lead;
    for (const auto& v : layout.points[p]) lead += v + ",";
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
  out << "study of " << layout.name << ": " << rows.size() - failed << " of " << rows.size() << " runs completed (seeds "
      << layout.first_seed << ".." << layout.first_seed + layout.runs_per_point - 1;
  if (layout.points.size() > 1) out << " at each of " << layout.points.size() << " sweep points";
  if (layout.shards > 1) out << ", shard " << layout.shard << " of " << layout.shards;
  if (threads > 0) out << ", " << threads << " jobs";
  out << ")\n";
  if (ended_early > 0) {
    out << "  " << ended_early << " of them ended before the stop time, ended by a component: see run.ended_at_s\n";
  }
  for (std::size_t p = 0; p < layout.points.size(); ++p) {
    if (expected[p] == 0) continue;
    if (!layout.swept.empty()) out << layout.point_text(p) << ": " << done[p] << " of " << expected[p] << " runs\n";
    if (done[p] == 0) continue;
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

/// The rows of one study directory's runs.csv and timing.csv (completed runs).
std::vector<RunRow> read_rows(const std::filesystem::path& dir, const StudyLayout& layout) {
  std::vector<RunRow> rows;
  if (!std::filesystem::exists(dir / "runs.csv")) return rows;  // a shard whose every run failed
  auto read_file = [&](const char* name, bool timing) {
    std::istringstream in(read_input_file(dir / name, "study results file", kMaxCsvBytes, ErrorCode::io_error));
    std::string line;
    std::size_t line_number = 1;
    (void)read_header_line(in, line, line_number);  // past the provenance; an empty file fails below
    std::vector<std::string> head;
    {
      std::istringstream f(line);
      for (std::string x; std::getline(f, x, ',');) head.push_back(x);
    }
    const std::size_t lead = 2 + layout.swept.size();
    require(head.size() >= lead && head[0] == "run" && head[1] == "seed", ErrorCode::bad_argument,
            (dir / name).string() + ":" + std::to_string(line_number) + ": expected the header of a study's " + name);
    std::size_t k = 0;
    while (std::getline(in, line)) {
      ++line_number;
      std::vector<std::string> f;
      std::istringstream fields(line);
      for (std::string x; std::getline(fields, x, ',');) f.push_back(x);
      if (line.back() == ',') f.emplace_back();
      auto fail = [&](const std::string& m) {
        throw Error(ErrorCode::bad_argument, (dir / name).string() + ":" + std::to_string(line_number) + ": " + m);
      };
      if (f.size() != head.size()) fail("expected " + std::to_string(head.size()) + " fields");
      const auto run = parse_count(f[0]), seed = parse_count(f[1]);
      if (!run || *run >= layout.total() || !seed) fail("bad run or seed");
      if (!timing) {
        rows.push_back({});
        rows.back().run = *run;
        rows.back().point = *run / layout.runs_per_point;
        rows.back().seed = *seed;
        rows.back().completed = true;
      } else if (k >= rows.size() || rows[k].run != *run) {
        fail("timing.csv and runs.csv list different runs");
      }
      RunRow& row = timing ? rows[k++] : rows.back();
      for (std::size_t c = lead; c < f.size(); ++c) {
        if (f[c].empty()) continue;
        const auto v = parse_value(ValueType::real, f[c]);
        if (!v) fail("'" + f[c] + "' is not a number");
        (timing ? row.timing : row.values).emplace_back(head[c], std::get<double>(*v));
      }
    }
  };
  read_file("runs.csv", false);
  read_file("timing.csv", true);
  return rows;
}

}  // namespace

int run_study(const StudyOptions& o, const Registry& registry, std::ostream& out, std::ostream& err) {
  require(o.runs >= 1, ErrorCode::bad_argument, "--runs " + std::to_string(o.runs) + ": expected at least 1 run");
  require(o.jobs >= 1, ErrorCode::bad_argument, "--jobs " + std::to_string(o.jobs) + ": expected at least 1 job");
  require(!o.directory.empty(), ErrorCode::bad_argument, "--runs needs -o DIRECTORY for its results");
  StudyLayout layout;
  if (!o.shard.empty()) {
    const auto slash = o.shard.find('/');
    const auto k = parse_count(o.shard.substr(0, slash));
    const auto m = parse_count(slash == std::string::npos ? std::string() : o.shard.substr(slash + 1));
    require(k && m && *m > 0 && *k < *m, ErrorCode::bad_argument,
            "--shard " + o.shard + ": expected K/M with 0 <= K < M (this process runs runs K, K+M, K+2M, ...)");
    layout.shard = *k;
    layout.shards = *m;
  }
  const auto points = sweep_points(o.sweeps, layout.swept);
  // Parsed once on this thread (which also initialises libxml2 before any worker
  // reads a model file); each run builds its own components from the spec.
  const ScenarioSpec spec = parse_scenario(o.scenario);
  layout.name = spec.name;
  layout.fingerprint = fingerprint(o.scenario, o.sets);
  layout.first_seed = o.seed.value_or(spec.seed);
  layout.command = study_command(o, layout.first_seed);
  layout.runs_per_point = static_cast<std::size_t>(o.runs);
  for (const auto& p : points) layout.points.push_back(p.values);
  // Every point is checked before any run: a bad value is bad input, not N failed runs.
  for (const auto& p : points) {
    try {
      (void)build_scenario(spec, registry, make_load_options(joined(o.sets, p.sets), layout.first_seed));
    } catch (const Error& e) {
      if (p.sets.empty()) throw;
      std::string where;
      for (const auto& set : p.sets) where += (where.empty() ? "" : " ") + set;
      throw Error(e.code(), "sweep point " + where + ": " + e.what());
    }
  }
  std::filesystem::create_directories(o.directory);
  if (o.keep_trajectories) std::filesystem::create_directories(std::filesystem::path(o.directory) / "trajectories");

  // This process's runs: all, or every M-th from K.
  const auto n = layout.runs_per_point;
  std::vector<RunRow> rows;
  for (std::size_t r = layout.shard; r < layout.total(); r += layout.shards) {
    rows.emplace_back();
    rows.back().run = r;
  }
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
  auto fly = [&](std::size_t i) {
    const auto r = rows[i].run;
    const std::uint64_t seed = layout.first_seed + r % n;
    const auto trajectory = o.keep_trajectories ? std::filesystem::path(o.directory) / "trajectories" /
                                                      ("run-" + std::to_string(r) + "-seed-" + std::to_string(seed) + ".csv")
                                                : std::filesystem::path();
    RunRow row = run_once(spec, registry, joined(o.sets, points[r / n].sets), seed, trajectory);
    row.run = r;
    row.point = r / n;
    return row;
  };
  if (mpi::launched()) {
    // Under mpirun / srun: every rank's threads take runs from rank 0 as they get free;
    // rank 0 gathers the rows and writes what a single process would, byte for byte.
    require(o.shard.empty(), ErrorCode::bad_argument,
            "--shard " + o.shard + ": under MPI the ranks share the runs already; give one or the other");
    mpi::Session session;
    std::vector<int> ran_on;
    const auto results = session.distribute(
        rows.size(), o.jobs, [&](std::size_t i) { return serialise(fly(i)); },
        [&](std::size_t, const std::string& row) { report_progress(deserialise(row).completed); }, &ran_on);
    int code = kExitSuccess;
    if (session.rank() == 0) {
      for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = deserialise(results[i]);
      std::vector<std::size_t> per_rank(static_cast<std::size_t>(session.size()), 0);
      for (const int r : ran_on) ++per_rank[static_cast<std::size_t>(r)];
      out << "study spread over " << session.size() << " MPI processes of " << o.jobs << " threads; runs per process:";
      for (const auto c : per_rank) out << " " << c;
      out << "\n";
      code = write_results(layout, rows, o.directory, static_cast<std::size_t>(o.jobs), out, err);
    }
    return session.broadcast(code);
  }
  const auto threads = parallel_for(rows.size(), o.jobs, [&](std::size_t i) {
    rows[i] = fly(i);
    report_progress(rows[i].completed);
  });
  return write_results(layout, rows, o.directory, threads, out, err);
}

StudyRuns read_study(const std::filesystem::path& dir) {
  const auto layout = parse_layout(dir / kLayoutFile);
  const auto rows = read_rows(dir, layout);
  StudyRuns study;
  study.swept = layout.swept;
  study.columns = column_names(rows, false);
  for (const auto& row : rows) study.runs.push_back({layout.point_text(row.point), row.values});
  return study;
}

int merge_studies(const std::vector<std::string>& directories, const std::string& output, std::ostream& out,
                  std::ostream& err) {
  require(!directories.empty(), ErrorCode::bad_argument, "merge: expected the study directories to merge");
  require(!output.empty(), ErrorCode::bad_argument, "merge needs -o DIRECTORY for the merged results");
  std::optional<StudyLayout> layout;
  std::vector<bool> shard_seen;
  std::vector<RunRow> rows;
  for (const auto& d : directories) {
    const auto l = parse_layout(std::filesystem::path(d) / kLayoutFile);
    if (!layout) {
      layout = l;
      shard_seen.assign(l.shards, false);
    }
    auto same = layout->name == l.name && layout->fingerprint == l.fingerprint && layout->first_seed == l.first_seed &&
                layout->runs_per_point == l.runs_per_point && layout->swept == l.swept && layout->points == l.points &&
                layout->shards == l.shards;
    require(same, ErrorCode::bad_argument,
            d + ": another study than " + directories.front() +
                " (scenario file, --set values, seeds, runs, sweeps or shard count differ)");
    require(!shard_seen[l.shard], ErrorCode::bad_argument, d + ": shard " + std::to_string(l.shard) + " is given twice");
    shard_seen[l.shard] = true;
    auto part = read_rows(d, l);
    for (const auto& row : part) {
      require(row.run % l.shards == l.shard, ErrorCode::bad_argument,
              d + ": run " + std::to_string(row.run) + " does not belong to shard " + std::to_string(l.shard));
    }
    rows.insert(rows.end(), std::make_move_iterator(part.begin()), std::make_move_iterator(part.end()));
  }
  std::sort(rows.begin(), rows.end(), [](const RunRow& a, const RunRow& b) { return a.run < b.run; });
  // Every run of the study, in order; one no shard has is reported as failed.
  std::vector<RunRow> all(layout->total());
  for (std::size_t r = 0; r < all.size(); ++r) {
    all[r].run = r;
    all[r].point = r / layout->runs_per_point;
    all[r].seed = layout->first_seed + r % layout->runs_per_point;
    all[r].failure = "not in any of the directories (it failed there, or its shard is missing)";
  }
  for (auto& row : rows) {
    require(!all[row.run].completed, ErrorCode::bad_argument, "run " + std::to_string(row.run) + " appears twice");
    all[row.run] = std::move(row);
  }
  StudyLayout merged = *layout;
  merged.shard = 0;
  merged.shards = 1;
  return write_results(merged, all, output, 0, out, err);
}

double wilcoxon_signed_rank_p(const std::vector<double>& a, const std::vector<double>& b) {
  require(a.size() == b.size(), ErrorCode::bad_argument, "wilcoxon_signed_rank_p: samples of different sizes");
  std::vector<double> d;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (b[i] - a[i] != 0) d.push_back(b[i] - a[i]);
  }
  if (d.empty()) return 1.0;
  std::vector<std::size_t> order(d.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t i, std::size_t j) { return std::abs(d[i]) < std::abs(d[j]); });
  // Twice the mean ranks of the |differences| (integers: ties share (first + last) ranks).
  std::vector<std::size_t> rank2(d.size());
  for (std::size_t i = 0; i < order.size();) {
    std::size_t j = i;
    while (j + 1 < order.size() && std::abs(d[order[j + 1]]) == std::abs(d[order[i]])) ++j;
    for (std::size_t k = i; k <= j; ++k) rank2[order[k]] = (i + 1) + (j + 1);
    i = j + 1;
  }
  std::size_t total = 0, positive = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    total += rank2[i];
    if (d[i] > 0) positive += rank2[i];
  }
  // The null distribution of the positive rank sum: each sign + or - with probability 1/2.
  std::vector<double> p(total + 1, 0.0);
  p[0] = 1.0;
  std::size_t reach = 0;
  for (const auto r : rank2) {
    reach += r;
    for (std::size_t s = reach; s >= r; --s) p[s] = 0.5 * p[s] + 0.5 * p[s - r];
    for (std::size_t s = std::min(r, reach + 1); s-- > 0;) p[s] *= 0.5;
  }
  double below = 0, above = 0;
  for (std::size_t s = 0; s <= total; ++s) {
    if (s <= positive) below += p[s];
    if (s >= positive) above += p[s];
  }
  return std::min(1.0, 2 * std::min(below, above));
}

int run_compare(const CompareOptions& o, const Registry& registry, std::ostream& out, std::ostream& err) {
  require(o.scenarios.size() >= 2, ErrorCode::bad_argument, "compare: expected at least two scenarios");
  require(o.runs >= 1, ErrorCode::bad_argument, "--runs " + std::to_string(o.runs) + ": expected at least 1 run");
  require(o.jobs >= 1, ErrorCode::bad_argument, "--jobs " + std::to_string(o.jobs) + ": expected at least 1 job");
  std::vector<ScenarioSpec> specs;
  for (const auto& file : o.scenarios) specs.push_back(parse_scenario(file));
  const std::uint64_t first_seed = o.seed.value_or(specs.front().seed);
  for (const auto& spec : specs) (void)build_scenario(spec, registry, make_load_options(o.sets, first_seed));
  const auto n = static_cast<std::size_t>(o.runs);
  std::vector<RunRow> rows(specs.size() * n);
  const auto threads = parallel_for(rows.size(), o.jobs, [&](std::size_t r) {
    rows[r] = run_once(specs[r / n], registry, o.sets, first_seed + r % n);
    rows[r].run = r;
  });
  std::size_t failed = 0;
  for (const auto& row : rows) {
    if (row.completed) continue;
    ++failed;
    err << "gpmpc compare: " << o.scenarios[row.run / n] << " seed " << row.seed << " failed: " << row.failure << "\n";
  }

  // value(scenario, seed index, name): NaN when that run failed or lacks it.
  auto value = [&](std::size_t sc, std::size_t k, const std::string& name, bool timing) {
    const auto& row = rows[sc * n + k];
    if (!row.completed) return std::numeric_limits<double>::quiet_NaN();
    const auto& list = timing ? row.timing : row.values;
    const auto it = std::find_if(list.begin(), list.end(), [&](const auto& p) { return p.first == name; });
    return it == list.end() ? std::numeric_limits<double>::quiet_NaN() : it->second;
  };
  auto fmt = [](double v) {
    std::ostringstream s;
    s << std::setprecision(3) << std::scientific << v;
    return s.str();
  };
  std::vector<std::vector<std::string>> table;
  std::vector<std::string> head = {"metric"};
  for (std::size_t sc = 0; sc < specs.size(); ++sc) {
    head.push_back(specs[sc].name + " mean +- std");
    if (sc > 0) {
      head.push_back("ratio");
      head.push_back("p");
    }
  }
  table.push_back(head);
  auto add_row = [&](const std::string& label, const std::string& name, bool timing, bool with_test) {
    std::vector<std::string> line = {label};
    std::vector<std::vector<double>> samples(specs.size());
    for (std::size_t sc = 0; sc < specs.size(); ++sc) {
      for (std::size_t k = 0; k < n; ++k) samples[sc].push_back(value(sc, k, name, timing));
    }
    double first_mean = 0;
    for (std::size_t sc = 0; sc < specs.size(); ++sc) {
      std::vector<double> present;
      for (double v : samples[sc]) {
        if (!std::isnan(v)) present.push_back(v);
      }
      if (present.empty()) {
        line.insert(line.end(), sc > 0 ? 3 : 1, "-");
        continue;
      }
      const auto st = stats_of(present);
      if (sc == 0) first_mean = st.mean;
      line.push_back(fmt(st.mean) + " +- " + fmt(st.std));
      if (sc == 0) continue;
      std::ostringstream ratio;
      ratio << std::fixed << std::setprecision(3) << st.mean / first_mean;
      line.push_back(first_mean != 0 ? ratio.str() : "-");
      std::vector<double> a, b;
      for (std::size_t k = 0; k < n; ++k) {
        if (!std::isnan(samples[0][k]) && !std::isnan(samples[sc][k])) {
          a.push_back(samples[0][k]);
          b.push_back(samples[sc][k]);
        }
      }
      std::ostringstream pv;
      pv << std::setprecision(3) << wilcoxon_signed_rank_p(a, b);
      line.push_back(with_test && !a.empty() ? pv.str() : "-");
    }
    table.push_back(line);
  };
  // Metrics and component statistics named as in the first scenario's first completed run.
  const auto first = std::find_if(rows.begin(), rows.begin() + static_cast<long>(n), [](const RunRow& r) { return r.completed; });
  if (first == rows.begin() + static_cast<long>(n)) {
    err << "gpmpc compare: no run of " << o.scenarios.front() << " completed\n";
    return kExitRunFailed;
  }
  for (const auto& [name, v] : first->values) {
    if (name.size() > 4 && name.substr(name.size() - 4) == "_mse") add_row(name.substr(0, name.size() - 4) + " MSE", name, false, true);
  }
  for (const auto& [name, v] : first->timing) {
    if (name.size() > 16 && name.substr(name.size() - 16) == ".solve_ms_median") {
      add_row(name.substr(0, name.size() - 16) + " solve [ms, median]", name, true, false);
    }
  }
  for (const auto& [name, v] : first->timing) {
    if (name.size() > 17 && name.substr(name.size() - 17) == ".wall_us_per_step") {
      add_row(name.substr(0, name.size() - 17) + " time per step [us]", name, true, false);
    }
  }

  out << "compare over seeds " << first_seed << ".." << first_seed + n - 1 << " (" << n << " runs each, " << threads
      << " jobs" << (failed > 0 ? ", " + std::to_string(failed) + " runs failed" : "") << "); ratio and p "
      << "(Wilcoxon signed-rank, two-sided, paired by seed) against " << specs.front().name << "\n";
  if (o.markdown) {
    for (std::size_t r = 0; r < table.size(); ++r) {
      out << "|";
      for (const auto& c : table[r]) out << " " << c << " |";
      out << "\n";
      if (r == 0) {
        out << "|";
        for (std::size_t c = 0; c < table[r].size(); ++c) out << (c == 0 ? "---|" : "---:|");
        out << "\n";
      }
    }
  } else {
    std::vector<std::size_t> width(table.front().size(), 0);
    for (const auto& line : table) {
      for (std::size_t c = 0; c < line.size(); ++c) width[c] = std::max(width[c], line[c].size());
    }
    for (const auto& line : table) {
      for (std::size_t c = 0; c < line.size(); ++c) {
        out << (c == 0 ? "" : "  ") << (c == 0 ? std::left : std::right) << std::setw(static_cast<int>(width[c])) << line[c];
      }
      out << "\n";
    }
  }
  return failed == 0 ? kExitSuccess : kExitRunFailed;
}

}  // namespace gpmpc
