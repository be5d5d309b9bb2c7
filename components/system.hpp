#pragma once
/// @file
/// A coupled system: the component instances and the connections between them.
/// The System owns its components; the Master steps them without owning them.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "components/component.hpp"

namespace gpmpc {

/// One variable of one component of a System.
struct VariableRef {
  std::size_t component = 0;
  ValueReference vr = 0;
  friend bool operator==(const VariableRef&, const VariableRef&) = default;
};

/// Output `from` drives input `to`.
struct Connection {
  VariableRef from;
  VariableRef to;
};

class System {
 public:
  /// Adds a component that the master steps every `period_steps` communication steps.
  /// Throws bad_argument on a duplicate instance name or a period below 1.
  std::size_t add_component(std::unique_ptr<Component> component, std::int64_t period_steps = 1);

  /// Checks the causality rules and records the connection. Throws invalid_connection
  /// naming both ends when the source is not an output, the target is not an input,
  /// the types differ, or the target is already connected.
  void connect(VariableRef from, VariableRef to);

  [[nodiscard]] std::size_t size() const noexcept { return components_.size(); }
  [[nodiscard]] Component& component(std::size_t index) { return *components_.at(index); }
  [[nodiscard]] const Component& component(std::size_t index) const { return *components_.at(index); }
  [[nodiscard]] std::int64_t period_steps(std::size_t index) const { return periods_.at(index); }
  [[nodiscard]] std::optional<std::size_t> find_component(std::string_view name) const;

  /// Resolves "instance.variable". Throws bad_argument listing the valid choices.
  [[nodiscard]] VariableRef resolve(std::string_view qualified_name) const;
  [[nodiscard]] std::string name_of(VariableRef ref) const;
  [[nodiscard]] const VariableDescription& description(VariableRef ref) const;

  [[nodiscard]] const std::vector<Connection>& connections() const noexcept { return connections_; }
  /// The connection that drives `input`, if any.
  [[nodiscard]] const Connection* driver_of(VariableRef input) const;
  /// Every input of every component that no connection drives, in declaration order.
  [[nodiscard]] std::vector<VariableRef> unconnected_inputs() const;

 private:
  std::vector<std::unique_ptr<Component>> components_;
  std::vector<std::int64_t> periods_;
  std::vector<Connection> connections_;
  // Indices, so that building and checking a system is linear in its size.
  std::unordered_map<std::string, std::size_t> by_name_;    ///< instance name -> component
  std::unordered_map<std::uint64_t, std::size_t> driver_;  ///< input key -> its connection
  [[nodiscard]] static std::uint64_t key(VariableRef ref) noexcept {
    return (static_cast<std::uint64_t>(ref.component) << 32) | ref.vr;
  }
};

}  // namespace gpmpc
