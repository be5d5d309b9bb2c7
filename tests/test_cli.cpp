// The gpmpc command line end to end: exit codes, messages, outputs, determinism.
#include <gtest/gtest.h>

#include <sstream>

#include "cli_runner.hpp"
#include "components/cli/cli.hpp"
#include "controllers/builtin_components.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

using test::cli;

std::string shipped(const char* name) { return (test::source_dir() / "scenarios" / name).string(); }

TEST(Cli, RunWritesTheCsvAndPrintsTheTrackingError) {
  const auto dir = test::scratch_dir("cli_run");
  const auto csv = (dir / "hover.csv").string();
  const auto r = cli({"run", shipped("hover.xml"), "-o", csv, "--quiet"});
  ASSERT_EQ(r.code, kExitSuccess) << r.err;
  EXPECT_NE(r.out.find("run completed: 1000 steps"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tracking error over 1001 samples"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("statistics of plant: cvode_steps="), std::string::npos) << r.out;
  const auto text = test::read_text(csv);
  EXPECT_EQ(text.rfind("time,plant.x,plant.x_dot,", 0), 0u);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1002);
}

TEST(Cli, SameScenarioAndSeedGiveByteIdenticalCsv) {
  const auto dir = test::scratch_dir("cli_determinism");
  const auto a = (dir / "a.csv").string(), b = (dir / "b.csv").string(), c = (dir / "c.csv").string();
  ASSERT_EQ(cli({"run", shipped("lorenz_cascade.xml"), "-o", a, "-q", "--seed", "7"}).code, 0);
  ASSERT_EQ(cli({"run", shipped("lorenz_cascade.xml"), "-o", b, "-q", "--seed", "7"}).code, 0);
  ASSERT_EQ(cli({"run", shipped("lorenz_cascade.xml"), "-o", c, "-q", "--seed", "8"}).code, 0);
  const auto text_a = test::read_text(a);
  EXPECT_GT(text_a.size(), 1000000u);
  EXPECT_EQ(text_a, test::read_text(b));
  EXPECT_NE(text_a, test::read_text(c));  // the seed reaches the noise
}

TEST(Cli, BadScenarioExitsOneWithFileAndLine) {
  const auto r = cli({"run", test::scenario_path("bad_mass.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("bad_mass.xml:5: 'plant.m': mass [kg] must be positive"), std::string::npos) << r.err;
}

TEST(Cli, UnwritableOutputExitsOneNamingTheOutputElement) {
  const auto r = cli({"run", test::scenario_path("bad_output_path.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("bad_output_path.xml:5: cannot write output file '/nonexistent-gpmpc-directory/out.csv'"),
            std::string::npos)
      << r.err;
  const auto r2 = cli({"run", test::scenario_path("good_minimal.xml").string(), "-o", "/nonexistent-gpmpc-directory/x.csv"});
  EXPECT_EQ(r2.code, kExitBadInput);
  EXPECT_NE(r2.err.find("-o /nonexistent-gpmpc-directory/x.csv: cannot write output file"), std::string::npos) << r2.err;
}

TEST(Cli, FailedRunExitsTwoAndLeavesOnlyAPartialCsv) {
  const auto dir = test::scratch_dir("cli_failure");
  const auto csv = dir / "fail.csv";
  const auto r = cli({"run", test::scenario_path("fail_solver.xml").string(), "-o", csv.string()});
  EXPECT_EQ(r.code, kExitRunFailed);
  EXPECT_NE(r.err.find("run stopped at t = 0 s (step 0 of 100) in component 'plant'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("CV_TOO_MUCH_WORK"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(csv));
  const auto partial = test::partial_files(csv);
  ASSERT_EQ(partial.size(), 1u);
  EXPECT_NE(r.err.find("results up to the failure are in " + partial[0].string()), std::string::npos) << r.err;
}

TEST(Cli, SetOverridesParametersAndBadOverridesAreRejected) {
  const auto dir = test::scratch_dir("cli_set");
  auto r = cli({"run", shipped("hover.xml"), "-q", "-o", (dir / "h.csv").string(), "--set", "plant.z_start=1.5"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(test::read_text(dir / "h.csv").find("\n0,0,0,0,0,1.5,"), std::string::npos);
  r = cli({"run", shipped("hover.xml"), "--set", "plant.m"});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("--set 'plant.m': expected component.variable=value"), std::string::npos) << r.err;
  r = cli({"run", shipped("hover.xml"), "--set", "drone.m=1"});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("--set drone.m=1: no component named 'drone'"), std::string::npos) << r.err;
}

TEST(Cli, ValidateListsUnconnectedInputsWithTheirStartValues) {
  const auto r = cli({"validate", shipped("hover.xml")});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("valid: 4 components, 29 connections, 1000 communication steps"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("step order: ref tctrl actrl plant"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("  plant.eps_x = 0 m/s2"), std::string::npos) << r.out;
}

/// The cells of an aligned table row: separated by two or more spaces (cells hold at
/// most single spaces).
std::vector<std::string> aligned_cells(const std::string& line) {
  std::vector<std::string> cells;
  std::size_t at = 0;
  while (at < line.size()) {
    auto end = line.find("  ", at);
    if (end == std::string::npos) end = line.size();
    cells.push_back(line.substr(at, end - at));
    at = line.find_first_not_of(' ', end);
    if (at == std::string::npos) break;
  }
  return cells;
}

/// One CSV record (RFC 4180 quoting, no line breaks inside cells).
std::vector<std::string> csv_cells(const std::string& line) {
  std::vector<std::string> cells(1);
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted && c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
      cells.back() += '"';
      ++i;
    } else if (c == '"') {
      quoted = !quoted;
    } else if (c == ',' && !quoted) {
      cells.emplace_back();
    } else {
      cells.back() += c;
    }
  }
  return cells;
}

TEST(Cli, DescribePrintsTheVariableTable) {
  auto r = cli({"describe", "quadrotor"});
  ASSERT_EQ(r.code, 0);
  // Every column as wide as its widest cell, two spaces apart: each row splits into its
  // cells, whatever their lengths ("calculatedParameter" is the longest causality).
  std::istringstream lines(r.out);
  std::string line;
  std::getline(lines, line);  // the title
  std::getline(lines, line);
  EXPECT_EQ(aligned_cells(line),
            (std::vector<std::string>{"name", "vr", "causality", "variability", "type", "start", "unit", "description"}));
  const auto column = line.find("causality");
  int rows = 0;
  bool found_mass = false;
  while (std::getline(lines, line)) {
    ++rows;
    const auto cells = aligned_cells(line);
    ASSERT_GE(cells.size(), 7U) << line;
    EXPECT_EQ(line.find(cells[2]), column) << "the causality column is aligned: " << line;
    if (cells[0] == "m") {
      found_mass = true;
      EXPECT_EQ(cells, (std::vector<std::string>{"m", "0", "parameter", "fixed", "Real", "0.65", "kg", "mass"}));
    }
  }
  EXPECT_TRUE(found_mass);
  EXPECT_GT(rows, 40);
  EXPECT_NE(r.out.find("[depends directly on inputs]"), std::string::npos);
  // --csv: a header and one record per variable, descriptions with commas quoted.
  r = cli({"describe", "quadrotor", "--csv"});
  ASSERT_EQ(r.code, 0);
  std::istringstream records(r.out);
  std::getline(records, line);
  EXPECT_EQ(line, "name,vr,causality,variability,type,start,unit,description");
  int records_seen = 0;
  while (std::getline(records, line)) {
    ++records_seen;
    const auto cells = csv_cells(line);
    ASSERT_EQ(cells.size(), 8U) << line;
    if (cells[0] == "l") {
      EXPECT_EQ(cells[7], "arm length, centre to rotor axis");
    }
  }
  EXPECT_EQ(records_seen, rows);
  r = cli({"describe"});
  EXPECT_NE(r.out.find("lorenz_reference"), std::string::npos);
  r = cli({"describe", "hexacopter"});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("unknown component type 'hexacopter'; known types are:"), std::string::npos);
}

TEST(Cli, HelpAndUsageErrors) {
  EXPECT_EQ(cli({"--help"}).code, 0);
  EXPECT_EQ(cli({"run", "--help"}).code, 0);
  EXPECT_EQ(cli({"accuracy", "--help"}).code, 0);
  EXPECT_EQ(cli({}).code, kExitBadInput);
  EXPECT_EQ(cli({"fly"}).code, kExitBadInput);
  EXPECT_EQ(cli({"run"}).code, kExitBadInput);
}

TEST(Cli, AccuracyTableShrinksWithTolerance) {
  const auto r = cli({"accuracy", shipped("step.xml"), "--rtol", "1e-3,1e-6", "--method", "adams,bdf"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("reference: bdf, rtol = atol = 1e-12"), std::string::npos) << r.out;
  // Four result rows: method, rtol, max error, ...
  std::istringstream lines(r.out);
  std::vector<std::pair<std::string, double>> rows;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream fields(line);
    std::string method;
    double rtol = 0, max_error = 0;
    if (fields >> method >> rtol >> max_error && (method == "adams" || method == "bdf")) {
      rows.emplace_back(method + "@" + std::to_string(rtol), max_error);
      // The closed loop amplifies the local error control; 1000 x rtol bounds it.
      EXPECT_LT(max_error, 1000 * rtol) << line;
    }
  }
  ASSERT_EQ(rows.size(), 4u) << r.out;
  EXPECT_LT(rows[1].second, rows[0].second);
  EXPECT_LT(rows[3].second, rows[2].second);
  const auto bad = cli({"accuracy", shipped("step.xml"), "--method", "euler"});
  EXPECT_EQ(bad.code, kExitBadInput);
  EXPECT_NE(bad.err.find("'euler' is not a CVODE method; valid methods are: bdf, adams"), std::string::npos);
}

}  // namespace
}  // namespace gpmpc
