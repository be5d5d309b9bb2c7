#include "components/registry.hpp"

#include <algorithm>
#include <charconv>

#include "components/error.hpp"

namespace gpmpc {

bool ComponentType::is_structural(std::string_view parameter) const {
  return std::find(structural.begin(), structural.end(), parameter) != structural.end();
}

std::int32_t structural_integer(const StructuralValues& values, std::string_view name, std::int32_t fallback,
                                std::int32_t lo, std::int32_t hi) {
  const auto it = values.find(name);
  if (it == values.end()) return fallback;
  const std::string& text = it->second;
  std::int32_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  require(r.ec == std::errc{} && r.ptr == text.data() + text.size() && v >= lo && v <= hi, ErrorCode::bad_argument,
          "structural parameter '" + std::string(name) + "' = '" + text + "': expected an integer from " +
              std::to_string(lo) + " to " + std::to_string(hi));
  return v;
}

void Registry::add(ComponentType type) {
  const std::string name = type.name;
  require(types_.emplace(name, std::move(type)).second, ErrorCode::bad_argument,
          "component type '" + name + "' is registered twice");
}

const ComponentType& Registry::get(std::string_view name) const {
  const auto it = types_.find(name);
  require(it != types_.end(), ErrorCode::bad_argument,
          "unknown component type '" + std::string(name) + "'; known types are: " + names_joined());
  return it->second;
}

bool Registry::contains(std::string_view name) const { return types_.find(name) != types_.end(); }

std::vector<std::string> Registry::names() const {
  std::vector<std::string> result;
  for (const auto& [name, type] : types_) result.push_back(name);
  return result;
}

std::string Registry::names_joined() const {
  std::string result;
  for (const auto& [name, type] : types_) result += (result.empty() ? "" : ", ") + name;
  return result;
}

}  // namespace gpmpc
