#pragma once
/// @file
/// `gpmpc plot RUN.csv -o DIR [--scenario SCENARIO.xml]`: PNG figures of a run's CSV,
/// drawn by gnuplot (found on PATH at run time; Debian's gnuplot-nox):
///  - positions.png: x, y, z against their references over time (the paper's Fig. 3);
///  - attitudes.png: phi, theta, psi against their desired values;
///  - trajectory.png: the 3-D path against the reference (Figs. 4 and 5);
///  - errors.png: each tracking error over time.
/// The pairs (output, reference) are the scenario's metrics when --scenario is given,
/// else found by name: <c>.x with <r>.x_ref, ..., <c>.phi with <t>.phi_d,
/// <c>.psi with <r>.psi_ref. A figure whose columns the CSV lacks is left out. The
/// gnuplot script is kept as DIR/plot.gp.
///
/// `gpmpc plot STUDY_DIR -o DIR`, given a study's results directory (gpmpc run --runs
/// N -o STUDY_DIR): boxplots.png, one panel per metric, with the MSE of every run as a
/// box per sweep point (one box without sweeps); the data behind it as DIR/study.dat.

#include <ostream>
#include <string>

namespace gpmpc {

struct PlotOptions {
  std::string csv;
  std::string directory;
  std::string scenario;  ///< optional: its metrics pair the columns
};

/// Throws Error(bad_argument / io_error) for a missing gnuplot, an unreadable CSV or
/// one with nothing to plot; the message names the file and what was expected.
int run_plot(const PlotOptions& options, std::ostream& out);

}  // namespace gpmpc
