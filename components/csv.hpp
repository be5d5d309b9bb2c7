#pragma once
/// @file
/// Numeric CSV tables: a header row of names, then rows of reals. Lines starting with
/// '#' before the header are comments. Every problem is an Error(bad_model_file) naming
/// the file, the line (1-based) and the column.

#include <filesystem>
#include <string>
#include <vector>

namespace gpmpc {

struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;

  /// Index of a column; throws naming the file and listing the columns when missing.
  [[nodiscard]] std::size_t column(const std::string& name) const;
};

/// Reads a table whose every value must be a finite real.
CsvTable read_csv(const std::filesystem::path& path);

}  // namespace gpmpc
