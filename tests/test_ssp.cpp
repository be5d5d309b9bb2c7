// SSP 1.0: export-ssp then run gives the native CSV byte for byte; the exported
// SystemStructure.ssd follows SSP 1.0's element order and required attributes (rules
// taken from the standard's text and written out here, independently of the writer);
// a hand-written SSD as another tool writes it runs; every unsupported feature gets one
// message with its file and line, exit code 1 and no CSV.

#include <gtest/gtest.h>
#include <libxml/parser.h>
#include <libxml/tree.h>

#include <cstdlib>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "cli_runner.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "fmu_test_support.hpp"

namespace gpmpc::test {
namespace {

std::string run_to(const std::filesystem::path& scenario, const std::filesystem::path& csv,
                   std::vector<std::string> extra = {}) {
  std::vector<std::string> args{"run", scenario.string(), "-o", csv.string(), "--quiet"};
  args.insert(args.end(), extra.begin(), extra.end());
  const auto r = cli(args);
  EXPECT_EQ(r.code, 0) << r.err;
  return read_text(csv);
}

std::filesystem::path export_ssp(const std::filesystem::path& scenario, const std::filesystem::path& ssp, int version,
                                 std::vector<std::string> extra = {}) {
  setenv("GPMPC_FMU_BINARIES", GPMPC_FMU_DIR, 1);
  std::vector<std::string> args{"export-ssp", scenario.string(), "-o", ssp.string(), "--fmi", std::to_string(version)};
  args.insert(args.end(), extra.begin(), extra.end());
  const auto r = cli(args);
  EXPECT_EQ(r.code, 0) << r.err;
  return ssp;
}

// --- round trips -----------------------------------------------------------------------------

class SspRoundTrip : public testing::TestWithParam<std::tuple<std::string, int>> {};

// The package, and its SystemStructure.ssd unpacked beside its resources/, both give
// the native run's CSV: the FMUs run the same code on the same doubles, the bindings
// carry the parameters at round-trip precision and the annotation the rest.
TEST_P(SspRoundTrip, PackageAndBareSsdGiveTheNativeCsv) {
  const auto& [scenario, version] = GetParam();
  const auto dir = scratch_dir("ssp_" + scenario + "_" + std::to_string(version));
  const auto path = source_dir() / "scenarios" / (scenario + ".xml");
  const std::string native = run_to(path, dir / "native.csv");
  ASSERT_FALSE(native.empty());
  const auto ssp = export_ssp(path, dir / (scenario + ".ssp"), version);
  EXPECT_EQ(run_to(ssp, dir / "package.csv"), native);
  const auto unpacked = dir / "unpacked";
  std::filesystem::create_directories(unpacked);
  fmi::unpack_archive(ssp, unpacked);
  EXPECT_EQ(run_to(unpacked / "SystemStructure.ssd", dir / "bare.csv"), native);
  // validate takes it as it takes a scenario.
  const auto v = cli({"validate", ssp.string()});
  EXPECT_EQ(v.code, 0) << v.err;
}

INSTANTIATE_TEST_SUITE_P(Shipped, SspRoundTrip,
                         testing::Combine(testing::Values("hover", "step", "lorenz_cascade"), testing::Values(2, 3)),
                         [](const auto& test_info) {
                           return std::get<0>(test_info.param) + "_fmi" + std::to_string(std::get<1>(test_info.param));
                         });

// The GP-MPC scenario: the GP models travel inside the controllers' FMUs, and the
// noise seed is derived from the run seed on both sides, for the package's seed and
// for another given at run time. Cut to 3 s (300 solves per controller).
TEST(SspRoundTrip, GpMpcScenarioWithItsModelsAndSeeds) {
  const auto dir = scratch_dir("ssp_gpmpc");
  std::filesystem::copy(source_dir() / "scenarios" / "models", dir / "models");
  std::string xml = read_text(source_dir() / "scenarios" / "lorenz_gpmpc.xml");
  const std::string stop = "stop=\"100\"";
  ASSERT_NE(xml.find(stop), std::string::npos);
  xml.replace(xml.find(stop), stop.size(), "stop=\"3\"");
  write_text(dir / "g.xml", xml);
  const auto ssp = export_ssp(dir / "g.xml", dir / "g.ssp", 2);
  EXPECT_EQ(run_to(ssp, dir / "package.csv"), run_to(dir / "g.xml", dir / "native.csv"));
  EXPECT_EQ(run_to(ssp, dir / "package7.csv", {"--seed", "7"}),
            run_to(dir / "g.xml", dir / "native7.csv", {"--seed", "7"}));
  // --set and --seed at export are kept by the package.
  const auto set = export_ssp(dir / "g.xml", dir / "set.ssp", 3, {"--set", "tctrl.solver=gauss_newton", "--seed", "5"});
  EXPECT_EQ(run_to(set, dir / "set.csv"),
            run_to(dir / "g.xml", dir / "native_set.csv", {"--set", "tctrl.solver=gauss_newton", "--seed", "5"}));
}

// --- the exported SSD against SSP 1.0's rules ------------------------------------------------

constexpr const char* kSsd = "http://ssp-standard.org/SSP1/SystemStructureDescription";
constexpr const char* kSsc = "http://ssp-standard.org/SSP1/SystemStructureCommon";
constexpr const char* kSsv = "http://ssp-standard.org/SSP1/SystemStructureParameterValues";

std::string ns_of(const xmlNode* n) { return n->ns != nullptr ? reinterpret_cast<const char*>(n->ns->href) : ""; }
std::string name_of(const xmlNode* n) { return reinterpret_cast<const char*>(n->name); }
std::optional<std::string> attr_of(const xmlNode* n, const char* name) {
  xmlChar* v = xmlGetNoNsProp(n, reinterpret_cast<const xmlChar*>(name));
  if (v == nullptr) return std::nullopt;
  std::string s(reinterpret_cast<const char*>(v));
  xmlFree(v);
  return s;
}
std::vector<xmlNode*> kids(const xmlNode* n) {
  std::vector<xmlNode*> out;
  for (xmlNode* c = n->children; c != nullptr; c = c->next) {
    if (c->type == XML_ELEMENT_NODE) out.push_back(c);
  }
  return out;
}

/// The children's names follow `order` (SSP 1.0's xs:sequence for the element), each
/// optional element at most once unless listed in `repeatable`.
testing::AssertionResult follows(const xmlNode* n, const std::vector<std::string>& order,
                                 const std::set<std::string>& repeatable = {}) {
  std::size_t at = 0;
  std::map<std::string, int> count;
  for (const auto* c : kids(n)) {
    const auto it = std::find(order.begin(), order.end(), name_of(c));
    if (it == order.end()) return testing::AssertionFailure() << name_of(c) << " is not allowed in " << name_of(n);
    const auto k = static_cast<std::size_t>(it - order.begin());
    if (k < at) return testing::AssertionFailure() << name_of(c) << " is out of order in " << name_of(n);
    at = k;
    if (++count[name_of(c)] > 1 && repeatable.count(name_of(c)) == 0) {
      return testing::AssertionFailure() << name_of(c) << " appears twice in " << name_of(n);
    }
  }
  return testing::AssertionSuccess();
}

TEST(SspExport, SystemStructureFollowsSsp10) {
  const auto dir = scratch_dir("ssp_rules");
  const auto ssp = export_ssp(source_dir() / "scenarios" / "lorenz_cascade.xml", dir / "c.ssp", 2);
  const auto unpacked = dir / "unpacked";
  std::filesystem::create_directories(unpacked);
  fmi::unpack_archive(ssp, unpacked);
  // §3: SystemStructure.ssd at the root; everything else under resources/.
  ASSERT_TRUE(std::filesystem::is_regular_file(unpacked / "SystemStructure.ssd"));
  for (const auto& e : std::filesystem::directory_iterator(unpacked)) {
    const auto name = e.path().filename().string();
    EXPECT_TRUE(name == "SystemStructure.ssd" || name == "resources") << name;
  }
  const std::string text = read_text(unpacked / "SystemStructure.ssd");
  std::unique_ptr<xmlDoc, void (*)(xmlDoc*)> doc(
      xmlReadMemory(text.data(), static_cast<int>(text.size()), "ssd", nullptr, XML_PARSE_NONET), xmlFreeDoc);
  ASSERT_NE(doc, nullptr);
  const xmlNode* root = xmlDocGetRootElement(doc.get());
  // §5.1: the root element, its required version ("1.0") and name, its sequence.
  EXPECT_EQ(ns_of(root), kSsd);
  EXPECT_EQ(name_of(root), "SystemStructureDescription");
  EXPECT_EQ(attr_of(root, "version"), "1.0");
  EXPECT_TRUE(attr_of(root, "name").has_value());
  EXPECT_TRUE(follows(root, {"System", "Enumerations", "Units", "DefaultExperiment", "Annotations"}));
  const auto top = kids(root);
  ASSERT_FALSE(top.empty());
  const xmlNode* system = top.front();
  ASSERT_EQ(name_of(system), "System");
  EXPECT_TRUE(attr_of(system, "name").has_value());
  // TElement then TSystem: Connectors, ElementGeometry, ParameterBindings, Elements,
  // Connections, SignalDictionaries, SystemGeometry, GraphicalElements, Annotations.
  EXPECT_TRUE(follows(system, {"Connectors", "ElementGeometry", "ParameterBindings", "Elements", "Connections",
                               "SignalDictionaries", "SystemGeometry", "GraphicalElements", "Annotations"}));
  std::map<std::string, std::map<std::string, std::string>> connector_kind;  // element -> connector -> kind
  const std::set<std::string> kinds{"input", "output", "parameter", "calculatedParameter", "inout"};
  const std::set<std::string> types{"Real", "Integer", "Boolean", "String", "Enumeration", "Binary"};
  for (const auto* part : kids(system)) {
    if (name_of(part) == "Elements") {
      for (const auto* c : kids(part)) {
        ASSERT_EQ(name_of(c), "Component");
        const auto name = attr_of(c, "name");
        const auto source = attr_of(c, "source");
        ASSERT_TRUE(name && source) << "Component needs name and source";
        EXPECT_TRUE(std::filesystem::is_regular_file(unpacked / *source)) << *source;
        EXPECT_EQ(attr_of(c, "type").value_or("application/x-fmu-sharedlibrary"), "application/x-fmu-sharedlibrary");
        EXPECT_TRUE(follows(c, {"Connectors", "ElementGeometry", "ParameterBindings", "Annotations"}));
        for (const auto* group : kids(c)) {
          if (name_of(group) == "Connectors") {
            for (const auto* k : kids(group)) {
              EXPECT_EQ(name_of(k), "Connector");
              const auto kind = attr_of(k, "kind");
              ASSERT_TRUE(attr_of(k, "name") && kind);
              EXPECT_EQ(kinds.count(*kind), 1u) << *kind;
              connector_kind[*name][*attr_of(k, "name")] = *kind;
              const auto type = kids(k);
              ASSERT_EQ(type.size(), 1u);
              EXPECT_EQ(ns_of(type.front()), kSsc);
              EXPECT_EQ(types.count(name_of(type.front())), 1u);
            }
          } else if (name_of(group) == "ParameterBindings") {
            for (const auto* b : kids(group)) {
              EXPECT_EQ(name_of(b), "ParameterBinding");
              EXPECT_TRUE(follows(b, {"ParameterValues", "ParameterMapping", "Annotations"}));
              const auto values = kids(b);
              ASSERT_EQ(values.size(), 1u);
              const auto sets = kids(values.front());
              ASSERT_EQ(sets.size(), 1u) << "ParameterValues holds one ParameterSet";
              EXPECT_EQ(ns_of(sets.front()), kSsv);
              EXPECT_TRUE(attr_of(sets.front(), "version") && attr_of(sets.front(), "name"));
              EXPECT_TRUE(follows(sets.front(), {"Parameters", "Enumerations", "Units", "Annotations"}));
              for (const auto* p : kids(kids(sets.front()).front())) {
                EXPECT_TRUE(attr_of(p, "name").has_value());
                const auto value = kids(p);
                ASSERT_FALSE(value.empty());
                EXPECT_EQ(types.count(name_of(value.front())), 1u);
                EXPECT_TRUE(attr_of(value.front(), "value").has_value());
              }
            }
          } else if (name_of(group) == "Annotations") {
            for (const auto* a : kids(group)) {
              EXPECT_EQ(ns_of(a), kSsc);
              EXPECT_TRUE(attr_of(a, "type").has_value()) << "every Annotation has a type";
              EXPECT_LE(kids(a).size(), 1u) << "an Annotation holds at most one element";
            }
          }
        }
      }
    } else if (name_of(part) == "Connections") {
      for (const auto* c : kids(part)) {
        ASSERT_EQ(name_of(c), "Connection");
        const auto se = attr_of(c, "startElement"), sc = attr_of(c, "startConnector");
        const auto ee = attr_of(c, "endElement"), ec = attr_of(c, "endConnector");
        ASSERT_TRUE(se && sc && ee && ec);
        // Both ends are declared connectors of elements of the system; an output feeds an input.
        EXPECT_EQ(connector_kind[*se][*sc], "output") << *se << "." << *sc;
        EXPECT_EQ(connector_kind[*ee][*ec], "input") << *ee << "." << *ec;
      }
    }
  }
  EXPECT_GE(connector_kind.size(), 3u);
}

// --- an SSD as another tool writes it ---------------------------------------------------------

/// The step scenario's components as FMUs in `dir`/resources, exported with defaults.
void export_step_fmus(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir / "resources");
  for (const auto& [name, type] : std::map<std::string, std::string>{
           {"plant", "quadrotor"}, {"ref", "step_reference"}, {"tctrl", "baseline_translation"},
           {"actrl", "baseline_attitude"}}) {
    export_type(type, dir / "resources", 2, name);
  }
}

/// step.xml's connections (from, to), written out.
std::vector<std::pair<std::string, std::string>> step_connections() {
  std::vector<std::pair<std::string, std::string>> c;
  for (const char* v : {"x", "x_dot", "y", "y_dot", "z", "z_dot"}) c.emplace_back(std::string("plant.") + v, std::string("tctrl.") + v);
  for (const char* v : {"x_ref", "x_dot_ref", "x_ddot_ref", "y_ref", "y_dot_ref", "y_ddot_ref", "z_ref", "z_dot_ref",
                        "z_ddot_ref"}) {
    c.emplace_back(std::string("ref.") + v, std::string("tctrl.") + v);
  }
  c.emplace_back("ref.psi_ref", "tctrl.psi_d");
  for (const char* v : {"phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot"}) {
    c.emplace_back(std::string("plant.") + v, std::string("actrl.") + v);
  }
  c.emplace_back("tctrl.phi_d", "actrl.phi_d");
  c.emplace_back("tctrl.theta_d", "actrl.theta_d");
  c.emplace_back("ref.psi_ref", "actrl.psi_d");
  for (const char* v : {"U1"}) c.emplace_back(std::string("tctrl.") + v, std::string("plant.") + v);
  for (const char* v : {"U2", "U3", "U4"}) c.emplace_back(std::string("actrl.") + v, std::string("plant.") + v);
  return c;
}

std::string element(const std::string& s) { return s.substr(0, s.find('.')); }
std::string connector(const std::string& s) { return s.substr(s.find('.') + 1); }

/// A foreign-style SSD of the step scenario: its own prefixes, declared connectors,
/// every other connection written from input to output, one identity transformation,
/// a component binding that the system's binding overrides, a .ssv file for the
/// reference, no gpmpc annotation (so the step is the FMUs' stepSize, the coupling is
/// Jacobi and every output is recorded).
std::string foreign_step_ssd() {
  const auto connections = step_connections();
  std::map<std::string, std::map<std::string, std::string>> declared;
  for (const auto& [from, to] : connections) {
    declared[element(from)][connector(from)] = "output";
    declared[element(to)][connector(to)] = "input";
  }
  std::string x = R"(<?xml version="1.0" encoding="UTF-8"?>
<a:SystemStructureDescription xmlns:a="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:b="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:c="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    version="1.0" name="foreign" generationTool="a test">
  <a:System name="root">
    <a:ParameterBindings>
      <a:ParameterBinding>
        <a:ParameterValues>
          <c:ParameterSet version="1.0" name="system">
            <c:Parameters><c:Parameter name="plant.z_start"><c:Real value="1.0E0"/></c:Parameter></c:Parameters>
          </c:ParameterSet>
        </a:ParameterValues>
      </a:ParameterBinding>
    </a:ParameterBindings>
    <a:Elements>
)";
  for (const char* name : {"plant", "ref", "tctrl", "actrl"}) {
    x += std::string("      <a:Component name=\"") + name + "\" source=\"resources/" + name + ".fmu\">\n        <a:Connectors>\n";
    for (const auto& [c, kind] : declared[name]) {
      x += "          <a:Connector name=\"" + c + "\" kind=\"" + kind + "\"><b:Real/></a:Connector>\n";
    }
    x += "        </a:Connectors>\n";
    if (std::string(name) == "plant") {
      x += R"(        <a:ElementGeometry x1="0" y1="0" x2="10" y2="10"/>
        <a:ParameterBindings><a:ParameterBinding><a:ParameterValues><c:ParameterSet version="1.0" name="p">
          <c:Parameters><c:Parameter name="z_start"><c:Real value="5"/></c:Parameter></c:Parameters>
        </c:ParameterSet></a:ParameterValues></a:ParameterBinding></a:ParameterBindings>
)";
    }
    if (std::string(name) == "ref") {
      x += "        <a:ParameterBindings><a:ParameterBinding source=\"resources/ref.ssv\"/></a:ParameterBindings>\n";
    }
    x += "      </a:Component>\n";
  }
  x += "    </a:Elements>\n    <a:Connections>\n";
  bool reverse = false;
  for (const auto& [from, to] : connections) {
    const auto& [start, end] = reverse ? std::pair{to, from} : std::pair{from, to};
    x += "      <a:Connection startElement=\"" + element(start) + "\" startConnector=\"" + connector(start) +
         "\" endElement=\"" + element(end) + "\" endConnector=\"" + connector(end) + "\"";
    x += from == "tctrl.U1" ? "><b:LinearTransformation factor=\"1\" offset=\"0\"/></a:Connection>\n" : "/>\n";
    reverse = !reverse;
  }
  x += R"(    </a:Connections>
  </a:System>
  <a:DefaultExperiment startTime="0" stopTime="8"/>
  <a:Annotations><b:Annotation type="com.example.other"><other xmlns="urn:x">ignored</other></b:Annotation></a:Annotations>
</a:SystemStructureDescription>
)";
  return x;
}

constexpr const char* kRefSsv = R"(<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="ref">
  <ssv:Parameters>
    <ssv:Parameter name="z_initial"><ssv:Real value="1"/></ssv:Parameter>
    <ssv:Parameter name="x_final"><ssv:Real value="1"/></ssv:Parameter>
    <ssv:Parameter name="y_final"><ssv:Real value="1"/></ssv:Parameter>
    <ssv:Parameter name="z_final"><ssv:Real value="1.5"/></ssv:Parameter>
    <ssv:Parameter name="step_time"><ssv:Real value="1"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
)";

// The same flight as step.xml with Jacobi coupling: bindings (the system's winning over the component's),
// the .ssv file, connections in either orientation and an identity transformation
// are honoured, and every output is recorded in element order, as step.xml records.
TEST(SspImport, ForeignSsdAndPackageRunTheStepScenario) {
  const auto dir = scratch_dir("ssp_foreign");
  // Without gpmpc's annotation the coupling is Jacobi, as fixed-step masters run.
  std::string xml = read_text(source_dir() / "scenarios" / "step.xml");
  const std::string experiment = "<experiment start=\"0\" stop=\"8\" step=\"0.01\"/>";
  ASSERT_NE(xml.find(experiment), std::string::npos);
  xml.replace(xml.find(experiment), experiment.size(),
              "<experiment start=\"0\" stop=\"8\" step=\"0.01\" coupling=\"jacobi\"/>");
  write_text(dir / "step_jacobi.xml", xml);
  const std::string native = run_to(dir / "step_jacobi.xml", dir / "native.csv");
  EXPECT_NE(native, run_to(source_dir() / "scenarios" / "step.xml", dir / "gauss_seidel.csv"))
      << "the two couplings must differ, or this test cannot tell which one ran";
  const auto tree = dir / "tree";
  export_step_fmus(tree);
  write_text(tree / "SystemStructure.ssd", foreign_step_ssd());
  write_text(tree / "resources" / "ref.ssv", kRefSsv);
  EXPECT_EQ(run_to(tree / "SystemStructure.ssd", dir / "bare.csv"), native);
  // Packed by another zip writer (libarchive, through cmake -E tar).
  const auto package = dir / "foreign.ssp";
  const std::string command = "cd '" + tree.string() + "' && '" GPMPC_CMAKE_COMMAND "' -E tar cf '" + package.string() +
                              "' --format=zip SystemStructure.ssd resources";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  EXPECT_EQ(run_to(package, dir / "package.csv"), native);
  // With no output given, the package's own name: foreign.csv in the working directory.
  const auto r = cli({"validate", package.string()});
  EXPECT_EQ(r.code, 0) << r.err;
}

// --- refused features --------------------------------------------------------------------------

/// One component (the plant) and a DefaultExperiment; `system_extra` is spliced into
/// <ssd:System> after <ssd:Elements>, `component_extra` into the component.
std::string minimal_ssd(const std::string& component_extra = "", const std::string& system_extra = "",
                        const std::string& elements_extra = "") {
  return R"(<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="m">
  <ssd:System name="root">
    <ssd:Elements>
      <ssd:Component name="plant" source="resources/plant.fmu">
        <ssd:Connectors>
          <ssd:Connector name="x" kind="output"><ssc:Real unit="m"/></ssd:Connector>
          <ssd:Connector name="U1" kind="input"><ssc:Real unit="N"/></ssd:Connector>
        </ssd:Connectors>
)" + component_extra +
         R"(      </ssd:Component>
)" + elements_extra +
         R"(    </ssd:Elements>
)" + system_extra +
         R"(  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.1"/>
</ssd:SystemStructureDescription>
)";
}

struct Refusal {
  std::string name;
  std::string ssd;
  int line;              ///< the line the message must name
  std::string message;   ///< a part of the message
};

std::vector<Refusal> refusals() {
  const std::string binding_head =
      "        <ssd:ParameterBindings><ssd:ParameterBinding>\n"
      "          <ssd:ParameterValues><ssv:ParameterSet version=\"1.0\" name=\"p\"><ssv:Parameters>\n";
  const std::string binding_tail =
      "          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>\n"
      "        </ssd:ParameterBinding></ssd:ParameterBindings>\n";
  // gpmpc's own annotations, with one bad value each: the scenario's after
  // <ssd:DefaultExperiment> (its element on line 18), the component's after its
  // connectors (line 12).
  auto scenario_annotation = [](const std::string& attributes) {
    std::string ssd = minimal_ssd();
    const std::string after = "<ssd:DefaultExperiment startTime=\"0\" stopTime=\"0.1\"/>\n";
    return ssd.insert(ssd.find(after) + after.size(),
                      "  <ssd:Annotations>\n    <ssc:Annotation type=\"org.gpmpc.scenario\">\n"
                      "      <gpmpc:scenario xmlns:gpmpc=\"urn:gpmpc:ssp-annotation:1\" " + attributes + "/>\n"
                      "    </ssc:Annotation>\n  </ssd:Annotations>\n");
  };
  const std::string component_annotation =
      "        <ssd:Annotations><ssc:Annotation type=\"org.gpmpc.component\"><gpmpc:component "
      "xmlns:gpmpc=\"urn:gpmpc:ssp-annotation:1\" period=\"nan\"/></ssc:Annotation></ssd:Annotations>\n";
  return {
      {"annotation_seed", scenario_annotation("seed=\"-1\""), 18,
       "seed=\"-1\": expected an unsigned integer from 0 to 18446744073709551615"},
      {"annotation_coupling", scenario_annotation("coupling=\"sideways\""), 18,
       "coupling=\"sideways\": expected gauss_seidel or jacobi"},
      {"annotation_step", scenario_annotation("step=\"inf\""), 18, "step=\"inf\": expected a finite number"},
      {"annotation_tolerance", scenario_annotation("tolerance=\"abc\""), 18,
       "tolerance=\"abc\": expected a finite number"},
      {"annotation_period", minimal_ssd(component_annotation), 12, "period=\"nan\": expected a finite number"},
      {"nested_system", minimal_ssd("", "", "      <ssd:System name=\"inner\"/>\n"), 13, "nested systems are not supported"},
      {"signal_dictionary",
       minimal_ssd("", "    <ssd:SignalDictionaries><ssd:SignalDictionary name=\"d\"/></ssd:SignalDictionaries>\n"), 14,
       "<ssd:SignalDictionaries> are not supported"},
      {"parameter_mapping",
       minimal_ssd("        <ssd:ParameterBindings><ssd:ParameterBinding source=\"p.ssv\">\n"
                   "          <ssd:ParameterMapping source=\"m.ssm\"/>\n"
                   "        </ssd:ParameterBinding></ssd:ParameterBindings>\n"),
       13, "<ssd:ParameterMapping> is not supported"},
      {"linear_transformation",
       minimal_ssd("", "    <ssd:Connections><ssd:Connection startElement=\"plant\" startConnector=\"x\" endElement=\"plant\"\n"
                       "        endConnector=\"U1\"><ssc:LinearTransformation factor=\"2\"/></ssd:Connection></ssd:Connections>\n"),
       15, "only the identity is supported"},
      {"unit_conversion",
       minimal_ssd("", "    <ssd:Connections>\n      <ssd:Connection startElement=\"plant\" startConnector=\"x\" "
                       "endElement=\"plant\" endConnector=\"U1\"/>\n    </ssd:Connections>\n"),
       15, "unit conversion is not supported"},
      {"system_connector",
       minimal_ssd("", "    <ssd:Connections>\n      <ssd:Connection startConnector=\"in\" endElement=\"plant\" "
                       "endConnector=\"U1\"/>\n    </ssd:Connections>\n"),
       15, "connections to the system's own connectors are not supported"},
      {"not_an_fmu", minimal_ssd("", "", "      <ssd:Component name=\"c\" type=\"text/x-modelica\" source=\"c.mo\"/>\n"), 13,
       "only FMUs"},
      {"enumeration_value",
       minimal_ssd(binding_head + "            <ssv:Parameter name=\"solver\"><ssv:Enumeration value=\"bdf\"/></ssv:Parameter>\n" +
                   binding_tail),
       14, "Enumeration values are not supported"},
      {"order",
       minimal_ssd("", "", "").replace(
           minimal_ssd().find("    <ssd:Elements>"), 0,
           "    <ssd:Connections><ssd:Connection startElement=\"a\" startConnector=\"b\" endElement=\"c\" endConnector=\"d\"/>"
           "</ssd:Connections>\n"),
       7, "<ssd:Elements> is not allowed in <ssd:System> here"},
      {"leaves_the_package", minimal_ssd("", "", "      <ssd:Component name=\"c\" source=\"../c.fmu\"/>\n"), 13,
       "may not contain '..'"},
      {"uri_scheme", minimal_ssd("", "", "      <ssd:Component name=\"c\" source=\"http://example.com/c.fmu\"/>\n"), 13,
       "only relative paths are supported"},
      {"bad_kind",
       minimal_ssd().replace(minimal_ssd().find("kind=\"output\""), 13, "kind=\"sideways\""), 9, "kind=\"sideways\""},
      {"connector_type",
       minimal_ssd().replace(minimal_ssd().find("<ssc:Real unit=\"m\"/>"), 20, "<ssc:Integer/>"), 9,
       "connector 'plant.x': declared Integer, but the FMU's variable is Real"},
      {"connector_kind",
       minimal_ssd().replace(minimal_ssd().find("kind=\"output\""), 13, "kind=\"input\""), 9,
       "connector 'plant.x': kind=\"input\", but the variable is an output of the FMU"},
      {"no_stop_time",
       minimal_ssd().replace(minimal_ssd().find(" stopTime=\"0.1\""), 15, ""), 15, "no stop time"},
      {"doctype",
       minimal_ssd().insert(39, "<!DOCTYPE x>\n"), 2,
       "DOCTYPE declarations are not allowed"},
  };
}

class SspRefusal : public testing::TestWithParam<Refusal> {};

// In a package: one message with the package's SSD and the line, exit code 1, no CSV.
TEST_P(SspRefusal, OneMessageWithFileAndLineAndNoCsv) {
  const auto& refusal = GetParam();
  const auto dir = scratch_dir("ssp_refusal_" + refusal.name);
  std::filesystem::create_directories(dir / "tree" / "resources");
  export_type("quadrotor", dir / "tree" / "resources", 2, "plant");
  write_text(dir / "tree" / "SystemStructure.ssd", refusal.ssd);
  const auto package = dir / "m.ssp";
  const std::string command = "cd '" + (dir / "tree").string() + "' && '" GPMPC_CMAKE_COMMAND "' -E tar cf '" +
                              package.string() + "' --format=zip SystemStructure.ssd resources";
  ASSERT_EQ(std::system(command.c_str()), 0);
  const auto csv = dir / "out.csv";
  const auto r = cli({"run", package.string(), "-o", csv.string(), "--quiet"});
  EXPECT_EQ(r.code, 1) << r.err;
  const std::string where = package.string() + "/SystemStructure.ssd:" + std::to_string(refusal.line) + ": ";
  EXPECT_NE(r.err.find(where), std::string::npos) << "expected '" << where << "' in:\n" << r.err;
  EXPECT_NE(r.err.find(refusal.message), std::string::npos) << r.err;
  std::size_t messages = 0;
  for (auto at = r.err.find("SystemStructure.ssd:"); at != std::string::npos; at = r.err.find("SystemStructure.ssd:", at + 1)) {
    ++messages;
  }
  EXPECT_EQ(messages, 1u) << "one feature, one message:\n" << r.err;
  EXPECT_FALSE(std::filesystem::exists(csv));
}

INSTANTIATE_TEST_SUITE_P(Features, SspRefusal, testing::ValuesIn(refusals()),
                         [](const auto& test_info) { return test_info.param.name; });

TEST(SspImport, PackageWithoutSystemStructureIsRefused) {
  const auto dir = scratch_dir("ssp_no_ssd");
  std::filesystem::create_directories(dir / "tree" / "resources");
  write_text(dir / "tree" / "Other.ssd", minimal_ssd());
  const auto package = dir / "x.ssp";
  const std::string command = "cd '" + (dir / "tree").string() + "' && '" GPMPC_CMAKE_COMMAND "' -E tar cf '" +
                              package.string() + "' --format=zip Other.ssd";
  ASSERT_EQ(std::system(command.c_str()), 0);
  const auto r = cli({"run", package.string(), "-o", (dir / "o.csv").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("no SystemStructure.ssd at its root"), std::string::npos) << r.err;
  const auto missing = cli({"run", (dir / "none.ssp").string()});
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.err.find("does not exist"), std::string::npos) << missing.err;
}

TEST(SspExport, BadRequestsAreRefused) {
  const auto dir = scratch_dir("ssp_export_bad");
  setenv("GPMPC_FMU_BINARIES", GPMPC_FMU_DIR, 1);
  auto r = cli({"export-ssp", (source_dir() / "scenarios" / "hover.xml").string(), "-o", (dir / "x.zip").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("expected a file name ending in .ssp"), std::string::npos) << r.err;
  r = cli({"export-ssp", (source_dir() / "scenarios" / "hover.xml").string(), "-o", (dir / "x.ssp").string(), "--set",
           "plant.m=-1"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("plant.m"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.ssp"));
}

}  // namespace
}  // namespace gpmpc::test
