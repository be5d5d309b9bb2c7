#pragma once
/// @file
/// Command-line checks shared by every command, so that a number given on the command
/// line goes through the project's one parser (components/variable.hpp) before CLI11
/// converts it: "-1" is not a seed, and 2^64 does not wrap to 2^64 - 1.

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>

#include "components/variable.hpp"

namespace gpmpc {

/// The whole token is an unsigned integer from `lo` to `hi` (parse_unsigned).
inline CLI::Validator unsigned_in(std::uint64_t lo, std::uint64_t hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        const auto v = parse_unsigned(text);
        if (v && *v >= lo && *v <= hi) return {};
        return "expected a whole number from " + std::to_string(lo) + " to " + std::to_string(hi) + ", got '" + text +
               "'";
      },
      "UINT");
}

/// Seeds: any unsigned 64-bit value.
inline CLI::Validator seed_check() { return unsigned_in(0, UINT64_MAX); }

}  // namespace gpmpc
