#pragma once
/// @file
/// The co-simulation component interface, with the semantics of FMI 2.0 co-simulation.
///
/// Call order (enforced; a call in another state throws ErrorCode::lifecycle_error
/// naming the call, the state and the allowed states):
///
///     construct            -> instantiated
///     set parameters/inputs   (instantiated, initialization)
///     setup_experiment        (instantiated)
///     enter_initialization_mode  instantiated   -> initialization
///     exit_initialization_mode   initialization -> stepping
///     { set inputs; do_step(t, h); get outputs }  (stepping)
///     terminate                  stepping       -> terminated
///
/// A failure inside exit_initialization_mode or do_step moves the component to the
/// `error` state, where only get_* remains allowed.
///
/// Initialisation. Parameters can be set only before enter_initialization_mode, which
/// checks them and computes every output that does not depend on inputs. In
/// initialization mode the master sets the inputs at t0; exit_initialization_mode then
/// computes the outputs that depend on them.
///
/// Timing convention. After exit_initialization_mode the outputs describe the start
/// time t0. An output without dependencies describes, after do_step(t, h), the time t+h.
/// An output that lists dependencies (a discrete-time controller's command) is computed
/// by do_step(t, h) from the inputs set before that call, i.e. sampled at t, and is
/// held over [t, t+h). The master orders components so that such outputs are produced
/// before the components that read them step.
///
/// Variables are declared once, by the derived class's constructor, bound to member
/// storage. That declaration is the single description of the component's interface.
///
/// Instances of one type with the same declarations share one immutable variable table
/// (descriptions and name index); each instance keeps only its storage pointers. A
/// constructor that declares what the last finished instance of its class declared, in
/// the same order and with the same start values, allocates no description of its own.
/// The first difference gives the instance a table of its own. So a system of 100k
/// components holds a few tables, not 100k.

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <typeindex>
#include <unordered_map>
#include <utility>
#include <variant>
#include <vector>

#include "components/variable.hpp"

namespace gpmpc {

class StateWriter;
class StateReader;

enum class LifecycleState { instantiated, initialization, stepping, terminated, error };
std::string_view to_string(LifecycleState state) noexcept;
/// Whether a component in `state` has been through enter_initialization_mode and can
/// still be used (error is inert: no step, no initialisation).
constexpr bool past_instantiation(LifecycleState state) noexcept {
  return state == LifecycleState::initialization || state == LifecycleState::stepping ||
         state == LifecycleState::terminated;
}

/// A named solver or component statistic reported in the run summary.
struct Statistic {
  std::string name;
  double value = 0;
};

/// A parameter value the component cannot work with.
/// The component's suggested experiment (an FMU's DefaultExperiment).
struct DefaultExperiment {
  double start_time = 0;                  ///< [s]
  std::optional<double> stop_time;        ///< [s]
  std::optional<double> tolerance;        ///< relative tolerance of the component's integrator
  std::optional<double> step_size;        ///< [s]
};

struct ParameterProblem {
  std::string variable;  ///< variable name within the component
  std::string message;   ///< what is wrong and what is expected
};

class Component {
 public:
  explicit Component(std::string instance_name);
  virtual ~Component() = default;
  Component(const Component&) = delete;
  Component& operator=(const Component&) = delete;

  /// The registry type name, e.g. "quadrotor".
  [[nodiscard]] virtual std::string_view type_name() const = 0;
  [[nodiscard]] const std::string& instance_name() const noexcept { return instance_name_; }

  // --- variable description -------------------------------------------------------
  [[nodiscard]] const std::vector<VariableDescription>& variables() const { return table().descriptions; }
  /// Throws bad_argument naming the reference when it is unknown.
  [[nodiscard]] const VariableDescription& variable(ValueReference vr) const;
  [[nodiscard]] std::optional<ValueReference> find_variable(std::string_view name) const;
  /// Throws bad_argument listing the valid names when `name` is unknown.
  [[nodiscard]] ValueReference value_reference(std::string_view name) const;
  /// "instance.variable"
  [[nodiscard]] std::string qualified_name(ValueReference vr) const;
  /// True when any output declares dependencies on inputs.
  [[nodiscard]] bool has_direct_feedthrough() const;

  // --- lifecycle --------------------------------------------------------------------
  void setup_experiment(double start_time, std::optional<double> stop_time,
                        std::optional<double> tolerance);
  void enter_initialization_mode();
  void exit_initialization_mode();
  /// Advances from communication point t (which must equal the component's time to
  /// within 1e-9 relative) by h > 0.
  void do_step(double t, double h);
  void terminate();
  [[nodiscard]] LifecycleState state() const noexcept { return state_; }
  /// The current communication point [s].
  [[nodiscard]] double time() const noexcept { return time_; }

  // --- values -----------------------------------------------------------------------
  /// Real access is on every transfer of every step: an inline check of a per-state
  /// permission table, with the full checks (and messages) on the slow path.
  void set_real(ValueReference vr, double value) {
    if (vr < fast_real_.size() && fast_real_[vr].settable) [[likely]] {
      *fast_real_[vr].storage = value;
      return;
    }
    set_real_checked(vr, value);
  }
  void set_integer(ValueReference vr, std::int32_t value);
  void set_boolean(ValueReference vr, bool value);
  void set_string(ValueReference vr, const std::string& value);
  void set_value(ValueReference vr, const Value& value);
  [[nodiscard]] double get_real(ValueReference vr) const {
    if (vr < fast_real_.size() && fast_real_[vr].gettable) [[likely]] return *fast_real_[vr].storage;
    return get_real_checked(vr);
  }
  [[nodiscard]] std::int32_t get_integer(ValueReference vr) const;
  [[nodiscard]] bool get_boolean(ValueReference vr) const;
  [[nodiscard]] std::string get_string(ValueReference vr) const;
  [[nodiscard]] Value get_value(ValueReference vr) const;

  /// Every parameter the component cannot work with: non-finite reals, plus the
  /// component's own rules (positive mass, ...). Empty when all are fine.
  [[nodiscard]] std::vector<ParameterProblem> check_parameters() const;

  /// Solver and component statistics for the run summary.
  [[nodiscard]] virtual std::vector<Statistic> statistics() const { return {}; }

  // --- state copies (rollback; FMI get/set FMU state) --------------------------------
  /// Whether save_state()/restore_state() work for this type.
  [[nodiscard]] virtual bool can_save_state() const { return false; }
  /// Everything that determines the component's future: lifecycle state, time,
  /// experiment, every variable's value and the type's internal state, as bytes.
  /// Throws lifecycle_error when the type cannot copy its state.
  [[nodiscard]] std::string save_state() const;
  /// Returns to a save_state() of a component of the same type. Throws bad_argument,
  /// changing nothing, when the bytes are not such a state, or (once this instance is
  /// past instantiation) when their fixed parameters differ from this instance's.
  void restore_state(std::string_view bytes);

  /// Why the component has no variable `name`, when it can tell, e.g. "ref previews 5
  /// samples: set its parameter preview to at least 10"; empty otherwise. Appended to
  /// the scenario loader's unknown-variable message.
  [[nodiscard]] virtual std::string missing_variable_hint(std::string_view /*name*/) const { return {}; }
  /// Variables the component has but cannot offer (an imported FMU's types gpmpc does
  /// not support yet): name and why. Listed by describe; empty for native types.
  [[nodiscard]] virtual std::vector<std::pair<std::string, std::string>> unsupported_variables() const { return {}; }

  /// The sample period [s] a discrete-time component is designed for, as its parameters
  /// stand (the parameter `sample_period` by convention); the scenario loader requires
  /// the component's period to equal it. nullopt: any period.
  [[nodiscard]] virtual std::optional<double> sample_period() const { return std::nullopt; }

  /// The files the component reads as its parameters stand (a model file, say), so that
  /// a command can refuse an output path that would overwrite one of them.
  [[nodiscard]] virtual std::vector<std::filesystem::path> input_files() const { return {}; }

  /// A request, made in the last step, to end the simulation there: an FMU's
  /// fmi2Terminated status after fmi2Discard, or fmi3DoStep's terminateSimulation. The
  /// master ends the run after that communication step and reports who ended it.
  struct EndOfSimulation {
    bool step_completed = true;  ///< the step reached t + h, so its outputs are valid
    double reached = 0;          ///< [s] the component's last successful time
  };
  [[nodiscard]] virtual std::optional<EndOfSimulation> end_of_simulation() const { return std::nullopt; }

  /// The experiment the component suggests when run on its own.
  [[nodiscard]] virtual DefaultExperiment default_experiment() const { return {}; }

  /// Where the component resolves relative data-file names: an FMU's resources/
  /// directory, or the directory of the scenario file. Empty: the working directory.
  void set_resource_directory(std::filesystem::path directory) { resource_directory_ = std::move(directory); }
  [[nodiscard]] const std::filesystem::path& resource_directory() const noexcept { return resource_directory_; }

 protected:
  /// Declares a variable bound to `storage`, whose current value becomes the start value.
  /// Only for use in the derived class's constructor.
  ValueReference declare(std::string_view name, double* storage, Causality causality,
                         Variability variability, std::string_view unit, std::string_view description);
  ValueReference declare(std::string_view name, std::int32_t* storage, Causality causality,
                         Variability variability, std::string_view description);
  ValueReference declare(std::string_view name, bool* storage, Causality causality,
                         Variability variability, std::string_view description);
  ValueReference declare(std::string_view name, std::string* storage, Causality causality,
                         Variability variability, std::string_view description);
  /// Declares that `output` depends directly on `inputs` (see the timing convention).
  void declare_dependencies(std::string_view output, std::span<const std::string_view> inputs);
  void declare_dependencies(std::string_view output, std::initializer_list<std::string_view> inputs) {
    declare_dependencies(output, std::span<const std::string_view>(inputs.begin(), inputs.size()));
  }

  [[nodiscard]] double start_time() const noexcept { return start_time_; }
  [[nodiscard]] std::optional<double> stop_time() const noexcept { return stop_time_; }
  [[nodiscard]] std::optional<double> tolerance() const noexcept { return tolerance_; }

  /// Component-specific parameter rules; append one problem per bad variable.
  virtual void validate(std::vector<ParameterProblem>& /*problems*/) const {}
  /// Called by enter_initialization_mode, parameters checked: compute the outputs at
  /// the start time that do not depend on inputs.
  virtual void on_enter_initialization() {}
  /// Called by exit_initialization_mode, inputs at t0 set: compute the rest.
  virtual void on_exit_initialization() {}
  /// Advance from t to t+h; inputs have been set.
  virtual void on_do_step(double t, double h) = 0;
  virtual void on_terminate() {}
  /// The type's state beyond its variables, for save_state() (can_save_state() true).
  virtual void save_internal(StateWriter& /*out*/) const {}
  /// Reads what save_internal wrote: read everything, call in.expect_end(), then
  /// apply, so that a throw leaves the component as it was. The variables already
  /// hold the saved values (put back if this throws); `restored` is the saved
  /// lifecycle state. Past instantiation (past_instantiation(restored)) a state
  /// must bring everything a step uses: the bytes may be forged.
  virtual void restore_internal(StateReader& /*in*/, LifecycleState /*restored*/) {}

 private:
  using Storage = std::variant<double*, std::int32_t*, bool*, std::string*>;
  /// The descriptions and the name index: immutable once finished, shared by instances.
  struct VariableTable {
    std::vector<VariableDescription> descriptions;
    std::unordered_map<std::string, ValueReference> by_name;
  };
  /// What one declare() call says, before it is matched or stored.
  struct Declaration {
    std::string_view name;
    ValueType type;
    Causality causality;
    Variability variability;
    Value start;
    std::string_view unit;
    std::string_view description;
  };
  ValueReference add(const Declaration& declaration, Storage storage);
  /// The finished table; finishes it on the first call after construction.
  [[nodiscard]] const VariableTable& table() const {
    if (!finished_) [[unlikely]] finish_table();
    return *table_;
  }
  void finish_table() const;
  /// The table as declared so far (during construction).
  [[nodiscard]] const VariableDescription* declared_variable(std::string_view name) const;
  void build_own_table() const;
  void reopen_table();
  void require_state(std::string_view call, std::initializer_list<LifecycleState> allowed) const;
  const VariableDescription& settable(std::string_view call, ValueReference vr, ValueType type) const;
  const VariableDescription& gettable(std::string_view call, ValueReference vr, ValueType type) const;

  void set_real_checked(ValueReference vr, double value);
  [[nodiscard]] double get_real_checked(ValueReference vr) const;
  void set_state(LifecycleState state);
  /// Variable i's entry of the fast-path permission table, for the current state.
  void update_permissions(std::size_t i);

  /// Per variable, for the Real fast path: storage (null if not Real) and whether the
  /// current state allows set/get. Rebuilt by set_state().
  struct FastReal {
    double* storage = nullptr;
    bool settable = false;
    bool gettable = false;
  };
  std::vector<FastReal> fast_real_;

  std::string instance_name_;
  std::filesystem::path resource_directory_;
  // The variable table. While the constructor declares, either `building_` holds this
  // instance's own table, or `table_` is a finished table of the same class whose first
  // `declared_` entries equal what was declared, with the dependencies declared so far
  // in `pending_dependencies_` (output, input) until they are compared at the finish.
  mutable std::shared_ptr<const VariableTable> table_;
  mutable std::unique_ptr<VariableTable> building_;
  mutable std::size_t declared_ = 0;
  mutable bool finished_ = false;  ///< construction is over: `table_` is this instance's table
  mutable std::vector<std::pair<ValueReference, ValueReference>> pending_dependencies_;
  std::optional<std::type_index> table_class_;  ///< the class whose finished tables this one shares
  std::vector<Storage> storage_;
  LifecycleState state_ = LifecycleState::instantiated;
  double start_time_ = 0;
  std::optional<double> stop_time_;
  std::optional<double> tolerance_;
  double time_ = 0;
};

}  // namespace gpmpc
