#pragma once
/// @file
/// The one way gpmpc reads an input file (a scenario, a data CSV, a model): it must be a
/// regular file, also behind a link (a device, FIFO or directory would hang or mislead
/// the reader), no larger than the limit for its kind, and it is read whole.

#include <cstdint>
#include <filesystem>
#include <string>

#include "components/error.hpp"

namespace gpmpc {

/// Input size limits [bytes]: far above any real file of the kind, low enough that a
/// mistaken path cannot exhaust memory.
inline constexpr std::uintmax_t kMaxScenarioBytes = std::uintmax_t{64} << 20;  ///< 64 MiB
inline constexpr std::uintmax_t kMaxModelBytes = std::uintmax_t{1} << 30;      ///< 1 GiB
inline constexpr std::uintmax_t kMaxCsvBytes = std::uintmax_t{1} << 30;        ///< 1 GiB

/// The bytes of `path`. Throws Error(code) naming `what` and the path when it does not
/// exist, is not a regular file, is larger than `max_bytes`, or cannot be read.
std::string read_input_file(const std::filesystem::path& path, const std::string& what, std::uintmax_t max_bytes,
                            ErrorCode code);

}  // namespace gpmpc
