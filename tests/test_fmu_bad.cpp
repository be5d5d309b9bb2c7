// Bad FMUs, built here: each gives one clear error naming the FMU and the problem, and
// nothing crashes. Also a scenario whose FMU fails in doStep: the run stops with exit
// code 2, a message naming the FMU, the function, the time and the FMU's own log, and
// only a partial CSV.

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <sstream>
#include <sys/stat.h>
#include <zip.h>

#include "cli_runner.hpp"
#include "components/error.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "components/fmi/fmu_import.hpp"
#include "fmu_test_support.hpp"

// Every allocation of this test program by operator new, counted: a replacement of
// the global operators, as the standard allows. All eight plain forms are replaced,
// so that every pointer one of them returns is freed by one of them (AddressSanitizer
// checks the pairs); the aligned forms keep their own pairs.
// ForeignFmu3.StepsAllocateNothing reads the count.
namespace {
std::atomic<long> allocations{0};
void* counted_allocation(std::size_t size) noexcept {
  allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(size == 0 ? 1 : size);
}
}  // namespace
// Not inlined: GCC would otherwise see free() meet a pointer from operator new at the
// call sites in this file and warn of a mismatch that is not there.
[[gnu::noinline]] void* operator new(std::size_t size) {
  if (void* p = counted_allocation(size)) return p;
  throw std::bad_alloc();
}
[[gnu::noinline]] void* operator new[](std::size_t size) {
  if (void* p = counted_allocation(size)) return p;
  throw std::bad_alloc();
}
[[gnu::noinline]] void* operator new(std::size_t size, const std::nothrow_t&) noexcept { return counted_allocation(size); }
[[gnu::noinline]] void* operator new[](std::size_t size, const std::nothrow_t&) noexcept { return counted_allocation(size); }
[[gnu::noinline]] void operator delete(void* p) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete[](void* p) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete(void* p, std::size_t) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }

namespace gpmpc::test {
namespace {

struct Entry {
  std::string name;
  std::string data;
  unsigned mode = S_IFREG | 0644;
};

/// A zip written with libzip directly, so that entries can be anything.
std::filesystem::path make_zip(const std::filesystem::path& path, const std::vector<Entry>& entries) {
  int error = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &error);
  EXPECT_NE(z, nullptr);
  for (const auto& e : entries) {
    zip_source_t* s = zip_source_buffer(z, e.data.data(), e.data.size(), 0);
    const auto i = zip_file_add(z, e.name.c_str(), s, ZIP_FL_ENC_UTF_8);
    EXPECT_GE(i, 0) << e.name;
    zip_file_set_external_attributes(z, static_cast<zip_uint64_t>(i), 0, ZIP_OPSYS_UNIX, e.mode << 16);
  }
  EXPECT_EQ(zip_close(z), 0);
  return path;
}

/// The entries of a good FMU of `type` (FMI `version`), to be spoilt by each test.
std::vector<Entry> good_entries(const std::string& type, int version, const std::filesystem::path& dir,
                                bool test_types = false) {
  const auto fmu = export_type(type, dir, version, "good", {}, {}, test_types);
  const auto unpacked = dir / "unpacked";
  fmi::unpack_archive(fmu, unpacked);
  std::vector<Entry> entries;
  for (const auto& f : std::filesystem::recursive_directory_iterator(unpacked)) {
    if (f.is_regular_file()) {
      entries.push_back({std::filesystem::relative(f.path(), unpacked).string(), read_text(f.path())});
    }
  }
  return entries;
}

std::string load_error(const std::filesystem::path& fmu) {
  try {
    fmi::load_fmu(fmu, "x");
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::fmi_error);
    return e.what();
  }
  ADD_FAILURE() << fmu << " loaded";
  return "";
}

#define EXPECT_HAS(text, part) EXPECT_NE((text).find(part), std::string::npos) << (text)

TEST(BadFmu, CorruptZip) {
  const auto dir = scratch_dir("bad_corrupt");
  write_text(dir / "corrupt.fmu", "PK\x03\x04 this is not really a zip archive");
  const auto e = load_error(dir / "corrupt.fmu");
  EXPECT_HAS(e, "corrupt.fmu");
  EXPECT_HAS(e, "not a readable zip");
  // A real archive truncated in the middle.
  const std::string good = read_text(export_type("signal", dir, 2, "sig"));
  write_text(dir / "truncated.fmu", good.substr(0, good.size() / 2));
  EXPECT_HAS(load_error(dir / "truncated.fmu"), "truncated.fmu");
}

TEST(BadFmu, MissingModelDescription) {
  const auto dir = scratch_dir("bad_no_md");
  auto entries = good_entries("signal", 2, dir);
  std::erase_if(entries, [](const Entry& e) { return e.name == "modelDescription.xml"; });
  EXPECT_HAS(load_error(make_zip(dir / "nomd.fmu", entries)), "no modelDescription.xml");
}

TEST(BadFmu, NoBinaryForThisPlatform) {
  const auto dir = scratch_dir("bad_platform");
  auto entries = good_entries("signal", 2, dir);
  for (auto& e : entries) {
    if (e.name.rfind("binaries/", 0) == 0) e.name = "binaries/win64/good.dll";
  }
  const auto error = load_error(make_zip(dir / "win.fmu", entries));
  EXPECT_HAS(error, "no binary for this platform");
  EXPECT_HAS(error, "binaries/linux64/good.so");
  EXPECT_HAS(error, "binaries/win64/good.dll");
}

TEST(BadFmu, UnsupportedFmiVersion) {
  const auto dir = scratch_dir("bad_version");
  auto entries = good_entries("signal", 2, dir);
  for (auto& e : entries) {
    if (e.name == "modelDescription.xml") {
      e.data.replace(e.data.find("fmiVersion=\"2.0\""), 16, "fmiVersion=\"1.0\"");
    }
  }
  const auto error = load_error(make_zip(dir / "v1.fmu", entries));
  EXPECT_HAS(error, "fmiVersion '1.0' is not supported");
  EXPECT_HAS(error, "modelDescription.xml:2");  // the line of the root element
}

// Causality/variability pairs the FMI tables forbid, and a malformed FMI 3 version, are
// refused at load with the variable and its line; the checks parse modelDescription.xml
// alone (parse_model_description), as the importer does before it loads a binary.
TEST(BadFmu, IllegalCausalityVariabilityPairsAndVersionsAreRefused) {
  auto md2 = [](const std::string& variable) {
    return "<?xml version=\"1.0\"?>\n<fmiModelDescription fmiVersion=\"2.0\" modelName=\"m\" guid=\"{1}\">\n"
           "  <CoSimulation modelIdentifier=\"m\"/>\n  <ModelVariables>\n    " + variable +
           "\n  </ModelVariables>\n</fmiModelDescription>\n";
  };
  auto md3 = [](const std::string& version, const std::string& variable) {
    return "<?xml version=\"1.0\"?>\n<fmiModelDescription fmiVersion=\"" + version +
           "\" modelName=\"m\" instantiationToken=\"{1}\">\n  <CoSimulation modelIdentifier=\"m\"/>\n"
           "  <ModelVariables>\n    " + variable + "\n  </ModelVariables>\n</fmiModelDescription>\n";
  };
  auto error_of = [](const std::string& text) {
    try {
      (void)fmi::parse_model_description(text, "modelDescription.xml");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  const std::vector<std::pair<std::string, std::string>> refused = {
      {md2(R"(<ScalarVariable name="u" valueReference="1" causality="input" variability="constant"><Real start="1"/></ScalarVariable>)"),
       "modelDescription.xml:5: variable 'u': causality 'input' with variability 'constant' is not allowed (an input is discrete or continuous, FMI 2.0, 2.2.7)"},
      {md2(R"(<ScalarVariable name="k" valueReference="1" causality="parameter" variability="continuous"><Real start="1"/></ScalarVariable>)"),
       "variable 'k': causality 'parameter' with variability 'continuous' is not allowed (a parameter is fixed or tunable"},
      {md2(R"(<ScalarVariable name="k" valueReference="1" causality="parameter"><Real start="1"/></ScalarVariable>)"),
       "causality 'parameter' with variability 'continuous'"},  // the FMI 2 default variability
      {md2(R"(<ScalarVariable name="y" valueReference="1" causality="output" variability="tunable"><Real/></ScalarVariable>)"),
       "an output is constant, discrete or continuous"},
      {md2(R"(<ScalarVariable name="n" valueReference="1" causality="output" variability="continuous"><Integer/></ScalarVariable>)"),
       "only a Real/Float variable is continuous"},
      {md3("3.0", R"(<Int32 name="n" valueReference="1" causality="input" variability="continuous" start="0"/>)"),
       "(only a Real/Float variable is continuous, FMI 3.0, 2.4.7.4)"},
      {md3("3.0", R"(<Float64 name="c" valueReference="1" causality="calculatedParameter" variability="discrete"/>)"),
       "a calculated parameter is fixed or tunable"},
      {md3("3.abc", R"(<Float64 name="x" valueReference="1" causality="output"/>)"), "fmiVersion '3.abc' is not supported"},
      {md3("3.01", R"(<Float64 name="x" valueReference="1" causality="output"/>)"), "fmiVersion '3.01' is not supported"},
      {md3("3.0-", R"(<Float64 name="x" valueReference="1" causality="output"/>)"), "fmiVersion '3.0-' is not supported"},
      // A structural parameter's start sizes arrays: it must be an unsigned integer, said with its value.
      {md3("3.0", R"(<UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="two"/>)"),
       "modelDescription.xml:5: structural parameter 'n': start 'two' is not an unsigned integer"},
      {md3("3.0", R"(<UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="-1"/>)"),
       "start '-1' is not an unsigned integer"},
      {md3("3.0", R"(<Float64 name="x" valueReference="4294967296" causality="output"/>)"),
       "valueReference '4294967296' is not an unsigned 32-bit integer"},
  };
  for (const auto& [text, message] : refused) EXPECT_HAS(error_of(text), message);
  // What the tables allow, and versions as the FMI 3 schema writes them, pass.
  EXPECT_EQ(error_of(md2(R"(<ScalarVariable name="n" valueReference="1" causality="output"><Integer/></ScalarVariable>)")),
            "(accepted)")
      << "a non-Real without variability is discrete";
  for (const std::string version : {"3.0", "3.0.1", "3.1", "3.0-beta.2"}) {
    EXPECT_EQ(error_of(md3(version, R"(<Float64 name="x" valueReference="1" causality="output"/>)")), "(accepted)")
        << version;
  }
}

TEST(BadFmu, ModelDescriptionWithADoctypeOrBadXml) {
  const auto dir = scratch_dir("bad_md_xml");
  auto entries = good_entries("signal", 3, dir);
  for (auto& e : entries) {
    if (e.name == "modelDescription.xml") {
      e.data.insert(e.data.find("<fmiModelDescription"),
                    "<!DOCTYPE x [<!ENTITY e SYSTEM \"file:///etc/passwd\">]>\n");
    }
  }
  EXPECT_HAS(load_error(make_zip(dir / "doctype.fmu", entries)), "DOCTYPE");
  for (auto& e : entries) {
    if (e.name == "modelDescription.xml") e.data = "<fmiModelDescription fmiVersion=\"3.0\"";
  }
  EXPECT_HAS(load_error(make_zip(dir / "broken.fmu", entries)), "not well-formed");
}

// A variable of a type gpmpc cannot drive yet (here the signal's output y made a Clock,
// and an array sized by a value reference that names no structural parameter) no
// longer refuses the whole FMU: it is left out, describe lists it, and only a scenario
// that names it is refused, with the reason.
TEST(BadFmu, UnsupportedVariablesAreLeftOutAndRefusedOnlyWhereUsed) {
  const auto dir = scratch_dir("bad_type");
  auto entries = good_entries("signal", 3, dir);
  for (auto& e : entries) {
    if (e.name == "modelDescription.xml") {
      const auto at = e.data.find("<Float64 name=\"y\"");
      ASSERT_NE(at, std::string::npos);
      e.data.replace(at, 8, "<Clock  ");
      const auto vars = e.data.find("</ModelVariables>");
      e.data.insert(vars, "    <Float64 name=\"table\" valueReference=\"900\" causality=\"parameter\" variability=\"fixed\" "
                          "start=\"1 2\"><Dimension valueReference=\"777\"/></Float64>\n  ");
    }
  }
  const auto fmu = make_zip(dir / "clock.fmu", entries);
  auto c = fmi::load_fmu(fmu, "s");
  EXPECT_FALSE(c->find_variable("y").has_value());
  EXPECT_TRUE(c->find_variable("amplitude").has_value());
  const auto unsupported = c->unsupported_variables();
  ASSERT_EQ(unsupported.size(), 2U);
  EXPECT_EQ(unsupported[0].first, "y");
  EXPECT_HAS(unsupported[0].second, "of type Clock");
  EXPECT_EQ(unsupported[1].first, "table");
  EXPECT_HAS(unsupported[1].second, "an array");
  auto r = cli({"describe", fmu.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_HAS(r.out, "not supported (left out; a scenario that names one is refused):\n  y: of type Clock");
  // A scenario that records y is refused, naming it and why.
  write_text(dir / "s.xml", "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
                            "  <component name=\"s\" fmu=\"clock.fmu\"/>\n"
                            "  <output file=\"o.csv\"><record variable=\"s.y\"/></output>\n</scenario>\n");
  r = cli({"validate", (dir / "s.xml").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_HAS(r.err, "s.xml:4: recorded variable 's.y'");
  EXPECT_HAS(r.err, "the FMU has it, but it is of type Clock");
}

TEST(BadFmu, ZipSlipEntriesAreRejectedBeforeAnythingIsWritten) {
  const auto dir = scratch_dir("bad_zipslip");
  const auto outside = dir / "evil.txt";
  auto entries = good_entries("signal", 2, dir);
  auto with = [&](Entry extra) {
    auto e = entries;
    e.insert(e.begin(), std::move(extra));
    return e;
  };
  EXPECT_HAS(load_error(make_zip(dir / "dotdot.fmu", with({"resources/../../../evil.txt", "x"}))),
             "'..' leaves the FMU directory");
  EXPECT_HAS(load_error(make_zip(dir / "absolute.fmu", with({"/tmp/gpmpc-evil.txt", "x"}))), "absolute path");
  EXPECT_HAS(load_error(make_zip(dir / "backslash.fmu", with({"resources\\..\\evil.txt", "x"}))), "backslash");
  EXPECT_HAS(load_error(make_zip(dir / "symlink.fmu", with({"resources/link", "/etc/passwd", S_IFLNK | 0777}))),
             "symbolic link");
  EXPECT_FALSE(std::filesystem::exists(outside));
  EXPECT_FALSE(std::filesystem::exists("/tmp/gpmpc-evil.txt"));
}

TEST(BadFmu, BinaryMissingARequiredFunction) {
  const auto dir = scratch_dir("bad_symbol");
  auto entries = good_entries("signal", 2, dir);
  for (auto& e : entries) {
    if (e.name.rfind("binaries/", 0) == 0) {
      e.data = read_text(std::filesystem::path(GPMPC_TEST_FMU_DIR) / "gpmpc_test_missing_symbols.so");
    }
  }
  const auto error = load_error(make_zip(dir / "nosym.fmu", entries));
  EXPECT_HAS(error, "lacks the required function fmi2Instantiate");
  EXPECT_HAS(error, "binaries/linux64/good.so");
}

TEST(BadFmu, WrongGuidIsRefusedByTheBinary) {
  const auto dir = scratch_dir("bad_guid");
  auto entries = good_entries("signal", 2, dir);
  for (auto& e : entries) {
    if (e.name == "modelDescription.xml") {
      const auto at = e.data.find("guid=\"{") + 7;
      e.data.replace(at, 8, "00000000");
    }
  }
  const auto error = load_error(make_zip(dir / "guid.fmu", entries));
  EXPECT_HAS(error, "fmi2Instantiate returned NULL");
  EXPECT_HAS(error, "does not match");  // the FMU's own logged reason
}

TEST(BadFmu, NoSuchFile) { EXPECT_HAS(load_error("/no/such/file.fmu"), "no such FMU file"); }

// A scenario referring to a bad FMU is bad input: exit 1, the scenario file and line.
TEST(BadFmu, InAScenarioIsReportedWithFileAndLine) {
  const auto dir = scratch_dir("bad_in_scenario");
  write_text(dir / "corrupt.fmu", "not a zip");
  write_text(dir / "s.xml",
             "<scenario name=\"s\">\n"
             "  <experiment stop=\"1\" step=\"0.1\"/>\n"
             "  <component name=\"a\" fmu=\"corrupt.fmu\"/>\n"
             "</scenario>\n");
  const auto r = cli({"run", (dir / "s.xml").string(), "-o", (dir / "s.csv").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_HAS(r.err, "s.xml:3");
  EXPECT_HAS(r.err, "corrupt.fmu");
  write_text(dir / "both.xml",
             "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
             "  <component name=\"a\" type=\"signal\" fmu=\"x.fmu\"/>\n</scenario>\n");
  const auto both = cli({"validate", (dir / "both.xml").string()});
  EXPECT_EQ(both.code, 1);
  EXPECT_HAS(both.err, "exactly one of the attributes 'type' and 'fmu'");
}

// A value reference outside the unsigned 32-bit range of fmi2ValueReference /
// fmi3ValueReference: validate refuses it as run does, with exit code 1 and the
// modelDescription's line (issue: run must never be the first to reject bad input).
TEST(BadFmu, OutOfRangeValueReferencesAreRefusedByValidateAsByRun) {
  const auto dir = scratch_dir("bad_value_reference");
  for (const int version : {2, 3}) {
    const auto exported = scratch_dir("bad_value_reference_" + std::to_string(version));
    const auto good = good_entries("signal", version, exported);
    for (const std::string bad : {"4294967296", "-1", "1e3", ""}) {
      auto entries = good;
      for (auto& e : entries) {
        if (e.name != "modelDescription.xml") continue;
        const auto at = e.data.find("valueReference=\"");
        ASSERT_NE(at, std::string::npos);
        const auto end = e.data.find('"', at + 16);
        e.data.replace(at + 16, end - at - 16, bad);
      }
      const std::string name = "vr" + std::to_string(version) + "_" + std::to_string(bad.size()) + ".fmu";
      make_zip(dir / name, entries);
      write_text(dir / "s.xml", "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
                                "  <component name=\"a\" fmu=\"" + name + "\"/>\n</scenario>\n");
      for (const bool validate : {true, false}) {
        const auto r = validate ? cli({"validate", (dir / "s.xml").string()})
                                : cli({"run", (dir / "s.xml").string(), "-o", (dir / "s.csv").string()});
        EXPECT_EQ(r.code, 1) << (validate ? "validate " : "run ") << bad << ": " << r.err;
        EXPECT_HAS(r.err, "s.xml:3: component 'a': " + (dir / name).string() + ": modelDescription.xml:");
        EXPECT_HAS(r.err, "valueReference '" + bad + "' is not an unsigned 32-bit integer");
      }
    }
  }
}

/// dir/integrator.fmu: the hand-written FMI 2 binary (tests/fmu/foreign_fmi2.cpp) with
/// the test's own modelDescription.xml.
std::filesystem::path foreign_fmi2_fmu(const std::filesystem::path& dir, const std::string& md) {
  return make_zip(dir / "integrator.fmu",
                  {{"modelDescription.xml", md},
                   {"binaries/linux64/integrator.so",
                    read_text(std::filesystem::path(GPMPC_TEST_FMU_DIR) / "gpmpc_test_foreign_fmi2.so")}});
}

// An FMU made by hand (tests/fmu/foreign_fmi2.cpp), not by gpmpc: an independent
// `time` first (so ScalarVariable indices are not value references), its own value
// references (FMI 2 counts them per type), an output whose dependencies attribute is
// absent (so: every input), one that lists `time`, and warnings from doStep, which the
// run reports and survives.
TEST(ForeignFmu, RunsInAScenarioWithItsOwnReferencesAndWarnings) {
  const auto dir = scratch_dir("foreign_fmu");
  const std::string md = R"(<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="integrator" guid="{f0f0f0f0-0000-0000-0000-000000000001}"
                     generationTool="by hand">
  <CoSimulation modelIdentifier="integrator" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="999" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="100" causality="parameter" variability="fixed"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="7" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="u_echo" valueReference="5" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="count" valueReference="3" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="over" valueReference="0" causality="output" variability="discrete"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5"/>
      <Unknown index="6" dependencies="1"/>
      <Unknown index="7" dependencies="3"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
)";
  const auto fmu = foreign_fmi2_fmu(dir, md);

  auto c = fmi::load_fmu(fmu, "i");
  EXPECT_EQ(c->variable(c->value_reference("u_echo")).dependencies,
            std::vector<ValueReference>{c->value_reference("u")});
  EXPECT_TRUE(c->variable(c->value_reference("y")).dependencies.empty());
  EXPECT_EQ(c->variable(c->value_reference("count")).type, ValueType::integer);
  EXPECT_EQ(c->variable(c->value_reference("over")).type, ValueType::boolean);
  EXPECT_EQ(c->variable(c->value_reference("over")).dependencies,
            std::vector<ValueReference>{c->value_reference("u")});
  EXPECT_TRUE(c->variable(c->value_reference("count")).dependencies.empty());  // time is no input
  EXPECT_FALSE(c->find_variable("time").has_value());

  write_text(dir / "s.xml",
             "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
             "  <component name=\"src\" type=\"signal\">\n"
             "    <parameter name=\"step_time\" value=\"0.5\"/><parameter name=\"step_height\" value=\"1.5\"/>\n"
             "  </component>\n"
             "  <component name=\"f\" fmu=\"integrator.fmu\"/>\n"
             "  <connection from=\"src.y\" to=\"f.u\"/>\n"
             "  <output file=\"s.csv\"><record component=\"f\"/></output>\n</scenario>\n");
  testing::internal::CaptureStderr();
  const auto r = cli({"run", (dir / "s.xml").string(), "-o", (dir / "s.csv").string()});
  const std::string warnings = testing::internal::GetCapturedStderr();
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_HAS(warnings, "integrator.fmu (component 'f'): fmi2DoStep at t = 0.5 s returned fmi2Warning");
  EXPECT_HAS(warnings, "u = 1.5 exceeds 1");
  EXPECT_HAS(r.out, "fmu_warnings=5");
  // The last row: time, y, u_echo, count, over. u = 0 before t = 0.5 and 1.5 from it
  // (held over each step); y integrates gain * u over five steps of 0.1 s.
  const std::string csv = read_text(dir / "s.csv");
  std::istringstream lines(csv);
  std::string header, line, last;
  std::getline(lines, header);
  EXPECT_EQ(header, "time,f.y,f.u_echo,f.count,f.over");
  while (std::getline(lines, line)) last = line;
  std::istringstream cells(last);
  std::vector<std::string> v;
  for (std::string cell; std::getline(cells, cell, ',');) v.push_back(cell);
  ASSERT_EQ(v.size(), 5u) << last;
  EXPECT_EQ(v[0], "1");
  EXPECT_NEAR(std::stod(v[1]), 1.5, 1e-12);  // five sums of 0.3 in binary floating point
  EXPECT_EQ(v[2], "1.5");
  EXPECT_EQ(v[3], "10");
  EXPECT_TRUE(v[4] == "1" || v[4] == "true") << v[4];
}

// An FMU that ends the simulation (fmi2Discard with fmi2Terminated, FMI 2.0.1 §4.2.3,
// as the Reference-FMUs' Stair does) ends the run after that step: the run is complete,
// its CSV is final and stops at the FMU's last successful time, and the summary says who
// ended it. Without fmi2Terminated, fmi2Discard is an error as before.
TEST(ForeignFmu, AnFmuThatEndsTheSimulationEndsTheRun) {
  const auto dir = scratch_dir("foreign_fmu_end");
  const std::string md = R"(<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="integrator" guid="{f0f0f0f0-0000-0000-0000-000000000001}">
  <CoSimulation modelIdentifier="integrator" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="end_at" valueReference="101" causality="parameter" variability="fixed"><Real start="0.55"/></ScalarVariable>
    <ScalarVariable name="count" valueReference="3" causality="output" variability="discrete"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2" dependencies=""/></Outputs></ModelStructure>
</fmiModelDescription>
)";
  (void)foreign_fmi2_fmu(dir, md);
  write_text(dir / "s.xml",
             "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
             "  <component name=\"f\" fmu=\"integrator.fmu\"/>\n"
             "  <output file=\"s.csv\"><record component=\"f\"/></output>\n</scenario>\n");
  auto r = cli({"run", (dir / "s.xml").string(), "-o", (dir / "s.csv").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_HAS(r.out, "component 'f' ended the simulation at t = 0.6000000000000001 s, before the stop time (6 of 10 steps)");
  EXPECT_EQ(read_text(dir / "s.csv"), "time,f.count\n0,0\n0.1,1\n0.2,2\n0.30000000000000004,3\n0.4,4\n0.5,5\n0.6000000000000001,6\n");  // t_6 = 6 * 0.1
  EXPECT_TRUE(partial_files(dir / "s.csv").empty());
  // The same FMU whose step past the end is not a termination: end_at beyond the stop
  // time, so the run goes on to t = 1.
  r = cli({"run", (dir / "s.xml").string(), "-o", (dir / "s2.csv").string(), "--set", "f.end_at=5"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.find("ended the simulation"), std::string::npos) << r.out;
  EXPECT_NE(read_text(dir / "s2.csv").find("\n1,10\n"), std::string::npos);

  // In a study, a run the FMU ended early is completed, but its metrics cover a
  // shorter flight: runs.csv says when it ended, and the study says so plainly.
  r = cli({"run", (dir / "s.xml").string(), "--runs", "1", "--sweep", "f.end_at=0.55,5", "-o", (dir / "study").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_HAS(r.err, "run 0 (seed 1, f.end_at=0.55) ended early: component 'f' ended the simulation at t = "
                    "0.6000000000000001 s, before the stop time (6 of 10 steps)");
  EXPECT_EQ(r.err.find("run 1 (seed"), std::string::npos) << r.err;
  EXPECT_HAS(r.out, "2 of 2 runs completed");
  EXPECT_HAS(r.out, "1 of them ended before the stop time");
  const auto runs = read_text(dir / "study" / "runs.csv");
  EXPECT_HAS(runs, "run.ended_at_s");
  EXPECT_HAS(runs, "\n0,1,0.55,");
  // The early run has the time, the full run an empty cell in that column.
  std::istringstream lines(runs);
  std::string line, head;
  std::vector<std::string> rows;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (head.empty()) head = line; else rows.push_back(line);
  }
  ASSERT_EQ(rows.size(), 2u) << runs;
  auto cell = [](const std::string& text, std::size_t k) {
    std::vector<std::string> cells;
    std::string c;
    std::istringstream in(text);
    while (std::getline(in, c, ',')) cells.push_back(c);
    if (!text.empty() && text.back() == ',') cells.emplace_back();
    return k < cells.size() ? cells[k] : std::string("<none>");
  };
  std::size_t column = 0;
  for (std::size_t k = 0;; ++k) {
    const auto name = cell(head, k);
    ASSERT_NE(name, "<none>") << head;
    if (name == "run.ended_at_s") {
      column = k;
      break;
    }
  }
  EXPECT_EQ(cell(rows[0], column), "0.6000000000000001");
  EXPECT_EQ(cell(rows[1], column), "");
}

// FMI 2 aliases: variables that share a value reference and base type (FMI 2.0.1
// §2.2.7) are one FMU value under several names, as Modelica tools write them by the
// hundred. Each name is a variable of its own that reads that value; an FMI 3
// description may not repeat a value reference (it declares aliases as <Alias>).
TEST(ForeignFmu, Fmi2AliasesReadTheValueTheyShare) {
  const auto dir = scratch_dir("foreign_fmu_alias");
  const std::string md = R"(<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="integrator" guid="{f0f0f0f0-0000-0000-0000-000000000001}">
  <CoSimulation modelIdentifier="integrator" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="gain" valueReference="100" causality="parameter" variability="fixed"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="7" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="body.y" valueReference="3" causality="local"><Real/></ScalarVariable>
    <ScalarVariable name="u_again" valueReference="7" causality="input"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="3" dependencies=""/></Outputs></ModelStructure>
</fmiModelDescription>
)";
  const auto fmu = foreign_fmi2_fmu(dir, md);
  write_text(dir / "s.xml",
             "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
             "  <component name=\"src\" type=\"signal\"><parameter name=\"step_height\" value=\"0.5\"/></component>\n"
             "  <component name=\"f\" fmu=\"integrator.fmu\"/>\n"
             "  <connection from=\"src.y\" to=\"f.u\"/>\n"
             "  <output file=\"s.csv\"><record variable=\"f.y\"/><record variable=\"f.body.y\"/></output>\n</scenario>\n");
  const auto r = cli({"run", (dir / "s.xml").string(), "-o", (dir / "s.csv").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  std::istringstream lines(read_text(dir / "s.csv"));
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line, "time,f.y,f.body.y");
  int rows = 0;
  while (std::getline(lines, line)) {
    const auto first = line.find(',');
    const auto second = line.find(',', first + 1);
    EXPECT_EQ(line.substr(first + 1, second - first - 1), line.substr(second + 1)) << line;
    ++rows;
  }
  EXPECT_EQ(rows, 11);
  EXPECT_NE(read_text(dir / "s.csv").find(",1,1\n"), std::string::npos) << "y reaches gain * 0.5 * 1 s = 1";
  // A second name that could be set would overwrite the first one's value: left out,
  // listed by describe, refused where a scenario uses it.
  const auto d = cli({"describe", (dir / "integrator.fmu").string()});
  EXPECT_HAS(d.out, "u_again");
  EXPECT_HAS(d.out, "an alias of 'u' that can be set; set 'u'");
  // FMI 3 <Alias> elements: an output's alias is a variable of its own; an input's is
  // left out for the same reason.
  const std::string md3_alias = R"(<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="t">
  <CoSimulation modelIdentifier="m"/>
  <ModelVariables>
    <Float64 name="u" valueReference="1" causality="input" start="0"><Alias name="u2"/></Float64>
    <Float64 name="y" valueReference="3" causality="output"><Alias name="body.y"/><Alias name="y_too"/></Float64>
  </ModelVariables>
  <ModelStructure><Output valueReference="3" dependencies="1"/></ModelStructure>
</fmiModelDescription>
)";
  EXPECT_EQ(fmi::parse_model_description(md3_alias, "m.xml"), 4u) << "u, y, body.y and y_too";
  // FMI 3: the same repetition is an error naming the value reference.
  const std::string md3 = R"(<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="t">
  <CoSimulation modelIdentifier="m"/>
  <ModelVariables>
    <Float64 name="y" valueReference="3" causality="output"/>
    <Float64 name="body.y" valueReference="3" causality="local"/>
  </ModelVariables>
</fmiModelDescription>
)";
  try {
    (void)fmi::parse_model_description(md3, "m.xml");
    ADD_FAILURE() << "a repeated FMI 3 value reference was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("value reference 3 is used twice"), std::string::npos) << e.what();
  }
}

// An FMI 3 FMU made by hand (tests/fmu/foreign_fmi3.cpp) with variables of the types
// gpmpc converts: Float32 to and from Real; Int8, UInt16, UInt32, UInt64 and
// Enumeration to and from Integer, range-checked both ways.
std::filesystem::path typed_fmi3_fmu(const std::filesystem::path& dir) {
  const std::string md = R"(<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="typed" instantiationToken="{f0f0f0f0-0000-0000-0000-000000000003}">
  <CoSimulation modelIdentifier="typed"/>
  <TypeDefinitions>
    <EnumerationType name="Mode"><Item name="a" value="0"/><Item name="b" value="1"/><Item name="c" value="2"/></EnumerationType>
  </TypeDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float32 name="gain" valueReference="10" causality="parameter" variability="fixed" start="2"/>
    <Float32 name="u" valueReference="1" causality="input" start="0"/>
    <Float32 name="y" valueReference="2" causality="output"/>
    <Int8 name="k" valueReference="3" causality="parameter" variability="fixed" start="0"/>
    <Int8 name="k_next" valueReference="4" causality="output" variability="discrete"/>
    <UInt64 name="big" valueReference="5" causality="output" variability="discrete"/>
    <UInt32 name="scale" valueReference="6" causality="parameter" variability="fixed" start="1"/>
    <UInt16 name="count" valueReference="7" causality="output" variability="discrete"/>
    <Enumeration name="mode" declaredType="Mode" valueReference="8" causality="output" variability="discrete"/>
    <Float64 name="vec" valueReference="20" causality="output" variability="discrete"><Dimension start="3"/></Float64>
    <Float32 name="w" valueReference="21" causality="parameter" variability="fixed" start="0.5 0.25"><Dimension valueReference="30"/></Float32>
    <Float32 name="wsum" valueReference="22" causality="output" variability="discrete"/>
    <UInt64 name="n" valueReference="30" causality="structuralParameter" variability="fixed" start="2"/>
    <Binary name="tag" valueReference="40" causality="parameter" variability="fixed"><Start value="0a0b"/></Binary>
    <Binary name="tag_rev" valueReference="41" causality="output" variability="discrete"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="4" dependencies=""/>
    <Output valueReference="5" dependencies=""/>
    <Output valueReference="7" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="20" dependencies=""/>
    <Output valueReference="22" dependencies=""/>
    <Output valueReference="41" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
)";
  return make_zip(dir / "typed.fmu",
                  {{"modelDescription.xml", md},
                   {"binaries/x86_64-linux/typed.so",
                    read_text(std::filesystem::path(GPMPC_TEST_FMU_DIR) / "gpmpc_test_foreign_fmi3.so")}});
}

std::string typed_scenario(const std::string& sets) {
  return "<scenario name=\"s\">\n  <experiment stop=\"0.5\" step=\"0.1\"/>\n"
         "  <component name=\"src\" type=\"signal\">\n"
         "    <parameter name=\"step_time\" value=\"0.2\"/><parameter name=\"step_height\" value=\"0.1\"/>\n"
         "  </component>\n"
         "  <component name=\"f\" fmu=\"typed.fmu\">\n" + sets + "  </component>\n"
         "  <connection from=\"src.y\" to=\"f.u\"/>\n"
         "  <output file=\"s.csv\"><record component=\"f\"/></output>\n</scenario>\n";
}

TEST(ForeignFmu3, Float32AndIntegerTypesAreConvertedOnEveryTransfer) {
  const auto dir = scratch_dir("foreign_fmu3");
  const auto fmu = typed_fmi3_fmu(dir);
  auto c = fmi::load_fmu(fmu, "f");
  ASSERT_EQ(c->unsupported_variables().size(), 1U);  // n: a structural parameter, which still sizes w
  EXPECT_EQ(c->unsupported_variables()[0].first, "n");
  for (const char* name : {"gain", "u", "y", "vec[1]", "vec[2]", "vec[3]", "w[1]", "w[2]", "wsum"}) {
    EXPECT_EQ(c->variable(c->value_reference(name)).type, ValueType::real) << name;
  }
  EXPECT_FALSE(c->find_variable("vec").has_value());
  for (const char* name : {"k", "k_next", "big", "scale", "count", "mode"}) {
    EXPECT_EQ(c->variable(c->value_reference(name)).type, ValueType::integer) << name;
  }
  write_text(dir / "s.xml", typed_scenario("    <parameter name=\"k\" value=\"-100\"/>\n"
                                           "    <parameter name=\"scale\" value=\"1000000\"/>\n"
                                           "    <parameter name=\"w[2]\" value=\"0.75\"/>\n"
                                           "    <parameter name=\"tag\" value=\"01A2ff\"/>\n"));
  const auto r = cli({"run", (dir / "s.xml").string(), "-o", (dir / "s.csv").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  std::istringstream lines(read_text(dir / "s.csv"));
  std::string header, line, last;
  std::getline(lines, header);
  EXPECT_EQ(header, "time,f.y,f.k_next,f.big,f.count,f.mode,f.vec[1],f.vec[2],f.vec[3],f.wsum,f.tag_rev");
  while (std::getline(lines, line)) last = line;
  // After five steps: y = gain * u as a float, u = 0.1 held from t = 0.2 (0.1 rounded to
  // float, times 2, widened exactly); k_next = -99; big = 5 * 10^6; count 5; mode 5 % 3.
  const double y = static_cast<double>(2.0F * static_cast<float>(0.1));
  // The arrays: vec = 5 * (1, 2, 3); w = (0.5, 0.75), its second element set by name.
  // Binary as hex text: tag set to 01 a2 ff, so tag_rev is ff a2 01.
  EXPECT_EQ(last, "0.5," + format_real(y) + ",-99,5000000,5,2,5,10,15,1.25,\"ffa201\"");  // strings are quoted
}

// A step of an FMU of mixed FMI 3 types (Float32, the integer widths, an array, Binary)
// moves every value through buffers the driver keeps: after the first steps, no
// allocation at all.
TEST(ForeignFmu3, StepsAllocateNothing) {
  const auto dir = scratch_dir("foreign_fmu3_allocations");
  auto c = fmi::load_fmu(typed_fmi3_fmu(dir), "f");
  const auto u = c->value_reference("u");
  std::vector<ValueReference> outputs;
  for (const char* name : {"y", "k_next", "big", "count", "mode", "vec[1]", "wsum", "tag_rev"}) {
    outputs.push_back(c->value_reference(name));
  }
  c->setup_experiment(0, std::nullopt, std::nullopt);
  c->enter_initialization_mode();
  c->exit_initialization_mode();
  double t = 0, sum = 0;
  auto step = [&] {
    c->set_real(u, 0.01 * t);
    c->do_step(t, 0.1);
    t += 0.1;
    for (const auto vr : outputs) {
      const auto& v = c->variable(vr);
      if (v.type == ValueType::real) sum += c->get_real(vr);
      else if (v.type == ValueType::integer) sum += c->get_integer(vr);
      else sum += static_cast<double>(c->get_string(vr).size());
    }
  };
  for (int k = 0; k < 5; ++k) step();  // buffers reach their sizes
  const long before = allocations.load();
  for (int k = 0; k < 100; ++k) step();
  EXPECT_EQ(allocations.load() - before, 0) << "allocations in 100 steps";
  EXPECT_GT(sum, 0);  // the values were read
}

TEST(ForeignFmu3, ValuesOutOfRangeForEitherSideAreErrorsNamingTheVariable) {
  const auto dir = scratch_dir("foreign_fmu3_range");
  (void)typed_fmi3_fmu(dir);
  // Into the FMU: 300 is no Int8.
  write_text(dir / "k.xml", typed_scenario("    <parameter name=\"k\" value=\"300\"/>\n"));
  auto r = cli({"run", (dir / "k.xml").string(), "-o", (dir / "k.csv").string()});
  EXPECT_NE(r.code, 0);
  EXPECT_HAS(r.err, "f.k: 300 does not fit the FMU's Int8 variable (-128..127)");
  // Out of it: the third step's count * scale = 3 * 10^9 is beyond a 32-bit Integer.
  write_text(dir / "big.xml", typed_scenario("    <parameter name=\"scale\" value=\"1000000000\"/>\n"));
  r = cli({"run", (dir / "big.xml").string(), "-o", (dir / "big.csv").string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_HAS(r.err, "f.big: 3000000000 from the FMU's UInt64 variable does not fit gpmpc's Integer (-2147483648..2147483647)");
  EXPECT_FALSE(std::filesystem::exists(dir / "big.csv"));  // a failed run leaves no complete-looking output
  // A Float32 input beyond the float range.
  write_text(dir / "f.xml", "<scenario name=\"s\">\n  <experiment stop=\"0.5\" step=\"0.1\"/>\n"
                            "  <component name=\"src\" type=\"signal\"><parameter name=\"offset\" value=\"1e300\"/></component>\n"
                            "  <component name=\"f\" fmu=\"typed.fmu\"/>\n"
                            "  <connection from=\"src.y\" to=\"f.u\"/>\n"
                            "  <output file=\"f.csv\"><record variable=\"f.y\"/></output>\n</scenario>\n");
  r = cli({"run", (dir / "f.xml").string(), "-o", (dir / "f.csv").string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_HAS(r.err, "f.u: 1e+300 does not fit the FMU's Float32 variable");
  EXPECT_HAS(r.err, "(the value came from src.y through their connection)");  // both ends named
  // Binary values are set from hex text: two digits per byte.
  write_text(dir / "b.xml", typed_scenario("    <parameter name=\"tag\" value=\"abc\"/>\n"));
  r = cli({"run", (dir / "b.xml").string(), "-o", (dir / "b.csv").string()});
  EXPECT_NE(r.code, 0);
  EXPECT_HAS(r.err, "f.tag: 'abc' is not hex text, which the FMU's Binary variable is set from");
}

class FailingFmu : public testing::TestWithParam<int> {};

TEST_P(FailingFmu, DoStepErrorStopsTheRunWithTheFmusMessage) {
  const int version = GetParam();
  const auto dir = scratch_dir("failing_fmu_" + std::to_string(version));
  const auto fmu = export_type("failing_step", dir, version, "failing", {"fail_time=0.5"}, {}, true);
  write_text(dir / "s.xml",
             "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
             "  <component name=\"src\" type=\"signal\"/>\n"
             "  <component name=\"f\" fmu=\"" + fmu.string() + "\"/>\n"
             "  <connection from=\"src.y\" to=\"f.u\"/>\n"
             "  <output file=\"s.csv\"><record variable=\"f.y\"/></output>\n</scenario>\n");
  const auto csv = dir / "s.csv";
  const auto r = cli({"run", (dir / "s.xml").string(), "-o", csv.string(), "--quiet"});
  EXPECT_EQ(r.code, 2) << r.err;
  const std::string doStep = version == 2 ? "fmi2DoStep" : "fmi3DoStep";
  EXPECT_HAS(r.err, "failing.fmu");
  EXPECT_HAS(r.err, "component 'f'");
  EXPECT_HAS(r.err, doStep + " at t = 0.5 s returned " + (version == 2 ? "fmi2Error" : "fmi3Error"));
  EXPECT_HAS(r.err, "deliberate failure at t = 0.5");  // logged by the FMU
  EXPECT_HAS(r.out + r.err, "run stopped at t = 0.5 s");
  EXPECT_FALSE(std::filesystem::exists(csv)) << "no CSV that looks complete";
  EXPECT_EQ(test::partial_files(csv).size(), 1u);
}

INSTANTIATE_TEST_SUITE_P(Fmi, FailingFmu, testing::Values(2, 3));

}  // namespace
}  // namespace gpmpc::test
