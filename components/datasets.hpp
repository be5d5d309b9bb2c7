#pragma once
/// @file
/// Transition datasets for learning dynamics: (x_k, u_k, x_{k+1} - x_k) sampled every
/// `period_steps` communication steps while a scenario runs.

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "components/observer.hpp"
#include "components/recorders.hpp"

namespace gpmpc {

struct NamedVariable {
  std::string name;  ///< column name
  VariableRef ref;
};

struct TransitionDataset {
  std::string name;
  std::int64_t period_steps = 1;
  std::vector<NamedVariable> states;
  std::vector<NamedVariable> controls;
};

/// Writes <directory>/<name>.csv with the columns <states>, <controls>, d_<states>,
/// period (the sample period [s], the same in every row: a model trained on the file
/// records it, and a controller of another period refuses the model).
/// A row is written at every sample t_k = k * period after the first: the state at
/// t_{k-1}, the control read at t_k (i.e. the command held over [t_{k-1}, t_k), which
/// is what a discrete controller of that period published) and the state change.
/// Like the CSV writer it writes through a PartialFile, renamed when the run completes.
class TransitionRecorder final : public Observer {
 public:
  /// `inputs`: the files the run reads, which the dataset file must not be.
  TransitionRecorder(const std::filesystem::path& directory, TransitionDataset dataset,
                     const std::vector<std::filesystem::path>& inputs = {});

  void on_start(const System& system, const Experiment& experiment) override;
  void on_sample(std::int64_t step, double time, const System& system) override;
  void on_finish(const RunReport& report, const System& system) override;

  [[nodiscard]] const std::filesystem::path& path() const noexcept { return file_.path(); }
  [[nodiscard]] std::int64_t rows() const noexcept { return rows_; }

 private:
  TransitionDataset dataset_;
  PartialFile file_;
  std::vector<double> previous_;
  bool have_previous_ = false;
  std::int64_t rows_ = 0;
  std::string line_;
  std::string period_text_;  ///< ",<period>\n", the tail of every row
};

}  // namespace gpmpc
