#pragma once
// Helpers shared by the tests.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "components/component.hpp"

namespace gpmpc::test {

/// Element-wise |a_i - b_i| <= tol, reporting the first offending index.
inline testing::AssertionResult all_near(std::span<const double> a, std::span<const double> b,
                                         double tol) {
  if (a.size() != b.size()) {
    return testing::AssertionFailure() << "sizes differ: " << a.size() << " vs " << b.size();
  }
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!(std::abs(a[i] - b[i]) <= tol)) {
      return testing::AssertionFailure() << "element " << i << ": " << a[i] << " vs " << b[i]
                                         << " (|diff| = " << std::abs(a[i] - b[i])
                                         << " > " << tol << ")";
    }
  }
  return testing::AssertionSuccess();
}

inline std::filesystem::path source_dir() { return GPMPC_SOURCE_DIR; }
inline std::filesystem::path scenario_path(const std::string& name) {
  return source_dir() / "tests" / "data" / "scenarios" / name;
}

/// Removes the scratch directories a test made once it ends without failing; a failed
/// test's stay for a look. Those made outside any test (a suite's set-up) go at the end of
/// a program that passed. Without this the sanitizer build's FMUs alone filled gigabytes.
class ScratchCleaner : public testing::EmptyTestEventListener {
 public:
  /// `for_the_process`: a fixture later tests reuse, kept to the end of the program.
  void made(const std::filesystem::path& dir, bool for_the_process) {
    const bool in_test = testing::UnitTest::GetInstance()->current_test_info() != nullptr;
    (in_test && !for_the_process ? in_test_ : outside_).push_back(dir);
  }
  void OnTestEnd(const testing::TestInfo& info) override {
    if (!info.result()->Failed()) remove(in_test_);
    in_test_.clear();
  }
  void OnTestProgramEnd(const testing::UnitTest& unit_test) override {
    if (unit_test.Passed()) remove(outside_);
  }

 private:
  static void remove(const std::vector<std::filesystem::path>& dirs) {
    std::error_code ignored;  // a directory a test removed itself is no failure
    for (const auto& dir : dirs) std::filesystem::remove_all(dir, ignored);
  }
  std::vector<std::filesystem::path> in_test_, outside_;
};

/// The one cleaner of the test program; Google Test owns (and deletes) its listeners.
inline ScratchCleaner& scratch_cleaner() {
  static ScratchCleaner* const cleaner = [] {
    auto* c = new ScratchCleaner;
    testing::UnitTest::GetInstance()->listeners().Append(c);
    return c;
  }();
  return *cleaner;
}
// Registered before main runs the tests, as Google Test asks of listeners.
inline const bool scratch_cleaner_registered = (scratch_cleaner(), true);

/// A fresh, empty directory under the build tree for one test's files, removed when the
/// test passes (ScratchCleaner). `for_the_process`: it holds a fixture that the tests
/// after it in the same process reuse, so it stays until the program ends.
inline std::filesystem::path scratch_dir(const std::string& name, bool for_the_process = false) {
  const auto dir = std::filesystem::path(GPMPC_BINARY_DIR) / "test-scratch" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  scratch_cleaner().made(dir, for_the_process);
  return dir;
}

inline std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// A CSV split into fields, line by line, as text (for reports whose first column is a
/// name, which read_csv would refuse as a number).
inline std::vector<std::vector<std::string>> read_csv_fields(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> lines;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> fields;
    std::stringstream fields_in(line);
    for (std::string f; std::getline(fields_in, f, ',');) fields.push_back(f);
    lines.push_back(fields);
  }
  return lines;
}

/// The partial files PartialFile left for `target` ("<name>.partial-XXXXXX" beside it).
inline std::vector<std::filesystem::path> partial_files(const std::filesystem::path& target) {
  std::vector<std::filesystem::path> found;
  const auto prefix = target.filename().string() + ".partial-";
  const auto dir = target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().filename().string().rfind(prefix, 0) == 0) found.push_back(entry.path());
  }
  return found;
}

inline void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

/// Sets a Real variable by name.
inline void set(Component& c, const std::string& name, double value) {
  c.set_real(c.value_reference(name), value);
}
inline double get(const Component& c, const std::string& name) {
  return c.get_real(c.value_reference(name));
}

}  // namespace gpmpc::test
