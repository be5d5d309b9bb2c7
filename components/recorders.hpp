#pragma once
/// @file
/// The standard observers: the CSV writer, the run summary with tracking metrics, and
/// an in-memory recorder for tests and accuracy studies.

#include <cstdio>
#include <filesystem>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "components/observer.hpp"

namespace gpmpc {

/// What an output path names.
enum class OutputKind {
  file,    ///< a regular file, written through a temporary file and a rename
  stream,  ///< "-" or /dev/stdout: standard output, written in place
};

/// Checks an output path before any work starts, and throws io_error naming `what`
/// and the path when it cannot be written as one:
///  - an existing directory, device, FIFO or socket (also behind a symbolic link) is
///    refused; "-" and /dev/stdout are standard output;
///  - its directory must exist and be writable;
///  - it must not be the same file as any of `inputs` (the command's scenario, model,
///    data or FMU files; those that do not exist are skipped).
OutputKind check_output_path(const std::filesystem::path& path, const std::string& what,
                             const std::vector<std::filesystem::path>& inputs = {});

/// The one way gpmpc writes an output file. The text goes to a new temporary file in the
/// target's directory, created exclusively (mkstemp: never a predictable name, never
/// through an existing link) and named "<name>.partial-XXXXXX"; finish(true) flushes,
/// syncs and closes it, checking every step, and renames it onto the target. Nothing at
/// the target is touched before that, so an earlier file survives a failed run, and no
/// file at the target ever looks complete when the writing did not finish. A run that
/// stops early keeps its rows in the partial file (partial_path()). Output to "-" or
/// /dev/stdout is written in place.
class PartialFile {
 public:
  /// What becomes of the partial file when the writing fails: kept and named (a run's
  /// rows up to a failure), or removed (a file that is no use in part).
  enum class OnFailure { keep, remove };
  /// Checks the path (check_output_path with `inputs`) and creates the partial file;
  /// throws io_error naming `what` and the path.
  PartialFile(std::filesystem::path path, const std::string& what,
              const std::vector<std::filesystem::path>& inputs = {}, OnFailure on_failure = OnFailure::keep);
  ~PartialFile();
  PartialFile(const PartialFile&) = delete;
  PartialFile& operator=(const PartialFile&) = delete;

  /// Throws io_error when the write fails (disk full, file size limit, ...).
  void write(const std::string& text);
  /// Closes the file. With `completed`, every error of the flush, sync, close and rename
  /// throws io_error (the partial file is then kept and named, or removed); without,
  /// the file is closed and kept as partial_path().
  void finish(bool completed);

  [[nodiscard]] const std::filesystem::path& path() const noexcept { return path_; }
  /// The temporary file (the target itself for standard output).
  [[nodiscard]] const std::filesystem::path& partial_path() const noexcept { return partial_; }

 private:
  std::filesystem::path path_;
  std::filesystem::path partial_;
  std::string what_;
  /// After a failed finish: removes the partial file under OnFailure::remove, or returns
  /// the message's tail that names it under OnFailure::keep.
  [[nodiscard]] std::string after_failure() const;

  std::FILE* file_ = nullptr;
  bool stream_ = false;
  OnFailure keep_ = OnFailure::keep;
};

/// A whole output at once through PartialFile: check, write, finish(true).
void write_output_file(const std::filesystem::path& path, const std::string& what, const std::string& bytes,
                       const std::vector<std::filesystem::path>& inputs = {});

/// Writes `time` then one column per variable, one row per communication point, with
/// round-trip precision, through a PartialFile: renamed onto <path> only when the run
/// completes.
class CsvWriter final : public Observer {
 public:
  /// Opens the partial file at once; throws io_error naming the path when it cannot.
  CsvWriter(std::filesystem::path path, std::vector<VariableRef> variables,
            const std::vector<std::filesystem::path>& inputs = {});

  void on_start(const System& system, const Experiment& experiment) override;
  void on_sample(std::int64_t step, double time, const System& system) override;
  void on_finish(const RunReport& report, const System& system) override;

  [[nodiscard]] const std::filesystem::path& path() const noexcept { return file_.path(); }
  [[nodiscard]] const std::filesystem::path& partial_path() const { return file_.partial_path(); }

 private:
  PartialFile file_;
  std::vector<VariableRef> variables_;
  std::string row_;
};

/// One tracking metric: the error output - reference, accumulated at every sample.
struct TrackingMetric {
  std::string label;  ///< e.g. "x"
  VariableRef output;
  VariableRef reference;
};

/// Accumulates the tracking metrics and prints the run summary at the end: status,
/// per-metric MSE, RMS and maximum error, wall time per component, and every
/// component's statistics (CVODE steps, RHS evaluations, ...).
class RunSummary final : public Observer {
 public:
  struct Result {
    std::string label;
    double mse = 0;
    double max_abs = 0;
  };

  RunSummary(std::vector<TrackingMetric> metrics, std::ostream* out);

  void on_sample(std::int64_t step, double time, const System& system) override;
  void on_finish(const RunReport& report, const System& system) override;

  [[nodiscard]] std::vector<Result> results() const;

 private:
  std::vector<TrackingMetric> metrics_;
  std::vector<double> sum_sq_;
  std::vector<double> max_abs_;
  std::int64_t samples_ = 0;
  std::ostream* out_;
};

/// Keeps the values of chosen Real variables at every communication point.
class MemoryRecorder final : public Observer {
 public:
  explicit MemoryRecorder(std::vector<VariableRef> variables) : variables_(std::move(variables)) {}
  void on_sample(std::int64_t step, double time, const System& system) override;

  [[nodiscard]] const std::vector<double>& times() const noexcept { return times_; }
  /// rows()[k][j]: variable j at sample k.
  [[nodiscard]] const std::vector<std::vector<double>>& rows() const noexcept { return rows_; }

 private:
  std::vector<VariableRef> variables_;
  std::vector<double> times_;
  std::vector<std::vector<double>> rows_;
};

}  // namespace gpmpc
