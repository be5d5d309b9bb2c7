#pragma once
// Helpers for the FMU tests: exporting types to FMUs under the scratch tree, and
// rewriting a scenario so that named components come from FMUs.

#include <map>
#include <string>
#include <vector>

#include "components/fmi/fmu_export.hpp"
#include "components/registry.hpp"
#include "builtin_registry.hpp"
#include "test_support.hpp"


namespace gpmpc::test {

void register_test_types(Registry& registry);  // tests/fmu/test_fmu_types.cpp

/// The registry of the test FMU binaries: built-in types plus the test types.
inline const Registry& test_registry() {
  static const Registry registry = [] {
    Registry r;
    register_test_types(r);
    return r;
  }();
  return registry;
}

/// build/fmu/gpmpc_fmi<v>.so (shipped types) or build/tests/fmu/gpmpc_test_fmi<v>.so.
inline std::filesystem::path fmu_binary(int version, bool test_types = false) {
  return test_types ? std::filesystem::path(GPMPC_TEST_FMU_DIR) / ("gpmpc_test_fmi" + std::to_string(version) + ".so")
                    : std::filesystem::path(GPMPC_FMU_DIR) / ("gpmpc_fmi" + std::to_string(version) + ".so");
}

/// Exports `type` as `dir/<identifier>.fmu`.
inline std::filesystem::path export_type(const std::string& type, const std::filesystem::path& dir, int version,
                                         const std::string& identifier, std::vector<std::string> sets = {},
                                         std::vector<std::string> resources = {}, bool test_types = false) {
  fmi::ExportRequest request;
  request.type = type;
  request.output = dir / (identifier + ".fmu");
  request.fmi_version = version;
  request.sets = std::move(sets);
  request.resources = std::move(resources);
  if (test_types) {
    request.binary = fmu_binary(version, true);
    fmi::export_fmu(request, test_registry());
  } else {
    auto files = fmi::fmu_binary_files(builtin_registry().get(type), GPMPC_FMU_DIR, version);
    request.binary = std::move(files.binary);
    request.companions = std::move(files.companions);
    fmi::export_fmu(request, builtin_registry());
  }
  return request.output;
}

/// The scenario text with <component name="NAME" type="..."> replaced by
/// <component name="NAME" fmu="PATH"> for each entry of `fmus`.
// (Plain string search, not std::regex: GCC 12 warns falsely inside <regex> in the
// sanitizer build.)
inline std::string with_fmus(std::string xml, const std::map<std::string, std::filesystem::path>& fmus) {
  for (const auto& [name, path] : fmus) {
    const std::string head = "<component name=\"" + name + "\" type=\"";
    const auto at = xml.find(head);
    EXPECT_NE(at, std::string::npos) << "no component '" << name << "' in the scenario";
    if (at == std::string::npos) continue;
    const auto end = xml.find('"', at + head.size());
    xml.replace(at, end + 1 - at, "<component name=\"" + name + "\" fmu=\"" + path.string() + "\"");
  }
  return xml;
}

/// name -> type of every <component name="..." type="..."> in a scenario text.
inline std::map<std::string, std::string> component_types(const std::string& xml) {
  std::map<std::string, std::string> out;
  const std::string head = "<component name=\"";
  for (auto at = xml.find(head); at != std::string::npos; at = xml.find(head, at + 1)) {
    const auto name_end = xml.find('"', at + head.size());
    const std::string name = xml.substr(at + head.size(), name_end - at - head.size());
    const std::string type_head = "\" type=\"";
    if (xml.compare(name_end, type_head.size(), type_head) != 0) continue;
    const auto type_start = name_end + type_head.size();
    out[name] = xml.substr(type_start, xml.find('"', type_start) - type_start);
  }
  return out;
}

}  // namespace gpmpc::test
