// gpmpc collect / train / predict end to end, the model file round trip and the
// bad-data messages.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "cli_runner.hpp"
#include "components/cli/cli.hpp"
#include "components/csv.hpp"
#include "components/random.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/cli/gp_commands.hpp"
#include "controllers/gp/model_file.hpp"
#include "controllers/gp/model_text.hpp"
#include "controllers/gp/training.hpp"
#include "gp_test_support.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

using test::cli;

std::string data(const char* name) { return (test::source_dir() / "tests" / "data" / "gp" / name).string(); }

/// Trains the small model once per test process, in a folder of the test's own
/// (ctest runs every test as a separate process, in parallel).
const std::string& trained_model() {
  static const std::string path = [] {
    const auto dir = test::scratch_dir(
        std::string("gp_model_") + testing::UnitTest::GetInstance()->current_test_info()->name(), true);
    const auto file = (dir / "model.xml").string();
    const auto r = cli({"train", data("good.csv"), "--inputs", "a,b", "--targets", "f,g", "--points", "40", "-o", file});
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.out.find("trained 2 GPs on 40 of 60 rows"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("hold-out MSE"), std::string::npos) << r.out;
    return file;
  }();
  return path;
}

TEST(GpCommands, ModelFileRoundTripIsBitExact) {
  const auto model = gp::read_model(trained_model());
  const auto dir = test::scratch_dir("gp_roundtrip");
  gp::write_model(model, dir / "again.xml");
  EXPECT_EQ(test::read_text(trained_model()), test::read_text(dir / "again.xml"));
  const auto again = gp::read_model(dir / "again.xml");
  const gp::Vector x = (gp::Vector(2) << 0.3, -0.7).finished();
  EXPECT_EQ(model.predict(x, true).mean, again.predict(x, true).mean);
  EXPECT_EQ(model.predict(x, true).variance, again.predict(x, true).variance);
  for (std::size_t a = 0; a < 2; ++a) {
    EXPECT_EQ(model.gps()[a].hyperparameters().pack(), again.gps()[a].hyperparameters().pack());
  }
}

// The shipped data-collection flights stay on their references: excitation that
// saturates the rotors can lift the vehicle away while the data still look plausible
// (seen: a 1 km climb under a 40 rad/s^2 yaw excitation). Bound: 0.5 m max |e| per
// axis; the mismatched vehicle's cascade sags 0.36 m in z (its nominal thrust), a
// vehicle that flew off is metres away.
TEST(GpCommands, ShippedCollectionFlightsStayOnTheirReferences) {
  const auto dir = test::scratch_dir("gp_collect_flights");
  for (const char* scenario : {"collect_lorenz.xml", "mismatch/collect.xml", "speed/collect.xml"}) {
    SCOPED_TRACE(scenario);
    const auto r = cli({"collect", (test::source_dir() / "scenarios" / scenario).string(), "-o", (dir / "d").string()});
    ASSERT_EQ(r.code, 0) << r.err;
    int axes = 0;
    std::istringstream lines(r.out);
    for (std::string line; std::getline(lines, line);) {
      std::istringstream fields(line);
      std::string name;
      double mse = 0, rms = 0, max_error = 0;
      if (!(fields >> name >> mse >> rms >> max_error) || (name != "x" && name != "y" && name != "z")) continue;
      ++axes;
      EXPECT_LT(max_error, 0.5) << name;
    }
    EXPECT_EQ(axes, 3) << r.out;
  }
}

// The text twin an FMU carries: XML -> text -> model reproduces every number to the
// bit, so an exported controller predicts exactly what the native one does.
TEST(GpModelText, TwinOfTheShippedModelsIsBitExact) {
  const auto dir = test::scratch_dir("gp_model_text");
  for (const char* name : {"translation", "rotation"}) {
    SCOPED_TRACE(name);
    const auto xml = test::source_dir() / "scenarios" / "models" / (std::string(name) + ".xml");
    const auto model = gp::read_model(xml);
    const std::string text = gp::model_text(model);
    ASSERT_TRUE(gp::is_model_text(text));
    test::write_text(dir / (std::string(name) + ".gpmodel"), text);
    const auto twin = gp::read_model_file(dir / (std::string(name) + ".gpmodel"));
    EXPECT_EQ(gp::model_text(twin), text);
    EXPECT_EQ(twin.input_names(), model.input_names());
    EXPECT_EQ(twin.target_names(), model.target_names());
    EXPECT_EQ(twin.scaling(), model.scaling());
    EXPECT_EQ(twin.sample_period(), model.sample_period());
    EXPECT_EQ(twin.training_inputs(), model.training_inputs());
    EXPECT_EQ(twin.training_targets(), model.training_targets());
    // A point off the data, with gradients and under input covariance.
    gp::Vector x = model.training_inputs().colwise().mean().transpose();
    x(0) += 0.05;
    const auto a = model.predict(x, true, true);
    const auto b = twin.predict(x, true, true);
    EXPECT_EQ(a.mean, b.mean);
    EXPECT_EQ(a.variance, b.variance);
    EXPECT_EQ(a.mean_jacobian, b.mean_jacobian);
    EXPECT_EQ(a.variance_jacobian, b.variance_jacobian);
    const gp::Matrix S = 1e-4 * gp::Matrix::Identity(x.size(), x.size());
    EXPECT_EQ(model.predict(x, S, gp::PropagationMode::exact, false).mean,
              twin.predict(x, S, gp::PropagationMode::exact, false).mean);
  }
}

TEST(GpModelText, BadTextNamesTheFileAndTheLine) {
  const auto model = gp::read_model(trained_model());
  const std::string good = gp::model_text(model);
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string t = good;
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? t : t.replace(at, from.size(), to);
  };
  auto line_replaced = [&](const std::string& head, const std::string& line) {
    std::string t = good;
    const auto at = t.find("\n" + head) + 1;
    return t.replace(at, t.find('\n', at) - at, line);
  };
  const std::string last_row = good.substr(good.rfind('\n', good.size() - 2) + 1);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"gpmpc-gp/2" + good.substr(good.find('\n')), "m.gpmodel:1: expected the header line 'gpmpc-gp-text/1'"},
      {replaced("\nscaling ", "\nscaling cubic"), "m.gpmodel:2: "},
      {replaced("\ninput b ", "\ninput b nan "), "m.gpmodel:4: expected 'input NAME OFFSET SCALE'"},
      {line_replaced("input b ", "input b nan 1"), "m.gpmodel:4: input b offset: 'nan' is not a finite number"},
      {line_replaced("input b ", "input b 0 -1"), "m.gpmodel:4: input b scale: -1 must be positive"},
      {replaced("rows 40", "rows 41"), "training row 41 of 41: expected 4 values, found 0"},
      {replaced("rows 40", "rows 0"), "rows: '0' is not a whole number in [1, 100000000]"},
      {replaced("rows 40", "rows 99999999999999999999"), "is not a whole number"},
      {good + last_row, "unexpected content after the 40 training rows"},
      {replaced("target g ", "target g 1 "), "log lengthscales (9 fields)"},
  };
  const auto dir = test::scratch_dir("gp_model_text_bad");
  for (const auto& [text, expected] : cases) {
    test::write_text(dir / "m.gpmodel", text);
    try {
      (void)gp::read_model_text(dir / "m.gpmodel");
      ADD_FAILURE() << "accepted: " << expected;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::bad_model_file);
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("m.gpmodel:"), std::string::npos) << e.what();
    }
  }
}

TEST(GpCommands, PredictMatchesTheModelByNameWithAndWithoutInputCovariance) {
  const auto model = gp::read_model(trained_model());
  const auto dir = test::scratch_dir("gp_predict");
  auto r = cli({"predict", trained_model(), data("points.csv"), "-o", (dir / "det.csv").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto det = read_csv(dir / "det.csv");
  EXPECT_EQ(det.header, (std::vector<std::string>{"f_mean", "f_var", "g_mean", "g_var"}));
  // points.csv lists b before a: matched by name.
  const auto p = model.predict((gp::Vector(2) << 0.2, 0.1).finished(), false);
  EXPECT_EQ(det.rows[0][0], p.mean(0));   // the file holds round-trip reals
  EXPECT_EQ(det.rows[0][3], p.variance(1));

  r = cli({"predict", trained_model(), data("points.csv"), "--noise", "-o", (dir / "noise.csv").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto noisy = read_csv(dir / "noise.csv");
  EXPECT_NEAR(noisy.rows[0][1] - det.rows[0][1], model.predict((gp::Vector(2) << 0.2, 0.1).finished(), true).variance(0) - p.variance(0), 1e-18);
  EXPECT_GT(noisy.rows[0][1], det.rows[0][1]);

  r = cli({"predict", trained_model(), data("points.csv"), "--input-cov", data("cov.csv"), "-o", (dir / "mm.csv").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto mm = read_csv(dir / "mm.csv");
  EXPECT_EQ(mm.header.back(), "cov_f_g");
  gp::Matrix Sigma(2, 2);
  Sigma << 0.01, 0.002, 0.002, 0.02;
  const auto g = model.predict((gp::Vector(2) << 0.2, 0.1).finished(), Sigma, gp::PropagationMode::exact, false);
  EXPECT_EQ(mm.rows[0][0], g.mean(0));
  EXPECT_EQ(mm.rows[0][4], g.covariance(0, 1));
  r = cli({"predict", trained_model(), data("points.csv"), "--input-cov", data("cov.csv"), "--mode", "taylor",
           "-o", (dir / "taylor.csv").string()});
  EXPECT_EQ(r.code, 0) << r.err;
  r = cli({"predict", trained_model(), data("points.csv"), "--input-cov", data("cov.csv"), "--mode", "cubic",
           "-o", (dir / "x.csv").string()});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_NE(r.err.find("--mode 'cubic': valid modes are exact, taylor, mean"), std::string::npos) << r.err;
}

struct BadData {
  std::vector<std::string> args;
  std::string fragment;
};

TEST(GpCommands, BadDataNameTheFileTheRowAndTheColumn) {
  const auto dir = test::scratch_dir("gp_bad");
  const auto out = (dir / "m.xml").string();
  const std::vector<BadData> cases = {
      {{"train", data("bad_nan.csv"), "--inputs", "a,b", "--targets", "f", "-o", out},
       "bad_nan.csv:6: column 'b': 'nan' is not a finite number"},
      {{"train", data("good.csv"), "--inputs", "a,c", "--targets", "f", "-o", out},
       "good.csv: no column named 'c'; the columns are: a, b, f, g"},
      {{"train", data("bad_few_rows.csv"), "--inputs", "a,b", "--targets", "f", "-o", out},
       "bad_few_rows.csv: 2 rows for 2 inputs; a GP needs more observations than inputs"},
      {{"train", data("bad_constant.csv"), "--inputs", "a,b", "--targets", "f", "--scale", "minmax", "-o", out},
       "bad_constant.csv: column 'b' is constant (0.5); minmax scaling needs max > min"},
      {{"train", data("bad_duplicates.csv"), "--inputs", "a,b", "--targets", "f", "--noise-floor", "0", "-o", out},
       "bad_duplicates.csv:12: the inputs (a,b) repeat row 5; without noise (--noise-floor 0) the kernel matrix is singular"},
      // The 5 rows the GP gets (lines 2, 4, 6, 8, 10) repeat nothing; the 11 the
      // hyperparameters are fitted on do.
      {{"train", data("bad_duplicates.csv"), "--inputs", "a,b", "--targets", "f", "--noise-floor", "0", "--points", "5",
        "--hyper-points", "11", "-o", out},
       "bad_duplicates.csv:12: the inputs (a,b) repeat row 5; without noise (--noise-floor 0) the kernel matrix is singular"},
      {{"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--scale", "log", "-o", out},
       "scaling 'log' is not known; valid scalings are: none, standard, minmax"},
      {{"predict", trained_model(), data("points_wrong.csv"), "-o", out},
       "points_wrong.csv: no column named 'b'; the columns are: a, c (the model"},
      {{"predict", trained_model(), data("points.csv"), "--input-cov", data("cov_asymmetric.csv"), "-o", out},
       "cov_asymmetric.csv:2: column 'b': the matrix is not symmetric (0.002 vs 0.003)"},
      {{"predict", data("bad_model_format.xml"), data("points.csv"), "-o", out},
       "bad_model_format.xml:2: unsupported format 'gpmpc-gp/0' (expected gpmpc-gp/1)"},
      {{"predict", data("bad_model_rows.xml"), data("points.csv"), "-o", out},
       "bad_model_rows.xml:7: <training_inputs> must hold rows x 1 values"},
      {{"predict", data("bad_model_value.xml"), data("points.csv"), "-o", out},
       "bad_model_value.xml:3: offset: 'zero' is not a finite number"},
      {{"predict", data("does_not_exist.xml"), data("points.csv"), "-o", out},
       "cannot read model file"},
      {{"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--period", "-0.01", "-o", out},
       "--period -0.01: expected a positive sample period [s]"},
      {{"train", data("bad_period.csv"), "--inputs", "a,b", "--targets", "f", "-o", out},
       "bad_period.csv:8: column 'period' must hold one positive sample period [s] in every row, got 0.02 after 0.01"},
  };
  for (const auto& c : cases) {
    const auto r = cli(c.args);
    EXPECT_EQ(r.code, kExitBadInput) << c.fragment;
    EXPECT_NE(r.err.find(c.fragment), std::string::npos) << r.err;
  }
}

TEST(GpCommands, CollectWritesConsistentTransitions) {
  const auto dir = test::scratch_dir("gp_collect");
  const auto scenario = (test::source_dir() / "scenarios" / "collect_lorenz.xml").string();
  const auto r = cli({"collect", scenario, "-o", dir.string(), "--set", "ref.transient=1"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("(10000 transitions)"), std::string::npos) << r.out;
  const auto t = read_csv(dir / "translation.csv");
  EXPECT_EQ(t.header, (std::vector<std::string>{"x", "x_dot", "y", "y_dot", "z", "z_dot", "U1", "ux", "uy", "d_x",
                                                "d_x_dot", "d_y", "d_y_dot", "d_z", "d_z_dot", "period"}));
  ASSERT_EQ(t.rows.size(), 10000u);
  for (const auto& row : t.rows) ASSERT_EQ(row[15], 0.01);  // the dataset's period, written once as text
  for (std::size_t k = 0; k + 1 < t.rows.size(); ++k) {
    for (std::size_t i = 0; i < 6; ++i) {
      // x_k + (x_{k+1} - x_k) rounds back to x_{k+1} to within one ulp.
      ASSERT_NEAR(t.rows[k][i] + t.rows[k][9 + i], t.rows[k + 1][i], 1e-15 * std::max(1.0, std::abs(t.rows[k + 1][i])));
    }
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "rotation.csv"));
  const auto none = cli({"collect", (test::source_dir() / "scenarios" / "hover.xml").string(), "-o", dir.string()});
  EXPECT_EQ(none.code, kExitBadInput);
  EXPECT_NE(none.err.find("declares no <dataset>"), std::string::npos);
}

// The shipped model `name` against what the models README's command regenerates from
// freshly collected data; `columns` is "states|controls". One test per subsystem, so
// that each fits within the sanitizer build's timeout (the 600-row fits dominate).
void expect_shipped_model_regenerates(const std::string& name, const std::string& columns) {
  const auto models = test::source_dir() / "scenarios" / "models";
  const auto dir = test::scratch_dir("gp_shipped_" + name);
  ASSERT_EQ(cli({"collect", (test::source_dir() / "scenarios" / "collect_lorenz.xml").string(), "-o", dir.string()}).code, 0);
  const auto states = columns.substr(0, columns.find('|'));
  const auto controls = columns.substr(columns.find('|') + 1);
  std::string targets;
  std::stringstream in(states);
  for (std::string s; std::getline(in, s, ',');) targets += (targets.empty() ? "d_" : ",d_") + s;
  const auto out = (dir / (name + ".xml")).string();
  const auto r = cli({"train", (dir / (name + ".csv")).string(), "--inputs", states + "," + controls, "--targets",
                      targets, "--points", "170", "--hyper-points", "600", "--scale", "minmax", "-o", out});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto shipped = gp::read_model(models / (name + ".xml"));
  const auto again = gp::read_model(out);
  EXPECT_EQ(shipped.input_names(), again.input_names());
  EXPECT_EQ(shipped.target_names(), again.target_names());
  // The period comes from the data's period column.
  ASSERT_TRUE(shipped.sample_period().has_value());
  EXPECT_EQ(*shipped.sample_period(), 0.01);
  EXPECT_EQ(again.sample_period(), shipped.sample_period());
  // The data and their selection are deterministic to the bit.
  EXPECT_EQ(shipped.training_inputs(), again.training_inputs());
  EXPECT_EQ(shipped.training_targets(), again.training_targets());
  for (std::size_t a = 0; a < shipped.gps().size(); ++a) {
    // Another build or kernel variant rounds differently, so the optimiser stops at a
    // slightly different point of a flat optimum (measured: 3e-4 in log space between
    // the -O3 and the sanitizer -O1 builds). What it controls is the evidence, allowed
    // 1e-5 relative (1e-3 nats here, far below the 0.1 nats that tell optima apart):
    // the sanitizer build on an AVX2 (x86-64-v3) machine stopped 1.03e-6 relative
    // (1.0e-4 nats, d_z_dot) above the shipped model, measured; the hyperparameters
    // themselves within 1e-2 in log space.
    const double lml1 = shipped.gps()[a].log_marginal_likelihood();
    const double lml2 = again.gps()[a].log_marginal_likelihood();
    EXPECT_NEAR(lml1, lml2, 1e-5 * std::abs(lml1)) << shipped.target_names()[a];
    const gp::Vector h1 = shipped.gps()[a].hyperparameters().pack();
    const gp::Vector h2 = again.gps()[a].hyperparameters().pack();
    EXPECT_LT((h1 - h2).cwiseAbs().maxCoeff(), 1e-2) << shipped.target_names()[a];
  }
}

TEST(GpCommands, TheShippedTranslationModelIsWhatItsCommandRegenerates) {
  expect_shipped_model_regenerates("translation", "x,x_dot,y,y_dot,z,z_dot|U1,ux,uy");
}

TEST(GpCommands, TheShippedRotationModelIsWhatItsCommandRegenerates) {
  expect_shipped_model_regenerates("rotation", "phi,phi_dot,theta,theta_dot,psi,psi_dot|U2,U3,U4");
}

// Issue 12 §2: `train` centres the targets by default under every scaling (the offset
// is the training mean), and --no-centre-targets keeps the paper's minmax offset (the
// minimum less 0.1 of the range over 0.8).
TEST(GpCommands, TrainCentresTargetsByDefaultAndNoCentreTargetsKeepsTheScalingsOffset) {
  const auto dir = test::scratch_dir("gp_centre");
  std::string csv = "a,b,f\n";
  std::vector<double> f;
  for (int i = 0; i < 40; ++i) {
    const double a = 0.05 * i, b = std::cos(0.3 * i);
    f.push_back(3.0 + std::sin(2 * a) + 0.5 * b);
    csv += format_real(a) + "," + format_real(b) + "," + format_real(f.back()) + "\n";
  }
  test::write_text(dir / "d.csv", csv);
  double mean = 0;
  for (double v : f) mean += v;
  mean /= static_cast<double>(f.size());
  const double lo = *std::min_element(f.begin(), f.end()), hi = *std::max_element(f.begin(), f.end());
  for (const char* scale : {"none", "standard", "minmax"}) {
    SCOPED_TRACE(scale);
    for (const bool centre : {true, false}) {
      const auto out = (dir / (std::string(scale) + (centre ? "_c.xml" : "_u.xml"))).string();
      std::vector<std::string> args = {"train", (dir / "d.csv").string(), "--inputs", "a,b", "--targets", "f",
                                       "--scale", scale, "--period", "0.01", "-o", out};
      if (!centre) args.push_back("--no-centre-targets");
      const auto r = cli(args);
      ASSERT_EQ(r.code, 0) << r.err;
      const double offset = gp::read_model(out).target_scaling().offset(0);
      // 1e-12: a mean of 40 values of order 3, written with round-trip precision.
      if (centre || std::string(scale) == "standard") {
        EXPECT_NEAR(offset, mean, 1e-12);
      } else if (std::string(scale) == "none") {
        EXPECT_EQ(offset, 0.0);
      } else {
        EXPECT_NEAR(offset, lo - 0.1 * (hi - lo) / 0.8, 1e-12);
      }
    }
  }
}

// `train --mean linear`: the model file carries each target's plane, the report says
// so, and the training rows' errors include it (a plane the GP could not follow alone
// from 30 rows). Any other --mean is refused.
TEST(GpCommands, TrainWithALinearMeanWritesThePlaneAndRefusesOtherMeans) {
  const auto dir = test::scratch_dir("gp_linear_mean");
  std::string csv = "a,b,f\n";
  for (int i = 0; i < 30; ++i) {
    const double a = -1.0 + 0.07 * i, b = std::cos(0.9 * i);
    csv += format_real(a) + "," + format_real(b) + "," + format_real(4.0 * a - 2.0 * b + 0.01 * std::sin(5 * a)) + "\n";
  }
  test::write_text(dir / "d.csv", csv);
  const auto out = (dir / "m.xml").string();
  const auto r = cli({"train", (dir / "d.csv").string(), "--inputs", "a,b", "--targets", "f", "--period", "0.01",
                      "--mean", "linear", "-o", out});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("linear prior mean"), std::string::npos) << r.out;
  const auto model = gp::read_model(out);
  ASSERT_TRUE(model.linear_mean().has_value());
  // The plane in physical units: slopes 4 and -2 (the sine is 0.01 of the target), to 2 %.
  const gp::Vector slope = model.target_scaling().scale(0) * model.linear_mean()->row(0).transpose().cwiseQuotient(
                                                                  model.input_scaling().scale);
  EXPECT_NEAR(slope(0), 4.0, 0.08);
  EXPECT_NEAR(slope(1), -2.0, 0.04);
  const auto bad = cli({"train", (dir / "d.csv").string(), "--inputs", "a,b", "--targets", "f", "--period", "0.01",
                        "--mean", "quadratic", "-o", (dir / "q.xml").string()});
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("--mean quadratic: expected zero or linear"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "q.xml"));
  // --mean-targets picks the targets that get the plane; the others keep the zero mean.
  std::string two = "a,b,f,g\n";
  for (int i = 0; i < 30; ++i) {
    const double a = -1.0 + 0.07 * i, b = std::cos(0.9 * i);
    two += format_real(a) + "," + format_real(b) + "," + format_real(4.0 * a - 2.0 * b) + "," +
           format_real(std::sin(3 * a)) + "\n";
  }
  test::write_text(dir / "two.csv", two);
  const std::vector<std::string> base = {"train", (dir / "two.csv").string(), "--inputs", "a,b", "--targets", "f,g",
                                         "--period", "0.01"};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = base;
    args.insert(args.end(), extra.begin(), extra.end());
    return cli(args);
  };
  const auto picked = with({"--mean", "linear", "--mean-targets", "f", "-o", (dir / "f.xml").string()});
  ASSERT_EQ(picked.code, 0) << picked.err;
  EXPECT_NE(picked.out.find("linear prior mean on f)"), std::string::npos) << picked.out;
  const auto W = gp::read_model(dir / "f.xml").linear_mean();
  ASSERT_TRUE(W.has_value());
  EXPECT_GT(W->row(0).norm(), 0.1);
  EXPECT_EQ(W->row(1).norm(), 0.0);
  const auto unknown = with({"--mean", "linear", "--mean-targets", "h", "-o", (dir / "h.xml").string()});
  EXPECT_EQ(unknown.code, 1);
  EXPECT_NE(unknown.err.find("--mean-targets: 'h' is not one of the --targets (f,g)"), std::string::npos) << unknown.err;
  const auto alone = with({"--mean-targets", "f", "-o", (dir / "z.xml").string()});
  EXPECT_EQ(alone.code, 1);
  EXPECT_NE(alone.err.find("--mean-targets f: only with --mean linear"), std::string::npos) << alone.err;
}

// Issue 12 §2 on the collected data: centred targets alone let d_x_dot and d_z_dot fall
// into the optimum where short lengthscales make the noise signal (measured: sn 5e-5
// against a noise of 5e-3; hold-out RMSE 1.03 and 1.09 x predicting the mean); the
// lengthscale prior keeps them out of it, and holds out as the shipped (uncentred
// minmax) model does.
TEST(GpCommands, TheLengthscalePriorKeepsCentredTargetsOutOfTheInterpolatingOptimum) {
  const auto dir = test::scratch_dir("gp_prior");
  const auto scenario = (test::source_dir() / "scenarios" / "collect_lorenz.xml").string();
  ASSERT_EQ(cli({"collect", scenario, "-o", (dir / "train").string()}).code, 0);
  ASSERT_EQ(cli({"collect", scenario, "--seed", "2", "-o", (dir / "test").string()}).code, 0);
  const auto held_out = (dir / "test" / "translation.csv").string();
  // Per target: hold-out RMSE, the mean baseline's RMSE, coverage within 2 SD.
  struct Score {
    double rmse, rmse_mean, coverage_2sd;
  };
  auto evaluate = [&](const std::string& model, const std::string& name) {
    const auto report = (dir / (name + ".csv")).string();
    const auto r = cli({"evaluate", model, held_out, "--noise", "-o", report});
    EXPECT_EQ(r.code, 0) << r.err;
    const auto lines = test::read_csv_fields(report);
    std::map<std::string, Score> scores;
    if (lines.empty()) return scores;
    auto at = [&](const std::vector<std::string>& row, const std::string& column) {
      const auto c = std::find(lines[0].begin(), lines[0].end(), column) - lines[0].begin();
      return std::stod(row.at(static_cast<std::size_t>(c)));
    };
    for (std::size_t i = 1; i < lines.size(); ++i) {
      scores[lines[i].at(0)] = {at(lines[i], "rmse"), at(lines[i], "rmse_mean"), at(lines[i], "coverage_2sd")};
    }
    return scores;
  };
  auto train = [&](const std::string& name, std::vector<std::string> extra) {
    const auto out = (dir / (name + ".xml")).string();
    std::vector<std::string> args = {"train", (dir / "train" / "translation.csv").string(), "--inputs",
                                      "x,x_dot,y,y_dot,z,z_dot,U1,ux,uy", "--targets", "d_x_dot,d_z_dot",
                                      "--points", "170", "--scale", "minmax", "--centre-targets", "-o", out};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = cli(args);
    EXPECT_EQ(r.code, 0) << r.err;
    return evaluate(out, name);
  };
  // A prior's sd must be a positive number, or 0 for none; the curb's ratio a finite
  // number above 1.
  struct BadOption {
    const char* option;
    std::vector<const char*> values;
    const char* expected;
  };
  for (const auto& o : {BadOption{"--lengthscale-prior", {"-1", "nan", "inf"}, ": expected the prior's standard deviation"},
                        BadOption{"--max-lengthscale-ratio", {"1", "0.5", "-3", "nan", "inf"},
                                  ": expected the largest lengthscale"}}) {
    for (const char* bad : o.values) {
      const auto r = cli({"train", (dir / "train" / "translation.csv").string(), "--inputs", "x,U1", "--targets", "d_x",
                          o.option, bad, "-o", (dir / "bad.xml").string()});
      EXPECT_EQ(r.code, 1) << o.option << " " << bad;
      EXPECT_NE(r.err.find(std::string(o.option) + " " + bad + o.expected), std::string::npos) << r.err;
      EXPECT_FALSE(std::filesystem::exists(dir / "bad.xml"));
    }
  }
  const auto shipped = evaluate((test::source_dir() / "scenarios" / "models" / "translation.xml").string(), "shipped");
  const auto evidence = train("evidence", {"--lengthscale-prior", "0"});
  const auto prior = train("prior", {"--lengthscale-prior", "0.7"});
  // The trap is there: without the prior one target holds out worse than its mean.
  EXPECT_GT(std::max(evidence.at("d_x_dot").rmse / evidence.at("d_x_dot").rmse_mean,
                     evidence.at("d_z_dot").rmse / evidence.at("d_z_dot").rmse_mean),
            1.0);
  for (const char* target : {"d_x_dot", "d_z_dot"}) {
    SCOPED_TRACE(target);
    const auto& p = prior.at(target);
    // Measured 0.83 and 0.96 of the mean baseline; 1.000 of the shipped model's RMSE
    // and 0.993. Stated: within 2 % of the shipped model, and better than the mean.
    EXPECT_LT(p.rmse, 1.02 * shipped.at(target).rmse);
    EXPECT_LT(p.rmse, p.rmse_mean);
    // Measured 96.6 % and 95.7 %; the band of issue 12 §4.
    EXPECT_GE(p.coverage_2sd, 0.93);
    EXPECT_LE(p.coverage_2sd, 0.97);
  }
}

}  // namespace
}  // namespace gpmpc

namespace gpmpc {
namespace {

// Sparse (VFE) models end to end: train --sparse, both model-file forms bit-exact, a
// flight's prediction path, and the bad input of issue 12 §5.
TEST(GpCommands, SparseModelsTrainRoundTripAndRefuseBadInput) {
  const auto dir = test::scratch_dir("gp_sparse");
  const auto file = (dir / "sparse.xml").string();
  auto r = cli({"train", data("good.csv"), "--inputs", "a,b", "--targets", "f,g", "--points", "40", "--sparse", "10",
                "-o", file});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("trained 2 sparse GPs on 40 of 60 rows"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("10 inducing points by kmeans, VFE bound"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("log ML bound = "), std::string::npos) << r.out;
  const auto model = gp::read_model(file);
  ASSERT_TRUE(model.inducing_inputs().has_value());
  EXPECT_EQ(model.inducing_inputs()->rows(), 10);
  for (const auto& g : model.gps()) {
    EXPECT_TRUE(g.is_sparse());
    EXPECT_EQ(g.training_size(), 10);
  }
  EXPECT_NE(test::read_text(file).find("kind=\"sparse\""), std::string::npos);
  // Without --restarts a sparse model runs, and records, its own default starts.
  EXPECT_NE(r.out.find("of " + std::to_string(gp::kDefaultSparseRestarts) + " starts converged"), std::string::npos)
      << r.out;
  EXPECT_NE(test::read_text(file).find("restarts=\"" + std::to_string(gp::kDefaultSparseRestarts) + "\""),
            std::string::npos);
  // XML again: the same bytes. The text twin: the same predictions, bit for bit.
  gp::write_model(model, dir / "again.xml");
  EXPECT_EQ(test::read_text(file), test::read_text(dir / "again.xml"));
  const auto twin = gp::parse_model_text(gp::model_text(model), "twin");
  ASSERT_TRUE(twin.inducing_inputs().has_value());
  const gp::Vector x = (gp::Vector(2) << 0.3, -0.7).finished();
  const gp::Matrix Sigma = (gp::Vector(2) << 0.01, 0.02).finished().asDiagonal();
  for (const auto* m : {&twin, &model}) {
    EXPECT_EQ(m->predict(x, true).mean, model.predict(x, true).mean);
    EXPECT_EQ(m->predict(x, true).variance, model.predict(x, true).variance);
    EXPECT_EQ(m->predict(x, Sigma, gp::PropagationMode::exact, true).covariance,
              model.predict(x, Sigma, gp::PropagationMode::exact, true).covariance);
  }
  // predict takes it like any model.
  r = cli({"predict", file, data("points.csv"), "--input-cov", data("cov.csv"), "-o", (dir / "p.csv").string()});
  EXPECT_EQ(r.code, 0) << r.err;
  r = cli({"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--sparse", "7", "--inducing", "greedy", "-o",
           (dir / "greedy.xml").string()});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("7 inducing points by greedy"), std::string::npos) << r.out;
  // optimise: the k-means start moved with the hyperparameters, every bound at least
  // as high as the k-means model's (the joint run keeps its best point).
  r = cli({"train", data("good.csv"), "--inputs", "a,b", "--targets", "f,g", "--points", "40", "--sparse", "10",
           "--inducing", "optimise", "-o", (dir / "optimised.xml").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("10 inducing points by optimise"), std::string::npos) << r.out;
  const auto optimised = gp::read_model(dir / "optimised.xml");
  EXPECT_NE(*optimised.inducing_inputs(), *model.inducing_inputs());
  double sum_kmeans = 0, sum_optimised = 0;
  for (std::size_t t = 0; t < 2; ++t) {
    sum_kmeans += model.gps()[t].log_marginal_likelihood();
    sum_optimised += optimised.gps()[t].log_marginal_likelihood();
  }
  EXPECT_GE(sum_optimised, sum_kmeans);

  const auto out = (dir / "bad.xml").string();
  const std::vector<BadData> cases = {
      {{"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--points", "40", "--sparse", "41", "-o", out},
       "--sparse 41: more inducing points than the 40 training rows; expected 1 to 40"},
      {{"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--sparse", "5", "--inducing", "random", "-o", out},
       "--inducing random: expected kmeans, greedy or optimise"},
      {{"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--sparse", "5", "--noise-floor", "0", "-o", out},
       "--sparse needs a noise floor above 0"},
  };
  for (const auto& c : cases) {
    const auto bad = cli(c.args);
    EXPECT_EQ(bad.code, kExitBadInput) << c.fragment;
    EXPECT_NE(bad.err.find(c.fragment), std::string::npos) << bad.err;
    EXPECT_FALSE(std::filesystem::exists(out)) << c.fragment;
  }
  const auto zero = cli({"train", data("good.csv"), "--inputs", "a,b", "--targets", "f", "--sparse", "0", "-o", out});
  EXPECT_EQ(zero.code, kExitBadInput);
  EXPECT_NE(zero.err.find("--sparse"), std::string::npos) << zero.err;

  // Bad sparse model files, refused at load naming the element (XML) or the line (text).
  const std::string good = test::read_text(file);
  auto replaced = [](std::string t, const std::string& from, const std::string& to) {
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? t : t.replace(at, from.size(), to);
  };
  const auto z_open = good.find("<inducing_inputs");
  const auto z_close = good.find("</inducing_inputs>") + std::string("</inducing_inputs>").size();
  const std::string without_z = good.substr(0, z_open) + good.substr(z_close);
  const std::vector<std::pair<std::string, std::string>> files = {
      {replaced(good, "<inducing_inputs rows=\"10\">", "<inducing_inputs rows=\"11\">"),
       "<inducing_inputs rows=\"11\"> must hold 11 x 2 values (one per input); it holds 20"},
      {without_z, "a sparse model needs its <inducing_inputs>"},
      {replaced(good, "kind=\"sparse\"", "kind=\"full\""), "<inducing_inputs> in a model whose kind is not sparse"},
      {replaced(good, "kind=\"sparse\"", "kind=\"fitc\""), "kind=\"fitc\": expected full or sparse"},
  };
  for (const auto& [text, fragment] : files) {
    test::write_text(dir / "m.xml", text);
    try {
      (void)gp::read_model(dir / "m.xml");
      ADD_FAILURE() << "accepted: " << fragment;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::bad_model_file);
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("m.xml:"), std::string::npos) << e.what();
    }
  }
  const std::string text = gp::model_text(model);
  const auto at = text.find("\ninducing 10\n") + 1;
  ASSERT_GT(at, 0u);
  const auto first_row = text.find('\n', at) + 1;
  const std::vector<std::pair<std::string, std::string>> texts = {
      {text.substr(0, at) + "inducing 41\n", "inducing 41: more inducing points than the 40 training rows"},
      {text.substr(0, first_row) + "0.5\n" + text.substr(text.find('\n', first_row) + 1),
       "inducing row 1 of 10: expected 2 values (one per input), found 1"},
      {text.substr(0, at) + "inducing 10\n", "inducing row 1 of 10: expected 2 values"},
  };
  for (const auto& [t, fragment] : texts) {
    try {
      (void)gp::parse_model_text(t, "m.gpmodel");
      ADD_FAILURE() << "accepted: " << fragment;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("m.gpmodel:"), std::string::npos) << e.what();
    }
  }
}

// `train --hyper-points N`: the scaling and the hyperparameters are those of N rows, the
// GP is conditioned on the --points rows. Checked against training on the N rows
// alone and against a plain GP written here; the point of it, a noise estimate of N
// rows rather than of the few, on data of known noise; and its bad input.
TEST(GpCommands, HyperPointsFitOnManyRowsAndConditionOnFew) {
  const auto dir = test::scratch_dir("gp_hyper_points");
  constexpr double kNoise = 0.1;
  auto write_data = [&](std::uint64_t seed) {
    Random rng(seed);
    std::string csv = "a,b,f\n";
    for (int i = 0; i < 400; ++i) {
      const double a = 2 * rng.uniform() - 1, b = 2 * rng.uniform() - 1;
      csv += format_real(a) + "," + format_real(b) + "," + format_real(std::sin(2 * a) + 0.5 * b + kNoise * rng.normal()) +
             "\n";
    }
    const auto path = (dir / ("d" + std::to_string(seed) + ".csv")).string();
    test::write_text(path, csv);
    return path;
  };
  const auto csv = write_data(1);
  auto train = [&](const std::string& data, const std::string& out, std::vector<std::string> extra) {
    std::vector<std::string> args = {"train", data, "--inputs", "a,b", "--targets", "f", "--period", "0.01", "-o", out};
    args.insert(args.end(), extra.begin(), extra.end());
    return cli(args);
  };
  const auto few = (dir / "few.xml").string(), all = (dir / "all.xml").string();
  auto r = train(csv, few, {"--points", "40", "--hyper-points", "400"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("trained 1 GPs on 40 of 400 rows"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("scaling and hyperparameters fitted on 400 rows"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("log ML (of the 400 rows) = "), std::string::npos) << r.out;
  EXPECT_NE(test::read_text(few).find("evidence_rows=\"400\""), std::string::npos);
  ASSERT_EQ(train(csv, all, {"--points", "400"}).code, 0);
  const auto model = gp::read_model(few), reference = gp::read_model(all);
  ASSERT_EQ(model.training_reports().size(), 1U);
  EXPECT_EQ(model.training_reports()[0].evidence_rows, 400);
  EXPECT_EQ(reference.training_reports()[0].evidence_rows, 0);
  EXPECT_EQ(model.training_reports()[0].log_evidence, reference.training_reports()[0].log_evidence);
  // The same rows and options as training on the 400 alone: the same bits.
  EXPECT_EQ(model.gps()[0].hyperparameters().pack(), reference.gps()[0].hyperparameters().pack());
  EXPECT_EQ(model.input_scaling().offset, reference.input_scaling().offset);
  EXPECT_EQ(model.input_scaling().scale, reference.input_scaling().scale);
  EXPECT_EQ(model.target_scaling().offset, reference.target_scaling().offset);
  EXPECT_EQ(model.target_scaling().scale, reference.target_scaling().scale);
  // Conditioned on the 40 rows evenly spread (every tenth), not on the 400.
  ASSERT_EQ(model.training_inputs().rows(), 40);
  EXPECT_EQ(model.training_inputs().row(3), reference.training_inputs().row(30));
  // The plain dense GP's kernel (gp_test_support.hpp) on those 40 rows, scaled, with
  // those hyperparameters, solved by LDLT (its explicit inverse loses 2e-11 of the
  // variance to cancellation here).
  const auto& is = model.input_scaling();
  const double y0 = model.target_scaling().offset(0), ys = model.target_scaling().scale(0);
  const gp::fixtures::DenseGp plain{is.to_scaled(model.training_inputs()),
                                    ((model.training_targets().col(0).array() - y0) / ys).matrix(),
                                    model.gps()[0].hyperparameters()};
  const Eigen::LDLT<gp::Matrix> ldlt(plain.K());
  for (const auto& [a, b] : {std::pair{0.3, -0.7}, std::pair{-0.9, 0.1}, std::pair{2.5, 2.5}}) {
    const gp::Vector x = (gp::Vector(2) << a, b).finished();
    const gp::Vector kx = plain.kstar((x - is.offset).cwiseQuotient(is.scale));
    const auto p = model.predict(x, true);
    // 1e-10: the same sums, a Cholesky against an LDLT of a matrix of condition ~1e4.
    EXPECT_NEAR(p.mean(0), y0 + ys * kx.dot(ldlt.solve(plain.y)), 1e-10);
    const double sf2 = plain.h.signal_variance(), sn2 = plain.h.noise_variance();
    const double variance = ys * ys * (sf2 - kx.dot(ldlt.solve(kx)) + sn2);
    EXPECT_NEAR(p.variance(0), variance, 1e-10 * variance);
  }
  // A linear prior mean is fitted on the 400 rows too: the same plane.
  ASSERT_EQ(train(csv, few, {"--points", "40", "--hyper-points", "400", "--mean", "linear"}).code, 0);
  ASSERT_EQ(train(csv, all, {"--points", "400", "--mean", "linear"}).code, 0);
  const auto planes = gp::read_model(few).linear_mean(), reference_planes = gp::read_model(all).linear_mean();
  ASSERT_TRUE(planes.has_value() && reference_planes.has_value());
  EXPECT_EQ(*planes, *reference_planes);
  // The noise estimate of 400 rows against that of 40, over 6 data sets of noise 0.1:
  // the spread of log sn shrinks as 1/sqrt(2N), from 0.11 to 0.035 (a GP that does not
  // follow the function adds a bias, at 40 rows most).
  double se_few = 0, se_many = 0;
  for (std::uint64_t seed = 2; seed <= 7; ++seed) {
    const auto data = write_data(seed);
    const auto a = (dir / "a.xml").string(), b = (dir / "b.xml").string();
    ASSERT_EQ(train(data, a, {"--points", "40"}).code, 0);
    ASSERT_EQ(train(data, b, {"--points", "40", "--hyper-points", "400"}).code, 0);
    const auto log_sn = [&](const std::string& file) {
      const auto m = gp::read_model(file);
      return m.gps()[0].hyperparameters().log_noise_std + std::log(m.target_scaling().scale(0) / kNoise);
    };
    se_few += std::pow(log_sn(a), 2);
    se_many += std::pow(log_sn(b), 2);
  }
  RecordProperty("rms_log_noise_error_40_rows", std::to_string(std::sqrt(se_few / 6)));
  RecordProperty("rms_log_noise_error_400_rows", std::to_string(std::sqrt(se_many / 6)));
  EXPECT_LT(se_many, 0.5 * se_few);
  // Bad input: fewer rows than --points, more than the file, with --sparse. No file.
  const auto bad = (dir / "bad.xml").string();
  r = train(csv, bad, {"--points", "40", "--hyper-points", "30"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--hyper-points 30: expected from the 40 rows the model is conditioned on (--points) to the "
                       "400 rows of " + csv), std::string::npos) << r.err;
  r = train(csv, bad, {"--points", "40", "--hyper-points", "401"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--hyper-points 401: expected from the 40 rows"), std::string::npos) << r.err;
  r = train(csv, bad, {"--points", "40", "--hyper-points", "400", "--sparse", "10"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--hyper-points with --sparse"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(bad));
}

// The model file records the options `train` was given (<trained_with>), by train's own
// names, so that a model says how to make it again; the round trip keeps them, a file
// without them loads with none, and a second element is refused.
TEST(GpCommands, TheModelFileRecordsTheTrainingOptions) {
  const auto dir = test::scratch_dir("gp_trained_with");
  const auto out = (dir / "m.xml").string();
  const auto r = cli({"train", data("good.csv"), "--inputs", "a,b", "--targets", "f,g", "--points", "40", "--hyper-points",
                      "50", "--restarts", "4", "--lengthscale-prior", "1.4", "--mean", "linear", "--mean-targets", "f",
                      "--period", "0.01", "-o", out});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto model = gp::read_model(out);
  const gp::GpModel::TrainingOptionList expected = {
      {"data-rows", "60"},  {"points", "40"},          {"hyper-points", "50"},          {"scale", "minmax"},
      {"restarts", "4"},    {"seed", "1"},             {"noise-floor", "1e-06"},         {"lengthscale-prior", "1.4"},
      {"max-lengthscale-ratio", "100"}, {"centre-targets", "true"}, {"mean", "linear"}, {"mean-targets", "f"},
      {"period", "0.01"}};
  EXPECT_EQ(model.training_options(), expected);
  gp::write_model(model, dir / "again.xml");
  EXPECT_EQ(test::read_text(out), test::read_text(dir / "again.xml"));
  std::string text = test::read_text(out);
  const auto at = text.find("<trained_with");
  ASSERT_NE(at, std::string::npos);
  const auto end = text.find("/>", at) + 2;
  const std::string element = text.substr(at, end - at);
  std::string without = text;
  without.erase(at, end - at);
  test::write_text(dir / "without.xml", without);
  EXPECT_TRUE(gp::read_model(dir / "without.xml").training_options().empty());
  EXPECT_EQ(gp::read_model(dir / "without.xml").predict((gp::Vector(2) << 0.3, -0.7).finished(), true).mean,
            model.predict((gp::Vector(2) << 0.3, -0.7).finished(), true).mean);
  std::string twice = text;
  twice.insert(end, element);
  test::write_text(dir / "twice.xml", twice);
  try {
    (void)gp::read_model(dir / "twice.xml");
    ADD_FAILURE() << "accepted two <trained_with>";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("twice.xml:3: a model has one <trained_with> at most"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace gpmpc
