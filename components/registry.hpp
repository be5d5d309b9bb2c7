#pragma once
/// @file
/// Maps the type names used in scenario XML to component factories.

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "components/component.hpp"

namespace gpmpc {

/// The values of a type's structural parameters, by name, as written (scenario text,
/// --set, an FMU's start values). A structural parameter fixes the variable set (a
/// reference's preview length, a controller's horizon), so it is read before the
/// component is made; it is also an ordinary fixed Integer parameter of the component,
/// whose check_parameters() refuses any later value other than the one it was made with.
using StructuralValues = std::map<std::string, std::string, std::less<>>;

/// What a type adds to an FMU when it is exported (ComponentType::export_additions):
/// files for resources/ and parameter values that replace the ones set at export
/// (for example a data file converted to the form the FMU binary reads, and the
/// parameter naming it).
struct ExportAdditions {
  std::vector<std::pair<std::string, std::string>> resources;  ///< file name, content
  std::vector<std::pair<std::string, std::string>> sets;       ///< parameter, value
};

struct ComponentType {
  std::string name;     ///< as written in scenario XML, e.g. "quadrotor"
  std::string summary;  ///< one line for `gpmpc describe`
  std::function<std::unique_ptr<Component>(std::string instance_name, const StructuralValues& structural)> factory;
  /// Names of the structural parameters; the others in a StructuralValues are ignored.
  std::vector<std::string> structural;
  /// Why `gpmpc export` cannot make an FMU of this type; empty when it can.
  std::string not_exportable{};
  /// The FMU binary family that carries the type: build/fmu/<fmu_binary>_fmi2.so and
  /// _fmi3.so, with the shared libraries listed in build/fmu/<fmu_binary>.libs beside it.
  std::string fmu_binary = "gpmpc";
  /// Called by `gpmpc export` once the parameters are set and checked; may be empty.
  std::function<ExportAdditions(const Component& component)> export_additions{};

  /// Makes a component; throws bad_argument naming the parameter when a structural
  /// value is not acceptable.
  [[nodiscard]] std::unique_ptr<Component> create(std::string instance_name,
                                                  const StructuralValues& values = {}) const {
    return factory(std::move(instance_name), values);
  }
  [[nodiscard]] bool is_structural(std::string_view parameter) const;
};

/// A structural Integer parameter's value: `fallback` when absent from `values`, else
/// the whole text parsed as an integer in [lo, hi]; throws bad_argument naming the
/// parameter, the value and the range otherwise.
std::int32_t structural_integer(const StructuralValues& values, std::string_view name, std::int32_t fallback,
                                std::int32_t lo, std::int32_t hi);

class Registry {
 public:
  /// Throws bad_argument when the name is already taken.
  void add(ComponentType type);
  /// Throws bad_argument listing the known types when `name` is unknown.
  [[nodiscard]] const ComponentType& get(std::string_view name) const;
  [[nodiscard]] bool contains(std::string_view name) const;
  [[nodiscard]] std::vector<std::string> names() const;
  [[nodiscard]] std::string names_joined() const;

 private:
  std::map<std::string, ComponentType, std::less<>> types_;
};

}  // namespace gpmpc
