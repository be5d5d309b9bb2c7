// Strict numbers through one parser, and inputs that are regular files of bounded size
// (issue 10, section 2). Each case was seen accepted, misread or crashing on main.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <string>

#include "cli_runner.hpp"
#include "components/csv.hpp"
#include "components/fmi/fmu_import.hpp"
#include "controllers/gp/model_file.hpp"
#include "components/error.hpp"
#include "components/variable.hpp"
#include "components/xml_reader.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

using test::cli;

std::filesystem::path scenario_with_experiment(const std::filesystem::path& dir, const std::string& attributes) {
  const auto path = dir / "s.xml";
  test::write_text(path, "<scenario name=\"s\">\n  <experiment " + attributes +
                             "/>\n  <component name=\"c\" type=\"signal\"/>\n</scenario>\n");
  return path;
}

/// A one-input model trained on 12 points, as the text of its XML file (in dir/m.xml).
std::string trained_model(const std::filesystem::path& dir) {
  std::string data = "a,d_a\n";
  for (int i = 0; i < 12; ++i) data += std::to_string(0.1 * i) + "," + std::to_string(0.02 * i * i) + "\n";
  test::write_text(dir / "d.csv", data);
  const auto r = cli({"train", (dir / "d.csv").string(), "--inputs", "a", "--targets", "d_a", "--period", "0.01", "-o",
                      (dir / "m.xml").string()});
  EXPECT_EQ(r.code, 0) << r.err;
  return test::read_text(dir / "m.xml");
}

TEST(StrictInput, TheUnsignedParserTakesWholeTokensAndNeverWraps) {
  EXPECT_EQ(parse_unsigned("0"), 0u);
  EXPECT_EQ(parse_unsigned("+5"), 5u);  // XSD allows the sign
  EXPECT_EQ(parse_unsigned("18446744073709551615"), UINT64_MAX);
  for (const char* bad : {"", "-1", "+", "+-1", "18446744073709551616", "40abc", "abc", " 5", "5 ", "0x10", "1e3"}) {
    EXPECT_FALSE(parse_unsigned(bad).has_value()) << "'" << bad << "'";
  }
  EXPECT_EQ(trim_xml_space(" \t5\r\n"), "5");
  EXPECT_EQ(trim_xml_space("   "), "");
}

TEST(StrictInput, ExperimentTimesAreReadAsXsdDoublesOrRefusedWithTheirLine) {
  const auto dir = test::scratch_dir("strict_experiment");
  struct Case {
    const char* attributes;
    const char* message;  // empty: valid
  };
  const Case cases[] = {
      // Whitespace collapses: " 5" is 5 (it was read as 0, and the run went 0 -> 1).
      {R"(start=" 5" stop="1" step="0.1")", "s.xml:2: stop time 1 must be after start time 5"},
      {R"(start="0" stop=" 1 " step="0.1")", ""},
      {R"(start="1e999" stop="2" step="1")", "s.xml:2: experiment start=\"1e999\": expected a number within the range"},
      // More steps than an int64 holds was undefined behaviour, printed as a negative count.
      {R"(stop="1e19" step="1")", "communication steps of 1 s; at most 1e12 are allowed"},
      // A step longer than the run was a 0-step run with exit code 0.
      {R"(stop="1" step="1e300")", "is less than one communication step"},
      // Half a step over 1e9 steps: the old tolerance grew with the count and let it pass.
      {R"(stop="10000000.005" step="0.01")", "is not a whole number of communication steps of 0.01 s"},
      {R"(stop="1" step="0.1" tolerance="0")", "experiment tolerance=\"0\": expected a relative tolerance in (0, 1)"},
      {R"(stop="1" step="0.1" tolerance="NaN")", "experiment tolerance=\"NaN\""},
      {R"(stop="1" step="0.1" tolerance="-1")", "experiment tolerance=\"-1\""},
      // "+5" is a valid xs:nonNegativeInteger (it claimed not to fit in 64 bits).
      {R"(stop="1" step="0.1" seed="+5")", ""},
      {R"(stop="1" step="0.1" seed="18446744073709551616")",
       "seed=\"18446744073709551616\": expected an unsigned integer from 0 to 18446744073709551615"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.attributes);
    const auto path = scenario_with_experiment(dir, c.attributes);
    const auto r = cli({"validate", path.string()});
    if (std::string(c.message).empty()) {
      EXPECT_EQ(r.code, 0) << r.err;
    } else {
      EXPECT_EQ(r.code, kExitBadInput) << r.out;
      EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
      // run refuses it the same way, with no CSV.
      EXPECT_EQ(cli({"run", path.string(), "-q", "-o", (dir / "x.csv").string()}).code, kExitBadInput);
      EXPECT_FALSE(std::filesystem::exists(dir / "x.csv"));
    }
  }
}

TEST(StrictInput, CommandLineCountsAndSeedsAreCheckedWhole) {
  const auto dir = test::scratch_dir("strict_cli");
  const auto scenario = test::scenario_path("good_minimal.xml").string();
  const auto out = (dir / "o.csv").string();
  for (const char* seed : {"-1", "18446744073709551616", "5x", ""}) {
    SCOPED_TRACE(seed);
    const auto r = cli({"run", scenario, "-q", "-o", out, "--seed", seed});
    EXPECT_EQ(r.code, kExitBadInput);
    EXPECT_NE(r.err.find("--seed"), std::string::npos) << r.err;
  }
  EXPECT_EQ(cli({"run", scenario, "-q", "-o", out, "--seed", "18446744073709551615"}).code, 0);
  // train's counts and its noise floor.
  std::string data = "a,b,d_a\n";
  for (int i = 0; i < 20; ++i) data += std::to_string(0.1 * i) + "," + std::to_string(0.3 * i) + "," + std::to_string(0.01 * i) + "\n";
  test::write_text(dir / "d.csv", data);
  const std::vector<std::string> base = {"train", (dir / "d.csv").string(), "--inputs", "a,b", "--targets", "d_a",
                                         "--period", "0.01", "-o", (dir / "m.xml").string()};
  const std::vector<std::pair<std::vector<std::string>, std::string>> bad = {
      {{"--points", "-5"}, "--points: expected a whole number from 1"},  // wrapped to all rows: 9.5 GB
      {{"--points", "0"}, "--points: expected a whole number from 1"},
      {{"--restarts", "0"}, "--restarts: expected a whole number from 1 to 1000"},  // silently 1
      {{"--restarts", "-5"}, "--restarts: expected a whole number from 1 to 1000"},
      {{"--jobs", "0"}, "--jobs: expected a whole number from 1 to 4096"},
      {{"--jobs", "1.5"}, "--jobs: expected a whole number from 1 to 4096"},
      {{"--noise-floor", "-1"}, "--noise-floor -1: expected the smallest noise std relative to std(target), in [0, 1)"},
      {{"--noise-floor", "nan"}, "--noise-floor nan"},
      {{"--noise-floor", "inf"}, "--noise-floor inf"},  // NLopt's raw "bounds" text before
      {{"--noise-floor", "2"}, "--noise-floor 2"},
  };
  for (const auto& [extra, message] : bad) {
    SCOPED_TRACE(extra[0] + " " + extra[1]);
    auto args = base;
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = cli(args);
    EXPECT_EQ(r.code, kExitBadInput);
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "m.xml"));
  }
  const auto none = cli({"accuracy", scenario, "--method", ""});  // exited 0 with no rows
  EXPECT_EQ(none.code, kExitBadInput);
  EXPECT_NE(none.err.find("--method: expected at least one of bdf, adams"), std::string::npos) << none.err;
  const auto resource = cli({"export", "signal", "-o", (dir / "sig.fmu").string(), "--resource", dir.string()});
  EXPECT_EQ(resource.code, kExitBadInput);  // a directory as a resource exited 0
  EXPECT_NE(resource.err.find("is not a regular file"), std::string::npos) << resource.err;
}

TEST(StrictInput, ModelFileRowCountsAreWholeNumbersInRange) {
  const auto dir = test::scratch_dir("strict_model");
  const auto model = trained_model(dir);
  ASSERT_FALSE(model.empty());
  // The count of <training_inputs>, not <trained_with data-rows=...>.
  const auto element = model.find("<training_inputs rows=\"12\"");
  ASSERT_NE(element, std::string::npos);
  const auto at = model.find("rows=\"12\"", element);
  // "abc" printed "gpmpc: stol"; "40abc" was taken as 40; the huge count overflowed rows x D.
  for (const char* rows : {"abc", "40abc", "4611686018427387944", "-12", "0"}) {
    SCOPED_TRACE(rows);
    auto text = model;
    text.replace(at, std::string("rows=\"12\"").size(), std::string("rows=\"") + rows + "\"");
    test::write_text(dir / "bad.xml", text);
    const auto r = cli({"predict", (dir / "bad.xml").string(), (dir / "d.csv").string(), "-o", (dir / "p.csv").string()});
    EXPECT_EQ(r.code, kExitBadInput) << r.out;
    EXPECT_NE(r.err.find(std::string("rows=\"") + rows + "\": expected a whole number of rows from 1 to 10000000"),
              std::string::npos)
        << r.err;
    EXPECT_NE(r.err.find("bad.xml:"), std::string::npos) << "names the file and line: " << r.err;
  }
}

// Values that overflow when used made every prediction NaN with exit code 0.
TEST(StrictInput, ModelValuesThatWouldOverflowAreRefusedAtLoad) {
  const auto dir = test::scratch_dir("strict_model_values");
  const auto model = trained_model(dir);
  ASSERT_FALSE(model.empty());
  auto with = [&](const std::string& attribute, const std::string& value) {
    auto text = model;
    const auto at = text.find(attribute + "=\"", text.find("<target"));
    EXPECT_NE(at, std::string::npos) << attribute;
    const auto start = at + attribute.size() + 2, stop = text.find('"', start);
    text.replace(start, stop - start, value);
    return text;
  };
  auto lengthscale = [&](const std::string& value) {
    auto text = model;
    const auto start = text.find("<log_lengthscale>") + std::string("<log_lengthscale>").size();
    text.replace(start, text.find("</log_lengthscale>") - start, value);
    return text;
  };
  const std::vector<std::pair<std::string, std::string>> cases = {
      {with("log_signal_std", "800"), "target 'd_a': log_signal_std = 800 is outside [-30, 30]"},
      {with("log_noise_std", "-800"), "target 'd_a': log_noise_std = -800 is outside [-30, 30]"},
      {lengthscale("-800"), "target 'd_a': the log lengthscale of input 'a' = -800 is outside [-30, 30]"},
      {with("scale", "0"), "target 'd_a': scale 0 must be finite and non-zero"},
  };
  for (const auto& [text, message] : cases) {
    SCOPED_TRACE(message);
    test::write_text(dir / "bad.xml", text);
    const auto r = cli({"predict", (dir / "bad.xml").string(), (dir / "d.csv").string(), "-o", (dir / "p.csv").string()});
    EXPECT_EQ(r.code, kExitBadInput) << r.out;
    EXPECT_NE(r.err.find((dir / "bad.xml").string() + ": " + message), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "p.csv"));
  }
}

TEST(StrictInput, PredictRefusesANonCovarianceAndDuplicateColumns) {
  const auto dir = test::scratch_dir("strict_predict");
  std::string data = "a,b,d_a\n";
  for (int i = 0; i < 15; ++i) data += std::to_string(0.1 * i) + "," + std::to_string(0.07 * i * i) + "," + std::to_string(0.01 * i) + "\n";
  test::write_text(dir / "d.csv", data);
  ASSERT_EQ(cli({"train", (dir / "d.csv").string(), "--inputs", "a,b", "--targets", "d_a", "--period", "0.01", "-o",
                 (dir / "m.xml").string()})
                .code,
            0);
  test::write_text(dir / "points.csv", "a,b\n0.3,0.2\n");
  // Symmetric but indefinite (eigenvalues 3 and -1): negative variances with exit 0 before.
  test::write_text(dir / "cov.csv", "a,b\n1,2\n2,1\n");
  auto r = cli({"predict", (dir / "m.xml").string(), (dir / "points.csv").string(), "--input-cov",
                (dir / "cov.csv").string(), "-o", (dir / "p.csv").string()});
  EXPECT_EQ(r.code, kExitBadInput) << r.out;
  EXPECT_NE(r.err.find("cov.csv: the matrix is not positive semi-definite (its smallest eigenvalue is -0.99"),
            std::string::npos)
      << r.err;
  // A valid one is accepted.
  test::write_text(dir / "cov.csv", "a,b\n0.01,0.002\n0.002,0.01\n");
  r = cli({"predict", (dir / "m.xml").string(), (dir / "points.csv").string(), "--input-cov",
           (dir / "cov.csv").string(), "-o", (dir / "p.csv").string()});
  EXPECT_EQ(r.code, 0) << r.err;
  // Duplicate names in the points, the covariance or the training data.
  test::write_text(dir / "dup.csv", "a,b,a\n0.3,0.2,0.1\n");
  r = cli({"predict", (dir / "m.xml").string(), (dir / "dup.csv").string(), "-o", (dir / "q.csv").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("dup.csv:1: the column name 'a' appears twice (columns 1 and 3)"), std::string::npos) << r.err;
  test::write_text(dir / "dupcov.csv", "a,a\n1,0\n0,1\n");
  r = cli({"predict", (dir / "m.xml").string(), (dir / "points.csv").string(), "--input-cov",
           (dir / "dupcov.csv").string(), "-o", (dir / "q.csv").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("dupcov.csv:1: the column name 'a' appears twice"), std::string::npos) << r.err;
  r = cli({"train", (dir / "dup.csv").string(), "--inputs", "a,b", "--targets", "a", "--period", "0.01", "-o",
           (dir / "n.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_FALSE(std::filesystem::exists(dir / "q.csv"));
}

TEST(StrictInput, InputsMustBeRegularFiles) {
  const auto dir = test::scratch_dir("strict_special");
  // /dev/zero as a scenario hung while its memory grew; as a CSV or a model likewise.
  const auto start = std::chrono::steady_clock::now();
  auto r = cli({"validate", "/dev/zero"});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("scenario file '/dev/zero': it is not a regular file"), std::string::npos) << r.err;
  r = cli({"train", "/dev/zero", "--inputs", "a", "--targets", "b", "-o", (dir / "m.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("CSV file '/dev/zero': it is not a regular file"), std::string::npos) << r.err;
  r = cli({"predict", "/dev/zero", "/dev/null", "-o", (dir / "p.csv").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("model file '/dev/zero': it is not a regular file"), std::string::npos) << r.err;
  r = cli({"validate", dir.string()});
  EXPECT_NE(r.err.find("it is a directory"), std::string::npos) << r.err;
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10)) << "refused, not read";
}

TEST(StrictInput, AByteOrderMarkIsNotPartOfTheFirstColumnsName) {
  const auto dir = test::scratch_dir("strict_bom");
  std::string data = "\xEF\xBB\xBF" "a,d_a\n";
  for (int i = 0; i < 12; ++i) data += std::to_string(0.1 * i) + "," + std::to_string(0.02 * i) + "\n";
  test::write_text(dir / "d.csv", data);
  const auto r = cli({"train", (dir / "d.csv").string(), "--inputs", "a", "--targets", "d_a", "--period", "0.01", "-o",
                      (dir / "m.xml").string()});
  EXPECT_EQ(r.code, 0) << r.err;  // "no column named 'a'" before
}

TEST(StrictInput, CsvCommentLinesBeforeTheHeaderAreSkippedAndCounted) {
  const auto dir = test::scratch_dir("strict_csv_comments");
  test::write_text(dir / "c.csv", "# made by hand\n# second comment\na,b\n1,2\n3,x\n");
  try {
    (void)read_csv(dir / "c.csv");
    ADD_FAILURE() << "a bad value was read";
  } catch (const Error& e) {
    // Line 5 of the file: the two comments count.
    EXPECT_NE(std::string(e.what()).find("c.csv:5: column 'b': 'x' is not a finite number"), std::string::npos) << e.what();
  }
  test::write_text(dir / "only.csv", "# nothing but a comment\n");
  try {
    (void)read_csv(dir / "only.csv");
    ADD_FAILURE() << "a file without a header was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("only.csv:2: expected a header row"), std::string::npos) << e.what();
  }
  test::write_text(dir / "ok.csv", "# c\na,b\n1,2\n");
  const auto t = read_csv(dir / "ok.csv");
  EXPECT_EQ(t.header, (std::vector<std::string>{"a", "b"}));
  ASSERT_EQ(t.rows.size(), 1u);
  EXPECT_EQ(t.rows[0][1], 2.0);
}

// The GP model-file reader and the modelDescription parser read XML as the scenario
// loader does (components/xml_reader.hpp). Before, they relied on XML_PARSE_NOERROR
// and a silenced handler, and their limit messages advised XML_PARSE_HUGE.
TEST(StrictInput, EveryXmlReaderReportsParserLimitsInOwnWordsAndNothingReachesStderr) {
  const auto dir = test::scratch_dir("strict_xml_readers");
  std::string comment = "<!-- ";  // 10.8 MB over 180,000 lines, ending on line 180,002
  for (int i = 0; i < 180'000; ++i) comment += "0.123456789 0.123456789 0.123456789 0.123456789 0.12345678\n";
  comment += " -->";
  for (const bool model_description : {false, true}) {
    const std::string root = model_description ? "fmiModelDescription" : "gp_model";
    const std::string text = "<" + root + ">\n" + comment + "\n</" + root + ">\n";
    testing::internal::CaptureStderr();
    std::string message;
    try {
      if (model_description) {
        (void)fmi::parse_model_description(text, "modelDescription.xml");
      } else {
        test::write_text(dir / "m.xml", text);
        (void)gp::read_model(dir / "m.xml");
      }
    } catch (const Error& e) {
      message = e.what();
    }
    const std::string stderr_text = testing::internal::GetCapturedStderr();
    EXPECT_NE(message.find(std::string(model_description ? "modelDescription.xml" : "m.xml") + ":180002: "),
              std::string::npos)
        << message.substr(0, 300);
    EXPECT_NE(message.find("a comment of more than 10,000,000 characters (the XML parser's limit)"), std::string::npos)
        << message.substr(0, 300);
    EXPECT_EQ(message.find("XML_PARSE_HUGE"), std::string::npos) << message.substr(0, 300);
    EXPECT_EQ(stderr_text, "") << root;
  }
}

// Messages past line 65535 gave 65535 (libxml2 caps line numbers unless told otherwise).
// The readers' one attribute helper (scenarios, FMUs' modelDescription.xml, SSP files):
// the attribute without a namespace, never a namespaced one of the same name, and
// element names by their local name.
TEST(StrictInput, AttributesAreReadWithoutANamespaceAndElementsByLocalName) {
  const auto read = xml::read_xml(
      "<o:e xmlns:o=\"urn:other\" o:name=\"namespaced\" name=\"plain\" empty=\"\"><o:f o:name=\"only\"/></o:e>",
      "attributes.xml");
  ASSERT_NE(read.doc, nullptr);
  const xmlNode* root = xmlDocGetRootElement(read.doc.get());
  EXPECT_EQ(xml::attribute(root, "name"), std::optional<std::string>("plain"));
  EXPECT_EQ(xml::attribute(root, "empty"), std::optional<std::string>(""));
  EXPECT_EQ(xml::attribute(root, "missing"), std::nullopt);
  EXPECT_TRUE(xml::is_element(root, "e"));
  EXPECT_FALSE(xml::is_element(root, "o:e"));
  const xmlNode* child = root->children;
  ASSERT_NE(child, nullptr);
  EXPECT_TRUE(xml::is_element(child, "f"));
  EXPECT_EQ(xml::attribute(child, "name"), std::nullopt);
}

TEST(StrictInput, MessagesPastLine65535ReportTheTrueLine) {
  const auto dir = test::scratch_dir("strict_big_lines");
  std::string text = "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n";
  for (int i = 0; i < 70000; ++i) text += "  <!-- filler -->\n";
  test::write_text(dir / "type.xml", text + "  <component name=\"c\" type=\"nosuchtype\"/>\n</scenario>\n");
  auto r = cli({"validate", (dir / "type.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("type.xml:70003: unknown component type 'nosuchtype'"), std::string::npos) << r.err.substr(0, 300);
  // A schema error there, after a blank line.
  test::write_text(dir / "schema.xml", text + "\n  <bogus/>\n</scenario>\n");  // line 70004
  r = cli({"validate", (dir / "schema.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("schema.xml:70004: Element 'bogus'"), std::string::npos) << r.err.substr(0, 300);
  // A well-formedness error: libxml2's own line, exact with XML_PARSE_BIG_LINES.
  test::write_text(dir / "tags.xml", text + "  <component name=\"c\" type=\"signal\">\n</scenario>\n");
  r = cli({"validate", (dir / "tags.xml").string()});
  EXPECT_NE(r.err.find("tags.xml:70004:"), std::string::npos) << r.err.substr(0, 300);
}

// After a component that could not be made, its references added empty lists
// ("components are: ") to the one message that matters.
TEST(StrictInput, AComponentThatFailsToLoadIsReportedOnce) {
  const auto dir = test::scratch_dir("strict_follow_on");
  test::write_text(dir / "bad.fmu", "not a zip archive");
  test::write_text(dir / "s.xml",
                   "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
                   "  <component name=\"a\" fmu=\"bad.fmu\"/>\n  <component name=\"b\" type=\"nosuchtype\"/>\n"
                   "  <connection from=\"a.y\" to=\"b.u\"/>\n  <bus from=\"b\" to=\"a\" variables=\"x*\"/>\n"
                   "  <output file=\"o.csv\"><record variable=\"a.y\"/></output>\n</scenario>\n");
  const auto r = cli({"validate", (dir / "s.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("s.xml:3: component 'a': "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("s.xml:4: unknown component type 'nosuchtype'"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("components are: \n"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 2) << "two problems, two lines: " << r.err;
}

TEST(StrictInput, AnEmptyOutputFileNameIsRefused) {
  const auto dir = test::scratch_dir("strict_output");
  test::write_text(dir / "s.xml",
                   "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
                   "  <component name=\"c\" type=\"signal\"/>\n"
                   "  <output file=\"\">\n    <record variable=\"c.y\"/>\n  </output>\n</scenario>\n");
  const auto r = cli({"validate", (dir / "s.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("s.xml:4: <output file=\"\">: expected a file name"), std::string::npos) << r.err;
}

TEST(StrictInput, AVariableRecordedTwiceIsRefusedWithItsLine) {
  const auto dir = test::scratch_dir("strict_record");
  test::write_text(dir / "s.xml",
                   "<scenario name=\"s\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
                   "  <component name=\"c\" type=\"signal\"/>\n"
                   "  <output file=\"s.csv\">\n    <record variable=\"c.y\"/>\n    <record component=\"c\"/>\n"
                   "  </output>\n</scenario>\n");
  const auto r = cli({"validate", (dir / "s.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("s.xml:6: 'c.y' is already recorded (line 5)"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace gpmpc
