#include "components/variable.hpp"

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>

#include "components/error.hpp"

namespace gpmpc {

std::string_view to_string(Causality value) noexcept {
  switch (value) {
    case Causality::parameter: return "parameter";
    case Causality::calculated_parameter: return "calculatedParameter";
    case Causality::input: return "input";
    case Causality::output: return "output";
    case Causality::local: return "local";
  }
  return "?";
}

std::string_view to_string(Variability value) noexcept {
  switch (value) {
    case Variability::constant: return "constant";
    case Variability::fixed: return "fixed";
    case Variability::tunable: return "tunable";
    case Variability::discrete: return "discrete";
    case Variability::continuous: return "continuous";
  }
  return "?";
}

std::string_view to_string(ValueType value) noexcept {
  switch (value) {
    case ValueType::real: return "Real";
    case ValueType::integer: return "Integer";
    case ValueType::boolean: return "Boolean";
    case ValueType::string: return "String";
  }
  return "?";
}

std::string format_value(const Value& value) {
  struct Visitor {
    std::string operator()(double v) const { return format_real(v); }
    std::string operator()(std::int32_t v) const { return std::to_string(v); }
    std::string operator()(bool v) const { return v ? "true" : "false"; }
    std::string operator()(const std::string& v) const { return v; }
  };
  return std::visit(Visitor{}, value);
}

std::optional<Value> parse_value(ValueType type, std::string_view text) {
  const char* first = text.data();
  const char* last = text.data() + text.size();
  switch (type) {
    case ValueType::real: {
      if (text == "nan" || text == "NaN") return Value{std::numeric_limits<double>::quiet_NaN()};
      if (text == "inf" || text == "+inf") return Value{std::numeric_limits<double>::infinity()};
      if (text == "-inf") return Value{-std::numeric_limits<double>::infinity()};
      double v = 0;
      const auto r = std::from_chars(first, last, v);
      if (r.ec != std::errc{} || r.ptr != last || text.empty()) return std::nullopt;
      return Value{v};
    }
    case ValueType::integer: {
      std::int32_t v = 0;
      const auto r = std::from_chars(first, last, v);
      if (r.ec != std::errc{} || r.ptr != last || text.empty()) return std::nullopt;
      return Value{v};
    }
    case ValueType::boolean:
      if (text == "true" || text == "1") return Value{true};
      if (text == "false" || text == "0") return Value{false};
      return std::nullopt;
    case ValueType::string: return Value{std::string(text)};
  }
  return std::nullopt;
}

std::optional<std::uint64_t> parse_unsigned(std::string_view text) {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty() || text.front() < '0' || text.front() > '9') return std::nullopt;
  std::uint64_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc{} || r.ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

std::string_view trim_xml_space(std::string_view text) {
  constexpr std::string_view space = " \t\r\n";
  const auto first = text.find_first_not_of(space);
  if (first == std::string_view::npos) return {};
  const auto last = text.find_last_not_of(space);
  return text.substr(first, last - first + 1);
}

}  // namespace gpmpc
