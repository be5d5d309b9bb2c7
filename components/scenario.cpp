#include "components/scenario.hpp"

#include <libxml/parser.h>
#include <libxml/tree.h>
#include <libxml/xmlerror.h>
#include <libxml/xmlschemas.h>

#include <charconv>
#include <cstdarg>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <algorithm>
#include <cstdarg>
#include <cstdio>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "components/error.hpp"
#include "components/input_file.hpp"
#include "components/problems.hpp"
#include "components/xml_line.hpp"
#include "components/xml_reader.hpp"
#include "components/random.hpp"
#include "components/fmi/fmu_import.hpp"
#include "components/fmi/ssp.hpp"

namespace gpmpc {

namespace {

// ---------------------------------------------------------------- diagnostics ------

// ------------------------------------------------------------------- libxml2 -------

struct SchemaParserDeleter {
  void operator()(xmlSchemaParserCtxt* ctxt) const { xmlSchemaFreeParserCtxt(ctxt); }
};
struct SchemaDeleter {
  void operator()(xmlSchema* schema) const { xmlSchemaFree(schema); }
};
struct SchemaValidDeleter {
  void operator()(xmlSchemaValidCtxt* ctxt) const { xmlSchemaFreeValidCtxt(ctxt); }
};

int line_of(xmlNode* node) { return static_cast<int>(xml_line(node)); }

/// libxml2's messages (components/xml_reader.hpp) as problems: "file:line[:column]: text".
void add_messages(Problems& problems, const std::string& file, const std::vector<xml::Message>& messages) {
  for (const auto& m : messages) {
    problems.add_raw(file + ":" + std::to_string(m.line) + (m.column > 0 ? ":" + std::to_string(m.column) : "") + ": " +
                     m.text);
  }
}

using xml::attribute;
using xml::is_element;


std::string read_file(const std::filesystem::path& path) {
  return read_input_file(path, "scenario file", kMaxScenarioBytes, ErrorCode::bad_scenario);
}

// ----------------------------------------------------------------- building --------

std::string names_with(const Component& c, std::initializer_list<Causality> causalities) {
  std::string names;
  for (const auto& d : c.variables()) {
    for (auto cause : causalities) {
      if (d.causality == cause) names += (names.empty() ? "" : ", ") + d.name;
    }
  }
  return names.empty() ? "(none)" : names;
}

std::string component_names(const System& system) {
  std::string names;
  for (std::size_t i = 0; i < system.size(); ++i) {
    names += (names.empty() ? "" : ", ") + system.component(i).instance_name();
  }
  return names.empty() ? "(none)" : names;
}

/// Resolves "component.variable", reporting an unknown component or variable with the
/// choices of the expected causality. Returns nullopt after reporting.
std::optional<VariableRef> resolve(const System& system, const std::string& text, int line,
                                   std::initializer_list<Causality> expected,
                                   std::string_view role, Problems& problems) {
  const auto dot = text.find('.');
  const auto component = system.find_component(text.substr(0, dot));
  if (!component && problems.is_missing(text.substr(0, dot))) return std::nullopt;  // said already
  if (!component) {
    problems.add(line, std::string(role) + " '" + text + "': no component named '" +
                           text.substr(0, dot) + "'; components are: " + component_names(system));
    return std::nullopt;
  }
  const auto& c = system.component(*component);
  const auto vr = c.find_variable(text.substr(dot + 1));
  if (!vr) {
    const std::string hint = c.missing_variable_hint(text.substr(dot + 1));
    const std::string head = std::string(role) + " '" + text + "': component '" + c.instance_name() + "' (type " +
                             std::string(c.type_name()) + ") has no variable '" + text.substr(dot + 1) + "'";
    const std::string tail = "; valid choices are: " + names_with(c, expected);
    if (hint.empty()) {
      problems.add(line, head + tail);
    } else {
      // One cause (a preview too short for a bus's horizon): one problem per line.
      problems.add_grouped(line, std::string(role) + '\n' + c.instance_name(), head, text, hint, tail);
    }
    return std::nullopt;
  }
  return VariableRef{*component, *vr};
}

/// The connections with every bus prefix item replaced by one connection per input of
/// its target that starts with the prefix, in the target's declaration order.
std::vector<ConnectionSpec> expand_bus_prefixes(const System& system, const std::vector<ConnectionSpec>& specs,
                                                Problems& problems) {
  std::vector<ConnectionSpec> out;
  for (const auto& cs : specs) {
    if (!cs.prefix) {
      out.push_back(cs);
      continue;
    }
    const auto dot_to = cs.to.find('.'), dot_from = cs.from.find('.');
    const auto target = system.find_component(cs.to.substr(0, dot_to));
    if (!target && problems.is_missing(cs.to.substr(0, dot_to))) continue;  // said already
    if (!target) {
      problems.add(cs.line, "bus target '" + cs.to.substr(0, dot_to) + "': no component of that name; components are: " +
                                component_names(system));
      continue;
    }
    const std::string prefix = cs.to.substr(dot_to + 1);
    std::size_t matched = 0;
    for (const auto& d : system.component(*target).variables()) {
      if (d.causality != Causality::input || d.name.compare(0, prefix.size(), prefix) != 0) continue;
      out.push_back({cs.from.substr(0, dot_from) + "." + d.name, cs.to.substr(0, dot_to) + "." + d.name, cs.line});
      ++matched;
    }
    if (matched == 0) {
      problems.add(cs.line, "bus item '" + prefix + "*': component '" + cs.to.substr(0, dot_to) +
                                "' has no input whose name starts with '" + prefix + "'");
    }
  }
  return out;
}

}  // namespace

std::optional<Value> apply_value(Component& component, const std::string& name, const std::string& text,
                                 const std::function<void(const std::string&)>& report) {
  const auto vr = component.find_variable(name);
  if (!vr) {
    report("component '" + component.instance_name() + "' (type " +
           std::string(component.type_name()) + ") has no parameter '" + name +
           "'; its parameters are: " +
           names_with(component, {Causality::parameter}) +
           "; its inputs are: " + names_with(component, {Causality::input}));
    return std::nullopt;
  }
  const auto& d = component.variable(*vr);
  if (d.causality != Causality::parameter && d.causality != Causality::input) {
    report("causality mismatch: '" + component.qualified_name(*vr) + "' is " +
           std::string(d.causality == Causality::output ? "an " : "a ") +
           std::string(to_string(d.causality)) +
           "; only parameters and the start values of inputs can be set");
    return std::nullopt;
  }
  const auto value = parse_value(d.type, text);
  if (!value) {
    report("'" + component.qualified_name(*vr) + "': '" + text + "' is not a valid " +
           std::string(to_string(d.type)) +
           (d.type == ValueType::boolean ? " (expected true, false, 1 or 0)" : ""));
    return std::nullopt;
  }
  try {
    component.set_value(*vr, *value);
  } catch (const Error& e) {
    report(e.what());
    return std::nullopt;
  }
  return value;
}

namespace {

}  // namespace

Override parse_override(const std::string& text) {
  const auto eq = text.find('=');
  const auto dot = text.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot == 0 || dot + 1 >= eq) {
    throw Error(ErrorCode::bad_argument,
                "--set '" + text + "': expected component.variable=value");
  }
  return {text.substr(0, eq), text.substr(eq + 1)};
}

LoadOptions make_load_options(const std::vector<std::string>& sets, std::optional<std::uint64_t> seed) {
  LoadOptions options;
  for (const auto& s : sets) options.overrides.push_back(parse_override(s));
  options.seed = seed;
  return options;
}

ScenarioSpec parse_scenario(const std::filesystem::path& path) {
  if (fmi::is_ssp_path(path)) return fmi::read_ssp(path);
  const std::string file = path.string();
  const std::string content = read_file(path);
  Problems problems(file);
  auto read = xml::read_xml(content, file);
  add_messages(problems, file, read.messages);
  problems.throw_if_any();  // a failed or stopped parse, and recoverable parser errors
  if (read.doctype_line > 0) {
    problems.add(static_cast<int>(read.doctype_line), "DOCTYPE declarations are not allowed in scenario files");
    problems.throw_if_any();
  }
  const xml::Document doc = std::move(read.doc);

  {
    std::unique_ptr<xmlSchemaParserCtxt, SchemaParserDeleter> schema_parser(
        xmlSchemaNewMemParserCtxt(kScenarioSchema, static_cast<int>(std::strlen(kScenarioSchema))));
    std::unique_ptr<xmlSchema, SchemaDeleter> schema(xmlSchemaParse(schema_parser.get()));
    require(schema != nullptr, ErrorCode::bad_scenario, "internal error: the embedded scenario schema does not parse");
    std::unique_ptr<xmlSchemaValidCtxt, SchemaValidDeleter> validator(xmlSchemaNewValidCtxt(schema.get()));
    std::vector<xml::Message> invalid;
    xmlSchemaSetValidStructuredErrors(validator.get(), xml::collect_error, &invalid);
    const int status = xmlSchemaValidateDoc(validator.get(), doc.get());
    add_messages(problems, file, invalid);
    if (status != 0 && problems.empty()) problems.add(1, "the document does not conform to scenarios/scenario.xsd");
    problems.throw_if_any();
  }

  ScenarioSpec spec;
  spec.path = file;
  xmlNode* root = xmlDocGetRootElement(doc.get());
  // A numeric attribute, or NaN with a problem naming the line, the text and the range
  // (1e999 does not fit a double; " 5" is 5, as XSD collapses whitespace).
  auto number = [&](xmlNode* node, const char* name, const char* fallback) {
    const auto text = attribute(node, name).value_or(fallback);
    if (const auto v = xml::parse_double(text)) return *v;
    problems.add(line_of(node), std::string(reinterpret_cast<const char*>(node->name)) + " " + name + "=\"" + text +
                                    "\": expected a number within the range of a double (about +-1.8e308)");
    return std::numeric_limits<double>::quiet_NaN();
  };
  spec.name = attribute(root, "name").value_or("");
  for (xmlNode* node = root->children; node != nullptr; node = node->next) {
    if (is_element(node, "description")) {
      xmlChar* text = xmlNodeGetContent(node);
      spec.description = reinterpret_cast<const char*>(text);
      xmlFree(text);
    } else if (is_element(node, "experiment")) {
      spec.experiment_line = line_of(node);
      spec.experiment.start_time = number(node, "start", "0");
      spec.experiment.stop_time = number(node, "stop", "");
      spec.experiment.step_size = number(node, "step", "");
      if (attribute(node, "tolerance")) {
        spec.experiment.tolerance = number(node, "tolerance", "");
        const double tol = *spec.experiment.tolerance;
        if (!(tol > 0 && tol < 1)) {
          problems.add(line_of(node), "experiment tolerance=\"" + *attribute(node, "tolerance") +
                                          "\": expected a relative tolerance in (0, 1)");
        }
      }
      spec.experiment.coupling = attribute(node, "coupling").value_or("gauss_seidel") == "jacobi"
                                     ? CouplingScheme::jacobi
                                     : CouplingScheme::gauss_seidel;
      const auto seed_text = attribute(node, "seed").value_or("1");
      if (const auto seed = parse_unsigned(trim_xml_space(seed_text))) {
        spec.seed = *seed;
      } else {
        problems.add(line_of(node), "seed=\"" + seed_text + "\": expected an unsigned integer from 0 to 18446744073709551615");
      }
    } else if (is_element(node, "component")) {
      ComponentSpec c;
      c.line = line_of(node);
      c.name = *attribute(node, "name");
      c.type = attribute(node, "type").value_or("");
      c.fmu = attribute(node, "fmu").value_or("");
      if (c.type.empty() == c.fmu.empty()) {
        problems.add(c.line, "component '" + c.name + "' needs exactly one of the attributes 'type' and 'fmu'");
      }
      if (attribute(node, "period")) c.period = number(node, "period", "");
      for (xmlNode* p = node->children; p != nullptr; p = p->next) {
        if (!is_element(p, "parameter")) continue;
        c.parameters.push_back({*attribute(p, "name"), *attribute(p, "value"), line_of(p)});
      }
      spec.components.push_back(std::move(c));
    } else if (is_element(node, "connection")) {
      spec.connections.push_back({*attribute(node, "from"), *attribute(node, "to"), line_of(node)});
    } else if (is_element(node, "bus")) {
      const auto from = *attribute(node, "from");
      const auto to = *attribute(node, "to");
      std::istringstream names(*attribute(node, "variables"));
      for (std::string v; names >> v;) {
        const bool prefix = v.back() == '*';
        if (prefix) v.pop_back();
        spec.connections.push_back({from + "." + v, to + "." + v, line_of(node), prefix});
      }
    } else if (is_element(node, "output")) {
      spec.output_file = *attribute(node, "file");
      spec.output_line = line_of(node);
      if (trim_xml_space(spec.output_file).empty()) {
        problems.add(line_of(node), "<output file=\"" + spec.output_file +
                                        "\">: expected a file name (it wrote nothing before); leave out <output> for no CSV");
      }
      for (xmlNode* r = node->children; r != nullptr; r = r->next) {
        if (!is_element(r, "record")) continue;
        RecordSpec record{attribute(r, "variable").value_or(""), attribute(r, "component").value_or(""),
                          line_of(r)};
        if (record.variable.empty() == record.component.empty()) {
          problems.add(record.line, "<record> needs exactly one of the attributes 'variable' and 'component'");
        }
        spec.records.push_back(std::move(record));
      }
    } else if (is_element(node, "dataset")) {
      DatasetSpec d;
      d.name = *attribute(node, "name");
      d.line = line_of(node);
      if (attribute(node, "period")) d.period = number(node, "period", "");
      for (xmlNode* e = node->children; e != nullptr; e = e->next) {
        const bool state = is_element(e, "state");
        if (!state && !is_element(e, "control")) continue;
        DatasetEntrySpec entry{*attribute(e, "variable"), attribute(e, "name").value_or(""), line_of(e)};
        if (entry.name.empty()) entry.name = entry.variable.substr(entry.variable.find('.') + 1);
        (state ? d.states : d.controls).push_back(std::move(entry));
      }
      spec.datasets.push_back(std::move(d));
    } else if (is_element(node, "metric")) {
      spec.metrics.push_back({*attribute(node, "name"), *attribute(node, "output"),
                              *attribute(node, "reference"), line_of(node)});
    }
  }
  problems.throw_if_any();
  return spec;
}

LoadedScenario build_scenario(const ScenarioSpec& spec, const Registry& registry,
                              const LoadOptions& options) {
  Problems problems(spec.path);
  LoadedScenario out;
  out.spec = spec;
  out.experiment = spec.experiment;
  const std::uint64_t run_seed = options.seed.value_or(spec.seed);

  std::optional<std::int64_t> steps;
  try {
    steps = step_count(out.experiment);
  } catch (const Error& e) {
    problems.add(spec.experiment_line, e.what());
  }

  // Overrides grouped by component name, so they apply after that component's own values.
  std::map<std::string, std::vector<Override>, std::less<>> overrides;
  for (const auto& o : options.overrides) {
    overrides[o.target.substr(0, o.target.find('.'))].push_back(o);
  }
  std::set<std::string, std::less<>> overridden_components;

  // line_of_value[component index][variable] = line where the scenario set it
  std::vector<std::map<std::string, int, std::less<>>> line_of_value;
  // file_of_value[component index][variable] = the file of that line, when not the scenario's
  std::vector<std::map<std::string, std::string, std::less<>>> file_of_value;
  std::vector<const ComponentSpec*> spec_of;
  std::vector<std::map<std::string, std::string, std::less<>>> override_text;

  const auto scenario_directory = std::filesystem::path(spec.path).parent_path();
  for (const auto& cs : spec.components) {
    std::unique_ptr<Component> component;
    if (!cs.fmu.empty()) {
      try {
        component = fmi::load_fmu(scenario_directory / cs.fmu, cs.name);
      } catch (const Error& e) {
        problems.add(cs.line, "component '" + cs.name + "': " + e.what());
        problems.mark_missing(cs.name);
        continue;
      }
    } else if (!registry.contains(cs.type)) {
      problems.mark_missing(cs.name);
      problems.add(cs.line, "unknown component type '" + cs.type + "' for component '" + cs.name +
                                "'; known types are: " + registry.names_joined());
      continue;
    } else {
      const auto& type = registry.get(cs.type);
      // Structural parameters shape the variable set, so they are read first; a --set
      // of one wins over the scenario's value, as for every parameter.
      StructuralValues structural;
      std::map<std::string, int, std::less<>> structural_lines;
      for (const auto& p : cs.parameters) {
        if (type.is_structural(p.name)) {
          structural[p.name] = p.value;
          structural_lines[p.name] = p.line;
        }
      }
      if (auto it = overrides.find(cs.name); it != overrides.end()) {
        for (const auto& o : it->second) {
          const std::string variable = o.target.substr(o.target.find('.') + 1);
          if (type.is_structural(variable)) {
            structural[variable] = o.value;
            structural_lines.erase(variable);
          }
        }
      }
      try {
        component = type.create(cs.name, structural);
      } catch (const Error& e) {
        int line = cs.line;
        for (const auto& [name, l] : structural_lines) {
          if (std::string_view(e.what()).find("'" + name + "'") != std::string_view::npos) line = l;
        }
        problems.add(line, "component '" + cs.name + "': " + e.what());
        problems.mark_missing(cs.name);
        continue;
      }
      component->set_resource_directory(scenario_directory);
    }
    std::int64_t period_steps = 1;
    if (cs.period) {
      const double period = *cs.period;
      const double h = out.experiment.step_size;
      if (!std::isfinite(period) || period <= 0) {
        problems.add(cs.line, "component '" + cs.name + "': period " + format_real(period) +
                                  " s must be positive");
      } else if (std::isfinite(h) && h > 0 && !whole_steps(period, h)) {
        problems.add(cs.line, "component '" + cs.name + "': period " + format_real(period) +
                                  " s is not a whole multiple of the communication step " +
                                  format_real(h) + " s");
      } else if (const auto whole = whole_steps(period, h)) {
        period_steps = *whole;
      }
    }
    if (steps && *steps % period_steps != 0) {
      problems.add(cs.line, "component '" + cs.name + "': the run of " + std::to_string(*steps) +
                                " communication steps is not a whole number of its periods of " +
                                std::to_string(period_steps) + " steps");
    }
    std::map<std::string, int, std::less<>> lines;
    std::map<std::string, std::string, std::less<>> files;
    for (const auto& p : cs.parameters) {
      if (lines.count(p.name) != 0) {
        problems.add_in(p.file, p.line, "parameter '" + cs.name + "." + p.name + "' is already set at line " +
                                            std::to_string(lines[p.name]));
        continue;
      }
      apply_value(*component, p.name, p.value, [&](const std::string& m) { problems.add_in(p.file, p.line, m); });
      lines[p.name] = p.line;
      if (!p.file.empty()) files[p.name] = p.file;
    }
    std::map<std::string, std::string, std::less<>> texts;
    if (auto it = overrides.find(cs.name); it != overrides.end()) {
      overridden_components.insert(cs.name);
      for (const auto& o : it->second) {
        const std::string variable = o.target.substr(o.target.find('.') + 1);
        apply_value(*component, variable, o.value, [&](const std::string& m) {
          problems.add_raw("--set " + o.target + "=" + o.value + ": " + m);
        });
        texts[variable] = o.target + "=" + o.value;
      }
    }
    // Seeds not fixed by the scenario or the command line derive from the run seed.
    if (const auto seed_vr = component->find_variable("seed");
        seed_vr && component->variable(*seed_vr).type == ValueType::integer &&
        lines.count("seed") == 0 && texts.count("seed") == 0) {
      component->set_integer(*seed_vr, derive_seed(run_seed, cs.name));
    }
    // A discrete-time component that declares its sample period (its parameter
    // `sample_period`, as the MPC controllers have) must be stepped at that period.
    if (const auto sample_period = component->sample_period(); sample_period && std::isfinite(out.experiment.step_size)) {
      const double declared = *sample_period;
      const double actual = static_cast<double>(period_steps) * out.experiment.step_size;
      if (std::abs(declared - actual) > 1e-9 * actual) {
        const auto l = lines.find("sample_period");
        problems.add(l != lines.end() ? l->second : cs.line,
                     "component '" + cs.name + "': it is stepped every " + format_real(actual) +
                         " s, but its sample_period is " + format_real(declared) + " s; give it period=\"" +
                         format_real(declared) + "\" or set sample_period to " + format_real(actual));
      }
    }
    line_of_value.push_back(std::move(lines));
    file_of_value.push_back(std::move(files));
    override_text.push_back(std::move(texts));
    spec_of.push_back(&cs);
    try {
      out.system.add_component(std::move(component), period_steps);
    } catch (const Error& e) {
      problems.add(cs.line, e.what());
      line_of_value.pop_back();
      file_of_value.pop_back();
      override_text.pop_back();
      spec_of.pop_back();
    }
  }
  for (const auto& [name, list] : overrides) {
    if (overridden_components.count(name) == 0) {
      for (const auto& o : list) {
        problems.add_raw("--set " + o.target + "=" + o.value + ": no component named '" + name +
                         "'; components are: " + component_names(out.system));
      }
    }
  }

  for (std::size_t i = 0; i < out.system.size(); ++i) {
    const auto& component = out.system.component(i);
    for (const auto& problem : component.check_parameters()) {
      const std::string message = "'" + component.instance_name() + "." + problem.variable +
                                  "': " + problem.message;
      if (auto t = override_text[i].find(problem.variable); t != override_text[i].end()) {
        problems.add_raw("--set " + t->second + ": " + message);
      } else if (auto l = line_of_value[i].find(problem.variable); l != line_of_value[i].end()) {
        const auto f = file_of_value[i].find(problem.variable);
        problems.add_in(f != file_of_value[i].end() ? f->second : std::string(), l->second, message);
      } else {
        problems.add(spec_of[i]->line, message + " (default value)");
      }
    }
  }

  // An SSD's connectors against the variables they name. A name the component lacks
  // is left to the connections that use it (resolve names it there).
  for (const auto& k : spec.connectors) {
    const auto dot = k.variable.find('.');
    const auto index = out.system.find_component(std::string_view(k.variable).substr(0, dot));
    if (!index) continue;  // the component failed to build: reported above
    const auto& component = out.system.component(*index);
    const auto vr = component.find_variable(k.variable.substr(dot + 1));
    if (!vr) continue;
    const auto& v = component.variable(*vr);
    const bool causal_kind = k.kind == "input" || k.kind == "output" || k.kind == "parameter" ||
                             k.kind == "calculatedParameter";  // inout fits any; another kind was refused already
    if (causal_kind && k.kind != to_string(v.causality)) {
      problems.add(k.line, "connector '" + k.variable + "': kind=\"" + k.kind + "\", but the variable is " +
                               (v.causality == Causality::input || v.causality == Causality::output ? "an " : "a ") +
                               std::string(to_string(v.causality)) + " of the FMU");
    }
    const std::string type = k.type == "Enumeration" ? "Integer" : k.type == "Binary" ? "String" : k.type;
    if (!type.empty() && type != to_string(v.type)) {
      problems.add(k.line, "connector '" + k.variable + "': declared " + k.type + ", but the FMU's variable is " +
                               std::string(to_string(v.type)));
    }
  }

  std::vector<int> connection_lines;
  for (const auto& cs : expand_bus_prefixes(out.system, spec.connections, problems)) {
    const auto from = resolve(out.system, cs.from, cs.line, {Causality::output}, "connection source", problems);
    const auto to = resolve(out.system, cs.to, cs.line, {Causality::input}, "connection target", problems);
    if (!from || !to) continue;
    try {
      out.system.connect(*from, *to);
      connection_lines.push_back(cs.line);
    } catch (const Error& e) {
      std::string message = e.what();
      if (const auto* existing = out.system.driver_of(*to)) {
        for (std::size_t k = 0; k < out.system.connections().size(); ++k) {
          if (&out.system.connections()[k] == existing) {
            message += " at line " + std::to_string(connection_lines[k]);
          }
        }
      }
      problems.add(cs.line, message);
    }
  }
  if (out.experiment.coupling == CouplingScheme::gauss_seidel) {
    const auto loop = find_algebraic_loop(out.system);
    if (!loop.empty()) problems.add(connection_lines[loop.front()], describe_algebraic_loop(out.system, loop));
  }

  // Each recorded variable is one CSV column: recording one twice is an error.
  std::map<std::pair<std::size_t, ValueReference>, int> recorded_line;
  auto record = [&](VariableRef ref, int line) {
    const auto [it, fresh] = recorded_line.emplace(std::pair{ref.component, ref.vr}, line);
    if (fresh) {
      out.recorded.push_back(ref);
    } else {
      problems.add(line, "'" + out.system.name_of(ref) + "' is already recorded (line " + std::to_string(it->second) +
                             "); each variable is one column, recorded once");
    }
  };
  for (const auto& r : spec.records) {
    if (!r.variable.empty()) {
      if (auto ref = resolve(out.system, r.variable, r.line,
                             {Causality::output, Causality::input, Causality::parameter, Causality::local},
                             "recorded variable", problems)) {
        record(*ref, r.line);
      }
    } else if (!r.component.empty()) {
      const auto index = out.system.find_component(r.component);
      if (!index && problems.is_missing(r.component)) continue;  // its failure is said already
      if (!index) {
        problems.add(r.line, "recorded component '" + r.component +
                                 "': no such component; components are: " + component_names(out.system));
        continue;
      }
      for (const auto& d : out.system.component(*index).variables()) {
        if (d.causality == Causality::output) record({*index, d.value_reference}, r.line);
      }
    }
  }
  for (const auto& m : spec.metrics) {
    const auto output = resolve(out.system, m.output, m.line, {Causality::output}, "metric output", problems);
    const auto reference = resolve(out.system, m.reference, m.line, {Causality::output}, "metric reference", problems);
    if (!output || !reference) continue;
    if (out.system.description(*output).type != ValueType::real ||
        out.system.description(*reference).type != ValueType::real) {
      problems.add(m.line, "metric '" + m.name + "': both the output and the reference must be Real");
      continue;
    }
    out.metrics.push_back({m.name, *output, *reference});
  }

  // Names that become file names or CSV columns must be unique: two datasets of one
  // name would write the same file, two records the same column.
  std::map<std::string, int, std::less<>> dataset_line, metric_line;
  for (const auto& d : spec.datasets) {
    const auto [it, fresh] = dataset_line.emplace(d.name, d.line);
    if (!fresh) {
      problems.add(d.line, "dataset '" + d.name + "' is declared twice (first at line " + std::to_string(it->second) +
                               "); each dataset writes <name>.csv, so names must differ");
    }
  }
  for (const auto& m : spec.metrics) {
    const auto [it, fresh] = metric_line.emplace(m.name, m.line);
    if (!fresh) {
      problems.add(m.line, "metric '" + m.name + "' is declared twice (first at line " + std::to_string(it->second) + ")");
    }
  }

  for (const auto& d : spec.datasets) {
    TransitionDataset dataset;
    dataset.name = d.name;
    const double h = out.experiment.step_size;
    const double period = d.period.value_or(h);
    const auto period_steps = whole_steps(period, h);
    if (!period_steps) {
      problems.add(d.line, "dataset '" + d.name + "': period " + format_real(period) +
                               " s is not a positive whole multiple of the communication step " +
                               format_real(h) + " s");
      continue;
    }
    dataset.period_steps = *period_steps;
    bool ok = true;
    for (const auto* group : {&d.states, &d.controls}) {
      for (const auto& e : *group) {
        const auto ref = resolve(out.system, e.variable, e.line, {Causality::output},
                                 "dataset variable", problems);
        if (!ref) {
          ok = false;
          continue;
        }
        if (out.system.description(*ref).type != ValueType::real) {
          problems.add(e.line, "dataset variable '" + e.variable + "' must be Real");
          ok = false;
          continue;
        }
        (group == &d.states ? dataset.states : dataset.controls).push_back({e.name, *ref});
      }
    }
    if (ok) out.datasets.push_back(std::move(dataset));
  }

  problems.throw_if_any();
  return out;
}

std::vector<std::filesystem::path> scenario_inputs(const LoadedScenario& scenario) {
  std::vector<std::filesystem::path> files{scenario.spec.path};
  const auto directory = std::filesystem::path(scenario.spec.path).parent_path();
  if (scenario.spec.unpacked) files.push_back(directory);  // an SSP package: "NAME.ssp/SystemStructure.ssd"
  for (const auto& c : scenario.spec.components) {
    if (!c.fmu.empty()) files.push_back(directory / c.fmu);
  }
  for (std::size_t i = 0; i < scenario.system.size(); ++i) {
    for (auto& f : scenario.system.component(i).input_files()) files.push_back(std::move(f));
  }
  return files;
}

LoadedScenario load_scenario(const std::filesystem::path& path, const Registry& registry,
                             const LoadOptions& options) {
  return build_scenario(parse_scenario(path), registry, options);
}

}  // namespace gpmpc
