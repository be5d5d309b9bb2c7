#pragma once
/// @file
/// The project's single exception type and its input-check helper.
///
/// Internal invariants use assert(); everything a user or a caller can get wrong
/// throws gpmpc::Error with one of the codes below and a message that names the
/// object, the bad value and the valid choices.

#include <stdexcept>
#include <string>
#include <string_view>

namespace gpmpc {

enum class ErrorCode {
  bad_argument,        ///< API misuse or a bad command-line value
  bad_scenario,        ///< a scenario file that is malformed or inconsistent
  bad_model_file,      ///< a model or data file that cannot be used
  invalid_connection,  ///< a connection that breaks the causality rules
  lifecycle_error,     ///< a component call made in a state that does not allow it
  solver_error,        ///< an integrator or optimiser failure
  component_error,     ///< a component rejected its parameters or inputs
  io_error,            ///< a file that cannot be read or written
  fmi_error,           ///< an FMU that does not behave
};

/// Short stable name of a code, e.g. "bad_scenario".
std::string_view to_string(ErrorCode code) noexcept;

class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  [[nodiscard]] ErrorCode code() const noexcept { return code_; }

 private:
  ErrorCode code_;
};

/// An error about one variable of the component that throws it (e.g. a value that does
/// not fit an FMU variable's type). The master adds the other end of the connection
/// that feeds the variable, when one does.
class VariableError : public Error {
 public:
  VariableError(ErrorCode code, std::string variable, const std::string& message)
      : Error(code, message), variable_(std::move(variable)) {}
  [[nodiscard]] const std::string& variable() const noexcept { return variable_; }

 private:
  std::string variable_;
};

/// Throws Error(code, message) when `condition` is false. The message is built before
/// the call, so keep it off per-step paths (use a plain if there).
inline void require(bool condition, ErrorCode code, const std::string& message) {
  if (!condition) throw Error(code, message);
}

/// Shortest text that reads back to the same double ("0.1", "1e-06", "nan").
std::string format_real(double value);
/// Appends the shortest round-trip text of a finite double (std::to_chars) to `out`.
void append_real(std::string& out, double value);

}  // namespace gpmpc
