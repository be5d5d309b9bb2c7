#include "components/system.hpp"

#include "components/error.hpp"

namespace gpmpc {

std::size_t System::add_component(std::unique_ptr<Component> component, std::int64_t period_steps) {
  require(component != nullptr, ErrorCode::bad_argument, "add_component: null component");
  require(!find_component(component->instance_name()), ErrorCode::bad_argument,
          "duplicate component name '" + component->instance_name() + "'");
  require(period_steps >= 1, ErrorCode::bad_argument,
          component->instance_name() + ": period must be at least one communication step");
  by_name_.emplace(component->instance_name(), components_.size());
  components_.push_back(std::move(component));
  periods_.push_back(period_steps);
  return components_.size() - 1;
}

std::optional<std::size_t> System::find_component(std::string_view name) const {
  const auto it = by_name_.find(std::string(name));
  if (it == by_name_.end()) return std::nullopt;
  return it->second;
}

VariableRef System::resolve(std::string_view qualified_name) const {
  const auto dot = qualified_name.find('.');
  if (dot == std::string_view::npos || dot == 0 || dot + 1 == qualified_name.size()) {
    throw Error(ErrorCode::bad_argument, "'" + std::string(qualified_name) +
                                             "' is not of the form component.variable");
  }
  const auto component_name = qualified_name.substr(0, dot);
  const auto index = find_component(component_name);
  if (!index) {
    std::string names;
    for (const auto& c : components_) names += (names.empty() ? "" : ", ") + c->instance_name();
    throw Error(ErrorCode::bad_argument, "no component named '" + std::string(component_name) +
                                             "'; components are: " + names);
  }
  return {*index, components_[*index]->value_reference(qualified_name.substr(dot + 1))};
}

std::string System::name_of(VariableRef ref) const {
  return component(ref.component).qualified_name(ref.vr);
}

const VariableDescription& System::description(VariableRef ref) const {
  return component(ref.component).variable(ref.vr);
}

const Connection* System::driver_of(VariableRef input) const {
  const auto it = driver_.find(key(input));
  return it == driver_.end() ? nullptr : &connections_[it->second];
}

void System::connect(VariableRef from, VariableRef to) {
  const auto& source = description(from);
  const auto& target = description(to);
  const std::string what = "connection " + name_of(from) + " -> " + name_of(to) + ": ";
  if (source.causality == Causality::input) {
    throw Error(ErrorCode::invalid_connection,
                what + "source '" + name_of(from) + "' is an input; connections go from an output to an input");
  }
  if (source.causality != Causality::output) {
    throw Error(ErrorCode::invalid_connection,
                what + "causality mismatch: source '" + name_of(from) + "' is a " +
                    std::string(to_string(source.causality)) + ", expected an output");
  }
  if (target.causality == Causality::output) {
    throw Error(ErrorCode::invalid_connection,
                what + "target '" + name_of(to) + "' is an output; connections go from an output to an input");
  }
  if (target.causality != Causality::input) {
    throw Error(ErrorCode::invalid_connection,
                what + "causality mismatch: target '" + name_of(to) + "' is a " +
                    std::string(to_string(target.causality)) + ", expected an input");
  }
  if (source.type != target.type) {
    throw Error(ErrorCode::invalid_connection,
                what + "type mismatch: " + std::string(to_string(source.type)) + " to " +
                    std::string(to_string(target.type)));
  }
  if (const auto* existing = driver_of(to)) {
    throw Error(ErrorCode::invalid_connection, what + "input '" + name_of(to) +
                                                   "' is already connected (from '" +
                                                   name_of(existing->from) + "')");
  }
  driver_.emplace(key(to), connections_.size());
  connections_.push_back({from, to});
}

std::vector<VariableRef> System::unconnected_inputs() const {
  std::vector<VariableRef> result;
  for (std::size_t i = 0; i < components_.size(); ++i) {
    for (const auto& d : components_[i]->variables()) {
      const VariableRef ref{i, d.value_reference};
      if (d.causality == Causality::input && driver_of(ref) == nullptr) result.push_back(ref);
    }
  }
  return result;
}

}  // namespace gpmpc
