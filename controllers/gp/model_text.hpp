#pragma once
/// @file
/// The GP model file's plain-text twin, read without an XML library: what an exported
/// FMU carries in resources/ (its binary links libc and libm, and NLopt beside it, but
/// not libxml2). It holds exactly what the XML form (model_file.hpp) holds, reals in
/// their shortest round-trip form, so XML -> text -> model gives bit-identical
/// predictions. One record per line, fields separated by single spaces:
///
///   gpmpc-gp-text/1
///   scaling minmax
///   period 0.01                                       (optional)
///   input NAME OFFSET SCALE                           one per input, in order
///   target NAME OFFSET SCALE LOG_SIGNAL_STD LOG_NOISE_STD L_1 ... L_D
///   linear_mean NAME W_1 ... W_D                      (optional) one per target, in
///                                                     order: its linear prior mean
///   rows N
///   X_1 ... X_D Y_1 ... Y_E                            N lines of physical values
///   inducing M                                        a sparse model only:
///   Z_1 ... Z_D                                       M lines, its inducing inputs
///
/// Blank lines and lines starting with '#' are ignored.

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "controllers/gp/gp_model.hpp"

namespace gpmpc::gp {

inline constexpr std::string_view kModelTextHeader = "gpmpc-gp-text/1";

/// The text form of `model`; throws bad_argument for a name with white space.
std::string model_text(const GpModel& model);
/// Throws Error(bad_model_file) naming `source` and the line of a problem.
GpModel parse_model_text(std::string_view text, const std::string& source);
/// True when `text` starts with the header line (the file is the text form).
bool is_model_text(std::string_view text) noexcept;

/// A model file's bytes; throws Error(bad_model_file) naming the file when it cannot
/// be read.
std::string read_model_bytes(const std::filesystem::path& path);

/// The parts both model file forms read, put together as a GpModel; the model's own
/// checks (finite values, exponents in range) are prefixed with `source`.
struct ModelParts {
  std::vector<std::string> inputs, targets;
  Scaling scaling = Scaling::none;
  std::vector<double> input_offset, input_scale, target_offset, target_scale;
  Matrix X, Y;
  std::vector<Hyperparameters> hyper;
  std::optional<double> period;
  std::optional<Matrix> inducing;  ///< a sparse model's inducing inputs (physical)
  std::optional<Matrix> linear_mean;  ///< targets x inputs, scaled units (GpModel)
};
GpModel assemble_model(ModelParts parts, const std::string& source);
/// Reads the text form from a file; throws Error(bad_model_file) naming the file.
GpModel read_model_text(const std::filesystem::path& path);

}  // namespace gpmpc::gp
