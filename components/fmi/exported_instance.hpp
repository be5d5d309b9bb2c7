#pragma once
/// @file
/// The C++ core behind an exported FMU's C functions, shared by the FMI 2.0 and FMI 3.0
/// entry points (fmi2_functions.cpp, fmi3_functions.cpp) and by every component type.
///
/// It maps the FMI co-simulation state machine onto gpmpc::Component:
///
///   FMI                                 Component
///   instantiate                         create(type), apply the export's parameters
///   set (instantiated)                  set_*                  (parameters, inputs)
///   setup experiment / enter init.      remembered
///   set (initialization mode)           set_*; a parameter set after the first get
///                                       rebuilds the component and replays every set,
///                                       since a Component fixes its parameters when it
///                                       enters initialisation
///   get (initialization mode)           enter_initialization_mode() on first use
///   exit initialization mode            enter (if not yet), exit_initialization_mode()
///   do step (t, h)                      do_step(t, h)
///   terminate / reset                   terminate() / a fresh component
///
/// Every call runs inside guard(): an exception never crosses the C boundary; it
/// becomes an error status and a log message naming the instance and the function.
/// A call that the state does not allow returns an error and changes nothing. There
/// is no global mutable state: each instance owns its registry and component.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "components/component.hpp"
#include "components/fmi/fmu_config.hpp"
#include "components/registry.hpp"

namespace gpmpc::fmi {

/// The FMU's component types; defined by the library an FMU binary is linked from
/// (controllers/fmu_types.cpp for the shipped types, a test library for test FMUs).
void register_fmu_types(Registry& registry);

/// Same numeric values as fmi2Status and fmi3Status.
enum class Status : int { ok = 0, warning = 1, discard = 2, error = 3, fatal = 4 };

enum class Mode { instantiated, initialization, stepping, terminated, error };
std::string_view to_string(Mode mode) noexcept;

/// Receives every message for the importer's logger: status, category, text.
using LogSink = std::function<void(Status, const char* category, const std::string& message)>;

class ExportedInstance {
 public:
  /// Reads resources/gpmpc-fmu.cfg, checks the token, builds the component. Throws
  /// Error with the reason when any of that fails (the caller returns NULL).
  ExportedInstance(std::string instance_name, std::string_view token, const std::filesystem::path& resources,
                   int fmi_version, LogSink log, bool logging_on);

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] Mode mode() const noexcept { return mode_; }
  [[nodiscard]] double time() const noexcept { return component_->time(); }
  /// FMI 3's independent variable `time` has the value reference after the last variable.
  [[nodiscard]] ValueReference time_reference() const noexcept {
    return static_cast<ValueReference>(component_->variables().size());
  }

  Status set_debug_logging(bool on, std::size_t n, const char* const categories[]);
  Status setup_experiment(std::optional<double> tolerance, double start, std::optional<double> stop);
  Status enter_initialization();
  Status exit_initialization();
  Status do_step(double t, double h);
  Status terminate();
  Status reset();

  Status get_reals(std::string_view function, const std::uint32_t* vr, std::size_t n, double* out);
  Status set_reals(std::string_view function, const std::uint32_t* vr, std::size_t n, const double* in);
  Status get_integers(std::string_view function, const std::uint32_t* vr, std::size_t n, std::int32_t* out);
  Status set_integers(std::string_view function, const std::uint32_t* vr, std::size_t n, const std::int32_t* in);
  /// FMI 2 booleans are int, FMI 3's are bool: the caller's `values` array (checked
  /// for NULL here) is written through `store` and read through `load`.
  Status get_booleans(std::string_view function, const std::uint32_t* vr, std::size_t n, const void* values,
                      const std::function<void(std::size_t, bool)>& store);
  Status set_booleans(std::string_view function, const std::uint32_t* vr, std::size_t n, const void* values,
                      const std::function<bool(std::size_t)>& load);
  /// The returned pointers stay valid until the next get_strings call.
  Status get_strings(std::string_view function, const std::uint32_t* vr, std::size_t n, const char** out);
  Status set_strings(std::string_view function, const std::uint32_t* vr, std::size_t n, const char* const* in);

  /// FMU state (canGetAndSetFMUstate when the component can_save_state()): a copy of
  /// the component at a communication point in step mode, restorable in step mode,
  /// terminated or error (back to step mode). The bytes are also the serialized form.
  [[nodiscard]] bool can_save_state() const { return component_->can_save_state(); }

  /// The FMI state functions over an opaque handle (a heap std::string of state
  /// bytes), shared by both versions; `function` ("fmi2GetFMUstate", ...) names the call
  /// in messages. For a type that cannot copy its state they return error and say so.
  Status get_state_handle(std::string_view function, void** handle);
  Status set_state_handle(std::string_view function, void* handle);
  Status free_state_handle(std::string_view function, void** handle);
  Status state_size(std::string_view function, void* handle, std::size_t* size);
  Status serialize_state(std::string_view function, void* handle, unsigned char* bytes, std::size_t size);
  Status deserialize_state(std::string_view function, const unsigned char* bytes, std::size_t size, void** handle);

  /// For an optional function this FMU does not provide: logs why, returns error.
  Status unsupported(std::string_view function, std::string_view reason);
  /// For a call with a bad argument or in a bad state, outside guard().
  Status fail(std::string_view function, const std::string& message);

  /// Runs `body` if the mode is one of `allowed`, else logs and returns error. An
  /// exception from `body` is logged and returns error; with `fatal_to_instance` it also
  /// moves the instance to mode error when the component is left in its error state (a
  /// failed step or initialisation, not a rejected argument).
  Status guard(std::string_view function, std::initializer_list<Mode> allowed,
               const std::function<void()>& body, bool fatal_to_instance = false) noexcept;

 private:
  void build_component();
  void ensure_entered();
  void log(Status status, const char* category, const std::string& message) const;
  void record_set(ValueReference vr, Value value);
  void check_count(std::string_view function, std::size_t n, const void* vr, const void* values) const;
  void require_state_copies(std::string_view function) const;
  [[nodiscard]] std::string save_instance_state() const;
  /// Throws bad_argument for bytes that are no state of this instance's type, and
  /// leaves the instance as it was.
  void restore_instance_state(std::string_view bytes);

  std::string name_;
  FmuConfig config_;
  std::filesystem::path resources_;
  int fmi_version_;
  LogSink log_;
  bool logging_on_;
  Registry registry_;
  std::unique_ptr<Component> component_;
  Mode mode_ = Mode::instantiated;
  bool entered_ = false;  ///< component_->enter_initialization_mode() done
  double start_time_ = 0;
  std::optional<double> stop_time_;
  std::optional<double> tolerance_;
  std::vector<std::pair<ValueReference, Value>> sets_;  ///< every set before stepping, in order
  std::vector<std::string> string_buffer_;
};

}  // namespace gpmpc::fmi
