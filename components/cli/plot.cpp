#include "components/cli/plot.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <sstream>
#include <vector>

#include "components/cli/cli.hpp"
#include "components/cli/study.hpp"
#include "components/error.hpp"
#include "components/input_file.hpp"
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

/// Runs gnuplot on a script that draws each of `figures` (file names in `dir`) into
/// the path `scratch_name(figure)` gives, then renames the figures onto their names.
/// gnuplot draws into a fresh private directory beside them (mkdtemp: no predictable
/// name, no link to follow), and each is renamed only once gnuplot succeeded, as
/// PartialFile does for the files gpmpc writes itself: no earlier figure is lost to a
/// failed run and no figure looks complete when it is not. The script stays as
/// dir/plot.gp, with the figures' final names.
class Drawing {
 public:
  explicit Drawing(const std::filesystem::path& dir) : dir_(dir) {
    std::string pattern = (dir / ".gpmpc-plot-XXXXXX").string();
    require(::mkdtemp(pattern.data()) != nullptr, ErrorCode::io_error,
            "plot: cannot create a temporary directory in " + dir.string() + ": " + std::strerror(errno));
    scratch_ = pattern;
  }
  ~Drawing() {
    std::error_code ignored;
    std::filesystem::remove_all(scratch_, ignored);
  }
  Drawing(const Drawing&) = delete;
  Drawing& operator=(const Drawing&) = delete;

  /// The gnuplot text that directs output to `figure`, which this drawing then owns.
  std::string output(const std::string& figure) {
    figures_.push_back(figure);
    return "set output " + quoted((scratch_ / figure).string()) + "\n";
  }

  void draw(const std::string& gnuplot, const std::string& script_text, std::ostream& out) {
    for (const auto& f : figures_) (void)check_output_path(dir_ / f, "figure");  // a directory or device there: refused
    const auto script = dir_ / "plot.gp";
    {
      PartialFile file(script, "gnuplot script");
      file.write(script_text);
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
    for (const auto& f : figures_) {
      std::error_code ec;
      const bool complete = drawn && std::filesystem::file_size(scratch_ / f, ec) > 0 && !ec;
      if (!complete) {
        throw Error(ErrorCode::io_error, drawn ? "plot: gnuplot wrote no " + (dir_ / f).string()
                                               : "plot: gnuplot failed on " + script_path + " (its messages are above)");
      }
    }
    for (const auto& f : figures_) {
      std::error_code ec;
      std::filesystem::rename(scratch_ / f, dir_ / f, ec);
      require(!ec, ErrorCode::io_error, "plot: cannot rename '" + (scratch_ / f).string() + "' to '" + (dir_ / f).string() +
                                            "': " + ec.message());
    }
    out << "wrote";
    for (const auto& f : figures_) out << " " << (dir_ / f).string();
    out << "\n";
  }

 private:
  std::filesystem::path dir_, scratch_;
  std::vector<std::string> figures_;
};

std::string script_preamble(const std::string& what) {
  return "# gpmpc plot: figures of " + what + "\n"
         "set datafile separator ','\nset terminal pngcairo size 1000,800 font 'sans,10'\nset grid\n"
         "set key outside right top\nset termoption noenhanced\nset xyplane relative 0\n";
}

/// A study directory: box plots of each metric's MSE over the runs, one box per sweep
/// point, into boxplots.png; the data behind them into study.dat.
int plot_study(const PlotOptions& o, const std::string& gnuplot, std::ostream& out) {
  const std::filesystem::path study_dir = o.csv;
  require(std::filesystem::exists(study_dir / "study.txt"), ErrorCode::bad_argument,
          o.csv + ": a directory to plot must be a study's results (gpmpc run --runs N -o DIR), with study.txt");
  const auto study = read_study(study_dir);
  std::vector<std::string> metrics;  // each metric's MSE column
  for (const auto& n : study.columns) {
    if (n.size() > 4 && n.compare(n.size() - 4, 4, "_mse") == 0) metrics.push_back(n);
  }
  require(!metrics.empty(), ErrorCode::bad_argument,
          (study_dir / "runs.csv").string() + ":1: no metric columns (NAME_mse) to plot");
  require(!study.runs.empty(), ErrorCode::bad_argument, (study_dir / "runs.csv").string() + ": no completed runs to plot");
  // study.dat: the sweep point's label, then each metric's MSE, one row per run.
  std::string data = "point";
  for (const auto& m : metrics) data += "," + m;
  data += "\n";
  for (const auto& run : study.runs) {
    data += run.point.empty() ? "all runs" : run.point;
    for (const auto& m : metrics) {
      data += ",";
      const auto it = std::find_if(run.values.begin(), run.values.end(), [&](const auto& v) { return v.first == m; });
      if (it != run.values.end()) append_real(data, it->second);
    }
    data += "\n";
  }
  const std::size_t rows = study.runs.size();

  std::filesystem::create_directories(o.directory);
  const auto dir = std::filesystem::absolute(o.directory);
  write_output_file(dir / "study.dat", "box plot data", data);
  Drawing drawing(dir);
  std::string gp = script_preamble(o.csv);
  const auto panels = metrics.size();
  const auto columns = panels > 3 ? std::size_t{2} : std::size_t{1};
  const auto lines = (panels + columns - 1) / columns;
  gp += drawing.output("boxplots.png");
  gp += "set style boxplot nooutliers pointtype 7\nset style fill solid 0.3 border -1\n"
        "set boxwidth 0.5\nset pointsize 0.5\nset format y '%.1e'\nset xtics rotate by -20\nunset key\n";
  gp += "set multiplot layout " + std::to_string(lines) + "," + std::to_string(columns) + " title " +
        quoted("MSE over " + std::to_string(rows) + " runs: " + o.csv) + "\n";
  for (std::size_t m = 0; m < panels; ++m) {
    const auto& name = metrics[m];
    const std::string label = name.substr(0, name.size() - 4);
    gp += "set ylabel " + quoted(label + " MSE [" + unit_of(label) + "^2]") + "\n";
    gp += "plot " + quoted((dir / "study.dat").string()) + " skip 1 using (1):" + std::to_string(m + 2) +
          ":(0.5):1 with boxplot\n";
  }
  gp += "unset multiplot\nset output\n";
  drawing.draw(gnuplot, gp, out);
  return kExitSuccess;
}

}  // namespace

int run_plot(const PlotOptions& o, std::ostream& out) {
  require(!o.directory.empty(), ErrorCode::bad_argument, "plot needs -o DIRECTORY for its figures");
  const std::string gnuplot = find_on_path("gnuplot");
  require(!gnuplot.empty(), ErrorCode::bad_argument,
          "plot: gnuplot is not on PATH; install it (Debian: apt-get install gnuplot-nox; bootstrap.sh does)");
  if (std::filesystem::is_directory(o.csv)) return plot_study(o, gnuplot, out);
  std::istringstream in(read_input_file(o.csv, "CSV file", kMaxCsvBytes, ErrorCode::io_error));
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
  std::string gp = script_preamble(o.csv);
  Drawing drawing(dir);
  auto panels = [&](const std::string& file, const std::vector<const Pair*>& group, bool errors) {
    if (group.empty()) return;
    gp += drawing.output(file);
    // Fixed margins (in characters), so that every panel's time axis lines up whatever
    // the width of its tick labels and of its legend on the right.
    gp += "set lmargin 12\nset rmargin 32\n";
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
    gp += "unset multiplot\nset output\nunset lmargin\nunset rmargin\n";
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
    gp += drawing.output("trajectory.png");
    gp += "set xlabel 'x [m]'\nset ylabel 'y [m]'\nset zlabel 'z [m]'\nset view 60,30\n";
    gp += "splot " + data + " skip 1 using " + std::to_string(x.reference) + ":" + std::to_string(y.reference) + ":" +
          std::to_string(z.reference) + " with lines lw 2 dt 2 title 'reference', '' skip 1 using " +
          std::to_string(x.output) + ":" + std::to_string(y.output) + ":" + std::to_string(z.output) +
          " with lines lw 1.5 title " + quoted(x.output_name.substr(0, x.output_name.find('.'))) + "\nset output\n";
  }
  panels("errors.png", all, true);

  drawing.draw(gnuplot, gp, out);
  return kExitSuccess;
}

}  // namespace gpmpc
