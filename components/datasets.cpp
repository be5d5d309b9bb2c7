#include "components/datasets.hpp"


#include "components/error.hpp"
#include "components/master.hpp"

namespace gpmpc {

TransitionRecorder::TransitionRecorder(const std::filesystem::path& directory, TransitionDataset dataset,
                                       const std::vector<std::filesystem::path>& inputs)
    : dataset_(std::move(dataset)), file_(directory / (dataset_.name + ".csv"), "dataset", inputs) {}

void TransitionRecorder::on_start(const System& /*system*/, const Experiment& experiment) {
  line_.clear();
  for (const auto& s : dataset_.states) line_ += (line_.empty() ? "" : ",") + s.name;
  for (const auto& c : dataset_.controls) line_ += "," + c.name;
  for (const auto& s : dataset_.states) line_ += ",d_" + s.name;
  line_ += ",period\n";
  period_text_ = ",";
  append_real(period_text_, static_cast<double>(dataset_.period_steps) * experiment.step_size);
  period_text_ += '\n';
  file_.write(line_);
}

void TransitionRecorder::on_sample(std::int64_t step, double /*time*/, const System& system) {
  if (step % dataset_.period_steps != 0) return;
  std::vector<double> state(dataset_.states.size());
  for (std::size_t i = 0; i < state.size(); ++i) {
    const auto& r = dataset_.states[i].ref;
    state[i] = system.component(r.component).get_real(r.vr);
  }
  if (have_previous_) {
    line_.clear();
    for (std::size_t i = 0; i < state.size(); ++i) {
      if (i > 0) line_ += ',';
      append_real(line_, previous_[i]);
    }
    for (const auto& c : dataset_.controls) {
      line_ += ',';
      append_real(line_, system.component(c.ref.component).get_real(c.ref.vr));
    }
    for (std::size_t i = 0; i < state.size(); ++i) {
      line_ += ',';
      append_real(line_, state[i] - previous_[i]);
    }
    line_ += period_text_;
    file_.write(line_);
    ++rows_;
  }
  previous_ = std::move(state);
  have_previous_ = true;
}

void TransitionRecorder::on_finish(const RunReport& report, const System& /*system*/) {
  file_.finish(report.completed);
}

}  // namespace gpmpc
