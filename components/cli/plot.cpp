#include "components/cli/plot.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "components/cli/cli.hpp"
#include "components/error.hpp"
#include "components/recorders.hpp"
#include "components/scenario.hpp"

extern char** environ;

namespace gpmpc {

namespace {

struct Pair {
  std::string label;      ///< e.g. "x"
  std::size_t output;     ///< gnuplot column (1-based)
  std::size_t reference;  ///< gnuplot column
  std::string output_name, reference_name;
};

/// gnuplot single-quoted string ('' is a quote).
std::string quoted(const std::string& s) {
  std::string q = "'";
  for (const char c : s) q += c == '\'' ? std::string("''") : std::string(1, c);
  return q + "'";
}

std::string find_on_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path != nullptr ? path : "");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    if (dir.empty()) continue;
    const auto candidate = std::filesystem::path(dir) / program;
    if (access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return {};
}

std::string unit_of(const std::string& label) {
  return label == "phi" || label == "theta" || label == "psi" ? "rad" : "m";
}

}  // namespace

int run_plot(const PlotOptions& o, std::ostream& out) {
  require(!o.directory.empty(), ErrorCode::bad_argument, "plot needs -o DIRECTORY for its figures");
  const std::string gnuplot = find_on_path("gnuplot");
  require(!gnuplot.empty(), ErrorCode::bad_argument,
          "plot: gnuplot is not on PATH; install it (Debian: apt-get install gnuplot-nox; bootstrap.sh does)");
  std::ifstream in(o.csv, std::ios::binary);
  require(static_cast<bool>(in), ErrorCode::io_error, "plot: cannot read '" + o.csv + "'");
  std::string header;
  std::getline(in, header);
  std::map<std::string, std::size_t> column;
  std::vector<std::string> names;
  {
    std::istringstream fields(header);
    for (std::string f; std::getline(fields, f, ',');) {
      if (!f.empty() && f.back() == '\r') f.pop_back();
      names.push_back(f);
      column[f] = names.size();
    }
  }
  require(!names.empty() && names.front() == "time", ErrorCode::bad_argument,
          o.csv + ":1: expected a run's CSV, whose first column is 'time'");
  std::string second;
  require(static_cast<bool>(std::getline(in, second)), ErrorCode::bad_argument, o.csv + ": no data rows to plot");

  std::vector<Pair> pairs;
  auto add = [&](const std::string& label, const std::string& a, const std::string& b) {
    if (column.count(a) != 0 && column.count(b) != 0) pairs.push_back({label, column[a], column[b], a, b});
  };
  if (!o.scenario.empty()) {
    for (const auto& m : parse_scenario(o.scenario).metrics) add(m.name, m.output, m.reference);
  } else {
    auto suffixed = [&](const std::string& suffix) {
      for (const auto& n : names) {
        if (n.size() > suffix.size() && n.compare(n.size() - suffix.size(), suffix.size(), suffix) == 0) return n;
      }
      return std::string();
    };
    for (const std::string a : {"x", "y", "z"}) add(a, suffixed("." + a), suffixed("." + a + "_ref"));
    for (const std::string a : {"phi", "theta", "psi"}) {
      const auto desired = suffixed("." + a + "_d");
      add(a, suffixed("." + a), desired.empty() ? suffixed("." + a + "_ref") : desired);
    }
  }
  require(!pairs.empty(), ErrorCode::bad_argument,
          o.csv + ": no output/reference pairs to plot (expected columns such as plant.x and ref.x_ref; --scenario "
                  "pairs them by its metrics)");

  std::filesystem::create_directories(o.directory);
  const auto dir = std::filesystem::absolute(o.directory);
  const std::string data = quoted(std::filesystem::absolute(o.csv).string());
  std::string gp = "# gpmpc plot: figures of " + o.csv + "\n";
  gp += "set datafile separator ','\nset terminal pngcairo size 1000,800 font 'sans,10'\nset grid\n";
  gp += "set key outside right top\nset termoption noenhanced\nset xyplane relative 0\n";
  std::vector<std::string> written;
  // gnuplot draws every figure into a fresh private directory beside them (mkdtemp: no
  // predictable name, no link to follow), and each is renamed onto NAME once gnuplot
  // succeeded, as PartialFile does for the files gpmpc writes itself: no earlier figure
  // is lost to a failed run and no figure looks complete when it is not.
  std::string scratch_pattern = (dir / ".gpmpc-plot-XXXXXX").string();
  require(::mkdtemp(scratch_pattern.data()) != nullptr, ErrorCode::io_error,
          "plot: cannot create a temporary directory in " + dir.string() + ": " + std::strerror(errno));
  const std::filesystem::path scratch = scratch_pattern;
  struct RemoveScratch {
    std::filesystem::path path;
    ~RemoveScratch() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  } remove_scratch{scratch};
  auto partial = [&](const std::string& f) { return (scratch / std::filesystem::path(f).filename()).string(); };
  auto panels = [&](const std::string& file, const std::vector<const Pair*>& group, bool errors) {
    if (group.empty()) return;
    gp += "set output " + quoted(partial((dir / file).string())) + "\n";
    gp += "set multiplot layout " + std::to_string(group.size()) + ",1\n";
    for (std::size_t i = 0; i < group.size(); ++i) {
      const auto& p = *group[i];
      gp += "set xlabel " + quoted(i + 1 == group.size() ? "time [s]" : "") + "\n";
      if (errors) {
        gp += "set ylabel " + quoted(p.label + " error [" + unit_of(p.label) + "]") + "\n";
        gp += "plot " + data + " skip 1 using 1:($" + std::to_string(p.output) + "-$" + std::to_string(p.reference) +
              ") with lines lw 1.5 title " + quoted(p.output_name + " - " + p.reference_name) + "\n";
      } else {
        gp += "set ylabel " + quoted(p.label + " [" + unit_of(p.label) + "]") + "\n";
        gp += "plot " + data + " skip 1 using 1:" + std::to_string(p.reference) + " with lines lw 2 dt 2 title " +
              quoted(p.reference_name) + ", '' skip 1 using 1:" + std::to_string(p.output) +
              " with lines lw 1.5 title " + quoted(p.output_name) + "\n";
      }
    }
    gp += "unset multiplot\nset output\n";
    written.push_back((dir / file).string());
  };
  std::vector<const Pair*> position, attitude, all;
  std::map<std::string, const Pair*> by_label;
  for (const auto& p : pairs) {
    (unit_of(p.label) == "rad" ? attitude : position).push_back(&p);
    all.push_back(&p);
    by_label[p.label] = &p;
  }
  panels("positions.png", position, false);
  panels("attitudes.png", attitude, false);
  if (by_label.count("x") != 0 && by_label.count("y") != 0 && by_label.count("z") != 0) {
    const auto &x = *by_label["x"], &y = *by_label["y"], &z = *by_label["z"];
    gp += "set output " + quoted(partial((dir / "trajectory.png").string())) + "\n";
    gp += "set xlabel 'x [m]'\nset ylabel 'y [m]'\nset zlabel 'z [m]'\nset view 60,30\n";
    gp += "splot " + data + " skip 1 using " + std::to_string(x.reference) + ":" + std::to_string(y.reference) + ":" +
          std::to_string(z.reference) + " with lines lw 2 dt 2 title 'reference', '' skip 1 using " +
          std::to_string(x.output) + ":" + std::to_string(y.output) + ":" + std::to_string(z.output) +
          " with lines lw 1.5 title " + quoted(x.output_name.substr(0, x.output_name.find('.'))) + "\nset output\n";
    written.push_back((dir / "trajectory.png").string());
  }
  panels("errors.png", all, true);

  for (const auto& f : written) (void)check_output_path(f, "figure");  // a directory or device in its place: refused
  const auto script = dir / "plot.gp";
  {
    PartialFile file(script, "gnuplot script");
    file.write(gp);
    file.finish(true);
  }
  const std::string script_path = script.string();
  std::vector<char*> argv = {const_cast<char*>(gnuplot.c_str()), const_cast<char*>(script_path.c_str()), nullptr};
  pid_t pid = 0;
  require(posix_spawn(&pid, gnuplot.c_str(), nullptr, nullptr, argv.data(), environ) == 0, ErrorCode::io_error,
          "plot: cannot start " + gnuplot);
  int status = 0;
  waitpid(pid, &status, 0);
  const bool drawn = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  for (const auto& f : written) {
    std::error_code ec;
    const bool complete = drawn && std::filesystem::file_size(partial(f), ec) > 0 && !ec;
    if (!complete) {
      throw Error(ErrorCode::io_error, drawn ? "plot: gnuplot wrote no " + f
                                             : "plot: gnuplot failed on " + script_path + " (its messages are above)");
    }
  }
  for (const auto& f : written) {
    std::error_code ec;
    std::filesystem::rename(partial(f), f, ec);
    require(!ec, ErrorCode::io_error, "plot: cannot rename '" + partial(f) + "' to '" + f + "': " + ec.message());
  }
  out << "wrote";
  for (const auto& f : written) out << " " << f;
  out << "\n";
  return kExitSuccess;
}

}  // namespace gpmpc
