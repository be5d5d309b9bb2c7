#pragma once
/// @file
/// The description of one component variable: the single source of truth from which
/// `gpmpc describe`, the scenario checks, the get/set dispatch and (later) the FMU's
/// modelDescription.xml are all derived.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace gpmpc {

using ValueReference = std::uint32_t;

/// FMI 2.0 causality. `parameter` variables are set before initialisation; inputs are
/// set by the master before every step; outputs are read after it.
enum class Causality { parameter, calculated_parameter, input, output, local };

/// FMI 2.0 variability.
enum class Variability { constant, fixed, tunable, discrete, continuous };

enum class ValueType { real, integer, boolean, string };

using Value = std::variant<double, std::int32_t, bool, std::string>;

struct VariableDescription {
  std::string name;
  ValueReference value_reference = 0;
  ValueType type = ValueType::real;
  Causality causality = Causality::local;
  Variability variability = Variability::continuous;
  Value start;              ///< the value the component starts with
  std::string unit;         ///< SI unit, e.g. "kg", "m/s2", "rad/s"; empty when dimensionless
  std::string description;  ///< one line
  /// Outputs only: the inputs (value references) that this output depends on directly,
  /// i.e. within the same communication step. Empty means no direct feedthrough.
  std::vector<ValueReference> dependencies;
};

std::string_view to_string(Causality value) noexcept;
std::string_view to_string(Variability value) noexcept;
std::string_view to_string(ValueType value) noexcept;

/// Renders a value as text: reals with round-trip precision, booleans as true/false.
std::string format_value(const Value& value);

/// Parses `text` as a value of `type`. Returns nullopt when the text is not a complete
/// literal of that type (reals accept "nan"/"inf" so that the caller can reject them
/// with a precise message).
std::optional<Value> parse_value(ValueType type, std::string_view text);

/// Parses `text` as an unsigned 64-bit integer: decimal digits only (a leading '+' as
/// XSD allows), the whole token, no wrap-around. nullopt otherwise (also for "-1" and
/// for values past 2^64 - 1). Every count, seed and index gpmpc reads goes through it.
std::optional<std::uint64_t> parse_unsigned(std::string_view text);

/// `text` without leading and trailing XML whitespace (space, tab, CR, LF): the XSD
/// whiteSpace="collapse" of numeric attributes.
std::string_view trim_xml_space(std::string_view text);

}  // namespace gpmpc
