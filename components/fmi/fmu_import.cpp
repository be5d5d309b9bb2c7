#include "components/fmi/fmu_import.hpp"

#include <dlfcn.h>
#include <libxml/parser.h>
#include <libxml/tree.h>

#include <algorithm>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <tuple>
#include <type_traits>
#include <utility>
#include <cmath>
#include <limits>

#include "components/error.hpp"
#include "components/input_file.hpp"
#include "components/xml_line.hpp"
#include "components/xml_reader.hpp"
#include "components/fmi/fmi2_api.h"
#include "components/fmi/fmi3_api.h"
#include "components/fmi/fmu_archive.hpp"

namespace gpmpc::fmi {

namespace {

// --- modelDescription.xml ------------------------------------------------------------------

struct ParsedVariable {
  std::string name;
  std::uint32_t fmu_vr = 0;
  ValueType type = ValueType::real;
  /// FMI 3: the FMU's own type, e.g. "Float32" or "UInt64", which the driver converts
  /// to and from the master's Real or Integer with range checks; empty for FMI 2.
  std::string fmi3_type;
  /// FMI 3 arrays: each element is a variable "name[i]" (1-based; "name[i,j]" row-major
  /// for more dimensions), all with the array's value reference, consecutive in the
  /// list; element 0 of `array_size` (1 for a scalar).
  std::size_t element = 0;
  std::size_t array_size = 1;
  Causality causality = Causality::local;
  Variability variability = Variability::continuous;
  std::optional<std::string> start;
  std::string unit;
  std::string description;
  std::vector<std::size_t> dependencies;  ///< indices into variables (outputs only)
  bool alias = false;                     ///< an FMI 3 <Alias> of the variable before it
};

struct ParsedModel {
  int version = 2;
  std::string model_name;
  std::string model_identifier;
  std::string token;
  std::vector<ParsedVariable> variables;
  /// Variables gpmpc cannot connect or record (name, why): left out of the component,
  /// refused only when a scenario names them, and listed by describe.
  std::vector<std::pair<std::string, std::string>> unsupported;
};

using xml::attribute;
bool is(const xmlNode* node, const char* name) { return xml::is_element(node, name); }

xmlNode* child(xmlNode* node, const char* name) {
  for (xmlNode* c = node->children; c != nullptr; c = c->next) {
    if (is(c, name)) return c;
  }
  return nullptr;
}

class ModelParser {
 public:
  explicit ModelParser(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void fail(xmlNode* node, const std::string& message) const {
    const long line = xml_line(node);
    throw Error(ErrorCode::fmi_error, source_ + ":" + std::to_string(line > 0 ? line : 1) + ": " + message);
  }

  std::string required(xmlNode* node, const char* name) const {
    auto v = attribute(node, name);
    if (!v) fail(node, "<" + std::string(reinterpret_cast<const char*>(node->name)) + "> lacks the attribute '" + name + "'");
    return *v;
  }

  /// An xs:unsignedInt attribute, read by the project's one unsigned parser.
  std::uint32_t unsigned_attribute(xmlNode* node, const char* name) const {
    const auto text = required(node, name);
    const auto v = parse_unsigned(trim_xml_space(text));
    if (!v || *v > 0xffffffffULL) fail(node, std::string(name) + " '" + text + "' is not an unsigned 32-bit integer");
    return static_cast<std::uint32_t>(*v);
  }

  Causality causality(xmlNode* node, const std::string& text) const {
    if (text == "parameter") return Causality::parameter;
    if (text == "calculatedParameter") return Causality::calculated_parameter;
    if (text == "input") return Causality::input;
    if (text == "output") return Causality::output;
    if (text == "local") return Causality::local;
    fail(node, "causality '" + text + "' is not supported (parameter, calculatedParameter, input, output, local)");
  }

  /// FMI 3's fmiVersion pattern: 3[.](0|[1-9][0-9]*)([.](0|[1-9][0-9]*))?(-.+)?
  static bool is_fmi3_version(const std::string& text) {
    std::size_t at = 0;
    auto number = [&] {  // 0 or a number without a leading zero
      const std::size_t start = at;
      while (at < text.size() && std::isdigit(static_cast<unsigned char>(text[at])) != 0) ++at;
      return at > start && (at - start == 1 || text[start] != '0');
    };
    if (text.rfind("3.", 0) != 0) return false;
    at = 2;
    if (!number()) return false;
    if (at < text.size() && text[at] == '.') {
      ++at;
      if (!number()) return false;
    }
    if (at == text.size()) return true;
    return text[at] == '-' && at + 1 < text.size();
  }

  /// The causality/variability pairs the FMI 2.0 (2.2.7) and FMI 3.0 (2.4.7.4) tables
  /// allow, for the causalities gpmpc reads.
  void check_combination(xmlNode* node, const ParsedVariable& v, int version) const {
    using C = Causality;
    using V = Variability;
    bool ok = true;
    const char* rule = "";
    switch (v.causality) {
      case C::parameter:
        ok = v.variability == V::fixed || v.variability == V::tunable;
        rule = "a parameter is fixed or tunable";
        break;
      case C::calculated_parameter:
        ok = v.variability == V::fixed || v.variability == V::tunable;
        rule = "a calculated parameter is fixed or tunable";
        break;
      case C::input:
        ok = v.variability == V::discrete || v.variability == V::continuous;
        rule = "an input is discrete or continuous";
        break;
      case C::output:
        ok = v.variability == V::constant || v.variability == V::discrete || v.variability == V::continuous;
        rule = "an output is constant, discrete or continuous";
        break;
      case C::local:
        break;
    }
    if (ok && v.variability == V::continuous && v.type != ValueType::real) {
      ok = false;
      rule = "only a Real/Float variable is continuous";
    }
    if (!ok) {
      fail(node, "variable '" + v.name + "': causality '" + std::string(to_string(v.causality)) +
                     "' with variability '" + std::string(to_string(v.variability)) + "' is not allowed (" + rule +
                     ", FMI " + (version == 2 ? "2.0, 2.2.7" : "3.0, 2.4.7.4") + ")");
    }
  }

  Variability variability(xmlNode* node, const std::string& text) const {
    if (text == "constant") return Variability::constant;
    if (text == "fixed") return Variability::fixed;
    if (text == "tunable") return Variability::tunable;
    if (text == "discrete") return Variability::discrete;
    if (text == "continuous") return Variability::continuous;
    fail(node, "variability '" + text + "' is not one of constant, fixed, tunable, discrete, continuous");
  }

  ParsedModel parse(const std::string& text) {
    auto read = xml::read_xml(text, source_);
    if (read.doc == nullptr || !read.messages.empty()) {
      const auto& m = read.messages.front();
      throw Error(ErrorCode::fmi_error, source_ + ":" + std::to_string(m.line) + ": not well-formed XML: " + m.text);
    }
    if (read.doctype_line > 0) {
      throw Error(ErrorCode::fmi_error,
                  source_ + ":" + std::to_string(read.doctype_line) + ": DOCTYPE declarations are not accepted");
    }
    const xml::Document doc = std::move(read.doc);
    xmlNode* root = xmlDocGetRootElement(doc.get());
    if (root == nullptr || !is(root, "fmiModelDescription")) fail(root, "the root element is not <fmiModelDescription>");
    ParsedModel m;
    const auto version = required(root, "fmiVersion");
    if (version == "2.0") {
      m.version = 2;
    } else if (is_fmi3_version(version)) {
      m.version = 3;
    } else {
      fail(root, "fmiVersion '" + version + "' is not supported (2.0, or 3.0 as the FMI 3 schema writes it: "
                 "3.MINOR[.PATCH][-SUFFIX])");
    }
    m.model_name = attribute(root, "modelName").value_or("");
    m.token = required(root, m.version == 2 ? "guid" : "instantiationToken");
    xmlNode* cs = child(root, "CoSimulation");
    if (cs == nullptr) fail(root, "the FMU offers no <CoSimulation> interface");
    m.model_identifier = required(cs, "modelIdentifier");
    for (const char c : m.model_identifier) {
      if (!(std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_')) {
        fail(cs, "modelIdentifier '" + m.model_identifier + "' is not a C identifier");
      }
    }
    xmlNode* vars = child(root, "ModelVariables");
    if (vars == nullptr) fail(root, "no <ModelVariables>");
    // One ParsedVariable per element, at least: no regrowth (and copy) of the list.
    m.variables.reserve(static_cast<std::size_t>(xmlChildElementCount(vars)));
    if (m.version == 2) parse_variables2(vars, m); else parse_variables3(vars, m);
    if (xmlNode* structure = child(root, "ModelStructure")) parse_structure(structure, m);
    // An alias output depends on what its original depends on: ModelStructure lists
    // the original (FMI 3) or either name (FMI 2).
    for (std::size_t k = 0; k < m.variables.size(); ++k) {
      auto& v = m.variables[k];
      if (v.element != 0 || v.causality != Causality::output) continue;
      const auto it = by_vr_.find(std::pair{v.type, v.fmu_vr});
      if (it == by_vr_.end() || it->second == k) continue;
      auto& original = m.variables[it->second];
      if (v.dependencies.empty()) v.dependencies = original.dependencies;
      if (original.dependencies.empty()) original.dependencies = v.dependencies;
    }
    return m;
  }

 private:
  void add(xmlNode* node, ParsedModel& m, ParsedVariable v) {
    // FMI 2 declares aliases by a shared value reference and base type (FMI 2.0.1
    // §2.2.7): each alias is a variable of its own here, reading the same FMU value
    // (one that could be set is left out before, alias_refused). FMI 3 declares aliases
    // as <Alias> elements, so a repeated value reference is an error there.
    if (v.element == 0 && !by_vr_.emplace(std::pair{v.type, v.fmu_vr}, m.variables.size()).second && m.version != 2 &&
        !v.alias) {
      fail(node, "value reference " + std::to_string(v.fmu_vr) + " is used twice for " + std::string(to_string(v.type)));
    }
    if (!names_.insert(v.name).second) fail(node, "variable name '" + v.name + "' is used twice");
    m.variables.push_back(std::move(v));
  }

  /// The name of the variable that `v` aliases (same base type and value reference,
  /// declared before), if any.
  std::optional<std::string> alias_of(const ParsedModel& m, const ParsedVariable& v) const {
    const auto it = by_vr_.find(std::pair{v.type, v.fmu_vr});
    if (it == by_vr_.end()) return std::nullopt;
    return m.variables[it->second].name;
  }
  /// An alias that could be set would overwrite its original's value: left out, with
  /// the reason, when `alias` is an input or parameter. True when left out.
  static bool alias_refused(ParsedModel& m, const ParsedVariable& alias, const std::string& original) {
    if (alias.causality != Causality::input && alias.causality != Causality::parameter) return false;
    m.unsupported.emplace_back(alias.name, "an alias of '" + original + "' that can be set; set '" + original + "'");
    return true;
  }

  void parse_variables2(xmlNode* vars, ParsedModel& m) {
    for (xmlNode* sv = vars->children; sv != nullptr; sv = sv->next) {
      if (sv->type != XML_ELEMENT_NODE) continue;
      if (!is(sv, "ScalarVariable")) fail(sv, "unexpected element in <ModelVariables>");
      ++index2_;
      ParsedVariable v;
      v.name = required(sv, "name");
      v.fmu_vr = unsigned_attribute(sv, "valueReference");
      v.description = attribute(sv, "description").value_or("");
      const auto causality_text = attribute(sv, "causality").value_or("local");
      if (causality_text == "independent") {  // time: the master supplies it
        skipped_.insert(index2_);
        continue;
      }
      v.causality = causality(sv, causality_text);
      xmlNode* type = nullptr;
      for (xmlNode* c = sv->children; c != nullptr; c = c->next) {
        if (c->type == XML_ELEMENT_NODE) { type = c; break; }
      }
      if (type == nullptr) fail(sv, "variable '" + v.name + "' has no type element");
      if (is(type, "Real")) v.type = ValueType::real;
      else if (is(type, "Integer") || is(type, "Enumeration")) v.type = ValueType::integer;
      else if (is(type, "Boolean")) v.type = ValueType::boolean;
      else if (is(type, "String")) v.type = ValueType::string;
      else fail(type, "variable '" + v.name + "' has an unknown type element");
      // The default is continuous, which only a Real can be: a non-Real without the
      // attribute is read as discrete (an explicit "continuous" is refused below).
      v.variability = variability(sv, attribute(sv, "variability").value_or(v.type == ValueType::real ? "continuous" : "discrete"));
      v.start = attribute(type, "start");
      v.unit = attribute(type, "unit").value_or("");
      check_combination(sv, v, 2);
      if (const auto original = alias_of(m, v); original && alias_refused(m, v, *original)) {
        skipped_.insert(index2_);
        continue;
      }
      index2_to_variable_[index2_] = m.variables.size();
      add(sv, m, std::move(v));
    }
  }

  /// An array's element count from its <Dimension>s (each a start, or the value
  /// reference of a structural parameter with a start), and the element names'
  /// suffixes; nullopt with `why` set when it cannot be sized.
  std::optional<std::vector<std::string>> array_elements(xmlNode* node, std::string& why) const {
    std::vector<std::size_t> dims;
    for (xmlNode* d = node->children; d != nullptr; d = d->next) {
      if (!is(d, "Dimension")) continue;
      std::uint64_t n = 0;
      if (attribute(d, "start")) {
        n = unsigned_attribute(d, "start");
      } else if (attribute(d, "valueReference")) {
        const auto it = structural_starts_.find(unsigned_attribute(d, "valueReference"));
        if (it == structural_starts_.end()) {
          why = "an array sized by value reference " + *attribute(d, "valueReference") +
                ", which names no structural parameter with a start value";
          return std::nullopt;
        }
        n = it->second;
      } else {
        fail(d, "<Dimension> needs a start or a valueReference");
      }
      dims.push_back(static_cast<std::size_t>(n));
    }
    std::size_t total = 1;
    for (const auto n : dims) {
      if (n == 0 || total > kMaxArrayElements / n) {
        why = n == 0 ? "an array with an empty dimension"
                     : "an array of more than " + std::to_string(kMaxArrayElements) + " elements";
        return std::nullopt;
      }
      total *= n;
    }
    std::vector<std::string> suffixes;
    suffixes.reserve(total);
    for (std::size_t flat = 0; flat < total; ++flat) {
      std::string index;
      std::size_t rest = flat;
      std::vector<std::size_t> at(dims.size());
      for (std::size_t k = dims.size(); k-- > 0;) {  // row-major: the last index fastest
        at[k] = rest % dims[k];
        rest /= dims[k];
      }
      for (std::size_t k = 0; k < dims.size(); ++k) index += (k == 0 ? "" : ",") + std::to_string(at[k] + 1);
      suffixes.push_back("[" + index + "]");
    }
    return suffixes;
  }

  void parse_variables3(xmlNode* vars, ParsedModel& m) {
    // Structural parameters first: an array's <Dimension> may name one declared later.
    for (xmlNode* node = vars->children; node != nullptr; node = node->next) {
      if (node->type != XML_ELEMENT_NODE || attribute(node, "causality") != std::optional<std::string>("structuralParameter")) {
        continue;
      }
      const std::string type(reinterpret_cast<const char*>(node->name));
      if (type.rfind("UInt", 0) != 0 && type.rfind("Int", 0) != 0) continue;  // only integers size arrays
      const auto start = attribute(node, "start");
      if (!start) continue;  // an array it sizes is left out as unsizable, with that reason
      const auto n = parse_unsigned(trim_xml_space(*start));
      if (!n) {
        fail(node, "structural parameter '" + attribute(node, "name").value_or("") + "': start '" + *start +
                       "' is not an unsigned integer (it sizes arrays)");
      }
      structural_starts_[unsigned_attribute(node, "valueReference")] = *n;
    }
    for (xmlNode* node = vars->children; node != nullptr; node = node->next) {
      if (node->type != XML_ELEMENT_NODE) continue;
      ParsedVariable v;
      v.name = required(node, "name");
      v.fmu_vr = unsigned_attribute(node, "valueReference");
      const auto causality_text = attribute(node, "causality").value_or("local");
      if (causality_text == "independent") {  // time: the master supplies it
        skipped_.insert(v.fmu_vr);
        continue;
      }
      const std::string type = reinterpret_cast<const char*>(node->name);
      // What gpmpc cannot drive yet is left out, and refused only where a scenario uses it.
      auto leave_out = [&](const std::string& why) {
        skipped_.insert(v.fmu_vr);
        if (causality_text != "local") m.unsupported.emplace_back(v.name, why);
      };
      std::optional<std::vector<std::string>> elements;
      if (child(node, "Dimension") != nullptr) {
        std::string why;
        elements = array_elements(node, why);
        if (!elements) {
          leave_out(why);
          continue;
        }
      }
      static const std::set<std::string, std::less<>> integers{"Int8",  "UInt8", "Int16", "UInt16", "Int32",
                                                               "UInt32", "Int64", "UInt64", "Enumeration"};
      if (type == "Float64" || type == "Float32") v.type = ValueType::real;
      else if (integers.count(type) != 0) v.type = ValueType::integer;
      else if (type == "Boolean") v.type = ValueType::boolean;
      else if (type == "String" || type == "Binary") v.type = ValueType::string;  // Binary: as hex text
      else {
        leave_out("of type " + type +
                  " (supported: Float32, Float64, Int8 to UInt64, Enumeration, Boolean, String, Binary)");
        continue;
      }
      v.fmi3_type = type;
      if (causality_text == "structuralParameter") {
        leave_out("a structural parameter");
        continue;
      }
      v.causality = causality(node, causality_text);
      v.variability = variability(node, attribute(node, "variability")
                                             .value_or(v.type == ValueType::real ? "continuous" : "discrete"));
      v.description = attribute(node, "description").value_or("");
      v.unit = attribute(node, "unit").value_or("");
      check_combination(node, v, 3);
      if (v.type == ValueType::string) {
        if (xmlNode* s = child(node, "Start")) v.start = attribute(s, "value");
      } else {
        v.start = attribute(node, "start");
      }
      if (!elements) {
        // <Alias> children (FMI 3.0 §2.4.7.5): other names for this value. They read
        // it; one that could be set would overwrite the original's value, so aliases of
        // inputs and parameters are left out with that reason.
        std::vector<ParsedVariable> aliases;
        for (xmlNode* a = node->children; a != nullptr; a = a->next) {
          if (!is(a, "Alias")) continue;
          ParsedVariable alias = v;
          alias.name = required(a, "name");
          alias.description = attribute(a, "description").value_or(v.description);
          alias.start.reset();
          alias.alias = true;
          aliases.push_back(std::move(alias));
        }
        const std::string original = v.name;
        add(node, m, std::move(v));
        for (auto& alias : aliases) {
          if (!alias_refused(m, alias, original)) add(node, m, std::move(alias));
        }
        continue;
      }
      // An array: its start is every element's value, row-major, blank-separated (one
      // value for all is also read; strings have one <Start> per element).
      std::vector<std::string> starts;
      if (v.type == ValueType::string) {
        for (xmlNode* st = node->children; st != nullptr; st = st->next) {
          if (is(st, "Start")) starts.push_back(attribute(st, "value").value_or(""));
        }
      } else if (v.start) {
        std::istringstream words(*v.start);
        for (std::string w; words >> w;) starts.push_back(w);
      }
      if (!starts.empty() && starts.size() != 1 && starts.size() != elements->size()) {
        fail(node, "array '" + v.name + "' has " + std::to_string(elements->size()) + " elements but " +
                       std::to_string(starts.size()) + " start values");
      }
      const std::string base = v.name;
      for (std::size_t e = 0; e < elements->size(); ++e) {
        ParsedVariable element = v;
        element.name = base + (*elements)[e];
        element.element = e;
        element.array_size = elements->size();
        if (!starts.empty()) element.start = starts[starts.size() == 1 ? 0 : e];
        add(node, m, std::move(element));
      }
    }
  }

  /// The variable a ModelStructure reference names (an index for FMI 2, a value
  /// reference for FMI 3); nullopt for a variable left out (time, unused local types).
  std::optional<std::size_t> resolve(xmlNode* node, ParsedModel& m, const std::string& token) const {
    char* end = nullptr;
    const unsigned long long k = std::strtoull(token.c_str(), &end, 10);
    if (token.empty() || *end != '\0') fail(node, "'" + token + "' is not a variable reference");
    if (skipped_.count(static_cast<std::size_t>(k)) != 0) return std::nullopt;
    if (m.version == 2) {
      const auto it = index2_to_variable_.find(static_cast<std::size_t>(k));
      if (it == index2_to_variable_.end()) fail(node, "index " + token + " names no ScalarVariable");
      return it->second;
    }
    for (const auto& [key, index] : by_vr_) {
      if (key.second == k) return index;
    }
    fail(node, "value reference " + token + " names no variable");
  }

  void parse_structure(xmlNode* structure, ParsedModel& m) {
    std::vector<xmlNode*> outputs;
    if (m.version == 2) {
      if (xmlNode* list = child(structure, "Outputs")) {
        for (xmlNode* u = list->children; u != nullptr; u = u->next) {
          if (is(u, "Unknown")) outputs.push_back(u);
        }
      }
    } else {
      for (xmlNode* u = structure->children; u != nullptr; u = u->next) {
        if (is(u, "Output")) outputs.push_back(u);
      }
    }
    std::vector<bool> listed(m.variables.size(), false);
    for (xmlNode* u : outputs) {
      const auto resolved = resolve(u, m, required(u, m.version == 2 ? "index" : "valueReference"));
      if (!resolved) continue;  // an output left out (see ParsedModel::unsupported)
      const auto first = *resolved;
      if (m.variables[first].causality != Causality::output) {
        fail(u, "'" + m.variables[first].name + "' is listed as an output but is not one");
      }
      std::vector<std::size_t> deps_of;
      const auto deps = attribute(u, "dependencies");
      if (!deps) {
        // Absent: the output may depend on every input.
        for (std::size_t k = 0; k < m.variables.size(); ++k) {
          if (m.variables[k].causality == Causality::input) deps_of.push_back(k);
        }
      } else {
        std::istringstream tokens(*deps);
        for (std::string t; tokens >> t;) {
          const auto k = resolve(u, m, t);
          if (!k || m.variables[*k].causality != Causality::input) continue;
          for (std::size_t e = 0; e < m.variables[*k].array_size; ++e) deps_of.push_back(*k + e);  // every element
        }
      }
      // An array output: the same dependencies for each element.
      for (std::size_t e = 0; e < m.variables[first].array_size; ++e) {
        listed[first + e] = true;
        m.variables[first + e].dependencies = deps_of;
      }
    }
    for (std::size_t k = 0; k < m.variables.size(); ++k) {
      if (m.variables[k].causality == Causality::output && !listed[k] && !m.variables[k].alias) {  // aliases: their original's
        fail(structure, "output '" + m.variables[k].name + "' is missing from the ModelStructure outputs");
      }
    }
  }

  std::string source_;
  std::size_t index2_ = 0;
  std::set<std::size_t> skipped_;  ///< FMI 2 indices / FMI 3 value references left out
  std::map<std::size_t, std::size_t> index2_to_variable_;
  std::map<std::pair<ValueType, std::uint32_t>, std::size_t> by_vr_;
  std::set<std::string> names_;
  std::map<std::uint32_t, std::uint64_t> structural_starts_;  ///< FMI 3 structural parameters' starts
  static constexpr std::size_t kMaxArrayElements = 100'000;
};

// --- the shared library ------------------------------------------------------------------

struct Library {
  void* handle = nullptr;
  std::string path;
  ~Library() {
    if (handle != nullptr) dlclose(handle);
  }
  template <class F>
  void load(F*& function, const char* name) {
    function = reinterpret_cast<F*>(dlsym(handle, name));
    if (function == nullptr) {
      throw Error(ErrorCode::fmi_error, path + ": the binary lacks the required function " + name);
    }
  }
  /// A function the master can do without (null when the binary lacks it).
  template <class F>
  void load_optional(F*& function, const char* name) {
    function = reinterpret_cast<F*>(dlsym(handle, name));
  }
};

/// Messages the FMU logged since the last call; the environment pointer of both APIs.
struct LogBuffer {
  std::vector<std::string> messages;
  void add(const char* category, const char* message) {
    if (messages.size() >= 32) messages.erase(messages.begin());
    messages.push_back(std::string("[") + (category != nullptr ? category : "") + "] " +
                       (message != nullptr ? message : ""));
  }
  std::string take() {
    std::string text;
    for (const auto& m : messages) text += (text.empty() ? "" : "; ") + m;
    messages.clear();
    return text.empty() ? "(no message logged)" : text;
  }
};

void fmi2_logger(fmi2ComponentEnvironment env, fmi2String, fmi2Status, fmi2String category, fmi2String message, ...) {
  if (env == nullptr || message == nullptr) return;
  va_list args;
  va_start(args, message);
  char buffer[2048];
  std::vsnprintf(buffer, sizeof buffer, message, args);
  va_end(args);
  static_cast<LogBuffer*>(env)->add(category, buffer);
}

void fmi3_logger(fmi3InstanceEnvironment env, fmi3Status, fmi3String category, fmi3String message) {
  if (env != nullptr) static_cast<LogBuffer*>(env)->add(category, message);
}

const char* status_name(int version, int status) {
  static const char* const names2[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"};
  static const char* const names3[] = {"fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal"};
  if (status < 0 || status > (version == 2 ? 5 : 4)) return "an unknown status";
  return version == 2 ? names2[status] : names3[status];
}

/// "file:///..." for an absolute path, percent-encoding every byte outside
/// [A-Za-z0-9-._~/] (RFC 3986), as FMI 2's fmuResourceLocation requires.
std::string file_uri(const std::filesystem::path& path) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string uri = "file://";
  for (const unsigned char c : std::filesystem::absolute(path).string()) {
    if (std::isalnum(c) != 0 || c == '-' || c == '.' || c == '_' || c == '~' || c == '/') {
      uri += static_cast<char>(c);
    } else {
      uri += '%';
      uri += kHex[c >> 4];
      uri += kHex[c & 15];
    }
  }
  return uri;
}

/// The calls the component needs, for either FMI version.
class Driver {
 public:
  virtual ~Driver() = default;
  virtual int enter_initialization(double start, std::optional<double> stop, std::optional<double> tolerance) = 0;
  virtual int exit_initialization() = 0;
  /// The step's status; `end` is set when the FMU asks to end the simulation
  /// (fmi2Discard with fmi2Terminated, or fmi3DoStep's terminateSimulation), with the
  /// time it reached.
  struct EndRequest {
    bool requested = false;
    double reached = 0;  ///< [s] the FMU's last successful time
  };
  virtual int do_step(double t, double h, EndRequest& end) = 0;
  virtual int terminate() = 0;
  /// `n` values for the value references `vr` (more than vr.size() when an FMI 3
  /// array is among them: all its elements, in order).
  virtual int set_reals(const std::vector<std::uint32_t>& vr, const double* v, std::size_t n) = 0;
  virtual int get_reals(const std::vector<std::uint32_t>& vr, double* v, std::size_t n) = 0;
  virtual int set_integers(const std::vector<std::uint32_t>& vr, const std::int32_t* v, std::size_t n) = 0;
  virtual int get_integers(const std::vector<std::uint32_t>& vr, std::int32_t* v, std::size_t n) = 0;
  /// Booleans move between the component's storage and the version's own boolean
  /// type (int / bool) through a buffer of the driver's.
  virtual int set_booleans(const std::vector<std::uint32_t>& vr, const std::vector<bool*>& from) = 0;
  virtual int get_booleans(const std::vector<std::uint32_t>& vr, const std::vector<bool*>& to) = 0;
  virtual int set_strings(const std::vector<std::uint32_t>& vr, const std::vector<const char*>& v) = 0;
  virtual int get_strings(const std::vector<std::uint32_t>& vr, std::vector<const char*>& v) = 0;
};

class Fmi2Driver final : public Driver {
 public:
  Fmi2Driver(Library& lib, const ParsedModel& m, const std::string& instance, const std::filesystem::path& resources,
             LogBuffer* log) {
    lib.load(instantiate_, "fmi2Instantiate");
    lib.load(free_, "fmi2FreeInstance");
    lib.load(setup_, "fmi2SetupExperiment");
    lib.load(enter_, "fmi2EnterInitializationMode");
    lib.load(exit_, "fmi2ExitInitializationMode");
    lib.load(step_, "fmi2DoStep");
    lib.load(terminate_, "fmi2Terminate");
    lib.load_optional(boolean_status_, "fmi2GetBooleanStatus");
    lib.load_optional(real_status_, "fmi2GetRealStatus");
    lib.load(set_real_, "fmi2SetReal");
    lib.load(get_real_, "fmi2GetReal");
    lib.load(set_integer_, "fmi2SetInteger");
    lib.load(get_integer_, "fmi2GetInteger");
    lib.load(set_boolean_, "fmi2SetBoolean");
    lib.load(get_boolean_, "fmi2GetBoolean");
    lib.load(set_string_, "fmi2SetString");
    lib.load(get_string_, "fmi2GetString");
    callbacks_ = {&fmi2_logger, &std::calloc, &std::free, nullptr, log};
    const std::string uri = file_uri(resources);
    c_ = instantiate_(instance.c_str(), fmi2CoSimulation, m.token.c_str(), uri.c_str(), &callbacks_, fmi2False,
                      fmi2False);
    if (c_ == nullptr) {
      throw Error(ErrorCode::fmi_error, lib.path + ": fmi2Instantiate returned NULL: " + log->take());
    }
  }
  ~Fmi2Driver() override { free_(c_); }
  int enter_initialization(double start, std::optional<double> stop, std::optional<double> tolerance) override {
    const int s = setup_(c_, tolerance ? fmi2True : fmi2False, tolerance.value_or(0), start,
                         stop ? fmi2True : fmi2False, stop.value_or(0));
    return s >= fmi2Discard ? s : std::max(s, static_cast<int>(enter_(c_)));
  }
  int exit_initialization() override { return exit_(c_); }
  int do_step(double t, double h, EndRequest& end) override {
    const int status = step_(c_, t, h, fmi2True);
    // FMI 2.0.1 §4.2.3: after fmi2Discard, fmi2Terminated says whether the slave wants
    // the simulation to end, and fmi2LastSuccessfulTime how far it got.
    fmi2Boolean terminated = fmi2False;
    if (status == fmi2Discard && boolean_status_ != nullptr &&
        boolean_status_(c_, fmi2Terminated, &terminated) == fmi2OK && terminated != fmi2False) {
      end.requested = true;
      end.reached = t;
      fmi2Real last = t;
      if (real_status_ != nullptr && real_status_(c_, fmi2LastSuccessfulTime, &last) == fmi2OK) end.reached = last;
    }
    return status;
  }
  int terminate() override { return terminate_(c_); }
  int set_reals(const std::vector<std::uint32_t>& vr, const double* v, std::size_t /*n: vr.size() in FMI 2*/) override {
    return set_real_(c_, vr.data(), vr.size(), v);
  }
  int get_reals(const std::vector<std::uint32_t>& vr, double* v, std::size_t /*n: vr.size() in FMI 2*/) override { return get_real_(c_, vr.data(), vr.size(), v); }
  int set_integers(const std::vector<std::uint32_t>& vr, const std::int32_t* v, std::size_t /*n: vr.size() in FMI 2*/) override {
    return set_integer_(c_, vr.data(), vr.size(), v);
  }
  int get_integers(const std::vector<std::uint32_t>& vr, std::int32_t* v, std::size_t /*n: vr.size() in FMI 2*/) override {
    return get_integer_(c_, vr.data(), vr.size(), v);
  }
  int set_booleans(const std::vector<std::uint32_t>& vr, const std::vector<bool*>& from) override {
    booleans_.resize(from.size());
    for (std::size_t k = 0; k < from.size(); ++k) booleans_[k] = *from[k] ? fmi2True : fmi2False;
    return set_boolean_(c_, vr.data(), vr.size(), booleans_.data());
  }
  int get_booleans(const std::vector<std::uint32_t>& vr, const std::vector<bool*>& to) override {
    booleans_.assign(to.size(), fmi2False);
    const int s = get_boolean_(c_, vr.data(), vr.size(), booleans_.data());
    for (std::size_t k = 0; k < to.size(); ++k) *to[k] = booleans_[k] != fmi2False;
    return s;
  }
  int set_strings(const std::vector<std::uint32_t>& vr, const std::vector<const char*>& v) override {
    return set_string_(c_, vr.data(), vr.size(), v.data());
  }
  int get_strings(const std::vector<std::uint32_t>& vr, std::vector<const char*>& v) override {
    return get_string_(c_, vr.data(), vr.size(), v.data());
  }

 private:
  fmi2CallbackFunctions callbacks_{};
  fmi2Component c_ = nullptr;
  std::vector<fmi2Boolean> booleans_;
  decltype(&fmi2Instantiate) instantiate_ = nullptr;
  decltype(&fmi2FreeInstance) free_ = nullptr;
  decltype(&fmi2SetupExperiment) setup_ = nullptr;
  decltype(&fmi2EnterInitializationMode) enter_ = nullptr;
  decltype(&fmi2ExitInitializationMode) exit_ = nullptr;
  decltype(&fmi2DoStep) step_ = nullptr;
  decltype(&fmi2Terminate) terminate_ = nullptr;
  decltype(&fmi2GetBooleanStatus) boolean_status_ = nullptr;
  decltype(&fmi2GetRealStatus) real_status_ = nullptr;
  decltype(&fmi2SetReal) set_real_ = nullptr;
  decltype(&fmi2GetReal) get_real_ = nullptr;
  decltype(&fmi2SetInteger) set_integer_ = nullptr;
  decltype(&fmi2GetInteger) get_integer_ = nullptr;
  decltype(&fmi2SetBoolean) set_boolean_ = nullptr;
  decltype(&fmi2GetBoolean) get_boolean_ = nullptr;
  decltype(&fmi2SetString) set_string_ = nullptr;
  decltype(&fmi2GetString) get_string_ = nullptr;
};

/// The FMI 3 integer and float types beside Float64 and Int32, and how their values map
/// to the master's Real (double) and Integer (int32).
enum class Fmi3Kind { float64, float32, int8, uint8, int16, uint16, int32, uint32, int64, uint64 };

Fmi3Kind fmi3_kind(std::string_view type) {
  if (type == "Float32") return Fmi3Kind::float32;
  if (type == "Int8") return Fmi3Kind::int8;
  if (type == "UInt8") return Fmi3Kind::uint8;
  if (type == "Int16") return Fmi3Kind::int16;
  if (type == "UInt16") return Fmi3Kind::uint16;
  if (type == "UInt32") return Fmi3Kind::uint32;
  if (type == "Int64" || type == "Enumeration") return Fmi3Kind::int64;  // FMI 3.0 2.4.7.3: Int64 accessors
  if (type == "UInt64") return Fmi3Kind::uint64;
  if (type == "Int32") return Fmi3Kind::int32;
  return Fmi3Kind::float64;
}

/// The values of a mixed transfer that go by the plain accessor in one call: their
/// value references, their values and where each value sits in the whole transfer.
template <class V>
struct PlainGroup {
  std::vector<std::uint32_t> vr;
  std::vector<V> values;
  std::vector<std::size_t> at;
  void clear() {  // keeps the capacity: a driver reuses one group per transfer
    vr.clear();
    values.clear();
    at.clear();
  }
  void add(std::uint32_t r, const V* all, std::size_t first, std::size_t count) {
    vr.push_back(r);
    for (std::size_t e = 0; e < count; ++e) {
      values.push_back(all[first + e]);
      at.push_back(first + e);
    }
  }
  void scatter(V* all) const {
    for (std::size_t j = 0; j < at.size(); ++j) all[at[j]] = values[j];
  }
};

class Fmi3Driver final : public Driver {
 public:
  Fmi3Driver(Library& lib, const ParsedModel& m, const std::string& instance, const std::filesystem::path& resources,
             LogBuffer* log)
      : instance_(instance) {
    for (const auto& v : m.variables) {
      if (v.element != 0) continue;
      const auto kind = fmi3_kind(v.fmi3_type);
      if (v.array_size > 1) counts_[v.fmu_vr] = v.array_size;
      if (v.fmi3_type == "Binary") {
        auto& names = binary_[v.fmu_vr];
        for (std::size_t e = 0; e < v.array_size; ++e) names.push_back(m.variables[&v - m.variables.data() + e].name);
      }
      if (kind != Fmi3Kind::float64 && kind != Fmi3Kind::int32) {
        Typed t{kind, v.fmi3_type, {}};
        for (std::size_t e = 0; e < v.array_size; ++e) t.names.push_back(m.variables[&v - m.variables.data() + e].name);
        typed_[v.fmu_vr] = std::move(t);
      }
    }
#define GPMPC_LOAD_TYPED(Name, Type) \
  lib.load(get_##Name##_, "fmi3Get" #Name); \
  lib.load(set_##Name##_, "fmi3Set" #Name);
    if (!typed_.empty()) {
      GPMPC_LOAD_TYPED(Float32, fmi3Float32)
      GPMPC_LOAD_TYPED(Int8, fmi3Int8)
      GPMPC_LOAD_TYPED(UInt8, fmi3UInt8)
      GPMPC_LOAD_TYPED(Int16, fmi3Int16)
      GPMPC_LOAD_TYPED(UInt16, fmi3UInt16)
      GPMPC_LOAD_TYPED(UInt32, fmi3UInt32)
      GPMPC_LOAD_TYPED(Int64, fmi3Int64)
      GPMPC_LOAD_TYPED(UInt64, fmi3UInt64)
    }
#undef GPMPC_LOAD_TYPED
    if (!binary_.empty()) {
      lib.load(get_binary_, "fmi3GetBinary");
      lib.load(set_binary_, "fmi3SetBinary");
    }
    lib.load(instantiate_, "fmi3InstantiateCoSimulation");
    lib.load(free_, "fmi3FreeInstance");
    lib.load(enter_, "fmi3EnterInitializationMode");
    lib.load(exit_, "fmi3ExitInitializationMode");
    lib.load(step_, "fmi3DoStep");
    lib.load(terminate_, "fmi3Terminate");
    lib.load(set_real_, "fmi3SetFloat64");
    lib.load(get_real_, "fmi3GetFloat64");
    lib.load(set_integer_, "fmi3SetInt32");
    lib.load(get_integer_, "fmi3GetInt32");
    lib.load(set_boolean_, "fmi3SetBoolean");
    lib.load(get_boolean_, "fmi3GetBoolean");
    lib.load(set_string_, "fmi3SetString");
    lib.load(get_string_, "fmi3GetString");
    const std::string path = resources.string() + "/";
    c_ = instantiate_(instance.c_str(), m.token.c_str(), path.c_str(), false, false, false, false, nullptr, 0, log,
                      &fmi3_logger, nullptr);
    if (c_ == nullptr) {
      throw Error(ErrorCode::fmi_error, lib.path + ": fmi3InstantiateCoSimulation returned NULL: " + log->take());
    }
  }
  ~Fmi3Driver() override { free_(c_); }
  int enter_initialization(double start, std::optional<double> stop, std::optional<double> tolerance) override {
    return enter_(c_, tolerance.has_value(), tolerance.value_or(0), start, stop.has_value(), stop.value_or(0));
  }
  int exit_initialization() override { return exit_(c_); }
  int do_step(double t, double h, EndRequest& end) override {
    fmi3Boolean event = false, terminate = false, early = false;
    fmi3Float64 last = 0;
    const int status = step_(c_, t, h, true, &event, &terminate, &early, &last);
    if (terminate) {
      end.requested = true;
      end.reached = early ? last : t + h;  // without an early return the step reached t + h
    }
    return status;
  }
  int terminate() override { return terminate_(c_); }
  int set_reals(const std::vector<std::uint32_t>& vr, const double* v, std::size_t n) override {
    if (typed_.empty()) return set_real_(c_, vr.data(), vr.size(), v, n);
    return typed_transfer<double>(vr, const_cast<double*>(v), true);
  }
  int get_reals(const std::vector<std::uint32_t>& vr, double* v, std::size_t n) override {
    if (typed_.empty()) return get_real_(c_, vr.data(), vr.size(), v, n);
    return typed_transfer<double>(vr, v, false);
  }
  int set_integers(const std::vector<std::uint32_t>& vr, const std::int32_t* v, std::size_t n) override {
    if (typed_.empty()) return set_integer_(c_, vr.data(), vr.size(), v, n);
    return typed_transfer<std::int32_t>(vr, const_cast<std::int32_t*>(v), true);
  }
  int get_integers(const std::vector<std::uint32_t>& vr, std::int32_t* v, std::size_t n) override {
    if (typed_.empty()) return get_integer_(c_, vr.data(), vr.size(), v, n);
    return typed_transfer<std::int32_t>(vr, v, false);
  }
  int set_booleans(const std::vector<std::uint32_t>& vr, const std::vector<bool*>& from) override {
    bool* b = buffer(from.size());
    for (std::size_t k = 0; k < from.size(); ++k) b[k] = *from[k];
    return set_boolean_(c_, vr.data(), vr.size(), b, from.size());
  }
  int get_booleans(const std::vector<std::uint32_t>& vr, const std::vector<bool*>& to) override {
    bool* b = buffer(to.size());
    const int s = get_boolean_(c_, vr.data(), vr.size(), b, to.size());
    for (std::size_t k = 0; k < to.size(); ++k) *to[k] = b[k];
    return s;
  }
  int set_strings(const std::vector<std::uint32_t>& vr, const std::vector<const char*>& v) override {
    if (binary_.empty()) return set_string_(c_, vr.data(), vr.size(), v.data(), v.size());
    return strings_and_binaries(vr, const_cast<std::vector<const char*>&>(v), true);
  }
  int get_strings(const std::vector<std::uint32_t>& vr, std::vector<const char*>& v) override {
    if (binary_.empty()) return get_string_(c_, vr.data(), vr.size(), v.data(), v.size());
    return strings_and_binaries(vr, v, false);
  }

 private:
  /// n zero-initialised bools (std::vector<bool> has no array to hand over).
  bool* buffer(std::size_t n) {
    if (n > capacity_) {
      booleans_.reset(new bool[n]);
      capacity_ = n;
    }
    std::fill_n(booleans_.get(), n, false);
    return booleans_.get();
  }

  struct Typed {
    Fmi3Kind kind;
    std::string type;
    std::vector<std::string> names;  ///< the variable's, or each array element's
  };

  /// A value outside the range of the type it goes to: an error naming the variable
  /// (element `e`), the value and the range.
  [[noreturn]] void out_of_range(const Typed& t, std::size_t e, const std::string& value, bool to_fmu,
                                 const std::string& range) const {
    throw VariableError(ErrorCode::fmi_error, t.names[e],
                        instance_ + "." + t.names[e] + ": " + value +
                            (to_fmu ? " does not fit the FMU's " + t.type + " variable (" + range + ")"
                                    : " from the FMU's " + t.type + " variable does not fit gpmpc's Integer (" +
                                          range + ")"));
  }

  /// The `count` values of FMI type T at vr (a scalar, or an array's elements), to or
  /// from the master's M (double or int32).
  template <class T, class M, class Get, class Set>
  int block(Get get, Set set, std::uint32_t vr, M* values, std::size_t count, bool to_fmu, const Typed& t) {
    if constexpr (std::is_floating_point_v<T> != std::is_floating_point_v<M>) {
      // A float variable among the integers, or the reverse: the parser never groups so.
      throw Error(ErrorCode::fmi_error, instance_ + "." + t.names[0] + ": internal error: a " + t.type +
                                            " variable in the wrong transfer group");
    } else {
      auto& x = std::get<std::vector<T>>(typed_scratch_);  // reused: no allocation per step
      x.resize(count);
      if (to_fmu) {
        for (std::size_t e = 0; e < count; ++e) {
          const M value = values[e];
          if constexpr (std::is_floating_point_v<T>) {
            if (std::isfinite(value) && std::abs(value) > static_cast<double>(std::numeric_limits<T>::max())) {
              out_of_range(t, e, format_real(value), true, "|x| <= 3.4028235e38");
            }
          } else if (!std::in_range<T>(value)) {
            out_of_range(t, e, std::to_string(value), true,
                         std::to_string(+std::numeric_limits<T>::min()) + ".." +
                             std::to_string(+std::numeric_limits<T>::max()));
          }
          x[e] = static_cast<T>(value);  // Float32: rounded to nearest
        }
        return set(c_, &vr, 1, x.data(), count);
      }
      const int status = get(c_, &vr, 1, x.data(), count);
      for (std::size_t e = 0; e < count; ++e) {
        if constexpr (!std::is_floating_point_v<T>) {
          if (!std::in_range<M>(x[e])) out_of_range(t, e, std::to_string(x[e]), false, "-2147483648..2147483647");
        }
        values[e] = static_cast<M>(x[e]);
      }
      return status;
    }
  }

  /// Values of mixed FMI 3 types, in the master's M: each typed variable by its own
  /// accessor, the rest (Float64 / Int32) in one call.
  template <class M>
  int typed_transfer(const std::vector<std::uint32_t>& vr, M* values, bool to_fmu) {
    auto& plain = std::get<PlainGroup<M>>(plain_scratch_);
    plain.clear();
    int worst = 0;
    std::size_t at = 0;  // the first value of vr[k]
    for (std::size_t k = 0; k < vr.size(); at += count_of(vr[k]), ++k) {
      const std::size_t count = count_of(vr[k]);
      const auto it = typed_.find(vr[k]);
      if (it == typed_.end()) {
        plain.add(vr[k], values, at, count);
        continue;
      }
      const Typed& t = it->second;
      int s = 0;
      switch (t.kind) {
#define GPMPC_TYPED_CASE(kind, Name, Type) \
  case Fmi3Kind::kind: s = block<Type>(get_##Name##_, set_##Name##_, vr[k], values + at, count, to_fmu, t); break;
        GPMPC_TYPED_CASE(float32, Float32, fmi3Float32)
        GPMPC_TYPED_CASE(int8, Int8, fmi3Int8)
        GPMPC_TYPED_CASE(uint8, UInt8, fmi3UInt8)
        GPMPC_TYPED_CASE(int16, Int16, fmi3Int16)
        GPMPC_TYPED_CASE(uint16, UInt16, fmi3UInt16)
        GPMPC_TYPED_CASE(uint32, UInt32, fmi3UInt32)
        GPMPC_TYPED_CASE(int64, Int64, fmi3Int64)
        GPMPC_TYPED_CASE(uint64, UInt64, fmi3UInt64)
#undef GPMPC_TYPED_CASE
        case Fmi3Kind::float64:
        case Fmi3Kind::int32: break;
      }
      worst = std::max(worst, s);
    }
    if (!plain.vr.empty()) {
      auto& p = plain;
      int s = 0;
      if constexpr (std::is_same_v<M, double>) {
        s = to_fmu ? set_real_(c_, p.vr.data(), p.vr.size(), p.values.data(), p.values.size())
                   : get_real_(c_, p.vr.data(), p.vr.size(), p.values.data(), p.values.size());
      } else {
        s = to_fmu ? set_integer_(c_, p.vr.data(), p.vr.size(), p.values.data(), p.values.size())
                   : get_integer_(c_, p.vr.data(), p.vr.size(), p.values.data(), p.values.size());
      }
      if (!to_fmu) p.scatter(values);
      worst = std::max(worst, s);
    }
    return worst;
  }

  /// Strings as they are, Binary values as hex text ("" is no bytes): each Binary
  /// variable by its own accessor, every String in one call.
  int strings_and_binaries(const std::vector<std::uint32_t>& vr, std::vector<const char*>& v, bool to_fmu) {
    static constexpr char kHex[] = "0123456789abcdef";
    auto& plain = string_scratch_;
    plain.clear();
    int worst = 0;
    std::size_t at = 0;
    hex_.resize(v.size());
    for (std::size_t k = 0; k < vr.size(); at += count_of(vr[k]), ++k) {
      const std::size_t count = count_of(vr[k]);
      const auto it = binary_.find(vr[k]);
      if (it == binary_.end()) {
        plain.add(vr[k], v.data(), at, count);
        continue;
      }
      auto& bytes = binary_bytes_;  // reused, as the typed buffers are
      if (bytes.size() < count) bytes.resize(count);
      for (std::size_t e = 0; e < count; ++e) bytes[e].clear();
      auto& pointers = binary_pointers_;
      auto& sizes = binary_sizes_;
      pointers.assign(count, nullptr);
      sizes.assign(count, 0);
      if (to_fmu) {
        for (std::size_t e = 0; e < count; ++e) {
          const std::string_view text = v[at + e] != nullptr ? v[at + e] : "";
          auto nibble = [](char c) {
            return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
          };
          bool ok = text.size() % 2 == 0;
          for (std::size_t i = 0; ok && i < text.size(); i += 2) {
            const int hi = nibble(text[i]), lo = nibble(text[i + 1]);
            ok = hi >= 0 && lo >= 0;
            if (ok) bytes[e].push_back(static_cast<fmi3Byte>(hi * 16 + lo));
          }
          if (!ok) {
            throw VariableError(ErrorCode::fmi_error, it->second[e], instance_ + "." + it->second[e] + ": '" + std::string(text.substr(0, 40)) +
                                                  "' is not hex text, which the FMU's Binary variable is set from "
                                                  "(two hex digits per byte)");
          }
          pointers[e] = bytes[e].data();
          sizes[e] = bytes[e].size();
        }
        worst = std::max(worst, static_cast<int>(set_binary_(c_, &vr[k], 1, sizes.data(), pointers.data(), count)));
      } else {
        worst = std::max(worst, static_cast<int>(get_binary_(c_, &vr[k], 1, sizes.data(), pointers.data(), count)));
        for (std::size_t e = 0; e < count; ++e) {
          std::string& text = hex_[at + e];
          text.clear();
          for (std::size_t i = 0; pointers[e] != nullptr && i < sizes[e]; ++i) {
            text += kHex[pointers[e][i] >> 4];
            text += kHex[pointers[e][i] & 15];
          }
          v[at + e] = text.c_str();
        }
      }
    }
    if (!plain.vr.empty()) {
      const int s = to_fmu ? set_string_(c_, plain.vr.data(), plain.vr.size(), plain.values.data(), plain.values.size())
                           : get_string_(c_, plain.vr.data(), plain.vr.size(), plain.values.data(), plain.values.size());
      if (!to_fmu) plain.scatter(v.data());
      worst = std::max(worst, s);
    }
    return worst;
  }

  [[nodiscard]] std::size_t count_of(std::uint32_t vr) const {
    const auto it = counts_.find(vr);
    return it == counts_.end() ? 1 : it->second;
  }

  std::string instance_;
  std::map<std::uint32_t, Typed> typed_;
  std::map<std::uint32_t, std::size_t> counts_;  ///< arrays' element counts (absent: 1)
  std::map<std::uint32_t, std::vector<std::string>> binary_;  ///< Binary variables' (elements') names
  std::vector<std::string> hex_;  ///< the last Binary values got, as hex text (pointed to)
  /// Buffers the mixed-type, String and Binary transfers reuse from step to step (one
  /// instance is never stepped from two threads at once).
  std::tuple<std::vector<fmi3Float32>, std::vector<fmi3Int8>, std::vector<fmi3UInt8>, std::vector<fmi3Int16>,
             std::vector<fmi3UInt16>, std::vector<fmi3UInt32>, std::vector<fmi3Int64>, std::vector<fmi3UInt64>>
      typed_scratch_;
  std::tuple<PlainGroup<double>, PlainGroup<std::int32_t>> plain_scratch_;
  PlainGroup<const char*> string_scratch_;
  std::vector<std::vector<fmi3Byte>> binary_bytes_;
  std::vector<const fmi3Byte*> binary_pointers_;
  std::vector<std::size_t> binary_sizes_;
  decltype(&fmi3GetBinary) get_binary_ = nullptr;
  decltype(&fmi3SetBinary) set_binary_ = nullptr;
#define GPMPC_TYPED_MEMBERS(Name, Type)                \
  decltype(&fmi3Get##Name) get_##Name##_ = nullptr; \
  decltype(&fmi3Set##Name) set_##Name##_ = nullptr;
  GPMPC_TYPED_MEMBERS(Float32, fmi3Float32)
  GPMPC_TYPED_MEMBERS(Int8, fmi3Int8)
  GPMPC_TYPED_MEMBERS(UInt8, fmi3UInt8)
  GPMPC_TYPED_MEMBERS(Int16, fmi3Int16)
  GPMPC_TYPED_MEMBERS(UInt16, fmi3UInt16)
  GPMPC_TYPED_MEMBERS(UInt32, fmi3UInt32)
  GPMPC_TYPED_MEMBERS(Int64, fmi3Int64)
  GPMPC_TYPED_MEMBERS(UInt64, fmi3UInt64)
#undef GPMPC_TYPED_MEMBERS
  fmi3Instance c_ = nullptr;
  std::unique_ptr<bool[]> booleans_;
  std::size_t capacity_ = 0;
  decltype(&fmi3InstantiateCoSimulation) instantiate_ = nullptr;
  decltype(&fmi3FreeInstance) free_ = nullptr;
  decltype(&fmi3EnterInitializationMode) enter_ = nullptr;
  decltype(&fmi3ExitInitializationMode) exit_ = nullptr;
  decltype(&fmi3DoStep) step_ = nullptr;
  decltype(&fmi3Terminate) terminate_ = nullptr;
  decltype(&fmi3SetFloat64) set_real_ = nullptr;
  decltype(&fmi3GetFloat64) get_real_ = nullptr;
  decltype(&fmi3SetInt32) set_integer_ = nullptr;
  decltype(&fmi3GetInt32) get_integer_ = nullptr;
  decltype(&fmi3SetBoolean) set_boolean_ = nullptr;
  decltype(&fmi3GetBoolean) get_boolean_ = nullptr;
  decltype(&fmi3SetString) set_string_ = nullptr;
  decltype(&fmi3GetString) get_string_ = nullptr;
};

// --- the component -----------------------------------------------------------------------

/// Value transfers of one direction, grouped by type, with member storage.
struct Transfer {
  std::vector<std::uint32_t> real_vr, integer_vr, boolean_vr, string_vr;
  std::vector<double*> reals;
  std::vector<std::int32_t*> integers;
  std::vector<bool*> booleans;
  std::vector<std::string*> strings;
};

class FmuComponent final : public Component {
 public:
  FmuComponent(const std::filesystem::path& fmu, const std::string& instance_name)
      : Component(instance_name), fmu_name_(fmu.string()), directory_("gpmpc-fmu-") {
    unpack_archive(fmu, directory_.path());
    const auto md_path = directory_.path() / "modelDescription.xml";
    std::error_code md_error;
    if (!std::filesystem::exists(md_path, md_error)) {
      throw Error(ErrorCode::fmi_error, fmu_name_ + ": the archive has no modelDescription.xml at its root");
    }
    // Read in one piece, at its size: a stream copy would regrow and copy it twice.
    model_ = ModelParser(fmu_name_ + ": modelDescription.xml")
                 .parse(read_input_file(md_path, fmu_name_ + ": modelDescription.xml", kMaxModelBytes, ErrorCode::fmi_error));
    type_name_ = "fmu:" + model_.model_identifier;
    declare_variables();

    const std::string platform = model_.version == 2 ? "linux64" : "x86_64-linux";
    const auto relative = std::filesystem::path("binaries") / platform / (model_.model_identifier + ".so");
    library_.path = fmu_name_ + ": " + relative.string();
    if (!std::filesystem::is_regular_file(directory_.path() / relative)) {
      std::string found;
      std::error_code ec;
      for (auto it = std::filesystem::recursive_directory_iterator(directory_.path() / "binaries", ec);
           !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
        if (it->is_regular_file()) {
          found += (found.empty() ? "" : ", ") + std::filesystem::relative(it->path(), directory_.path()).string();
        }
      }
      throw Error(ErrorCode::fmi_error, fmu_name_ + ": no binary for this platform (expected " + relative.string() +
                                            "; the FMU has " + (found.empty() ? "no binaries" : found) + ")");
    }
    library_.handle = dlopen((directory_.path() / relative).c_str(), RTLD_NOW | RTLD_LOCAL);
    if (library_.handle == nullptr) {
      const char* why = dlerror();
      throw Error(ErrorCode::fmi_error, library_.path + ": cannot load (" + (why != nullptr ? why : "?") + ")");
    }
    const auto resources = directory_.path() / "resources";
    set_resource_directory(resources);
    if (model_.version == 2) {
      driver_ = std::make_unique<Fmi2Driver>(library_, model_, instance_name, resources, &log_);
    } else {
      driver_ = std::make_unique<Fmi3Driver>(library_, model_, instance_name, resources, &log_);
    }
  }

  ~FmuComponent() override { driver_.reset(); }  // free the instance before dlclose and the directory

  [[nodiscard]] std::string_view type_name() const override { return type_name_; }
  [[nodiscard]] std::string missing_variable_hint(std::string_view name) const override {
    for (const auto& [variable, why] : model_.unsupported) {
      if (variable == name) return "the FMU has it, but it is " + why + ", which gpmpc cannot connect or record yet";
    }
    return {};
  }
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> unsupported_variables() const override {
    return model_.unsupported;
  }
  [[nodiscard]] std::vector<Statistic> statistics() const override {
    return {{"fmu_warnings", static_cast<double>(warnings_)}};
  }
  [[nodiscard]] std::optional<EndOfSimulation> end_of_simulation() const override { return end_request_; }

 protected:
  void on_enter_initialization() override {
    // Parameters and inputs before initialisation mode, then the initial outputs.
    push(parameters_);
    push(inputs_);
    check(driver_->enter_initialization(start_time(), stop_time(), tolerance()), "fmi2SetupExperiment/fmi2EnterInitializationMode", "fmi3EnterInitializationMode");
    pull(outputs_);
  }
  void on_exit_initialization() override {
    push(inputs_);
    check(driver_->exit_initialization(), "fmi2ExitInitializationMode", "fmi3ExitInitializationMode");
    pull(outputs_);
  }
  void on_do_step(double t, double h) override {
    push(inputs_);
    Driver::EndRequest end;
    const int status = driver_->do_step(t, h, end);
    if (end.requested) {
      // The FMU ends the simulation. The step counts as done when it reached t + h
      // (within 1e-9 of the step, the round-off of the FMU's own time keeping).
      end_request_ = EndOfSimulation{end.reached >= t + h - 1e-9 * h, end.reached};
      if (status != 2 /* fmi2Discard: the way FMI 2 asks */) check(status, "fmi2DoStep", "fmi3DoStep");
      if (end_request_->step_completed) pull(outputs_);
      return;
    }
    check(status, "fmi2DoStep", "fmi3DoStep");
    pull(outputs_);
  }
  void on_terminate() override { check(driver_->terminate(), "fmi2Terminate", "fmi3Terminate"); }

 private:
  void declare_variables() {
    // Storage is sized before declare() binds pointers into it.
    reals_.resize(model_.variables.size());
    integers_.resize(model_.variables.size());
    booleans_.resize(model_.variables.size());
    strings_.resize(model_.variables.size());
    for (std::size_t k = 0; k < model_.variables.size(); ++k) {
      const auto& v = model_.variables[k];
      auto bad_start = [&] {
        return Error(ErrorCode::fmi_error, fmu_name_ + ": modelDescription.xml: variable '" + v.name + "': start '" +
                                               v.start.value_or("") + "' is not a " + std::string(to_string(v.type)));
      };
      Transfer* transfer = v.causality == Causality::parameter ? &parameters_
                           : v.causality == Causality::input   ? &inputs_
                                                               : &outputs_;
      switch (v.type) {
        case ValueType::real: {
          if (v.start) {
            const auto value = parse_value(ValueType::real, *v.start);
            if (!value) throw bad_start();
            reals_[k] = std::get<double>(*value);
          }
          declare(v.name, &reals_[k], v.causality, v.variability, v.unit, v.description);
          if (v.element == 0) transfer->real_vr.push_back(v.fmu_vr);
          transfer->reals.push_back(&reals_[k]);
          break;
        }
        case ValueType::integer: {
          if (v.start) {
            const auto value = parse_value(ValueType::integer, *v.start);
            if (!value) throw bad_start();
            integers_[k] = std::get<std::int32_t>(*value);
          }
          declare(v.name, &integers_[k], v.causality, v.variability, v.description);
          if (v.element == 0) transfer->integer_vr.push_back(v.fmu_vr);
          transfer->integers.push_back(&integers_[k]);
          break;
        }
        case ValueType::boolean: {
          if (v.start) {
            const auto value = parse_value(ValueType::boolean, *v.start);
            if (!value) throw bad_start();
            booleans_[k] = std::get<bool>(*value);
          }
          declare(v.name, &booleans_[k], v.causality, v.variability, v.description);
          if (v.element == 0) transfer->boolean_vr.push_back(v.fmu_vr);
          transfer->booleans.push_back(&booleans_[k]);
          break;
        }
        case ValueType::string: {
          strings_[k] = v.start.value_or("");
          declare(v.name, &strings_[k], v.causality, v.variability, v.description);
          if (v.element == 0) transfer->string_vr.push_back(v.fmu_vr);
          transfer->strings.push_back(&strings_[k]);
          break;
        }
      }
    }
    for (const auto& v : model_.variables) {
      if (v.causality != Causality::output || v.dependencies.empty()) continue;
      std::vector<std::string_view> inputs;
      for (const auto d : v.dependencies) inputs.push_back(model_.variables[d].name);
      declare_dependencies(v.name, inputs);
    }
    // Transfer buffers, sized once for the largest group.
    scratch_reals_.resize(std::max({outputs_.reals.size(), inputs_.reals.size(), parameters_.reals.size()}));
    scratch_integers_.resize(
        std::max({outputs_.integers.size(), inputs_.integers.size(), parameters_.integers.size()}));
  }

  void push(const Transfer& t) {
    if (!t.real_vr.empty()) {
      for (std::size_t k = 0; k < t.reals.size(); ++k) scratch_reals_[k] = *t.reals[k];
      check(driver_->set_reals(t.real_vr, scratch_reals_.data(), t.reals.size()), "fmi2SetReal", "fmi3SetFloat64");
    }
    if (!t.integer_vr.empty()) {
      for (std::size_t k = 0; k < t.integers.size(); ++k) scratch_integers_[k] = *t.integers[k];
      check(driver_->set_integers(t.integer_vr, scratch_integers_.data(), t.integers.size()), "fmi2SetInteger",
            "fmi3SetInt32");
    }
    if (!t.boolean_vr.empty()) {
      check(driver_->set_booleans(t.boolean_vr, t.booleans), "fmi2SetBoolean", "fmi3SetBoolean");
    }
    if (!t.string_vr.empty()) {
      scratch_strings_.resize(t.strings.size());
      for (std::size_t k = 0; k < t.strings.size(); ++k) scratch_strings_[k] = t.strings[k]->c_str();
      check(driver_->set_strings(t.string_vr, scratch_strings_), "fmi2SetString", "fmi3SetString");
    }
  }

  void pull(const Transfer& t) {
    if (!t.real_vr.empty()) {
      check(driver_->get_reals(t.real_vr, scratch_reals_.data(), t.reals.size()), "fmi2GetReal", "fmi3GetFloat64");
      for (std::size_t k = 0; k < t.reals.size(); ++k) *t.reals[k] = scratch_reals_[k];
    }
    if (!t.integer_vr.empty()) {
      check(driver_->get_integers(t.integer_vr, scratch_integers_.data(), t.integers.size()), "fmi2GetInteger",
            "fmi3GetInt32");
      for (std::size_t k = 0; k < t.integers.size(); ++k) *t.integers[k] = scratch_integers_[k];
    }
    if (!t.boolean_vr.empty()) {
      check(driver_->get_booleans(t.boolean_vr, t.booleans), "fmi2GetBoolean", "fmi3GetBoolean");
    }
    if (!t.string_vr.empty()) {
      scratch_strings_.assign(t.strings.size(), nullptr);
      check(driver_->get_strings(t.string_vr, scratch_strings_), "fmi2GetString", "fmi3GetString");
      for (std::size_t k = 0; k < t.strings.size(); ++k) {
        *t.strings[k] = scratch_strings_[k] != nullptr ? scratch_strings_[k] : "";
      }
    }
  }

  /// `fmi2_name`/`fmi3_name`: the function called, for the message.
  void check(int status, const char* fmi2_name, const char* fmi3_name) {
    if (status == 0) [[likely]] return;
    const std::string text = fmu_name_ + " (component '" + instance_name() + "'): " +
                             (model_.version == 2 ? fmi2_name : fmi3_name) + " at t = " + format_real(time()) +
                             " s returned " + status_name(model_.version, status) + ": " + log_.take();
    if (status == 1) {  // warning: report and go on
      ++warnings_;
      std::cerr << "warning: " << text << "\n";
      return;
    }
    throw Error(ErrorCode::fmi_error, text);
  }

  std::string fmu_name_;
  std::string type_name_;
  TemporaryDirectory directory_;
  ParsedModel model_;
  Library library_;
  LogBuffer log_;
  std::unique_ptr<Driver> driver_;
  std::vector<double> reals_;
  std::vector<std::int32_t> integers_;
  std::deque<bool> booleans_;
  std::vector<std::string> strings_;
  Transfer parameters_, inputs_, outputs_;
  std::vector<double> scratch_reals_;
  std::vector<std::int32_t> scratch_integers_;
  std::vector<const char*> scratch_strings_;
  std::int64_t warnings_ = 0;
  std::optional<EndOfSimulation> end_request_;
};

}  // namespace

std::size_t parse_model_description(std::string_view text, const std::string& source) {
  return ModelParser(source).parse(std::string(text)).variables.size();
}

std::unique_ptr<Component> load_fmu(const std::filesystem::path& fmu, const std::string& instance_name) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(fmu, ec)) {
    throw Error(ErrorCode::fmi_error, fmu.string() + ": no such FMU file");
  }
  return std::make_unique<FmuComponent>(fmu, instance_name);
}

}  // namespace gpmpc::fmi
