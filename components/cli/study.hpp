#pragma once
/// @file
/// `gpmpc run SCENARIO --runs N [--sweep c.v=a,b,...]... [--jobs J] [--seed S] -o DIR`:
/// N runs of one scenario, run k with seed S + k (S: the scenario's seed), on J threads
/// in this process, each run with its own components. Run k is bit for bit the run
/// `gpmpc run SCENARIO --seed S+k` gives.
///
/// With sweeps, the N seeds are flown at every point of the Cartesian product of the
/// swept values (the first --sweep varies slowest), each point as if its values were
/// given with --set after the others. The same seeds at every point, so points can be
/// compared run by run. runs.csv gets a column per swept variable; summary.csv one row
/// per point and column, led by the swept values; the printed block one table per
/// point.
///
/// `--shard K/M` runs only the runs K, K+M, ... (any scheduler can spread a study over
/// processes or machines this way); `merge_studies` puts the shards' directories
/// together. Every study directory has a study.txt describing it.
///
/// Started by an MPI launcher (mpirun, srun; see study_mpi.hpp), the ranks share the
/// runs dynamically and rank 0 writes the same files as one process.
///
/// Writes DIR/runs.csv (run, seed, per metric MSE/RMS/max, every component's
/// deterministic statistics), DIR/timing.csv (wall-time statistics, which differ from
/// run to run) and DIR/summary.csv (mean, std, min, median, max of each runs.csv
/// column), and prints a Table-I block: each metric's MSE, mean +- std. runs.csv and
/// summary.csv are byte-identical whatever J is. A failed run is reported with its seed
/// and left out of the tables; the exit code is then 2.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "components/cli/cli.hpp"

namespace gpmpc {

struct StudyOptions {
  std::string scenario;
  std::vector<std::string> sets;
  std::vector<std::string> sweeps;  ///< "component.variable=v1,v2,..."
  std::optional<std::uint64_t> seed;
  long runs = 1;
  long jobs = 1;
  std::string directory;
  /// Progress on `err` after each run (runs done of all, failures, the time left);
  /// the command line sets it when stderr is a terminal and --quiet is not given.
  bool progress = false;
  /// "K/M": run only the runs K, K+M, K+2M, ... of the study (empty: all of them).
  std::string shard;
  /// Each run's trajectory, as the single run of its seed writes it, in
  /// DIRECTORY/trajectories/run-R-seed-S.csv (a failed run's rows beside it, as a
  /// single run leaves them).
  bool keep_trajectories = false;
};

int run_study(const StudyOptions& options, const Registry& registry, std::ostream& out, std::ostream& err);

/// `gpmpc compare A.xml B.xml [...] --runs N`: each scenario flown under the same seeds
/// S..S+N-1 (S: --seed, else the first scenario's), side by side: per metric the MSE's
/// mean +- std for each, the ratio of each mean to the first's, and the two-sided
/// Wilcoxon signed-rank p-value of each against the first over the seeds both
/// completed; then each controller's median solve time and every component's wall time
/// per step, with their ratios. `markdown` prints the table as Markdown.
struct CompareOptions {
  std::vector<std::string> scenarios;
  std::vector<std::string> sets;  ///< applied to every scenario
  std::optional<std::uint64_t> seed;
  long runs = 1;
  long jobs = 1;
  bool markdown = false;
};
int run_compare(const CompareOptions& options, const Registry& registry, std::ostream& out, std::ostream& err);

/// The two-sided p-value of the Wilcoxon signed-rank test of the paired samples a, b
/// (b - a; zero differences dropped; tied |differences| share their mean rank), from
/// the exact distribution of the signed-rank sum over the 2^n sign patterns. 1 when no
/// difference is non-zero. Throws bad_argument for samples of different sizes.
double wilcoxon_signed_rank_p(const std::vector<double>& a, const std::vector<double>& b);

/// A study directory's completed runs, read as merge reads them: the swept variables,
/// the runs.csv columns in their order, and per run its sweep point ("v=1 w=a", empty
/// without sweeps) and its values by column name (a run may lack some).
struct StudyRuns {
  struct Run {
    std::string point;
    std::vector<std::pair<std::string, double>> values;
  };
  std::vector<std::string> swept;
  std::vector<std::string> columns;
  std::vector<Run> runs;
};
StudyRuns read_study(const std::filesystem::path& dir);

/// `gpmpc merge DIR... -o OUT`: the shards of one study (each directory written by
/// `run --shard K/M`, with its study.txt) into the files the whole study writes in one
/// process, byte for byte (runs.csv, summary.csv; timing.csv row for row). A run that no
/// directory has is reported as failed (exit code 2).
int merge_studies(const std::vector<std::string>& directories, const std::string& output, std::ostream& out,
                  std::ostream& err);

}  // namespace gpmpc
