// FMU export and import: round trips against the native components, the structural
// rules of modelDescription.xml (checked from the FMI 2.0.1 and 3.0 specifications,
// independently of the generator), the exported symbols and the binaries' dependencies.

#include <dlfcn.h>
#include <sys/stat.h>
#include <gtest/gtest.h>
#include <libxml/parser.h>
#include <libxml/tree.h>

#include <array>
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "cli_runner.hpp"
#include "components/error.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "components/fmi/fmu_import.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/model_file.hpp"
#include "fmu_test_support.hpp"

namespace gpmpc::test {
namespace {

// --- round trips ---------------------------------------------------------------------------

/// One FMU per (type, version), exported once per test process (ctest runs the tests
/// in parallel processes, hence a directory of the process's own, removed at exit).
const std::filesystem::path& exported(const std::string& type, int version) {
  static std::map<std::pair<std::string, int>, std::filesystem::path> cache;
  static const fmi::TemporaryDirectory dir("gpmpc-test-fmu-exports-");
  auto& path = cache[{type, version}];
  if (path.empty()) {
    // The GP controllers need a model to export; the shipped ones.
    std::vector<std::string> sets;
    if (type == "gpmpc_translation") sets.push_back("model=" + (source_dir() / "scenarios/models/translation.xml").string());
    if (type == "gpmpc_rotation") sets.push_back("model=" + (source_dir() / "scenarios/models/rotation.xml").string());
    path = export_type(type, dir.path(), version, type + "_v" + std::to_string(version), sets);
  }
  return path;
}

std::string run_csv(const std::filesystem::path& scenario, const std::filesystem::path& csv) {
  const auto r = cli({"run", scenario.string(), "-o", csv.string(), "--quiet"});
  EXPECT_EQ(r.code, 0) << r.err;
  return read_text(csv);
}

class RoundTrip : public testing::TestWithParam<std::tuple<std::string, int>> {};

// Each component of a shipped scenario replaced by its FMU, one at a time (a mix of
// native and FMU components) and all at once: the CSV is byte-identical to the native
// run. Identical, not close: the FMU runs the same compiled code on the same doubles,
// and values cross the C API unchanged.
TEST_P(RoundTrip, ShippedScenarioIsByteIdenticalWithFmuComponents) {
  const auto& [scenario, version] = GetParam();
  const auto dir = scratch_dir("roundtrip_" + scenario + "_" + std::to_string(version));
  const auto path = source_dir() / "scenarios" / (scenario + ".xml");
  const std::string xml = read_text(path);
  const std::string native = run_csv(path, dir / "native.csv");
  ASSERT_FALSE(native.empty());

  std::map<std::string, std::filesystem::path> all;
  for (const auto& [name, type] : component_types(xml)) {
    all[name] = exported(type, version);
    const auto mixed = dir / ("with_" + name + ".xml");
    write_text(mixed, with_fmus(xml, {{name, all[name]}}));
    EXPECT_EQ(run_csv(mixed, dir / ("with_" + name + ".csv")), native) << name << " as an FMU changes the results";
  }
  ASSERT_GE(all.size(), 2u);
  const auto every = dir / "all_fmus.xml";
  write_text(every, with_fmus(xml, all));
  EXPECT_EQ(run_csv(every, dir / "all_fmus.csv"), native) << "all components as FMUs change the results";
}

INSTANTIATE_TEST_SUITE_P(Shipped, RoundTrip,
                         testing::Combine(testing::Values("hover", "step", "lorenz_cascade"), testing::Values(2, 3)),
                         [](const auto& test_info) {
                           return std::get<0>(test_info.param) + "_fmi" + std::to_string(std::get<1>(test_info.param));
                         });

// --- archives as other tools write them ------------------------------------------------

/// The files of an FMU, by their path inside it.
std::map<std::string, std::string> fmu_files(const std::filesystem::path& fmu, const std::filesystem::path& dir) {
  fmi::unpack_archive(fmu, dir);
  std::map<std::string, std::string> files;
  for (const auto& f : std::filesystem::recursive_directory_iterator(dir)) {
    if (f.is_regular_file()) files[std::filesystem::relative(f.path(), dir).generic_string()] = read_text(f.path());
  }
  return files;
}

/// The step scenario with every component an FMU made by `repack` from our export.
std::string step_with_repacked_fmus(int version, const std::filesystem::path& dir,
                                    const std::function<std::filesystem::path(const std::filesystem::path&, const std::string&)>& repack) {
  const auto path = source_dir() / "scenarios" / "step.xml";
  const std::string xml = read_text(path);
  std::map<std::string, std::filesystem::path> fmus;
  for (const auto& [name, type] : component_types(xml)) fmus[name] = repack(exported(type, version), name);
  write_text(dir / "repacked.xml", with_fmus(xml, fmus));
  return run_csv(dir / "repacked.xml", dir / "repacked.csv");
}

class ForeignArchive : public testing::TestWithParam<int> {};

// `cmake -E tar cf X.fmu --format=zip` (libarchive underneath, as the FMI standard's
// example FMUs are packed) sets the data-descriptor bit with the sizes in the local
// headers too, and stores directory entries.
TEST_P(ForeignArchive, RepackedByCmakeRunsLikeTheOriginal) {
  const int version = GetParam();
  const auto dir = scratch_dir("cmake_zip_" + std::to_string(version));
  const std::string native = run_csv(source_dir() / "scenarios" / "step.xml", dir / "native.csv");
  const std::string repacked = step_with_repacked_fmus(version, dir, [&](const std::filesystem::path& fmu, const std::string& name) {
    const auto tree = dir / ("tree_" + name);
    (void)fmu_files(fmu, tree);
    const auto out = dir / (name + ".fmu");
    const std::string command = "cd '" + tree.string() + "' && '" GPMPC_CMAKE_COMMAND "' -E tar cf '" + out.string() +
                                "' --format=zip modelDescription.xml binaries resources documentation";
    EXPECT_EQ(std::system(command.c_str()), 0) << command;
    return out;
  });
  EXPECT_EQ(repacked, native);
}

/// CRC-32 (IEEE), bit by bit: the zip checksum, for the hand-written archives below.
std::uint32_t crc32(const std::string& data) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (const unsigned char byte : data) {
    c ^= byte;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

struct HandEntry {
  std::string name, data;
  unsigned mode = 0600;  ///< Unix mode in the external attributes: no file-type bits by default
};

/// A zip written byte by byte, stored (no compression), every entry with the
/// data-descriptor bit and a descriptor after its data, as streaming writers make them.
/// `sizes_in_local_header`: libarchive's form (sizes and CRC also in the local header);
/// otherwise zeros there, the classic streaming form.
std::string hand_zip(const std::vector<HandEntry>& entries, bool sizes_in_local_header) {
  std::string zip, central;
  auto u16 = [](std::string& s, unsigned v) {
    s += static_cast<char>(v & 0xFF);
    s += static_cast<char>((v >> 8) & 0xFF);
  };
  auto u32 = [&](std::string& s, std::uint32_t v) {
    u16(s, v & 0xFFFF);
    u16(s, v >> 16);
  };
  for (const auto& e : entries) {
    const auto offset = static_cast<std::uint32_t>(zip.size());
    const std::uint32_t crc = crc32(e.data), size = static_cast<std::uint32_t>(e.data.size());
    u32(zip, 0x04034b50);  // local file header
    u16(zip, 20);          // version needed: 2.0
    u16(zip, 0x0008);      // flags: data descriptor
    u16(zip, 0);           // stored
    u16(zip, 0);           // time
    u16(zip, 0x21);        // date: 1980-01-01
    u32(zip, sizes_in_local_header ? crc : 0);
    u32(zip, sizes_in_local_header ? size : 0);
    u32(zip, sizes_in_local_header ? size : 0);
    u16(zip, static_cast<unsigned>(e.name.size()));
    u16(zip, 0);  // extra
    zip += e.name + e.data;
    u32(zip, 0x08074b50);  // data descriptor, with its optional signature
    u32(zip, crc);
    u32(zip, size);
    u32(zip, size);
    u32(central, 0x02014b50);  // central directory header
    u16(central, 0x0314);      // made by: Unix, spec 2.0
    u16(central, 20);
    u16(central, 0x0008);
    u16(central, 0);
    u16(central, 0);
    u16(central, 0x21);
    u32(central, crc);
    u32(central, size);
    u32(central, size);
    u16(central, static_cast<unsigned>(e.name.size()));
    u16(central, 0);  // extra
    u16(central, 0);  // comment
    u16(central, 0);  // disk
    u16(central, 0);  // internal attributes
    u32(central, static_cast<std::uint32_t>(e.mode) << 16);
    u32(central, offset);
    central += e.name;
  }
  const auto central_offset = static_cast<std::uint32_t>(zip.size());
  zip += central;
  u32(zip, 0x06054b50);  // end of central directory
  u16(zip, 0);
  u16(zip, 0);
  u16(zip, static_cast<unsigned>(entries.size()));
  u16(zip, static_cast<unsigned>(entries.size()));
  u32(zip, static_cast<std::uint32_t>(central.size()));
  u32(zip, central_offset);
  u16(zip, 0);
  return zip;
}

// As Python's zipfile.writestr and other streaming writers make them: entries with a
// data descriptor, in both local-header forms, and Unix modes without file-type bits.
TEST_P(ForeignArchive, HandWrittenWithDataDescriptorsAndTypelessModesRunsLikeTheOriginal) {
  const int version = GetParam();
  const auto dir = scratch_dir("hand_zip_" + std::to_string(version));
  const std::string native = run_csv(source_dir() / "scenarios" / "step.xml", dir / "native.csv");
  for (const bool sizes : {true, false}) {
    SCOPED_TRACE(sizes ? "sizes in the local headers" : "zeros in the local headers");
    const std::string repacked = step_with_repacked_fmus(version, dir, [&](const std::filesystem::path& fmu, const std::string& name) {
      std::vector<HandEntry> entries;
      for (const auto& [path, data] : fmu_files(fmu, dir / ("tree_" + name + (sizes ? "_s" : "_z")))) entries.push_back({path, data});
      const auto out = dir / (name + (sizes ? "_s" : "_z") + ".fmu");
      write_text(out, hand_zip(entries, sizes));
      return out;
    });
    EXPECT_EQ(repacked, native);
  }
}

INSTANTIATE_TEST_SUITE_P(Fmi, ForeignArchive, testing::Values(2, 3),
                         [](const auto& test_info) { return "fmi" + std::to_string(test_info.param); });

TEST(ForeignArchiveBad, SpecialFilesDuplicatesAndLiesAreStillRefused) {
  const auto dir = scratch_dir("hand_zip_bad");
  auto files = fmu_files(exported("signal", 2), dir / "tree");
  std::vector<HandEntry> good;
  for (const auto& [path, data] : files) good.push_back({path, data});
  auto error_of = [&](std::vector<HandEntry> entries, const std::string& name) {
    const auto fmu = dir / name;
    write_text(fmu, hand_zip(entries, true));
    try {
      fmi::unpack_archive(fmu, dir / ("unpacked_" + name));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  auto with = [&](HandEntry extra) {
    auto e = good;
    e.insert(e.begin(), std::move(extra));
    return e;
  };
  EXPECT_NE(error_of(with({"resources/pipe", "", S_IFIFO | 0600}), "fifo.fmu").find("not a regular file or directory"),
            std::string::npos);
  EXPECT_NE(error_of(with({"resources/dev", "", S_IFCHR | 0600}), "dev.fmu").find("not a regular file or directory"),
            std::string::npos);
  EXPECT_NE(error_of(with({"resources/link", "/etc/passwd", S_IFLNK | 0777}), "link.fmu").find("symbolic link"),
            std::string::npos);
  EXPECT_NE(error_of(with({"modelDescription.xml", "<x/>"}), "twice.fmu").find("a second entry of that name with other contents"),
            std::string::npos);
  // The same entry twice with the same contents is no guess (the FMI standard's own
  // Roberts.fmu repeats its extra/ files): accepted.
  EXPECT_EQ(error_of(with(good.back()), "same_twice.fmu"), "(accepted)");
  EXPECT_NE(error_of(with({"resources/../../evil.txt", "x"}), "slip.fmu").find("'..' leaves the FMU directory"),
            std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(dir / "evil.txt"));
  // A CRC that does not match the data: libzip's check on reading.
  auto bad_crc = hand_zip(good, true);
  // In a local header the name is followed by the data (no extra field here).
  const auto at = bad_crc.find("modelDescription.xml<?xml");
  ASSERT_NE(at, std::string::npos);
  bad_crc[at + 30] ^= 0x01;  // a byte inside the XML declaration
  write_text(dir / "crc.fmu", bad_crc);
  try {
    fmi::unpack_archive(dir / "crc.fmu", dir / "unpacked_crc");
    ADD_FAILURE() << "a corrupt entry was unpacked";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("entry 'modelDescription.xml' rejected: corrupt data: CRC error"),
              std::string::npos)
        << e.what();
  }
}

// The MPC controllers of the shipped GP-MPC, PMPC and NMPC scenarios as FMUs: the GP
// models travel in the FMU (converted to their text form at export), the binaries
// carry NLopt beside them, and the CSV is byte-identical to the native run's. The
// flights are cut to 10 s (1000 solves per controller) to keep the test short.
class MpcRoundTrip : public testing::TestWithParam<std::tuple<std::string, int>> {};

TEST_P(MpcRoundTrip, ControllersAsFmusGiveTheNativeCsv) {
  const auto& [param, version] = GetParam();
  // "_linear_mean": the G-PMPC scenario with a translation model whose positions have a
  // linear prior mean, retrained here on the shipped model's own rows.
  const std::string suffix = "_linear_mean";
  const bool linear = param.size() > suffix.size() && param.ends_with(suffix);
  const std::string scenario = linear ? param.substr(0, param.size() - suffix.size()) : param;
  const auto dir = scratch_dir("mpc_roundtrip_" + param + "_" + std::to_string(version));
  std::filesystem::copy(source_dir() / "scenarios" / "models", dir / "models");
  if (linear) {
    const auto shipped = gp::read_model(dir / "models" / "translation.xml");
    gp::TrainingOptions options;
    options.linear_mean = {true, false, true, false, true, false};
    auto model = gp::GpModel::train(shipped.input_names(), shipped.target_names(), shipped.training_inputs(),
                                    shipped.training_targets(), shipped.scaling(), options);
    model.set_sample_period(shipped.sample_period());
    ASSERT_TRUE(model.linear_mean().has_value());
    gp::write_model(model, dir / "models" / "translation.xml");
  }
  std::string xml = read_text(source_dir() / "scenarios" / (scenario + ".xml"));
  const std::string stop = "stop=\"100\"";
  ASSERT_NE(xml.find(stop), std::string::npos);
  xml.replace(xml.find(stop), stop.size(), "stop=\"10\"");
  write_text(dir / "native.xml", xml);
  const std::string native = run_csv(dir / "native.xml", dir / "native.csv");
  ASSERT_FALSE(native.empty());

  std::map<std::string, std::filesystem::path> controllers;
  for (const auto& [name, type] : component_types(xml)) {
    if (name != "tctrl" && name != "actrl") continue;
    std::vector<std::string> sets;
    if (type.rfind("gpmpc_", 0) == 0) {
      sets.push_back("model=" + (dir / "models" / (type == "gpmpc_translation" ? "translation.xml" : "rotation.xml")).string());
    }
    controllers[name] = export_type(type, dir, version, name + "_fmu", sets);
    const auto one = dir / ("with_" + name + ".xml");
    write_text(one, with_fmus(xml, {{name, controllers[name]}}));
    EXPECT_EQ(run_csv(one, dir / ("with_" + name + ".csv")), native) << name << " as an FMU changes the results";
  }
  ASSERT_EQ(controllers.size(), 2u);
  const auto both = dir / "both.xml";
  write_text(both, with_fmus(xml, controllers));
  EXPECT_EQ(run_csv(both, dir / "both.csv"), native) << "both controllers as FMUs change the results";
}

INSTANTIATE_TEST_SUITE_P(Shipped, MpcRoundTrip,
                         testing::Combine(testing::Values("lorenz_gpmpc", "lorenz_pmpc", "lorenz_nmpc",
                                                          "lorenz_gpmpc_linear_mean"),
                                          testing::Values(2, 3)),
                         [](const auto& test_info) {
                           return std::get<0>(test_info.param) + "_fmi" + std::to_string(std::get<1>(test_info.param));
                         });

// An exported GP controller carries its model as resources/<stem>.gpmodel and names it
// in its start values; without a readable model the export fails naming it; an FMU
// pointed at an XML model at run time says what it reads instead.
TEST(FmuExport, GpControllerCarriesItsModelAndRefusesXmlAtRunTime) {
  const auto dir = scratch_dir("fmu_export_gpmpc");
  const auto model = source_dir() / "scenarios" / "models" / "rotation.xml";
  const auto fmu = export_type("gpmpc_rotation", dir, 2, "rot", {"model=" + model.string()});
  const fmi::TemporaryDirectory unpacked("gpmpc-test-gpmpc-fmu-");
  fmi::unpack_archive(fmu, unpacked.path());
  EXPECT_EQ(read_text(unpacked.path() / "resources" / "rotation.gpmodel").rfind("gpmpc-gp-text/1\n", 0), 0u);
  EXPECT_NE(read_text(unpacked.path() / "modelDescription.xml").find("start=\"rotation.gpmodel\""), std::string::npos);
  EXPECT_TRUE(std::filesystem::is_regular_file(unpacked.path() / "binaries" / "linux64" / "libnlopt.so.0"));

  const auto r = cli({"export", "gpmpc_rotation", "-o", (dir / "none.fmu").string(), "--set", "model=nowhere.xml"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("gpmpc_rotation.model: cannot read model file 'nowhere.xml'"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "none.fmu"));

  auto component = fmi::load_fmu(fmu, "actrl");
  component->set_string(component->value_reference("model"), model.string());
  try {
    component->setup_experiment(0.0, 1.0, std::nullopt);
    component->enter_initialization_mode();
    component->exit_initialization_mode();
    ADD_FAILURE() << "the FMU accepted an XML model";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("an FMU reads GP models in the text form (gpmpc-gp-text/1)"),
              std::string::npos)
        << e.what();
  }
}

// Every registered type, also those no shipped scenario uses: the FMU and the native
// component, driven in lockstep with the same inputs, give bit-identical outputs.
TEST(FmuLockstep, EveryTypeMatchesItsNativeComponentBitForBit) {
  Registry registry;
  register_fmu_exportable_components(registry);
  for (const auto& type : registry.names()) {
    for (const int version : {2, 3}) {
      SCOPED_TRACE(type + " FMI " + std::to_string(version));
      auto native = registry.get(type).create("c");
      auto fmu = fmi::load_fmu(exported(type, version), "c");
      ASSERT_EQ(fmu->variables().size(), native->variables().size());
      for (std::size_t k = 0; k < native->variables().size(); ++k) {
        const auto& a = native->variables()[k];
        const auto& b = fmu->variables()[k];
        EXPECT_EQ(a.name, b.name);
        EXPECT_EQ(a.type, b.type);
        EXPECT_EQ(a.causality, b.causality);
        EXPECT_EQ(a.variability, b.variability);
        EXPECT_EQ(a.unit, b.unit);
        EXPECT_EQ(a.dependencies, b.dependencies) << a.name;
        if (a.causality == Causality::parameter || a.causality == Causality::input) {
          EXPECT_EQ(format_value(a.start), format_value(b.start)) << a.name;
        }
      }
      std::vector<ValueReference> inputs, outputs;
      for (const auto& d : native->variables()) {
        if (d.causality == Causality::input && d.type == ValueType::real) inputs.push_back(d.value_reference);
        if (d.causality == Causality::output) outputs.push_back(d.value_reference);
      }
      for (auto* c : {native.get(), fmu.get()}) {
        c->setup_experiment(0.0, 1.0, std::nullopt);
        c->enter_initialization_mode();
        c->exit_initialization_mode();
      }
      const double h = 0.01;
      for (int n = 0; n < 50; ++n) {
        // Small deterministic input signals (a plant with U1 near hover).
        for (std::size_t k = 0; k < inputs.size(); ++k) {
          const double u = 1e-3 * std::sin(0.3 * n + static_cast<double>(k)) +
                           (native->variable(inputs[k]).name == "U1" ? 6.3765 : 0.0);
          native->set_real(inputs[k], u);
          fmu->set_real(inputs[k], u);
        }
        native->do_step(n * h, h);
        fmu->do_step(n * h, h);
        for (const auto vr : outputs) {
          const auto a = native->get_value(vr);
          const auto b = fmu->get_value(vr);
          ASSERT_EQ(a.index(), b.index());
          if (const auto* x = std::get_if<double>(&a)) {
            const double y = std::get<double>(b);
            ASSERT_EQ(std::memcmp(x, &y, sizeof y), 0) << native->variable(vr).name << " at step " << n << ": "
                                                        << *x << " vs " << y;
          } else {
            ASSERT_EQ(format_value(a), format_value(b)) << native->variable(vr).name;
          }
        }
      }
      native->terminate();
      fmu->terminate();
    }
  }
}

TEST(FmuExport, SetValuesAreTheFmuStartValuesAndResourcesAreShipped) {
  const auto dir = scratch_dir("fmu_export_sets");
  write_text(dir / "value.txt", "42.5\n");
  for (const int version : {2, 3}) {
    const auto fmu = export_type("resource_reader", dir, version, "reader" + std::to_string(version), {},
                                 {(dir / "value.txt").string()}, true);
    auto c = fmi::load_fmu(fmu, "r");
    c->setup_experiment(0, std::nullopt, std::nullopt);
    c->enter_initialization_mode();
    // Read by the FMU from fmuResourceLocation (FMI 2) / resourcePath (FMI 3).
    EXPECT_EQ(get(*c, "value"), 42.5) << "FMI " << version;
  }

  const auto plant = export_type("quadrotor", dir, 3, "heavy", {"m=0.9", "solver=bdf"});
  auto p = fmi::load_fmu(plant, "p");
  EXPECT_EQ(format_value(p->variable(p->value_reference("m")).start), "0.9");
  EXPECT_EQ(format_value(p->variable(p->value_reference("solver")).start), "bdf");
  // Without any set from the importer, the FMU applies its start values itself: hover
  // thrust for m = 0.9 keeps it at rest.
  p->setup_experiment(0, std::nullopt, std::nullopt);
  p->enter_initialization_mode();
  set(*p, "U1", 0.9 * 9.81);
  p->exit_initialization_mode();
  p->do_step(0, 0.5);
  EXPECT_NEAR(get(*p, "z"), 0.0, 1e-12);  // exact hover up to rounding in the rotor map
}

std::string token_of(const std::filesystem::path& fmu, int version);

// The FMI 2 resource location is a URI: a temporary directory with a space, '%' and
// '#' in its path must reach the FMU intact (percent-encoded by the importer).
TEST(FmuImport, ResourceLocationSurvivesUnusualCharactersInThePath) {
  const auto dir = scratch_dir("fmu odd %41 #dir");
  write_text(dir / "value.txt", "7.25\n");
  const auto fmu = export_type("resource_reader", scratch_dir("fmu_odd_export"), 2, "odd", {},
                               {(dir / "value.txt").string()}, true);
  const char* old = std::getenv("TMPDIR");
  const std::string saved = old != nullptr ? old : "";
  setenv("TMPDIR", dir.c_str(), 1);
  auto c = fmi::load_fmu(fmu, "r");
  if (old != nullptr) {
    setenv("TMPDIR", saved.c_str(), 1);
  } else {
    unsetenv("TMPDIR");
  }
  c->setup_experiment(0, std::nullopt, std::nullopt);
  c->enter_initialization_mode();
  EXPECT_EQ(get(*c, "value"), 7.25);
}

TEST(FmuExport, ArchiveHoldsTheStandardLayoutAndTheDocumentation) {
  const fmi::TemporaryDirectory dir("gpmpc-test-layout-");
  fmi::unpack_archive(exported("baseline_translation", 3), dir.path());
  std::set<std::string> files;
  for (const auto& f : std::filesystem::recursive_directory_iterator(dir.path())) {
    if (f.is_regular_file()) files.insert(std::filesystem::relative(f.path(), dir.path()).string());
  }
  EXPECT_EQ(files, (std::set<std::string>{"modelDescription.xml", "binaries/x86_64-linux/baseline_translation_v3.so",
                                          "resources/gpmpc-fmu.cfg", "documentation/index.html"}));
  const std::string html = read_text(dir.path() / "documentation" / "index.html");
  Registry registry;
  register_fmu_exportable_components(registry);
  const auto component = registry.get("baseline_translation").create("c");
  for (const auto& d : component->variables()) {
    EXPECT_NE(html.find("<td>" + d.name + "</td>"), std::string::npos) << d.name;
  }
}

TEST(FmuExport, SameExportGivesTheSameBytesAndAnotherStartValueAnotherToken) {
  const auto a = export_type("baseline_attitude", scratch_dir("fmu_export_a"), 2, "att");
  const auto b = export_type("baseline_attitude", scratch_dir("fmu_export_b"), 2, "att");
  EXPECT_EQ(read_text(a), read_text(b)) << "the same export must give the same archive bytes";
  const auto c = export_type("baseline_attitude", scratch_dir("fmu_export_c"), 2, "att", {"kp_att=7"});
  EXPECT_NE(token_of(a, 2), token_of(c, 2)) << "another start value must give another GUID";
}

TEST(FmuExport, CommandLineExportAndDescribe) {
  const auto dir = scratch_dir("fmu_cli");
  const auto fmu = (dir / "plant.fmu").string();
  setenv("GPMPC_FMU_BINARIES", GPMPC_FMU_DIR, 1);
  auto r = cli({"export", "quadrotor", "-o", fmu, "--fmi", "3", "--set", "m=0.7"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("modelIdentifier plant"), std::string::npos) << r.out;
  r = cli({"describe", fmu});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("0.7"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("U1_applied"), std::string::npos) << r.out;
  // Bad input: one message naming the parameter, exit 1, no FMU left behind.
  const auto bad = (dir / "bad.fmu").string();
  r = cli({"export", "quadrotor", "-o", bad, "--set", "m=-1"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("quadrotor.m"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(bad));
  r = cli({"export", "quadrotor", "-o", (dir / "my-plant.fmu").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("not a C identifier"), std::string::npos) << r.err;
  r = cli({"export", "no_such_type", "-o", fmu});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("quadrotor"), std::string::npos) << "lists the known types: " << r.err;
  r = cli({"export", "quadrotor", "-o", fmu, "--fmi", "4"});
  EXPECT_EQ(r.code, 1);
  r = cli({"export", "quadrotor", "-o", bad, "--set", "x=3"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("'quadrotor.x' is not a parameter"), std::string::npos) << r.err;
  r = cli({"export", "quadrotor", "-o", bad, "--set", "solver"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--set solver: expected parameter=value"), std::string::npos) << r.err;
  r = cli({"export", "quadrotor", "-o", bad, "--resource", "/no/such/file.xml"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--resource: '/no/such/file.xml' is not a regular file (it does not exist)"), std::string::npos) << r.err;
  write_text(dir / "gpmpc-fmu.cfg", "x");
  r = cli({"export", "quadrotor", "-o", bad, "--resource", (dir / "gpmpc-fmu.cfg").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("already has a resource named 'gpmpc-fmu.cfg'"), std::string::npos) << r.err;
  r = cli({"export", "quadrotor", "-o", (dir / "no_such_dir" / "p.fmu").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("cannot write"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(bad));
}

// --- modelDescription.xml, checked against the specifications' rules ----------------------

struct XmlDoc {
  std::unique_ptr<xmlDoc, decltype(&xmlFreeDoc)> doc{nullptr, &xmlFreeDoc};
  xmlNode* root = nullptr;
};

std::string attr(xmlNode* n, const char* name, const std::string& fallback = "\x01") {
  xmlChar* v = xmlGetProp(n, reinterpret_cast<const xmlChar*>(name));
  if (v == nullptr) return fallback;
  std::string s = reinterpret_cast<const char*>(v);
  xmlFree(v);
  return s;
}
bool has(xmlNode* n, const char* name) { return attr(n, name) != "\x01"; }
std::string name_of(xmlNode* n) { return reinterpret_cast<const char*>(n->name); }
std::vector<xmlNode*> elements(xmlNode* n) {
  std::vector<xmlNode*> out;
  for (xmlNode* c = n->children; c != nullptr; c = c->next) {
    if (c->type == XML_ELEMENT_NODE) out.push_back(c);
  }
  return out;
}
xmlNode* first(xmlNode* n, const std::string& name) {
  for (auto* c : elements(n)) {
    if (name_of(c) == name) return c;
  }
  return nullptr;
}

XmlDoc model_description(const std::filesystem::path& fmu) {
  const fmi::TemporaryDirectory dir("gpmpc-test-md-");
  fmi::unpack_archive(fmu, dir.path());
  const std::string text = read_text(dir.path() / "modelDescription.xml");
  XmlDoc d;
  d.doc.reset(xmlReadMemory(text.data(), static_cast<int>(text.size()), "md.xml", nullptr, XML_PARSE_NONET));
  EXPECT_TRUE(d.doc != nullptr);
  if (d.doc) d.root = xmlDocGetRootElement(d.doc.get());
  return d;
}

/// The children present, in order, must follow the schema's sequence.
void expect_order(xmlNode* parent, const std::vector<std::string>& sequence) {
  std::size_t pos = 0;
  for (auto* c : elements(parent)) {
    const auto it = std::find(sequence.begin() + static_cast<std::ptrdiff_t>(pos), sequence.end(), name_of(c));
    ASSERT_NE(it, sequence.end()) << "<" << name_of(c) << "> out of order or not allowed in <" << name_of(parent) << ">";
    pos = static_cast<std::size_t>(it - sequence.begin());
  }
}

// The causality/variability/initial table of FMI 2.0.1 section 2.2.7 (the same in FMI
// 3.0 section 2.4.7.4): which initial values each combination allows, the first one
// being the default when the attribute is absent; "" = attribute not allowed.
std::vector<std::string> allowed_initial(const std::string& causality, const std::string& variability) {
  using V = std::vector<std::string>;
  if (causality == "parameter") return (variability == "fixed" || variability == "tunable") ? V{"exact"} : V{};
  if (causality == "calculatedParameter")
    return (variability == "fixed" || variability == "tunable") ? V{"calculated", "approx"} : V{};
  if (causality == "input") return (variability == "discrete" || variability == "continuous") ? V{""} : V{};
  if (causality == "output") {
    if (variability == "constant") return {"exact"};
    return (variability == "discrete" || variability == "continuous") ? V{"calculated", "exact"} : V{};
  }
  if (causality == "local") {
    if (variability == "constant") return {"exact"};
    if (variability == "fixed" || variability == "tunable") return {"calculated", "approx"};
    return {"calculated", "exact", "approx"};
  }
  if (causality == "independent") return variability == "continuous" ? V{""} : V{};
  return {};
}

struct Variable {
  std::string name, causality, variability, initial, type, unit;
  std::uint32_t vr = 0;
  bool start = false;
  int index = 0;  // 1-based position (FMI 2)
};

void check_variable(const Variable& v) {
  SCOPED_TRACE(v.name);
  const auto allowed = allowed_initial(v.causality, v.variability);
  ASSERT_FALSE(allowed.empty()) << "illegal causality/variability " << v.causality << "/" << v.variability;
  const std::string initial = v.initial.empty() ? allowed.front() : v.initial;
  EXPECT_NE(std::find(allowed.begin(), allowed.end(), initial), allowed.end()) << "initial=" << v.initial;
  const bool start_required = initial == "exact" || initial == "approx" || v.causality == "input";
  const bool start_forbidden = initial == "calculated" || v.causality == "independent";
  if (start_required) {
    EXPECT_TRUE(v.start) << "start required";
  }
  if (start_forbidden) {
    EXPECT_FALSE(v.start) << "start not allowed";
  }
  if (v.variability == "continuous") {
    EXPECT_TRUE(v.type == "Real" || v.type == "Float64" || v.type == "Float32") << "only floats are continuous";
  }
}

/// "{8-4-4-4-12 lower-case hex digits}"
bool is_guid(const std::string& s) {
  const std::string shape = "{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}";
  if (s.size() != shape.size()) return false;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const bool hex = (s[k] >= '0' && s[k] <= '9') || (s[k] >= 'a' && s[k] <= 'f');
    if (shape[k] == 'x' ? !hex : s[k] != shape[k]) return false;
  }
  return true;
}

bool is_c_identifier(const std::string& s) {
  if (s.empty() || (s[0] >= '0' && s[0] <= '9')) return false;
  return std::all_of(s.begin(), s.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; });
}

class ModelDescriptionRules : public testing::TestWithParam<std::tuple<std::string, int>> {};

TEST_P(ModelDescriptionRules, FollowTheStandard) {
  const auto& [type, version] = GetParam();
  const auto md = model_description(exported(type, version));
  ASSERT_NE(md.root, nullptr);
  xmlNode* root = md.root;
  ASSERT_EQ(name_of(root), "fmiModelDescription");
  EXPECT_EQ(attr(root, "fmiVersion"), version == 2 ? "2.0" : "3.0");
  EXPECT_FALSE(attr(root, "modelName").empty());
  const std::string token = attr(root, version == 2 ? "guid" : "instantiationToken");
  EXPECT_TRUE(is_guid(token)) << token;
  EXPECT_TRUE(has(root, "generationTool"));
  if (version == 2) {
    expect_order(root, {"ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
                        "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure"});
  } else {
    expect_order(root, {"ModelExchange", "CoSimulation", "ScheduledExecution", "UnitDefinitions", "TypeDefinitions",
                        "LogCategories", "DefaultExperiment", "ModelVariables", "ModelStructure", "Annotations"});
  }
  xmlNode* cs = first(root, "CoSimulation");
  ASSERT_NE(cs, nullptr);
  EXPECT_TRUE(is_c_identifier(attr(cs, "modelIdentifier"))) << attr(cs, "modelIdentifier");
  // Honest flags: FMU state exactly when the type can copy its state; no derivatives,
  // no asynchrony, no event mode.
  const std::string copies = builtin_registry().get(type).create("c")->can_save_state() ? "true" : "false";
  EXPECT_EQ(attr(cs, version == 2 ? "canGetAndSetFMUstate" : "canGetAndSetFMUState"), copies);
  EXPECT_EQ(attr(cs, version == 2 ? "canSerializeFMUstate" : "canSerializeFMUState"), copies);
  EXPECT_EQ(attr(cs, "maxOutputDerivativeOrder", "0"), "0");
  if (version == 3) {
    EXPECT_EQ(attr(cs, "hasEventMode", "false"), "false");
  }

  std::set<std::string> units;
  if (xmlNode* u = first(root, "UnitDefinitions")) {
    for (auto* unit : elements(u)) units.insert(attr(unit, "name"));
  }
  std::set<std::string> categories;
  if (xmlNode* lc = first(root, "LogCategories")) {
    for (auto* c : elements(lc)) categories.insert(attr(c, "name"));
  }
  EXPECT_FALSE(categories.empty());

  std::vector<Variable> vars;
  std::set<std::string> names;
  std::set<std::pair<std::string, std::uint32_t>> refs;
  int independents = 0;
  xmlNode* mv = first(root, "ModelVariables");
  ASSERT_NE(mv, nullptr);
  for (auto* node : elements(mv)) {
    Variable v;
    v.index = static_cast<int>(vars.size()) + 1;
    v.name = attr(node, "name");
    v.vr = static_cast<std::uint32_t>(std::stoul(attr(node, "valueReference")));
    v.causality = attr(node, "causality", "local");
    v.initial = attr(node, "initial", "");
    if (version == 2) {
      ASSERT_EQ(name_of(node), "ScalarVariable");
      v.variability = attr(node, "variability", "continuous");
      const auto kids = elements(node);
      ASSERT_EQ(kids.size(), 1u) << v.name;
      v.type = name_of(kids[0]);
      v.start = has(kids[0], "start");
      v.unit = attr(kids[0], "unit", "");
      refs.insert({v.type, v.vr});
    } else {
      v.type = name_of(node);
      v.variability = attr(node, "variability", v.type.rfind("Float", 0) == 0 ? "continuous" : "discrete");
      v.start = v.type == "String" ? first(node, "Start") != nullptr : has(node, "start");
      v.unit = attr(node, "unit", "");
      EXPECT_TRUE(refs.insert({"any", v.vr}).second) << "value reference " << v.vr << " used twice (FMI 3)";
      if (v.causality == "independent") ++independents;
    }
    EXPECT_TRUE(names.insert(v.name).second) << "duplicate name " << v.name;
    if (!v.unit.empty()) {
      EXPECT_TRUE(units.count(v.unit)) << v.name << ": unit " << v.unit << " is not defined";
    }
    check_variable(v);
    vars.push_back(v);
  }
  if (version == 3) {
    EXPECT_EQ(independents, 1) << "exactly one independent variable";
  }

  // ModelStructure: every output, in order; the initial unknowns are exactly the
  // outputs and calculated parameters that are not exact, in order.
  std::vector<std::string> expected_outputs, expected_initial;
  std::map<std::string, const Variable*> by_ref;
  for (const auto& v : vars) {
    const std::string key = version == 2 ? std::to_string(v.index) : std::to_string(v.vr);
    by_ref[key] = &v;
    const auto allowed = allowed_initial(v.causality, v.variability);
    const std::string initial = v.initial.empty() ? allowed.front() : v.initial;
    if (v.causality == "output") expected_outputs.push_back(key);
    if ((v.causality == "output" && initial != "exact") || v.causality == "calculatedParameter") {
      expected_initial.push_back(key);
    }
  }
  xmlNode* ms = first(root, "ModelStructure");
  ASSERT_NE(ms, nullptr);
  std::vector<std::string> outputs, initial;
  std::vector<xmlNode*> output_nodes, initial_nodes;
  if (version == 2) {
    expect_order(ms, {"Outputs", "Derivatives", "InitialUnknowns"});
    if (xmlNode* o = first(ms, "Outputs")) output_nodes = elements(o);
    if (xmlNode* i = first(ms, "InitialUnknowns")) initial_nodes = elements(i);
  } else {
    expect_order(ms, {"Output", "ContinuousStateDerivative", "ClockedState", "InitialUnknown", "EventIndicator"});
    for (auto* n : elements(ms)) (name_of(n) == "Output" ? output_nodes : initial_nodes).push_back(n);
  }
  const char* key = version == 2 ? "index" : "valueReference";
  for (auto* n : output_nodes) {
    outputs.push_back(attr(n, key));
    std::istringstream deps(attr(n, "dependencies", ""));
    for (std::string d; deps >> d;) {
      ASSERT_TRUE(by_ref.count(d)) << "dependency " << d << " names no variable";
      EXPECT_EQ(by_ref[d]->causality, "input") << "a co-simulation output depends on inputs only";
    }
  }
  for (auto* n : initial_nodes) initial.push_back(attr(n, key));
  EXPECT_EQ(outputs, expected_outputs);
  EXPECT_EQ(initial, expected_initial);
}

std::string token_of(const std::filesystem::path& fmu, int version) {
  const auto md = model_description(fmu);
  return md.root != nullptr ? attr(md.root, version == 2 ? "guid" : "instantiationToken") : "";
}

std::vector<std::string> registered_types() { return builtin_registry().names(); }

INSTANTIATE_TEST_SUITE_P(EveryType, ModelDescriptionRules,
                         testing::Combine(testing::ValuesIn(registered_types()), testing::Values(2, 3)),
                         [](const auto& test_info) {
                           return std::get<0>(test_info.param) + "_fmi" + std::to_string(std::get<1>(test_info.param));
                         });

// --- the binaries ----------------------------------------------------------------------------

// The FMI 2.0.1 co-simulation functions (section 2.1.1: 25 common, 4.2: 9 co-simulation).
const std::vector<std::string> kFmi2Functions = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
    "fmi2GetStringStatus"};

// Every function declared by the FMI 3.0 fmi3Functions.h.
std::vector<std::string> fmi3_functions() {
  std::vector<std::string> f = {
      "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation",
      "fmi3InstantiateScheduledExecution", "fmi3FreeInstance", "fmi3EnterInitializationMode",
      "fmi3ExitInitializationMode", "fmi3EnterEventMode", "fmi3Terminate", "fmi3Reset", "fmi3GetBinary",
      "fmi3SetBinary", "fmi3GetClock", "fmi3SetClock", "fmi3GetNumberOfVariableDependencies",
      "fmi3GetVariableDependencies", "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
      "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState", "fmi3DeserializeFMUState",
      "fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative", "fmi3EnterConfigurationMode",
      "fmi3ExitConfigurationMode", "fmi3GetIntervalDecimal", "fmi3GetIntervalFraction", "fmi3GetShiftDecimal",
      "fmi3GetShiftFraction", "fmi3SetIntervalDecimal", "fmi3SetIntervalFraction", "fmi3SetShiftDecimal",
      "fmi3SetShiftFraction", "fmi3EvaluateDiscreteStates", "fmi3UpdateDiscreteStates",
      "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep", "fmi3SetTime", "fmi3SetContinuousStates",
      "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators", "fmi3GetContinuousStates",
      "fmi3GetNominalsOfContinuousStates", "fmi3GetNumberOfEventIndicators", "fmi3GetNumberOfContinuousStates",
      "fmi3EnterStepMode", "fmi3GetOutputDerivatives", "fmi3DoStep", "fmi3ActivateModelPartition"};
  for (const char* t : {"Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                        "UInt64", "Boolean", "String"}) {
    f.push_back(std::string("fmi3Get") + t);
    f.push_back(std::string("fmi3Set") + t);
  }
  return f;
}

std::string shell(const std::string& command) {
  std::string out;
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(command.c_str(), "r"), &pclose);
  if (!pipe) return out;
  std::array<char, 4096> buf{};
  while (std::fgets(buf.data(), buf.size(), pipe.get()) != nullptr) out += buf.data();
  return out;
}

TEST(FmuBinary, ExportsEveryFmiFunctionAndNothingElse) {
  for (const int version : {2, 3}) {
    const auto path = fmu_binary(version);
    const auto expected = version == 2 ? kFmi2Functions : fmi3_functions();
    EXPECT_EQ(expected.size(), version == 2 ? 34u : 75u);
    std::unique_ptr<void, int (*)(void*)> lib(dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL), &dlclose);
    ASSERT_TRUE(lib) << dlerror();
    for (const auto& f : expected) EXPECT_NE(dlsym(lib.get(), f.c_str()), nullptr) << path << " lacks " << f;
    // nm -D: the defined dynamic symbols are exactly these functions.
    std::set<std::string> defined;
    std::istringstream nm(shell("nm -D --defined-only '" + path.string() + "'"));
    for (std::string line; std::getline(nm, line);) {
      const auto name = line.substr(line.rfind(' ') + 1);
      defined.insert(name);
    }
    EXPECT_EQ(defined, std::set<std::string>(expected.begin(), expected.end()));
  }
}

// The binary must load where only the FMU is: it may need the C library and nothing
// else (the C++ runtime and SUNDIALS are linked in). The sanitizer build's binaries
// also need the sanitizer runtimes and, with them, the shared C++ runtime.
TEST(FmuBinary, NeedsOnlyTheCLibrary) {
  std::vector<std::string> allowed = {"linux-vdso", "libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"};
  if (GPMPC_SANITIZED) {
    allowed.insert(allowed.end(), {"libasan.so", "libubsan.so", "libstdc++.so", "libgcc_s.so"});
  }
  for (const int version : {2, 3}) {
    const fmi::TemporaryDirectory dir("gpmpc-test-ldd-");
    fmi::unpack_archive(exported("quadrotor", version), dir.path());
    const auto so = dir.path() / "binaries" / (version == 2 ? "linux64" : "x86_64-linux") /
                    ("quadrotor_v" + std::to_string(version) + ".so");
    ASSERT_TRUE(std::filesystem::exists(so));
    const std::string ldd = shell("ldd '" + so.string() + "'");
    std::istringstream lines(ldd);
    int count = 0;
    for (std::string line; std::getline(lines, line);) {
      ++count;
      const bool ok = std::any_of(allowed.begin(), allowed.end(),
                                  [&](const std::string& a) { return line.find(a) != std::string::npos; });
      EXPECT_TRUE(ok) << "unexpected dependency: " << line;
      EXPECT_EQ(line.find("not found"), std::string::npos) << line;
    }
    EXPECT_GE(count, 2) << ldd;
  }
}

// The MPC controllers' binary needs NLopt, which Debian has only as a shared library:
// the FMU carries it beside the binary, and ldd resolves it there, inside the FMU.
TEST(FmuBinary, MpcBinaryFindsNloptInsideTheFmu) {
  std::vector<std::string> allowed = {"linux-vdso", "libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"};
  if (GPMPC_SANITIZED) {
    allowed.insert(allowed.end(), {"libasan.so", "libubsan.so", "libstdc++.so", "libgcc_s.so"});
  }
  for (const int version : {2, 3}) {
    const fmi::TemporaryDirectory dir("gpmpc-test-ldd-mpc-");
    fmi::unpack_archive(exported("nmpc_rotation", version), dir.path());
    const auto folder = dir.path() / "binaries" / (version == 2 ? "linux64" : "x86_64-linux");
    const auto so = folder / ("nmpc_rotation_v" + std::to_string(version) + ".so");
    ASSERT_TRUE(std::filesystem::exists(so));
    const std::string ldd = shell("ldd '" + so.string() + "'");
    EXPECT_NE(ldd.find("libnlopt.so.0 => " + (folder / "libnlopt.so.0").string()), std::string::npos) << ldd;
    std::istringstream lines(ldd);
    for (std::string line; std::getline(lines, line);) {
      if (line.find("libnlopt.so.0") != std::string::npos) continue;
      const bool ok = std::any_of(allowed.begin(), allowed.end(),
                                  [&](const std::string& a) { return line.find(a) != std::string::npos; });
      EXPECT_TRUE(ok) << "unexpected dependency: " << line;
      EXPECT_EQ(line.find("not found"), std::string::npos) << line;
    }
  }
}

}  // namespace
}  // namespace gpmpc::test
