#pragma once
/// @file
/// Scenario files: parsed with libxml2 (no network, no entity expansion, no DOCTYPE),
/// validated against the XSD compiled into the binary (scenarios/scenario.xsd), then
/// checked against the registry. Every problem is collected as "file:line: message"
/// and reported in one Error(bad_scenario) whose message lists them all.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "components/master.hpp"
#include "components/datasets.hpp"
#include "components/recorders.hpp"
#include "components/registry.hpp"
#include "components/system.hpp"

namespace gpmpc {

/// The text of scenarios/scenario.xsd.
extern const char* const kScenarioSchema;

struct ParameterSpec {
  std::string name;
  std::string value;
  int line = 0;
  std::string file{};  ///< where `line` is, when not the scenario's own file (an SSP's .ssv)
};

struct ComponentSpec {
  std::string name;
  std::string type;  ///< a registry type, or empty when `fmu` is given
  std::string fmu;   ///< an FMU file, resolved against the scenario's directory
  std::optional<double> period;
  std::vector<ParameterSpec> parameters;
  int line = 0;
};

struct ConnectionSpec {
  std::string from;
  std::string to;
  int line = 0;
  /// A bus item "prefix*": `from` and `to` hold "component.prefix", and the connection
  /// stands for one per input of the target whose name starts with the prefix.
  bool prefix = false;
};

struct RecordSpec {
  std::string variable;   ///< "component.variable", or empty
  std::string component;  ///< every output of this component, or empty
  int line = 0;
};

struct MetricSpec {
  std::string name;
  std::string output;
  std::string reference;
  int line = 0;
};

struct DatasetEntrySpec {
  std::string variable;  ///< "component.variable"
  std::string name;      ///< column name (default: the variable's name)
  int line = 0;
};

struct DatasetSpec {
  std::string name;
  std::optional<double> period;
  std::vector<DatasetEntrySpec> states;
  std::vector<DatasetEntrySpec> controls;
  int line = 0;
};

/// A connector an SSD declares on a component: once the component is built, its kind
/// must be the variable's causality and its type the variable's (Enumeration counts as
/// Integer and Binary as String, as FMU import maps them).
struct ConnectorSpec {
  std::string variable;  ///< "component.variable"
  std::string kind;      ///< SSP 1.0's: input, output, parameter, calculatedParameter, inout
  std::string type;      ///< Real, Integer, Boolean, String, Enumeration, Binary; empty when not given
  int line = 0;
};

/// A scenario file as written, with the line of every element.
struct ScenarioSpec {
  std::string path;
  std::string name;
  std::string description;
  Experiment experiment;
  std::uint64_t seed = 1;
  int experiment_line = 0;
  std::vector<ComponentSpec> components;
  std::vector<ConnectionSpec> connections;
  std::vector<ConnectorSpec> connectors;  ///< an SSD's declared connectors (none in a scenario file)
  std::string output_file;
  int output_line = 0;
  std::vector<RecordSpec> records;
  std::vector<MetricSpec> metrics;
  std::vector<DatasetSpec> datasets;
  /// Files the spec refers to and keeps alive (an unpacked SSP package); null for XML.
  std::shared_ptr<const void> unpacked{};
};

/// Sets the parameter or input start value `name` of `component` from `text`. On a
/// problem (unknown name, not a parameter/input, unparsable value) calls `report` with
/// the message and returns nullopt; else returns the value set.
std::optional<Value> apply_value(Component& component, const std::string& name, const std::string& text,
                                 const std::function<void(const std::string&)>& report);

/// "component.variable=value" from the command line.
struct Override {
  std::string target;
  std::string value;
};
/// Parses "a.b=v"; throws bad_argument on another shape.
Override parse_override(const std::string& text);

struct LoadOptions {
  std::vector<Override> overrides;
  std::optional<std::uint64_t> seed;  ///< replaces the experiment's seed
};
/// Options from the command line's "--set a.b=v" texts and "--seed"; throws
/// bad_argument on a malformed --set.
LoadOptions make_load_options(const std::vector<std::string>& sets, std::optional<std::uint64_t> seed);

/// A scenario ready to run.
struct LoadedScenario {
  ScenarioSpec spec;
  System system;
  Experiment experiment;
  std::vector<VariableRef> recorded;
  std::vector<TrackingMetric> metrics;
  std::vector<TransitionDataset> datasets;
};

/// Every file a run of the scenario reads: the scenario itself, its FMUs and the files
/// its components read (Component::input_files).
std::vector<std::filesystem::path> scenario_inputs(const LoadedScenario& scenario);

/// Reads, validates and converts the file: scenario XML, or an SSP package (.ssp) or
/// system structure description (.ssd), fmi/ssp.hpp. Throws bad_scenario listing every
/// problem.
ScenarioSpec parse_scenario(const std::filesystem::path& path);

/// Instantiates and connects the components. Throws bad_scenario listing every problem.
LoadedScenario build_scenario(const ScenarioSpec& spec, const Registry& registry,
                              const LoadOptions& options = {});

/// parse_scenario + build_scenario.
LoadedScenario load_scenario(const std::filesystem::path& path, const Registry& registry,
                             const LoadOptions& options = {});

}  // namespace gpmpc
