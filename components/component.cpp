#include "components/component.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <mutex>
#include <type_traits>
#include <typeinfo>
#include <utility>

#include "components/error.hpp"
#include "components/state_bytes.hpp"

namespace gpmpc {

std::string_view to_string(LifecycleState state) noexcept {
  switch (state) {
    case LifecycleState::instantiated: return "instantiated";
    case LifecycleState::initialization: return "initialization";
    case LifecycleState::stepping: return "stepping";
    case LifecycleState::terminated: return "terminated";
    case LifecycleState::error: return "error";
  }
  return "?";
}

namespace {
constexpr auto kSettableParameterStates = {LifecycleState::instantiated};
constexpr auto kSettableInputStates = {LifecycleState::instantiated, LifecycleState::initialization,
                                       LifecycleState::stepping};
constexpr auto kGettableStates = {LifecycleState::initialization, LifecycleState::stepping,
                                  LifecycleState::terminated, LifecycleState::error};

bool state_in(LifecycleState state, std::initializer_list<LifecycleState> allowed) {
  return std::find(allowed.begin(), allowed.end(), state) != allowed.end();
}

template <class T>
constexpr ValueType value_type_of() {
  if constexpr (std::is_same_v<T, double>) return ValueType::real;
  else if constexpr (std::is_same_v<T, std::int32_t>) return ValueType::integer;
  else if constexpr (std::is_same_v<T, bool>) return ValueType::boolean;
  else return ValueType::string;
}
}  // namespace

Component::Component(std::string instance_name) : instance_name_(std::move(instance_name)) {}

const VariableDescription& Component::variable(ValueReference vr) const {
  const auto& descriptions = table().descriptions;
  if (vr >= descriptions.size()) {
    throw Error(ErrorCode::bad_argument, instance_name_ + ": unknown value reference " +
                                             std::to_string(vr) + " (valid: 0.." +
                                             std::to_string(descriptions.size()) + ")");
  }
  return descriptions[vr];
}

std::optional<ValueReference> Component::find_variable(std::string_view name) const {
  const auto& by_name = table().by_name;
  const auto it = by_name.find(std::string(name));
  if (it == by_name.end()) return std::nullopt;
  return it->second;
}

ValueReference Component::value_reference(std::string_view name) const {
  if (auto vr = find_variable(name)) return *vr;
  std::string names;
  for (const auto& d : variables()) names += (names.empty() ? "" : ", ") + d.name;
  throw Error(ErrorCode::bad_argument, "component '" + instance_name_ + "' (type " +
                                           std::string(type_name()) + ") has no variable '" +
                                           std::string(name) + "'; valid variables are: " + names);
}

std::string Component::qualified_name(ValueReference vr) const {
  return instance_name_ + "." + variable(vr).name;
}

bool Component::has_direct_feedthrough() const {
  const auto& descriptions = variables();
  return std::any_of(descriptions.begin(), descriptions.end(),
                     [](const VariableDescription& d) { return !d.dependencies.empty(); });
}

void Component::require_state(std::string_view call,
                              std::initializer_list<LifecycleState> allowed) const {
  if (state_in(state_, allowed)) return;
  std::string list;
  for (auto s : allowed) list += (list.empty() ? "" : ", ") + std::string(to_string(s));
  throw Error(ErrorCode::lifecycle_error, instance_name_ + ": " + std::string(call) +
                                              ": called in state '" +
                                              std::string(to_string(state_)) + "' (allowed: " +
                                              list + ")");
}

void Component::setup_experiment(double start_time, std::optional<double> stop_time,
                                 std::optional<double> tolerance) {
  require_state("setup_experiment", {LifecycleState::instantiated});
  require(std::isfinite(start_time), ErrorCode::bad_argument,
          instance_name_ + ": setup_experiment: start time " + format_real(start_time) +
              " is not finite");
  require(!stop_time || (std::isfinite(*stop_time) && *stop_time >= start_time),
          ErrorCode::bad_argument,
          instance_name_ + ": setup_experiment: stop time must be finite and >= start time");
  require(!tolerance || (std::isfinite(*tolerance) && *tolerance > 0), ErrorCode::bad_argument,
          instance_name_ + ": setup_experiment: tolerance must be positive");
  start_time_ = start_time;
  time_ = start_time;
  stop_time_ = stop_time;
  tolerance_ = tolerance;
}

void Component::enter_initialization_mode() {
  require_state("enter_initialization_mode", {LifecycleState::instantiated});
  const auto problems = check_parameters();
  if (!problems.empty()) {
    std::string text;
    for (const auto& p : problems) {
      text += (text.empty() ? "" : "; ") + instance_name_ + "." + p.variable + ": " + p.message;
    }
    throw Error(ErrorCode::component_error, text);
  }
  try {
    on_enter_initialization();
  } catch (...) {
    set_state(LifecycleState::error);
    throw;
  }
  set_state(LifecycleState::initialization);
}

void Component::exit_initialization_mode() {
  require_state("exit_initialization_mode", {LifecycleState::initialization});
  try {
    on_exit_initialization();
  } catch (...) {
    set_state(LifecycleState::error);
    throw;
  }
  set_state(LifecycleState::stepping);
}

void Component::do_step(double t, double h) {
  require_state("do_step", {LifecycleState::stepping});
  // (Plain ifs: this runs every step, and require() would build its message eagerly.)
  if (!(std::isfinite(h) && h > 0)) {
    throw Error(ErrorCode::bad_argument,
                instance_name_ + ": do_step: step size " + format_real(h) + " must be positive");
  }
  // Communication points are computed by the master as t0 + n*h; allow rounding only.
  const double tolerance = 1e-9 * std::max({1.0, std::abs(t), std::abs(time_)});
  if (!(std::abs(t - time_) <= tolerance)) {
    throw Error(ErrorCode::bad_argument, instance_name_ + ": do_step: communication point " +
                                             format_real(t) + " does not match the component's time " +
                                             format_real(time_));
  }
  try {
    on_do_step(t, h);
  } catch (...) {
    set_state(LifecycleState::error);
    throw;
  }
  time_ = t + h;
}

void Component::terminate() {
  require_state("terminate", {LifecycleState::stepping});
  on_terminate();
  set_state(LifecycleState::terminated);
}

// The checks below run on every value transfer: they compare enums only and build a
// message just when one fails.
const VariableDescription& Component::settable(std::string_view call, ValueReference vr,
                                               ValueType type) const {
  const auto& d = variable(vr);
  auto who = [&] { return std::string(call) + "(" + qualified_name(vr) + ")"; };
  if (d.type != type) {
    throw Error(ErrorCode::bad_argument, who() + ": variable is " + std::string(to_string(d.type)) +
                                             ", not " + std::string(to_string(type)));
  }
  if (d.causality == Causality::parameter) {
    const auto& allowed =
        d.variability == Variability::tunable ? kSettableInputStates : kSettableParameterStates;
    if (!state_in(state_, allowed)) require_state(who(), allowed);
  } else if (d.causality == Causality::input) {
    if (!state_in(state_, kSettableInputStates)) require_state(who(), kSettableInputStates);
  } else {
    throw Error(ErrorCode::bad_argument, who() + ": variable is " +
                                             std::string(to_string(d.causality)) +
                                             "; only parameters and inputs can be set");
  }
  return d;
}

const VariableDescription& Component::gettable(std::string_view call, ValueReference vr,
                                               ValueType type) const {
  const auto& d = variable(vr);
  auto who = [&] { return std::string(call) + "(" + qualified_name(vr) + ")"; };
  if (d.type != type) {
    throw Error(ErrorCode::bad_argument, who() + ": variable is " + std::string(to_string(d.type)) +
                                             ", not " + std::string(to_string(type)));
  }
  if (!state_in(state_, kGettableStates)) require_state(who(), kGettableStates);
  return d;
}

void Component::set_real_checked(ValueReference vr, double value) {
  settable("set_real", vr, ValueType::real);
  *std::get<double*>(storage_[vr]) = value;
}
void Component::set_integer(ValueReference vr, std::int32_t value) {
  settable("set_integer", vr, ValueType::integer);
  *std::get<std::int32_t*>(storage_[vr]) = value;
}
void Component::set_boolean(ValueReference vr, bool value) {
  settable("set_boolean", vr, ValueType::boolean);
  *std::get<bool*>(storage_[vr]) = value;
}
void Component::set_string(ValueReference vr, const std::string& value) {
  settable("set_string", vr, ValueType::string);
  *std::get<std::string*>(storage_[vr]) = value;
}
double Component::get_real_checked(ValueReference vr) const {
  gettable("get_real", vr, ValueType::real);
  return *std::get<double*>(storage_[vr]);
}
std::int32_t Component::get_integer(ValueReference vr) const {
  gettable("get_integer", vr, ValueType::integer);
  return *std::get<std::int32_t*>(storage_[vr]);
}
bool Component::get_boolean(ValueReference vr) const {
  gettable("get_boolean", vr, ValueType::boolean);
  return *std::get<bool*>(storage_[vr]);
}
std::string Component::get_string(ValueReference vr) const {
  gettable("get_string", vr, ValueType::string);
  return *std::get<std::string*>(storage_[vr]);
}

void Component::set_value(ValueReference vr, const Value& value) {
  std::visit(
      [&](const auto& v) {
        using T = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<T, double>) set_real(vr, v);
        else if constexpr (std::is_same_v<T, std::int32_t>) set_integer(vr, v);
        else if constexpr (std::is_same_v<T, bool>) set_boolean(vr, v);
        else set_string(vr, v);
      },
      value);
}

Value Component::get_value(ValueReference vr) const {
  switch (variable(vr).type) {
    case ValueType::real: return get_real(vr);
    case ValueType::integer: return get_integer(vr);
    case ValueType::boolean: return get_boolean(vr);
    case ValueType::string: return get_string(vr);
  }
  return {};
}

std::vector<ParameterProblem> Component::check_parameters() const {
  std::vector<ParameterProblem> problems;
  const auto& descriptions = variables();
  for (std::size_t i = 0; i < descriptions.size(); ++i) {
    const auto& d = descriptions[i];
    if (d.type != ValueType::real) continue;
    if (d.causality != Causality::parameter && d.causality != Causality::input) continue;
    const double v = *std::get<double*>(storage_[i]);
    if (!std::isfinite(v)) {
      problems.push_back({d.name, "value " + format_real(v) + " is not a finite number"});
    }
  }
  // Component rules assume finite values; report those first and alone.
  if (problems.empty()) validate(problems);
  return problems;
}

void Component::set_state(LifecycleState state) {
  state_ = state;
  for (std::size_t i = 0; i < storage_.size(); ++i) update_permissions(i);
}

void Component::update_permissions(std::size_t i) {
  auto& f = fast_real_[i];
  // Also called while the constructor declares, before the table is finished.
  const auto& d = building_ ? building_->descriptions[i] : table_->descriptions[i];
  f.gettable = f.storage != nullptr && state_in(state_, kGettableStates);
  bool settable = false;
  if (d.causality == Causality::input) {
    settable = state_in(state_, kSettableInputStates);
  } else if (d.causality == Causality::parameter) {
    settable = state_in(state_, d.variability == Variability::tunable ? kSettableInputStates
                                                                     : kSettableParameterStates);
  }
  f.settable = f.storage != nullptr && settable;
}

namespace {
/// The last finished variable table of each component class, for the next instance to
/// share. Weak, so that a table lives only as long as an instance uses it.
struct TableCache {
  std::mutex mutex;
  std::unordered_map<std::type_index, std::weak_ptr<const void>> tables;
};
TableCache& table_cache() {
  static TableCache cache;
  return cache;
}

bool same_start(const Value& a, const Value& b) {
  if (a.index() != b.index()) return false;
  // Reals bit for bit: -0 is not 0, and a NaN start equals the same NaN.
  if (const auto* x = std::get_if<double>(&a)) return std::bit_cast<std::uint64_t>(*x) == std::bit_cast<std::uint64_t>(std::get<double>(b));
  return a == b;
}

bool same_declaration(const VariableDescription& d, std::string_view name, ValueType type, Causality causality,
                      Variability variability, const Value& start, std::string_view unit,
                      std::string_view description) {
  return d.type == type && d.causality == causality && d.variability == variability && d.name == name &&
         d.unit == unit && d.description == description && same_start(d.start, start);
}
}  // namespace

const VariableDescription* Component::declared_variable(std::string_view name) const {
  if (building_) {
    const auto it = building_->by_name.find(std::string(name));
    return it == building_->by_name.end() ? nullptr : &building_->descriptions[it->second];
  }
  if (!table_) return nullptr;
  const auto it = table_->by_name.find(std::string(name));
  if (it == table_->by_name.end() || it->second >= declared_) return nullptr;
  return &table_->descriptions[it->second];
}

void Component::build_own_table() const {
  auto own = std::make_unique<VariableTable>();
  if (table_) {
    own->descriptions.assign(table_->descriptions.begin(),
                             table_->descriptions.begin() + static_cast<std::ptrdiff_t>(declared_));
    for (auto& d : own->descriptions) {
      d.dependencies.clear();
      own->by_name.emplace(d.name, d.value_reference);
    }
    for (const auto& [output, input] : pending_dependencies_) own->descriptions[output].dependencies.push_back(input);
  }
  pending_dependencies_.clear();
  pending_dependencies_.shrink_to_fit();
  table_.reset();
  building_ = std::move(own);
}

void Component::finish_table() const {
  if (!building_ && table_ && declared_ == table_->descriptions.size()) {
    // Sharing so far: the dependencies declared must be the table's, output by output.
    auto pending = pending_dependencies_;
    std::stable_sort(pending.begin(), pending.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    std::size_t k = 0;
    bool same = true;
    for (const auto& d : table_->descriptions) {
      for (const auto input : d.dependencies) {
        if (k == pending.size() || pending[k].first != d.value_reference || pending[k].second != input) same = false;
        ++k;
      }
      if (k < pending.size() && pending[k].first == d.value_reference) same = false;
      if (!same) break;
    }
    if (same && k == pending.size()) {
      pending_dependencies_.clear();
      pending_dependencies_.shrink_to_fit();
      finished_ = true;
      return;
    }
  }
  if (!building_) build_own_table();
  std::shared_ptr<const VariableTable> finished = std::move(building_);
  table_ = finished;
  declared_ = finished->descriptions.size();
  finished_ = true;
  if (table_class_) {
    auto& cache = table_cache();
    const std::lock_guard lock(cache.mutex);
    cache.tables[*table_class_] = finished;
  }
}

void Component::reopen_table() {
  if (!finished_) return;
  // A declaration after the table was used (a constructor that looked a variable up
  // midway): carry on as an instance sharing the finished table so far.
  for (const auto& d : table_->descriptions) {
    for (const auto input : d.dependencies) pending_dependencies_.emplace_back(d.value_reference, input);
  }
  finished_ = false;
}

ValueReference Component::add(const Declaration& x, Storage storage) {
  reopen_table();
  const auto vr = static_cast<ValueReference>(declared_);
  if (!table_class_) {
    // The first declaration: find the table the last finished instance of this class
    // made. (typeid during construction names the class whose constructor runs.)
    table_class_.emplace(typeid(*this));
    auto& cache = table_cache();
    const std::lock_guard lock(cache.mutex);
    const auto it = cache.tables.find(*table_class_);
    if (it != cache.tables.end()) table_ = std::static_pointer_cast<const VariableTable>(it->second.lock());
    if (table_) {
      storage_.reserve(table_->descriptions.size());
      fast_real_.reserve(table_->descriptions.size());
    }
  }
  const bool shares = !building_ && table_ && vr < table_->descriptions.size() &&
                      same_declaration(table_->descriptions[vr], x.name, x.type, x.causality, x.variability,
                                       x.start, x.unit, x.description);
  if (!shares) {
    if (!building_) build_own_table();
    std::string name(x.name);
    if (!building_->by_name.emplace(name, vr).second) {
      throw Error(ErrorCode::bad_argument, "duplicate variable name '" + name + "' in " + std::string(type_name()));
    }
    building_->descriptions.push_back({std::move(name), vr, x.type, x.causality, x.variability, x.start,
                                       std::string(x.unit), std::string(x.description), {}});
  }
  ++declared_;
  storage_.push_back(storage);
  fast_real_.push_back({std::holds_alternative<double*>(storage) ? std::get<double*>(storage) : nullptr,
                        false, false});
  update_permissions(vr);  // this variable only: declaring n variables stays O(n)
  return vr;
}

ValueReference Component::declare(std::string_view name, double* storage, Causality causality,
                                  Variability variability, std::string_view unit,
                                  std::string_view description) {
  return add({name, ValueType::real, causality, variability, *storage, unit, description}, storage);
}
ValueReference Component::declare(std::string_view name, std::int32_t* storage, Causality causality,
                                  Variability variability, std::string_view description) {
  return add({name, ValueType::integer, causality, variability, *storage, {}, description}, storage);
}
ValueReference Component::declare(std::string_view name, bool* storage, Causality causality,
                                  Variability variability, std::string_view description) {
  return add({name, ValueType::boolean, causality, variability, *storage, {}, description}, storage);
}
ValueReference Component::declare(std::string_view name, std::string* storage, Causality causality,
                                  Variability variability, std::string_view description) {
  return add({name, ValueType::string, causality, variability, *storage, {}, description}, storage);
}

void Component::declare_dependencies(std::string_view output, std::span<const std::string_view> inputs) {
  reopen_table();
  auto unknown = [&](std::string_view name) {
    std::string names;
    for (std::size_t i = 0; i < declared_; ++i) {
      names += (names.empty() ? "" : ", ") + (building_ ? building_->descriptions[i] : table_->descriptions[i]).name;
    }
    return Error(ErrorCode::bad_argument, "declare_dependencies: component type " + std::string(type_name()) +
                                              " has no variable '" + std::string(name) + "' (declared: " + names + ")");
  };
  const auto* out = declared_variable(output);
  if (!out) throw unknown(output);
  if (out->causality != Causality::output) {
    throw Error(ErrorCode::bad_argument, "declare_dependencies: '" + out->name + "' is not an output");
  }
  const auto out_vr = out->value_reference;
  for (auto name : inputs) {
    const auto* in = declared_variable(name);
    if (!in) throw unknown(name);
    if (in->causality != Causality::input) {
      throw Error(ErrorCode::bad_argument,
                  "declare_dependencies: '" + std::string(name) + "' is not an input");
    }
    if (building_) building_->descriptions[out_vr].dependencies.push_back(in->value_reference);
    else pending_dependencies_.emplace_back(out_vr, in->value_reference);
  }
}

namespace {
constexpr std::string_view kStateMagic = "gpmpc-state 2";
}

std::string Component::save_state() const {
  if (!can_save_state()) {
    throw Error(ErrorCode::lifecycle_error, instance_name_ + ": a " + std::string(type_name()) +
                                                " component cannot copy its state");
  }
  StateWriter w;
  w.text(kStateMagic);
  w.text(type_name());
  w.pod(static_cast<std::uint64_t>(storage_.size()));
  w.pod(static_cast<std::int32_t>(state_));
  w.pod(start_time_);
  w.pod(time_);
  w.pod(stop_time_.has_value());
  w.pod(stop_time_.value_or(0.0));
  w.pod(tolerance_.has_value());
  w.pod(tolerance_.value_or(0.0));
  for (const auto& storage : storage_) {
    std::visit([&](const auto* p) { w.value(Value(*p)); }, storage);
  }
  save_internal(w);
  return w.take();
}

namespace {

/// Equal values, reals by their bits (a NaN equals itself, -0 does not equal +0).
bool same_value(const Value& a, const Value& b) {
  if (a.index() != b.index()) return false;
  if (const auto* x = std::get_if<double>(&a)) {
    return std::bit_cast<std::uint64_t>(*x) == std::bit_cast<std::uint64_t>(std::get<double>(b));
  }
  return a == b;
}

}  // namespace

void Component::restore_state(std::string_view bytes) {
  StateReader r(bytes, instance_name_);
  if (r.text() != kStateMagic) r.fail("no state header");
  if (r.text() != type_name()) r.fail("saved from another component type");
  if (r.pod<std::uint64_t>() != storage_.size()) r.fail("another number of variables");
  const auto state = r.pod<std::int32_t>();
  if (state < 0 || state > static_cast<std::int32_t>(LifecycleState::error)) r.fail("bad lifecycle state");
  const auto restored = static_cast<LifecycleState>(state);
  const auto start_time = r.pod<double>();
  const auto time = r.pod<double>();
  const bool has_stop = r.pod<bool>();
  const auto stop = r.pod<double>();
  const bool has_tolerance = r.pod<bool>();
  const auto tolerance = r.pod<double>();
  std::vector<Value> values;
  values.reserve(storage_.size());
  for (const auto& storage : storage_) {
    values.push_back(r.value());
    std::visit(
        [&](const auto* p) {
          using T = std::remove_cv_t<std::remove_pointer_t<decltype(p)>>;
          if (!std::holds_alternative<T>(values.back())) r.fail("a value of another type than its variable's");
        },
        storage);
  }
  // The values as stored, whatever the lifecycle (get_value() keeps the FMI rules).
  std::vector<Value> previous;
  previous.reserve(storage_.size());
  for (const auto& storage : storage_) previous.push_back(std::visit([](const auto* p) { return Value(*p); }, storage));
  // What an initialised instance built from its fixed parameters (a solver, a cost
  // function, bounds) stays as it is: a state that says otherwise is another
  // configuration's, not one this instance can return to. Constants never differ.
  for (std::size_t k = 0; k < storage_.size(); ++k) {
    const auto& d = variable(static_cast<ValueReference>(k));
    const bool frozen = d.variability == Variability::constant ||
                        (d.variability == Variability::fixed && state_ != LifecycleState::instantiated);
    if (frozen && !same_value(values[k], previous[k])) {
      r.fail(std::string(to_string(d.variability)) + " " + d.name + " is " + format_value(values[k]) +
             " in the saved state and " + format_value(previous[k]) + " in this " +
             std::string(to_string(state_)) + " instance");
    }
  }
  // The variables first, so that the type's own part is restored against the saved
  // parameters (a fresh instance builds from them); put back if that part is refused.
  const auto assign = [this](const std::vector<Value>& from) {
    for (std::size_t k = 0; k < storage_.size(); ++k) {
      std::visit(
          [&](auto* p) {
            using T = std::remove_cv_t<std::remove_pointer_t<decltype(p)>>;
            *p = std::get<T>(from[k]);
          },
          storage_[k]);
    }
  };
  assign(values);
  try {
    restore_internal(r, restored);
    r.expect_end();
  } catch (...) {
    assign(previous);
    throw;
  }
  start_time_ = start_time;
  time_ = time;
  stop_time_ = has_stop ? std::optional<double>(stop) : std::nullopt;
  tolerance_ = has_tolerance ? std::optional<double>(tolerance) : std::nullopt;
  set_state(restored);
}

}  // namespace gpmpc
