#include "components/fmi/exported_instance.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <variant>

#include "components/error.hpp"
#include "components/fmi/fmi_export.hpp"
#include "components/state_bytes.hpp"

namespace gpmpc::fmi {

std::string_view to_string(Mode mode) noexcept {
  switch (mode) {
    case Mode::instantiated: return "instantiated";
    case Mode::initialization: return "initialization mode";
    case Mode::stepping: return "step mode";
    case Mode::terminated: return "terminated";
    case Mode::error: return "error";
  }
  return "?";
}

namespace {

constexpr const char* kCategoryError = "logStatusError";
constexpr const char* kCategoryWarning = "logStatusWarning";

std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  require(static_cast<bool>(in), ErrorCode::fmi_error,
          "cannot read '" + path.string() + "' (is the resource location right?)");
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

std::filesystem::path path_from_file_uri(std::string_view uri) {
  auto bad = [&](const std::string& why) {
    return Error(ErrorCode::fmi_error, "resource location '" + std::string(uri) + "': " + why);
  };
  std::string_view rest = uri;
  if (rest.substr(0, 5) != "file:") throw bad("expected a file: URI");
  rest.remove_prefix(5);
  if (rest.substr(0, 2) == "//") {
    rest.remove_prefix(2);
    const auto slash = rest.find('/');
    if (slash == std::string_view::npos) throw bad("no path after the authority");
    const auto host = rest.substr(0, slash);
    if (!host.empty() && host != "localhost") throw bad("host '" + std::string(host) + "' is not local");
    rest.remove_prefix(slash);
  }
  if (rest.empty() || rest.front() != '/') throw bad("expected an absolute path");
  std::string decoded;
  for (std::size_t i = 0; i < rest.size(); ++i) {
    if (rest[i] != '%') {
      decoded += rest[i];
      continue;
    }
    if (i + 2 >= rest.size()) throw bad("truncated percent-encoding");
    int value = 0;
    for (int k = 1; k <= 2; ++k) {
      const char c = rest[i + static_cast<std::size_t>(k)];
      const int digit = (c >= '0' && c <= '9') ? c - '0'
                        : (c >= 'a' && c <= 'f') ? c - 'a' + 10
                        : (c >= 'A' && c <= 'F') ? c - 'A' + 10
                                                 : -1;
      if (digit < 0) throw bad("bad percent-encoding");
      value = value * 16 + digit;
    }
    if (value == 0) throw bad("percent-encoded NUL");
    decoded += static_cast<char>(value);
    i += 2;
  }
  return std::filesystem::path(decoded);
}

ExportedInstance::ExportedInstance(std::string instance_name, std::string_view token,
                                   const std::filesystem::path& resources, int fmi_version, LogSink log,
                                   bool logging_on)
    : name_(std::move(instance_name)),
      resources_(resources),
      fmi_version_(fmi_version),
      log_(std::move(log)),
      logging_on_(logging_on) {
  const auto config_path = resources_ / kConfigFileName;
  config_ = parse_config(read_text(config_path), config_path.string());
  require(config_.fmi_version == fmi_version_, ErrorCode::fmi_error,
          config_path.string() + " is for FMI " + std::to_string(config_.fmi_version) +
              ", but this binary implements FMI " + std::to_string(fmi_version_));
  require(token == config_.token, ErrorCode::fmi_error,
          std::string(fmi_version_ == 2 ? "GUID" : "instantiation token") + " '" + std::string(token) +
              "' does not match this FMU's '" + config_.token + "'");
  register_fmu_types(registry_);
  require(registry_.contains(config_.type), ErrorCode::fmi_error,
          "this FMU binary has no component type '" + config_.type + "'; it has: " + registry_.names_joined());
  build_component();
}

void ExportedInstance::build_component() {
  const auto& type = registry_.get(config_.type);
  StructuralValues structural;
  for (const auto& [name, text] : config_.parameters) {
    if (type.is_structural(name)) structural[name] = text;
  }
  component_ = type.create(name_, structural);
  component_->set_resource_directory(resources_);
  for (const auto& [name, text] : config_.parameters) {
    const auto vr = component_->value_reference(name);
    const auto& d = component_->variable(vr);
    const auto value = parse_value(d.type, text);
    require(value.has_value(), ErrorCode::fmi_error,
            "start value '" + text + "' of parameter '" + name + "' is not a " + std::string(to_string(d.type)));
    component_->set_value(vr, *value);
  }
  entered_ = false;
}

void ExportedInstance::log(Status status, const char* category, const std::string& message) const {
  if (!log_) return;
  // FMI 2's logger receives the instance name; FMI 3's does not, so the text names it.
  log_(status, category, fmi_version_ == 2 ? message : "instance '" + name_ + "': " + message);
}

Status ExportedInstance::fail(std::string_view function, const std::string& message) {
  log(Status::error, kCategoryError, std::string(function) + ": " + message);
  return Status::error;
}

Status ExportedInstance::unsupported(std::string_view function, std::string_view reason) {
  return fail(function, "not supported by this FMU (" + std::string(reason) + ")");
}

Status ExportedInstance::guard(std::string_view function, std::initializer_list<Mode> allowed,
                               const std::function<void()>& body, bool fatal_to_instance) noexcept {
  try {
    bool ok = false;
    for (const auto m : allowed) ok = ok || m == mode_;
    if (!ok) {
      std::string list;
      for (const auto m : allowed) list += (list.empty() ? "" : ", ") + std::string(to_string(m));
      return fail(function, "not allowed in " + std::string(to_string(mode_)) + " (allowed in: " + list + ")");
    }
    body();
    return Status::ok;
  } catch (const std::exception& e) {
    // A rejected call (bad arguments) leaves the component as it was; a failure inside
    // the component's initialisation or step leaves it, and so the instance, in error.
    if (fatal_to_instance && component_->state() == LifecycleState::error) mode_ = Mode::error;
    try {
      return fail(function, e.what());
    } catch (...) {
      return Status::error;
    }
  } catch (...) {
    if (fatal_to_instance && component_->state() == LifecycleState::error) mode_ = Mode::error;
    return Status::error;
  }
}

Status ExportedInstance::set_debug_logging(bool on, std::size_t n, const char* const categories[]) {
  return guard("SetDebugLogging", {Mode::instantiated, Mode::initialization, Mode::stepping, Mode::terminated,
                                   Mode::error},
               [&] {
                 require(n == 0 || categories != nullptr, ErrorCode::bad_argument, "categories is NULL");
                 for (std::size_t i = 0; i < n; ++i) {
                   const std::string_view c = categories[i] != nullptr ? categories[i] : "";
                   require(c == kCategoryError || c == kCategoryWarning, ErrorCode::bad_argument,
                           "unknown log category '" + std::string(c) + "' (this FMU has " + kCategoryError +
                               " and " + kCategoryWarning + ")");
                 }
                 logging_on_ = on;
               });
}

Status ExportedInstance::setup_experiment(std::optional<double> tolerance, double start,
                                          std::optional<double> stop) {
  return guard("SetupExperiment", {Mode::instantiated}, [&] {
    require(std::isfinite(start), ErrorCode::bad_argument, "start time " + format_real(start) + " is not finite");
    require(!stop || (std::isfinite(*stop) && *stop >= start), ErrorCode::bad_argument,
            "stop time " + format_real(stop.value_or(0)) + " must be finite and not before the start time");
    require(!tolerance || (std::isfinite(*tolerance) && *tolerance > 0), ErrorCode::bad_argument,
            "tolerance " + format_real(tolerance.value_or(0)) + " must be positive");
    start_time_ = start;
    stop_time_ = stop;
    tolerance_ = tolerance;
  });
}

void ExportedInstance::ensure_entered() {
  if (entered_) return;
  component_->setup_experiment(start_time_, stop_time_, tolerance_);
  component_->enter_initialization_mode();
  entered_ = true;
}

Status ExportedInstance::enter_initialization() {
  return guard("EnterInitializationMode", {Mode::instantiated}, [&] { mode_ = Mode::initialization; });
}

Status ExportedInstance::exit_initialization() {
  return guard(
      "ExitInitializationMode", {Mode::initialization},
      [&] {
        ensure_entered();
        component_->exit_initialization_mode();
        mode_ = Mode::stepping;
        sets_.clear();
      },
      true);
}

Status ExportedInstance::do_step(double t, double h) {
  return guard("DoStep", {Mode::stepping}, [&] { component_->do_step(t, h); }, true);
}

Status ExportedInstance::terminate() {
  return guard("Terminate", {Mode::stepping}, [&] {
    component_->terminate();
    mode_ = Mode::terminated;
  });
}

Status ExportedInstance::reset() {
  return guard("Reset", {Mode::instantiated, Mode::initialization, Mode::stepping, Mode::terminated, Mode::error},
               [&] {
                 build_component();
                 sets_.clear();
                 start_time_ = 0;
                 stop_time_.reset();
                 tolerance_.reset();
                 mode_ = Mode::instantiated;
               });
}

void ExportedInstance::check_count(std::string_view function, std::size_t n, const void* vr,
                                   const void* values) const {
  if (n > 0 && (vr == nullptr || values == nullptr)) {
    throw Error(ErrorCode::bad_argument,
                std::string(function) + ": NULL value reference or value array for " + std::to_string(n) + " values");
  }
}

void ExportedInstance::record_set(ValueReference vr, Value value) {
  // Before stepping, a parameter set after the component entered initialisation
  // needs a fresh component (parameters are fixed from then on): rebuild and replay.
  if (mode_ == Mode::initialization && entered_ &&
      component_->variable(vr).causality == Causality::parameter) {
    build_component();
    for (const auto& [r, v] : sets_) component_->set_value(r, v);
  }
  component_->set_value(vr, value);
  if (mode_ != Mode::stepping) sets_.emplace_back(vr, std::move(value));
}

namespace {
constexpr auto kGettable = {Mode::initialization, Mode::stepping, Mode::terminated, Mode::error};
constexpr auto kSettable = {Mode::instantiated, Mode::initialization, Mode::stepping};
}  // namespace

Status ExportedInstance::get_reals(std::string_view function, const std::uint32_t* vr, std::size_t n, double* out) {
  return guard(function, kGettable, [&] {
    check_count(function, n, vr, out);
    if (mode_ == Mode::initialization) ensure_entered();
    for (std::size_t i = 0; i < n; ++i) {
      out[i] = (fmi_version_ == 3 && vr[i] == time_reference()) ? component_->time() : component_->get_real(vr[i]);
    }
  });
}

Status ExportedInstance::set_reals(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                   const double* in) {
  return guard(function, kSettable, [&] {
    check_count(function, n, vr, in);
    for (std::size_t i = 0; i < n; ++i) {
      if (mode_ == Mode::stepping) {
        component_->set_real(vr[i], in[i]);
      } else {
        record_set(vr[i], in[i]);
      }
    }
  });
}

Status ExportedInstance::get_integers(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                      std::int32_t* out) {
  return guard(function, kGettable, [&] {
    check_count(function, n, vr, out);
    if (mode_ == Mode::initialization) ensure_entered();
    for (std::size_t i = 0; i < n; ++i) out[i] = component_->get_integer(vr[i]);
  });
}

Status ExportedInstance::set_integers(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                      const std::int32_t* in) {
  return guard(function, kSettable, [&] {
    check_count(function, n, vr, in);
    for (std::size_t i = 0; i < n; ++i) record_set(vr[i], in[i]);
  });
}

Status ExportedInstance::get_booleans(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                      const void* values, const std::function<void(std::size_t, bool)>& store) {
  return guard(function, kGettable, [&] {
    check_count(function, n, vr, values);
    if (mode_ == Mode::initialization) ensure_entered();
    for (std::size_t i = 0; i < n; ++i) store(i, component_->get_boolean(vr[i]));
  });
}

Status ExportedInstance::set_booleans(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                      const void* values, const std::function<bool(std::size_t)>& load) {
  return guard(function, kSettable, [&] {
    check_count(function, n, vr, values);
    for (std::size_t i = 0; i < n; ++i) record_set(vr[i], load(i));
  });
}

Status ExportedInstance::get_strings(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                     const char** out) {
  return guard(function, kGettable, [&] {
    check_count(function, n, vr, out);
    if (mode_ == Mode::initialization) ensure_entered();
    string_buffer_.assign(n, {});
    for (std::size_t i = 0; i < n; ++i) string_buffer_[i] = component_->get_string(vr[i]);
    for (std::size_t i = 0; i < n; ++i) out[i] = string_buffer_[i].c_str();
  });
}

Status ExportedInstance::set_strings(std::string_view function, const std::uint32_t* vr, std::size_t n,
                                     const char* const* in) {
  return guard(function, kSettable, [&] {
    check_count(function, n, vr, in);
    for (std::size_t i = 0; i < n; ++i) {
      require(in[i] != nullptr, ErrorCode::bad_argument, "NULL string for value reference " + std::to_string(vr[i]));
      record_set(vr[i], std::string(in[i]));
    }
  });
}

namespace {
constexpr auto kAnyMode = {Mode::instantiated, Mode::initialization, Mode::stepping, Mode::terminated, Mode::error};
std::string* bytes_of(void* handle) { return static_cast<std::string*>(handle); }
}  // namespace

// An FMU state is the instance's own state (its mode, the experiment set up, the sets
// recorded before stepping) followed by the component's save_state(). FMI 2.0 (4.2.4)
// and FMI 3.0 (FMU State Settable) allow getting and setting it from instantiation on,
// so a tool can, for example, instantiate a new instance and set a state saved in step
// mode by another (fmusim's resume).
constexpr std::string_view kInstanceStateMagic = "gpmpc-fmu-instance-state/1";

std::string ExportedInstance::save_instance_state() const {
  StateWriter w;
  w.text(kInstanceStateMagic);
  w.pod(static_cast<std::int32_t>(mode_));
  w.pod(entered_);
  w.pod(start_time_);
  w.pod(stop_time_.has_value());
  w.pod(stop_time_.value_or(0.0));
  w.pod(tolerance_.has_value());
  w.pod(tolerance_.value_or(0.0));
  w.pod(static_cast<std::uint64_t>(sets_.size()));
  for (const auto& [vr, value] : sets_) {
    w.pod(static_cast<std::uint64_t>(vr));
    w.value(value);
  }
  w.text(component_->save_state());
  return w.take();
}

void ExportedInstance::restore_instance_state(std::string_view bytes) {
  StateReader r(bytes, "instance '" + name_ + "'");
  if (r.text() != kInstanceStateMagic) r.fail("no FMU state header");
  const auto mode = r.pod<std::int32_t>();
  if (mode < 0 || mode > static_cast<std::int32_t>(Mode::error)) r.fail("bad mode");
  const bool entered = r.pod<bool>();
  const double start = r.pod<double>();
  const bool has_stop = r.pod<bool>();
  const double stop = r.pod<double>();
  const bool has_tolerance = r.pod<bool>();
  const double tolerance = r.pod<double>();
  const auto count = r.pod<std::uint64_t>();
  std::vector<std::pair<ValueReference, Value>> sets;
  for (std::uint64_t k = 0; k < count; ++k) {
    const auto vr = r.pod<std::uint64_t>();
    Value value = r.value();
    if (vr >= component_->variables().size()) r.fail("a recorded set of an unknown variable");
    sets.emplace_back(static_cast<ValueReference>(vr), std::move(value));
  }
  const std::string component_state = r.text();
  r.expect_end();
  const auto expected = static_cast<Mode>(mode);
  std::unique_ptr<Component> previous;
  if (expected == Mode::stepping && mode_ == Mode::stepping) {
    component_->restore_state(component_state);  // a rollback: in place, as cheap as it gets
  } else {
    // Any other pair of modes: a fresh component, brought as far through its lifecycle
    // as the saved one had come (a running plant restores only into an initialised
    // one), then given the saved state. On failure the instance keeps its old one.
    previous = std::move(component_);
    try {
      build_component();
      for (const auto& [vr, value] : sets) component_->set_value(vr, value);
      if (entered) {
        component_->setup_experiment(start, has_stop ? std::optional<double>(stop) : std::nullopt,
                                     has_tolerance ? std::optional<double>(tolerance) : std::nullopt);
        component_->enter_initialization_mode();
        if (expected != Mode::initialization) component_->exit_initialization_mode();
      }
      component_->restore_state(component_state);
    } catch (...) {
      component_ = std::move(previous);
      throw;
    }
  }
  const bool consistent =
      (expected == Mode::instantiated && component_->state() == LifecycleState::instantiated) ||
      (expected == Mode::initialization &&
       component_->state() == (entered ? LifecycleState::initialization : LifecycleState::instantiated)) ||
      (expected == Mode::stepping && component_->state() == LifecycleState::stepping) ||
      (expected == Mode::terminated && component_->state() == LifecycleState::terminated) || expected == Mode::error;
  if (!consistent) {
    if (previous) component_ = std::move(previous);
    r.fail("the instance's mode and the component's lifecycle state disagree");
  }
  mode_ = expected;
  entered_ = entered;
  start_time_ = start;
  stop_time_ = has_stop ? std::optional<double>(stop) : std::nullopt;
  tolerance_ = has_tolerance ? std::optional<double>(tolerance) : std::nullopt;
  sets_ = std::move(sets);
}

Status ExportedInstance::get_state_handle(std::string_view function, void** handle) {
  return guard(function, kAnyMode, [&] {
    require_state_copies(function);
    require(handle != nullptr, ErrorCode::bad_argument, "NULL state pointer");
    std::string bytes = save_instance_state();
    if (*handle == nullptr) {
      *handle = new std::string(std::move(bytes));
    } else {
      *bytes_of(*handle) = std::move(bytes);  // FMI: update the given state in place
    }
  });
}

Status ExportedInstance::free_state_handle(std::string_view function, void** handle) {
  return guard(function, kAnyMode, [&] {
    require_state_copies(function);
    require(handle != nullptr, ErrorCode::bad_argument, "NULL state pointer");
    delete bytes_of(*handle);
    *handle = nullptr;
  });
}

Status ExportedInstance::state_size(std::string_view function, void* handle, std::size_t* size) {
  return guard(function, kAnyMode, [&] {
    require_state_copies(function);
    require(handle != nullptr && size != nullptr, ErrorCode::bad_argument, "NULL argument");
    *size = bytes_of(handle)->size();
  });
}

Status ExportedInstance::serialize_state(std::string_view function, void* handle, unsigned char* bytes,
                                         std::size_t size) {
  return guard(function, kAnyMode, [&] {
    require_state_copies(function);
    require(handle != nullptr && (bytes != nullptr || size == 0), ErrorCode::bad_argument, "NULL argument");
    const auto& state = *bytes_of(handle);
    require(size >= state.size(), ErrorCode::bad_argument,
            "buffer of " + std::to_string(size) + " bytes; the state needs " + std::to_string(state.size()));
    std::copy(state.begin(), state.end(), bytes);
  });
}

Status ExportedInstance::deserialize_state(std::string_view function, const unsigned char* bytes, std::size_t size,
                                           void** handle) {
  return guard(function, kAnyMode, [&] {
    require_state_copies(function);
    require(handle != nullptr && (bytes != nullptr || size == 0), ErrorCode::bad_argument, "NULL argument");
    *handle = new std::string(reinterpret_cast<const char*>(bytes), size);
  });
}

void ExportedInstance::require_state_copies(std::string_view function) const {
  if (!component_->can_save_state()) {
    throw Error(ErrorCode::bad_argument,
                std::string(function.substr(0, 4) == "fmi2" ? "canGetAndSetFMUstate" : "canGetAndSetFMUState") +
                    "=\"false\": a " + config_.type + " component cannot copy its state");
  }
}

Status ExportedInstance::set_state_handle(std::string_view function, void* handle) {
  return guard(function, kAnyMode, [&] {
    require_state_copies(function);
    require(handle != nullptr, ErrorCode::bad_argument, "NULL state");
    restore_instance_state(*bytes_of(handle));
  });
}

}  // namespace gpmpc::fmi
