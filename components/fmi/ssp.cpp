#include "components/fmi/ssp.hpp"

#include <libxml/tree.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <set>

#include "components/error.hpp"
#include "components/input_file.hpp"
#include "components/problems.hpp"
#include "components/xml_line.hpp"
#include "components/xml_reader.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "components/fmi/fmu_export.hpp"
#include "components/fmi/model_description.hpp"

namespace gpmpc::fmi {

namespace {

constexpr const char* kSsd = "http://ssp-standard.org/SSP1/SystemStructureDescription";
constexpr const char* kSsc = "http://ssp-standard.org/SSP1/SystemStructureCommon";
constexpr const char* kSsv = "http://ssp-standard.org/SSP1/SystemStructureParameterValues";
/// gpmpc's own annotation content (inside ssc:Annotation, which other tools skip).
constexpr const char* kGpmpc = "urn:gpmpc:ssp-annotation:1";
constexpr const char* kScenarioAnnotation = "org.gpmpc.scenario";
constexpr const char* kComponentAnnotation = "org.gpmpc.component";
constexpr const char* kFmuType = "application/x-fmu-sharedlibrary";
constexpr const char* kParameterSetType = "application/x-ssp-parameter-set";

// ------------------------------------------------------------------- reading -------

std::string_view local_name(const xmlNode* node) { return reinterpret_cast<const char*>(node->name); }
std::string_view namespace_of(const xmlNode* node) {
  return node->ns != nullptr && node->ns->href != nullptr ? reinterpret_cast<const char*>(node->ns->href) : "";
}
bool is(const xmlNode* node, const char* ns, std::string_view name) {
  return node->type == XML_ELEMENT_NODE && namespace_of(node) == ns && local_name(node) == name;
}
std::vector<xmlNode*> elements(xmlNode* parent) {
  std::vector<xmlNode*> out;
  for (xmlNode* n = parent->children; n != nullptr; n = n->next) {
    if (n->type == XML_ELEMENT_NODE) out.push_back(n);
  }
  return out;
}
using xml::attribute;
int line_of(const xmlNode* node) { return static_cast<int>(xml_line(node)); }

/// The prefix a reader sees in messages: ssd:, ssc:, ssv: or the namespace itself.
std::string qualified(const xmlNode* node) {
  const auto ns = namespace_of(node);
  const std::string prefix = ns == kSsd ? "ssd:" : ns == kSsc ? "ssc:" : ns == kSsv ? "ssv:" : "";
  return "<" + prefix + std::string(local_name(node)) + ">";
}

/// One child slot of an element in SSP 1.0's sequence: the names it accepts (a choice
/// when more than one), their namespace, and how often it may occur.
struct Slot {
  const char* ns;
  std::vector<std::string_view> names;
  bool many = false;
  bool required = false;
};

/// A problem at the element's line, or at a line.
void add(Problems& problems, const xmlNode* node, const std::string& message) { problems.add(line_of(node), message); }
void add(Problems& problems, int line, const std::string& message) { problems.add(line, message); }

/// Checks the element children of `parent` against SSP 1.0's sequence for it: every
/// child is one the standard allows there, in the standard's order, as often as it
/// allows. Returns the children by slot index (nullptr-free), for the caller to read.
std::vector<std::vector<xmlNode*>> children_in_order(Problems& problems, xmlNode* parent,
                                                     const std::vector<Slot>& slots) {
  std::vector<std::vector<xmlNode*>> found(slots.size());
  std::size_t at = 0;
  auto expected = [&] {
    std::string text;
    for (const auto& s : slots) {
      std::string names;
      for (const auto n : s.names) names += (names.empty() ? "" : "|") + std::string(n);
      text += (text.empty() ? "" : ", ") + names + (s.many ? "*" : s.required ? "" : "?");
    }
    return text;
  };
  auto slot_of = [&](const xmlNode* child) {
    std::size_t k = 0;
    while (k < slots.size() && !(namespace_of(child) == slots[k].ns &&
                                 std::find(slots[k].names.begin(), slots[k].names.end(), local_name(child)) !=
                                     slots[k].names.end())) {
      ++k;
    }
    return k;
  };
  for (xmlNode* child : elements(parent)) {
    const std::size_t k = slot_of(child);
    if (k == slots.size() || k < at) {
      add(problems, child, qualified(child) + " is not allowed in " + qualified(parent) +
                              " here; SSP 1.0 allows, in this order: " + expected());
      // Out of order, it is still read, so that one misplaced element gives one message.
      if (k == slots.size() || (!slots[k].many && !found[k].empty())) continue;
      found[k].push_back(child);
      continue;
    }
    if (!slots[k].many && !found[k].empty()) {
      add(problems, child, qualified(child) + " may appear only once in " + qualified(parent));
      continue;
    }
    found[k].push_back(child);
    at = k;
  }
  for (std::size_t k = 0; k < slots.size(); ++k) {
    if (slots[k].required && found[k].empty()) {
      add(problems, parent, qualified(parent) + " needs a child <" + std::string(slots[k].names.front()) + ">");
    }
  }
  return found;
}

/// The children of an element whose content is one slot (a list of one kind): by value,
/// so that a range-for over the result owns it.
std::vector<xmlNode*> children_of_one_kind(Problems& problems, xmlNode* parent, const Slot& slot) {
  return std::move(children_in_order(problems, parent, {slot})[0]);
}

/// The attribute, or a problem naming it when it is required and absent.
std::optional<std::string> required(Problems& problems, const xmlNode* node, const char* name) {
  auto value = attribute(node, name);
  if (!value) add(problems, node, qualified(node) + " needs the attribute '" + name + "'");
  return value;
}

/// Parsed XML with the project's safety rules; problems for a failed parse or a DOCTYPE.
xml::Document read_document(Problems& problems, const std::filesystem::path& path) {
  const std::string content = read_input_file(path, "SSP file", kMaxScenarioBytes, ErrorCode::bad_scenario);
  auto read = xml::read_xml(content, problems.file());
  for (const auto& m : read.messages) add(problems, static_cast<int>(m.line), m.text);
  if (read.doctype_line > 0) add(problems, static_cast<int>(read.doctype_line), "DOCTYPE declarations are not allowed");
  if (!problems.empty()) return nullptr;
  return std::move(read.doc);
}

/// A source URI resolved against `base`: only relative paths, and inside a package
/// none that leaves it.
std::optional<std::filesystem::path> resolve_source(Problems& problems, const xmlNode* node, const std::string& source,
                                                    const std::filesystem::path& base, bool in_package) {
  const auto colon = source.find(':');
  if (colon != std::string::npos && source.find('/') > colon) {
    add(problems, node, "source=\"" + source + "\": only relative paths are supported, not URIs with a scheme");
    return std::nullopt;
  }
  const std::filesystem::path relative(source);
  if (relative.empty() || relative.is_absolute()) {
    add(problems, node, "source=\"" + source + "\": expected a relative path");
    return std::nullopt;
  }
  if (in_package) {
    for (const auto& part : relative) {
      if (part == "..") {
        add(problems, node, "source=\"" + source + "\": a path inside the package may not contain '..'");
        return std::nullopt;
      }
    }
  }
  return base / relative;
}

/// An ssv:Real value as gpmpc's value text: read as xs:double and written at
/// round-trip precision; text that is not one is passed on for the parameter's own
/// check to refuse with its value.
std::string real_value_text(const std::string& text) {
  const auto v = xml::parse_double(text);
  return v ? format_real(*v) : text;
}

/// The one component a system-level binding or a ParameterSet names, and its variable.
struct Binding {
  std::string component;
  ParameterSpec parameter;
};

/// The <ssv:Parameter>s of a ParameterSet element (inline or the root of an .ssv file).
void read_parameter_set(Problems& problems, xmlNode* set, const std::string& component, std::vector<Binding>& out,
                        const std::string& file) {
  if (!is(set, kSsv, "ParameterSet")) {
    add(problems, set, qualified(set) + ": expected an <ssv:ParameterSet> (namespace " + std::string(kSsv) + ")");
    return;
  }
  (void)required(problems, set, "version");
  (void)required(problems, set, "name");
  const auto parts = children_in_order(problems, set,
                                       {{kSsv, {"Parameters"}, false, true},
                                        {kSsv, {"Enumerations"}},
                                        {kSsv, {"Units"}},
                                        {kSsv, {"Annotations"}}});
  if (parts[0].empty()) return;
  for (xmlNode* p : children_of_one_kind(problems, parts[0].front(), {kSsv, {"Parameter"}, true})) {
    const auto name = required(problems, p, "name");
    const auto value = children_in_order(
        problems, p, {{kSsv, {"Real", "Integer", "Boolean", "String", "Enumeration", "Binary"}, false, true},
                      {kSsv, {"Annotations"}}})[0];
    if (!name || value.empty()) continue;
    xmlNode* v = value.front();
    const auto text = required(problems, v, "value");
    if (!text) continue;
    if (local_name(v) == "Enumeration") {
      add(problems, v, "parameter '" + *name + "': Enumeration values are not supported (gpmpc maps FMI "
                                              "enumerations to integers); give the item's value as <ssv:Integer>");
      continue;
    }
    if (local_name(v) == "Real" && attribute(v, "unit")) {
      // A unit on a value asks for conversion to the variable's unit.
      add(problems, v, "parameter '" + *name + "': unit=\"" + *attribute(v, "unit") +
                          "\": unit conversion is not supported; give the value in the variable's own unit "
                          "without the attribute");
      continue;
    }
    std::string target_component = component;
    std::string variable = *name;
    if (component.empty()) {  // a system-level binding: "element.variable"
      const auto dot = name->find('.');
      if (dot == std::string::npos || dot == 0) {
        add(problems, p, "parameter '" + *name + "': a system-level binding must name 'component.variable' "
                                                "(parameters of the system's own connectors are not supported)");
        continue;
      }
      target_component = name->substr(0, dot);
      variable = name->substr(dot + 1);
    }
    const std::string value_text = local_name(v) == "Real" ? real_value_text(*text) : *text;
    out.push_back({target_component, {variable, value_text, line_of(p), file}});
  }
}

/// The <ssd:ParameterBindings> of a component (component != "") or of the system.
void read_bindings(Problems& problems, xmlNode* bindings, const std::string& component,
                   const std::filesystem::path& base, bool in_package, std::vector<Binding>& out,
                   std::vector<std::shared_ptr<Problems>>& other_files) {
  for (xmlNode* b : children_of_one_kind(problems, bindings, {kSsd, {"ParameterBinding"}, true})) {
    const auto parts = children_in_order(
        problems, b, {{kSsd, {"ParameterValues"}}, {kSsd, {"ParameterMapping"}}, {kSsd, {"Annotations"}}});
    if (const auto type = attribute(b, "type"); type && *type != kParameterSetType) {
      add(problems, b, "ParameterBinding type=\"" + *type + "\": only " + kParameterSetType + " is supported");
      continue;
    }
    if (!parts[1].empty()) {
      add(problems, parts[1].front(), "<ssd:ParameterMapping> is not supported; bind the parameters by their names");
      continue;
    }
    if (const auto prefix = attribute(b, "prefix"); prefix && !prefix->empty()) {
      add(problems, b, "ParameterBinding prefix=\"" + *prefix + "\" is not supported");
      continue;
    }
    const auto source = attribute(b, "source");
    if (source && attribute(b, "sourceBase").value_or("SSD") != "SSD") {
      add(problems, b, "sourceBase=\"" + *attribute(b, "sourceBase") + "\" is not supported; only SSD");
      continue;
    }
    if (source && !parts[0].empty()) {
      add(problems, b, "a ParameterBinding with a source may not also have <ssd:ParameterValues>");
      continue;
    }
    if (source) {
      const auto path = resolve_source(problems, b, *source, base, in_package);
      if (!path) continue;
      auto file = std::make_shared<Problems>(path->string());
      other_files.push_back(file);
      try {
        const auto doc = read_document(*file, *path);
        if (doc) read_parameter_set(*file, xmlDocGetRootElement(doc.get()), component, out, file->file());
      } catch (const Error& e) {
        add(problems, b, "source=\"" + *source + "\": " + e.what());
      }
    } else if (!parts[0].empty()) {
      const auto sets = elements(parts[0].front());
      if (sets.size() != 1) {
        add(problems, parts[0].front(), "<ssd:ParameterValues> must hold exactly one <ssv:ParameterSet>");
        continue;
      }
      read_parameter_set(problems, sets.front(), component, out, {});
    } else {
      add(problems, b, "a ParameterBinding needs a source or <ssd:ParameterValues>");
    }
  }
}

/// A connector's kind and unit as the SSD declares them.
struct ConnectorInfo {
  std::string kind;
  std::string unit;
};

/// The gpmpc annotation, if any, among the children of an <ssd:Annotations>.
xmlNode* gpmpc_annotation(Problems& problems, xmlNode* annotations, const char* type) {
  xmlNode* found = nullptr;
  for (xmlNode* a : children_of_one_kind(problems, annotations, {kSsc, {"Annotation"}, true, true})) {
    const auto t = required(problems, a, "type");
    if (!t || *t != type) continue;
    const auto content = elements(a);
    if (content.size() != 1 || namespace_of(content.front()) != kGpmpc) {
      add(problems, a, "annotation '" + std::string(type) + "': expected one element in namespace " + kGpmpc);
      continue;
    }
    found = content.front();
  }
  return found;
}

std::optional<double> number(Problems& problems, const xmlNode* node, const char* name) {
  const auto text = attribute(node, name);
  if (!text) return std::nullopt;
  const auto v = xml::parse_double(*text);
  if (!v || !std::isfinite(*v)) {
    add(problems, node, qualified(node) + " " + name + "=\"" + *text + "\": expected a finite number");
    return std::nullopt;
  }
  return *v;
}

/// <gpmpc:scenario>: what a scenario has and SSP cannot say.
void read_scenario_annotation(Problems& problems, xmlNode* node, ScenarioSpec& spec, bool& has_step) {
  if (local_name(node) != "scenario") {
    add(problems, node, "annotation '" + std::string(kScenarioAnnotation) + "': expected <scenario>, found " +
                           qualified(node));
    return;
  }
  if (const auto step = number(problems, node, "step")) {
    spec.experiment.step_size = *step;
    has_step = true;
  }
  if (const auto tolerance = number(problems, node, "tolerance")) spec.experiment.tolerance = *tolerance;
  if (const auto seed = attribute(node, "seed")) {
    if (const auto v = parse_unsigned(trim_xml_space(*seed))) {
      spec.seed = *v;
    } else {
      add(problems, node, "seed=\"" + *seed + "\": expected an unsigned integer from 0 to 18446744073709551615");
    }
  }
  if (const auto coupling = attribute(node, "coupling")) {
    if (*coupling == "jacobi") {
      spec.experiment.coupling = CouplingScheme::jacobi;
    } else if (*coupling == "gauss_seidel") {
      spec.experiment.coupling = CouplingScheme::gauss_seidel;
    } else {
      add(problems, node, "coupling=\"" + *coupling + "\": expected gauss_seidel or jacobi");
    }
  }
  auto text_of = [&](xmlNode* n, const char* name) {
    auto v = required(problems, n, name);
    return v.value_or("");
  };
  for (xmlNode* child : elements(node)) {
    const auto name = local_name(child);
    if (namespace_of(child) != kGpmpc) {
      add(problems, child, qualified(child) + " is not gpmpc annotation content");
    } else if (name == "output") {
      spec.output_file = text_of(child, "file");
      spec.output_line = line_of(child);
      for (xmlNode* r : elements(child)) {
        RecordSpec record{attribute(r, "variable").value_or(""), attribute(r, "component").value_or(""), line_of(r)};
        if (local_name(r) != "record" || record.variable.empty() == record.component.empty()) {
          add(problems, r, "expected <record> with exactly one of the attributes 'variable' and 'component'");
          continue;
        }
        spec.records.push_back(std::move(record));
      }
    } else if (name == "metric") {
      spec.metrics.push_back({text_of(child, "name"), text_of(child, "output"), text_of(child, "reference"), line_of(child)});
    } else if (name == "dataset") {
      DatasetSpec d;
      d.name = text_of(child, "name");
      d.line = line_of(child);
      d.period = number(problems, child, "period");
      for (xmlNode* e : elements(child)) {
        const bool state = local_name(e) == "state";
        if (!state && local_name(e) != "control") {
          add(problems, e, "expected <state> or <control> in <dataset>");
          continue;
        }
        DatasetEntrySpec entry{text_of(e, "variable"), attribute(e, "name").value_or(""), line_of(e)};
        if (entry.name.empty()) entry.name = entry.variable.substr(entry.variable.find('.') + 1);
        (state ? d.states : d.controls).push_back(std::move(entry));
      }
      spec.datasets.push_back(std::move(d));
    } else {
      add(problems, child, qualified(child) + " is not part of the gpmpc scenario annotation "
                                            "(expected output, metric or dataset)");
    }
  }
}

/// The smallest DefaultExperiment stepSize among the FMUs' model descriptions.
std::optional<double> smallest_fmu_step(const std::vector<std::filesystem::path>& fmus) {
  std::optional<double> step;
  for (const auto& fmu : fmus) {
    try {
      const TemporaryDirectory dir("gpmpc-ssp-step-");
      unpack_archive(fmu, dir.path());
      const auto text = read_input_file(dir.path() / "modelDescription.xml", "modelDescription.xml",
                                        kMaxScenarioBytes, ErrorCode::fmi_error);
      const auto read = xml::read_xml(text, fmu.string());
      if (!read.doc) continue;
      for (xmlNode* n : elements(xmlDocGetRootElement(read.doc.get()))) {
        if (local_name(n) != "DefaultExperiment") continue;
        if (const auto s = attribute(n, "stepSize")) {
          const auto v = xml::parse_double(*s);
          if (v && *v > 0 && std::isfinite(*v)) step = std::min(step.value_or(std::numeric_limits<double>::infinity()), *v);
        }
      }
    } catch (const Error&) {
      // The FMU's own problem is reported when it is loaded.
    }
  }
  return step;
}

}  // namespace

bool is_ssp_path(const std::filesystem::path& path) {
  const auto ext = path.extension();
  return ext == ".ssp" || ext == ".ssd";
}

ScenarioSpec read_ssp(const std::filesystem::path& path) {
  ScenarioSpec spec;
  std::filesystem::path ssd = path;
  std::filesystem::path base = path.parent_path();
  std::string shown = path.string();
  const bool in_package = path.extension() == ".ssp";
  if (in_package) {
    auto unpacked = std::make_shared<TemporaryDirectory>("gpmpc-ssp-");
    std::error_code ec;
    require(std::filesystem::is_regular_file(path, ec), ErrorCode::bad_scenario,
            path.string() + ": not a regular file" + (std::filesystem::exists(path, ec) ? "" : " (it does not exist)"));
    try {
      unpack_archive(path, unpacked->path());
    } catch (const Error& e) {
      throw Error(ErrorCode::bad_scenario, path.string() + ": not a readable SSP package: " + e.what());
    }
    base = unpacked->path();
    ssd = base / "SystemStructure.ssd";
    shown = path.string() + "/SystemStructure.ssd";
    require(std::filesystem::is_regular_file(ssd, ec), ErrorCode::bad_scenario,
            path.string() + ": the package has no SystemStructure.ssd at its root (SSP 1.0 §3 requires one)");
    spec.unpacked = std::move(unpacked);
  }
  spec.path = shown;
  // Without gpmpc's annotation, the coupling of the common fixed-step master (libcosim's
  // FixedStepAlgorithm, FMPy's): every component steps from the values of the step
  // before, so direct feedthrough between FMUs is no algebraic loop.
  spec.experiment.coupling = CouplingScheme::jacobi;
  Problems problems(shown);
  std::vector<std::shared_ptr<Problems>> other_files;
  const auto doc = read_document(problems, ssd);
  problems.throw_if_any();
  xmlNode* root = xmlDocGetRootElement(doc.get());
  if (!is(root, kSsd, "SystemStructureDescription")) {
    add(problems, root, "expected the root element <ssd:SystemStructureDescription> in namespace " + std::string(kSsd) +
                           ", found " + qualified(root));
    problems.throw_if_any();
  }
  if (const auto version = required(problems, root, "version"); version && *version != "1.0" && *version != "2.0") {
    add(problems, root, "version=\"" + *version + "\": expected 1.0 (or 2.0, read as far as it agrees with 1.0)");
  }
  spec.name = required(problems, root, "name").value_or("");
  const auto top = children_in_order(problems, root,
                                     {{kSsd, {"System"}, false, true},
                                      {kSsd, {"Enumerations"}},
                                      {kSsd, {"Units"}},
                                      {kSsd, {"DefaultExperiment"}},
                                      {kSsd, {"Annotations"}}});
  problems.throw_if_any();
  xmlNode* system = top[0].front();
  (void)required(problems, system, "name");
  spec.description = attribute(system, "description").value_or("");

  // The experiment: the DefaultExperiment, then gpmpc's annotation.
  bool has_stop = false;
  bool has_step = false;
  std::optional<double> osp_step;
  if (!top[3].empty()) {
    xmlNode* e = top[3].front();
    const auto annotations = children_in_order(problems, e, {{kSsd, {"Annotations"}}})[0];
    // The Open Simulation Platform's step (libcosim writes it here): honoured when
    // gpmpc's own annotation gives none.
    if (!annotations.empty()) {
      for (xmlNode* a : elements(annotations.front())) {
        if (attribute(a, "type").value_or("") != "com.opensimulationplatform") continue;
        for (xmlNode* algorithm : elements(a)) {
          for (xmlNode* fixed : elements(algorithm)) {
            if (local_name(fixed) != "FixedStepAlgorithm") continue;
            if (const auto step = number(problems, fixed, "baseStepSize")) osp_step = *step;
          }
        }
      }
    }
    spec.experiment_line = line_of(e);
    if (const auto t0 = number(problems, e, "startTime")) spec.experiment.start_time = *t0;
    if (const auto t1 = number(problems, e, "stopTime")) {
      spec.experiment.stop_time = *t1;
      has_stop = true;
    }
  }
  if (!top[4].empty()) {
    if (xmlNode* a = gpmpc_annotation(problems, top[4].front(), kScenarioAnnotation)) {
      read_scenario_annotation(problems, a, spec, has_step);
    }
  }
  if (!has_stop) {
    add(problems, top[3].empty() ? root : top[3].front(),
                 "no stop time: gpmpc needs <ssd:DefaultExperiment stopTime=\"...\">");
  }
  if (spec.experiment_line == 0) spec.experiment_line = line_of(root);

  const auto parts = children_in_order(problems, system,
                                       {{kSsd, {"Connectors"}},
                                        {kSsd, {"ElementGeometry"}},
                                        {kSsd, {"ParameterBindings"}},
                                        {kSsd, {"Elements"}},
                                        {kSsd, {"Connections"}},
                                        {kSsd, {"SignalDictionaries"}},
                                        {kSsd, {"SystemGeometry"}},
                                        {kSsd, {"GraphicalElements"}},
                                        {kSsd, {"Annotations"}}});
  if (!parts[5].empty()) {
    add(problems, parts[5].front(), "<ssd:SignalDictionaries> are not supported; connect the connectors directly");
  }

  // Elements: FMU components with their connectors and bindings.
  std::map<std::string, ConnectorInfo, std::less<>> connectors;  // "element.connector"
  std::map<std::string, int, std::less<>> element_line;
  std::vector<Binding> component_bindings;
  std::vector<std::filesystem::path> fmus;
  if (!parts[3].empty()) {
    const auto items = children_of_one_kind(problems, parts[3].front(),
                                            {kSsd, {"Component", "SignalDictionaryReference", "System"}, true});
    for (xmlNode* item : items) {
      if (local_name(item) == "System") {
        add(problems, item, "nested systems are not supported; gpmpc runs one flat system of FMUs");
        continue;
      }
      if (local_name(item) == "SignalDictionaryReference") {
        add(problems, item, "<ssd:SignalDictionaryReference> is not supported (signal dictionaries)");
        continue;
      }
      ComponentSpec c;
      c.line = line_of(item);
      c.name = required(problems, item, "name").value_or("");
      if (const auto [it, fresh] = element_line.emplace(c.name, c.line); !fresh) {
        add(problems, item, "element name '" + c.name + "' is already used at line " + std::to_string(it->second));
        continue;
      }
      if (const auto type = attribute(item, "type").value_or(kFmuType); type != kFmuType) {
        add(problems, item, "component '" + c.name + "': type=\"" + type + "\" is not supported; only FMUs (" +
                               kFmuType + ")");
        continue;
      }
      if (const auto impl = attribute(item, "implementation").value_or("any"); impl != "any" && impl != "CoSimulation") {
        add(problems, item, "component '" + c.name + "': implementation=\"" + impl +
                               "\" is not supported; gpmpc imports co-simulation FMUs");
        continue;
      }
      const auto source = required(problems, item, "source");
      if (!source) continue;
      const auto fmu = resolve_source(problems, item, *source, base, in_package);
      if (!fmu) continue;
      c.fmu = std::filesystem::absolute(*fmu).string();
      fmus.push_back(*fmu);
      const auto sub = children_in_order(problems, item,
                                         {{kSsd, {"Connectors"}},
                                          {kSsd, {"ElementGeometry"}},
                                          {kSsd, {"ParameterBindings"}},
                                          {kSsd, {"Annotations"}}});
      if (!sub[0].empty()) {
        for (xmlNode* k : children_of_one_kind(problems, sub[0].front(), {kSsd, {"Connector"}, true})) {
          const auto name = required(problems, k, "name");
          const auto kind = required(problems, k, "kind");
          const auto typed = children_in_order(
              problems, k, {{kSsc, {"Real", "Integer", "Boolean", "String", "Enumeration", "Binary"}},
                            {kSsd, {"ConnectorGeometry"}},
                            {kSsd, {"Annotations"}}})[0];
          if (!name || !kind) continue;
          static const std::set<std::string, std::less<>> kinds{"input", "output", "parameter", "calculatedParameter",
                                                                "inout"};
          if (kinds.count(*kind) == 0) {
            add(problems, k, "connector '" + *name + "': kind=\"" + *kind +
                                "\": expected input, output, parameter, calculatedParameter or inout");
          }
          ConnectorInfo info{*kind, {}};
          if (!typed.empty() && local_name(typed.front()) == "Real") info.unit = attribute(typed.front(), "unit").value_or("");
          connectors[c.name + "." + *name] = std::move(info);
          spec.connectors.push_back(
              {c.name + "." + *name, *kind, typed.empty() ? std::string() : std::string(local_name(typed.front())), line_of(k)});
        }
      }
      if (!sub[2].empty()) read_bindings(problems, sub[2].front(), c.name, base, in_package, component_bindings, other_files);
      if (!sub[3].empty()) {
        if (xmlNode* a = gpmpc_annotation(problems, sub[3].front(), kComponentAnnotation)) {
          if (local_name(a) != "component") {
            add(problems, a, "annotation '" + std::string(kComponentAnnotation) + "': expected <component>");
          } else {
            c.period = number(problems, a, "period");
          }
        }
      }
      spec.components.push_back(std::move(c));
    }
  }

  // Bindings: a later one wins over an earlier one, the system's over the components'.
  std::vector<Binding> bindings = std::move(component_bindings);
  if (!parts[2].empty()) read_bindings(problems, parts[2].front(), "", base, in_package, bindings, other_files);
  for (const auto& b : bindings) {
    auto c = std::find_if(spec.components.begin(), spec.components.end(),
                          [&](const ComponentSpec& s) { return s.name == b.component; });
    if (c == spec.components.end()) {
      add(problems, b.parameter.line, "parameter '" + b.component + "." + b.parameter.name + "': no element named '" +
                                         b.component + "'");
      continue;
    }
    std::erase_if(c->parameters, [&](const ParameterSpec& p) { return p.name == b.parameter.name; });
    c->parameters.push_back(b.parameter);
  }

  // Connections, oriented by the connectors' kinds where the SSD declares them.
  if (!parts[4].empty()) {
    for (xmlNode* n : children_of_one_kind(problems, parts[4].front(), {kSsd, {"Connection"}, true})) {
      const auto sub = children_in_order(
          problems, n,
          {{kSsc, {"LinearTransformation", "BooleanMappingTransformation", "IntegerMappingTransformation",
                   "EnumerationMappingTransformation"}},
           {kSsd, {"ConnectionGeometry"}},
           {kSsd, {"Annotations"}}});
      const auto start_element = attribute(n, "startElement");
      const auto end_element = attribute(n, "endElement");
      const auto start_connector = required(problems, n, "startConnector");
      const auto end_connector = required(problems, n, "endConnector");
      if (!start_connector || !end_connector) continue;
      if (!start_element || !end_element) {
        add(problems, n, "connections to the system's own connectors are not supported; connect two elements");
        continue;
      }
      if (!sub[0].empty()) {
        xmlNode* t = sub[0].front();
        const bool identity = local_name(t) == "LinearTransformation" &&
                              number(problems, t, "factor").value_or(1.0) == 1.0 &&
                              number(problems, t, "offset").value_or(0.0) == 0.0;
        if (!identity) {
          add(problems, t, qualified(t) + ": only the identity is supported (LinearTransformation with factor 1 and "
                                         "offset 0)");
          continue;
        }
      }
      std::string from = *start_element + "." + *start_connector;
      std::string to = *end_element + "." + *end_connector;
      const auto a = connectors.find(from);
      const auto b = connectors.find(to);
      if (a != connectors.end() && b != connectors.end()) {
        if (a->second.kind == "input" && b->second.kind == "output") std::swap(from, to);
        const auto& ua = a->second.unit;
        const auto& ub = b->second.unit;
        if (!ua.empty() && !ub.empty() && ua != ub && attribute(n, "suppressUnitConversion").value_or("false") != "true") {
          add(problems, n, "connection " + from + " -> " + to + ": units '" + ua + "' and '" + ub +
                              "' differ, and unit conversion is not supported");
          continue;
        }
      }
      spec.connections.push_back({from, to, line_of(n)});
    }
  }

  if (!has_step && osp_step) {
    spec.experiment.step_size = *osp_step;
  } else if (!has_step) {
    if (const auto step = smallest_fmu_step(fmus)) {
      spec.experiment.step_size = *step;
    } else {
      add(problems, spec.experiment_line, "no communication step: neither a '" + std::string(kScenarioAnnotation) +
                                             "' annotation nor any FMU's DefaultExperiment stepSize gives one");
    }
  }
  // Without gpmpc's annotation, record every output of every component.
  if (spec.output_file.empty() && spec.records.empty() && spec.metrics.empty()) {
    spec.output_file = path.stem().string() + ".csv";
    spec.output_line = line_of(root);
    for (const auto& c : spec.components) spec.records.push_back({"", c.name, c.line});
  }
  for (const auto& f : other_files) problems.add_all(*f);
  problems.throw_if_any();
  return spec;
}

// ------------------------------------------------------------------- writing -------

namespace {

std::string attr(const char* name, const std::string& value) {
  return std::string(" ") + name + "=\"" + xml_escape(value) + "\"";  // xml_escape keeps line breaks
}

/// A value as SSV writes it: xs:double spells the infinities INF and -INF.
std::string ssv_text(const Value& value) {
  if (const double* d = std::get_if<double>(&value)) {
    if (std::isnan(*d)) return "NaN";
    if (std::isinf(*d)) return *d > 0 ? "INF" : "-INF";
  }
  return format_value(value);
}

const char* type_element(ValueType type) {
  switch (type) {
    case ValueType::real: return "Real";
    case ValueType::integer: return "Integer";
    case ValueType::boolean: return "Boolean";
    case ValueType::string: return "String";
  }
  return "String";
}

const char* connector_kind(Causality causality) {
  switch (causality) {
    case Causality::input: return "input";
    case Causality::output: return "output";
    default: return "parameter";
  }
}

}  // namespace

void export_ssp(const SspExportRequest& request, const Registry& registry) {
  require(!is_ssp_path(request.scenario), ErrorCode::bad_argument,
          request.scenario.string() + ": export-ssp reads a scenario XML file, and this is already an SSP");
  require(request.output.extension() == ".ssp", ErrorCode::bad_argument,
          "-o " + request.output.string() + ": expected a file name ending in .ssp");
  const LoadOptions options = make_load_options(request.sets, request.seed);
  const ScenarioSpec spec = parse_scenario(request.scenario);
  const LoadedScenario loaded = build_scenario(spec, registry, options);
  const auto directory = std::filesystem::path(spec.path).parent_path();
  std::vector<std::filesystem::path> inputs = scenario_inputs(loaded);
  (void)check_output_path(request.output, "SSP package", inputs);

  const TemporaryDirectory scratch("gpmpc-ssp-export-");
  std::vector<ArchiveEntry> entries;
  std::string elements_xml;
  for (const auto& cs : spec.components) {
    const auto index = loaded.system.find_component(cs.name);
    require(index.has_value(), ErrorCode::bad_scenario, "internal error: component '" + cs.name + "' was not built");
    const Component& component = loaded.system.component(*index);
    // The values the scenario and then the command line set (as build_scenario applied
    // them; the component cannot be read before its initialisation): those are bound.
    std::map<std::string, Value, std::less<>> bound;
    auto bind = [&](const std::string& name, const std::string& text) {
      const auto& d = component.variable(component.value_reference(name));
      bound[name] = *parse_value(d.type, text);  // build_scenario accepted this text
    };
    for (const auto& p : cs.parameters) bind(p.name, p.value);
    for (const auto& o : options.overrides) {
      if (o.target.substr(0, o.target.find('.')) == cs.name) bind(o.target.substr(o.target.find('.') + 1), o.value);
    }
    std::set<std::string, std::less<>> carried;  // set inside the FMU by its export, not bound
    std::string fmu_bytes;
    if (!cs.fmu.empty()) {
      fmu_bytes = read_input_file(directory / cs.fmu, "component '" + cs.name + "': FMU", std::uintmax_t{4} << 30,
                                  ErrorCode::io_error);
    } else {
      ExportRequest e;
      e.type = cs.type;
      e.output = scratch.path() / (cs.name + ".fmu");
      e.fmi_version = request.fmi_version;
      e.resource_directory = directory;
      e.generation_tool = request.generation_tool;
      for (const auto& [name, value] : bound) {
        if (component.variable(component.value_reference(name)).causality == Causality::parameter) {
          e.sets.push_back(name + "=" + format_value(value));
        }
      }
      auto files = fmu_binary_files(registry.get(cs.type), request.binary_directory, request.fmi_version);
      e.binary = std::move(files.binary);
      e.companions = std::move(files.companions);
      try {
        for (const auto& name : export_fmu(e, registry).replaced_parameters) carried.insert(name);
      } catch (const Error& error) {
        throw Error(error.code(), spec.path + ":" + std::to_string(cs.line) + ": component '" + cs.name + "': " +
                                      error.what());
      }
      fmu_bytes = read_input_file(e.output, "exported FMU", std::uintmax_t{4} << 30, ErrorCode::io_error);
    }
    const std::string source = "resources/" + cs.name + ".fmu";
    entries.push_back({source, std::move(fmu_bytes)});

    std::string x = "      <ssd:Component" + attr("name", cs.name) + attr("type", kFmuType) + attr("source", source) + ">\n";
    x += "        <ssd:Connectors>\n";
    for (const auto& d : component.variables()) {
      if (d.causality != Causality::input && d.causality != Causality::output && d.causality != Causality::parameter) {
        continue;
      }
      x += "          <ssd:Connector" + attr("name", d.name) + attr("kind", connector_kind(d.causality)) + "><ssc:" +
           type_element(d.type) + "/></ssd:Connector>\n";
    }
    x += "        </ssd:Connectors>\n";
    std::string parameters;
    for (const auto& [name, value] : bound) {
      if (carried.count(name) != 0) continue;
      const auto& d = component.variable(component.value_reference(name));
      parameters += "                  <ssv:Parameter" + attr("name", name) + "><ssv:" + type_element(d.type) +
                    attr("value", ssv_text(value)) + "/></ssv:Parameter>\n";
    }
    if (!parameters.empty()) {
      x += "        <ssd:ParameterBindings>\n          <ssd:ParameterBinding>\n            <ssd:ParameterValues>\n";
      x += "              <ssv:ParameterSet" + attr("version", "1.0") + attr("name", cs.name) + ">\n";
      x += "                <ssv:Parameters>\n" + parameters + "                </ssv:Parameters>\n";
      x += "              </ssv:ParameterSet>\n            </ssd:ParameterValues>\n          </ssd:ParameterBinding>\n";
      x += "        </ssd:ParameterBindings>\n";
    }
    x += "        <ssd:Annotations>\n          <ssc:Annotation" + attr("type", kComponentAnnotation) + ">";
    x += "<gpmpc:component" + (cs.type.empty() ? std::string() : attr("type", cs.type)) +
         (cs.period ? attr("period", format_real(*cs.period)) : std::string()) + "/>";
    x += "</ssc:Annotation>\n        </ssd:Annotations>\n";
    x += "      </ssd:Component>\n";
    elements_xml += x;
  }

  std::string connections;
  for (const auto& c : loaded.system.connections()) {
    connections += "      <ssd:Connection" + attr("startElement", loaded.system.component(c.from.component).instance_name()) +
                   attr("startConnector", loaded.system.description(c.from).name) +
                   attr("endElement", loaded.system.component(c.to.component).instance_name()) +
                   attr("endConnector", loaded.system.description(c.to).name) + "/>\n";
  }

  const auto& experiment = loaded.experiment;
  std::string annotation = "      <gpmpc:scenario" + attr("step", format_real(experiment.step_size)) +
                           attr("seed", std::to_string(options.seed.value_or(spec.seed))) +
                           attr("coupling", experiment.coupling == CouplingScheme::jacobi ? "jacobi" : "gauss_seidel") +
                           (experiment.tolerance ? attr("tolerance", format_real(*experiment.tolerance)) : "") + ">\n";
  if (!spec.output_file.empty()) {
    annotation += "        <gpmpc:output" + attr("file", spec.output_file) + ">\n";
    for (const auto& r : spec.records) {
      annotation += "          <gpmpc:record" +
                    (r.variable.empty() ? attr("component", r.component) : attr("variable", r.variable)) + "/>\n";
    }
    annotation += "        </gpmpc:output>\n";
  }
  for (const auto& m : spec.metrics) {
    annotation += "        <gpmpc:metric" + attr("name", m.name) + attr("output", m.output) +
                  attr("reference", m.reference) + "/>\n";
  }
  for (const auto& d : spec.datasets) {
    annotation += "        <gpmpc:dataset" + attr("name", d.name) + (d.period ? attr("period", format_real(*d.period)) : "") +
                  ">\n";
    for (const auto* group : {&d.states, &d.controls}) {
      for (const auto& e : *group) {
        annotation += std::string("          <gpmpc:") + (group == &d.states ? "state" : "control") +
                      attr("variable", e.variable) + attr("name", e.name) + "/>\n";
      }
    }
    annotation += "        </gpmpc:dataset>\n";
  }
  annotation += "      </gpmpc:scenario>\n";

  const std::string name = spec.name.empty() ? request.scenario.stem().string() : spec.name;
  std::string ssd = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  ssd += "<ssd:SystemStructureDescription" + attr("xmlns:ssd", kSsd) + attr("xmlns:ssc", kSsc) +
         attr("xmlns:ssv", kSsv) + attr("xmlns:gpmpc", kGpmpc) + attr("version", "1.0") + attr("name", name) +
         attr("generationTool", request.generation_tool) + ">\n";
  ssd += "  <ssd:System" + attr("name", name) +
         (spec.description.empty() ? std::string() : attr("description", spec.description)) + ">\n";
  ssd += "    <ssd:Elements>\n" + elements_xml + "    </ssd:Elements>\n";
  if (!connections.empty()) ssd += "    <ssd:Connections>\n" + connections + "    </ssd:Connections>\n";
  ssd += "  </ssd:System>\n";
  ssd += "  <ssd:DefaultExperiment" + attr("startTime", format_real(experiment.start_time)) +
         attr("stopTime", format_real(experiment.stop_time)) + "/>\n";
  ssd += "  <ssd:Annotations>\n    <ssc:Annotation" + attr("type", kScenarioAnnotation) + ">\n" + annotation +
         "    </ssc:Annotation>\n  </ssd:Annotations>\n";
  ssd += "</ssd:SystemStructureDescription>\n";
  entries.insert(entries.begin(), {"SystemStructure.ssd", std::move(ssd)});
  write_archive(request.output, entries);
}

}  // namespace gpmpc::fmi
