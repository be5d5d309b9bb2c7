// Scenario loading: one bad_*.xml per bad-input case with its exact message, the
// shipped scenarios, determinism and XML safety.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

#include "components/error.hpp"
#include "components/master.hpp"
#include "components/scenario.hpp"
#include "controllers/builtin_components.hpp"
#include "builtin_registry.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

const Registry& registry() { return test::builtin_registry(); }

std::string load_error(const std::string& file, const LoadOptions& options = {}) {
  try {
    (void)load_scenario(test::scenario_path(file), registry(), options);
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::bad_scenario) << e.what();
    return e.what();
  }
  return "(loaded without error)";
}

struct BadCase {
  const char* file;
  int line;
  const char* fragment;
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.file; }

class BadScenario : public testing::TestWithParam<BadCase> {};

TEST_P(BadScenario, ReportsFileLineAndTheOffendingName) {
  const auto& c = GetParam();
  const std::string message = load_error(c.file);
  const std::string where = test::scenario_path(c.file).string() + ":" + std::to_string(c.line) + ":";
  EXPECT_EQ(message.rfind(where, 0), 0u) << message;
  EXPECT_NE(message.find(c.fragment), std::string::npos) << message;
}

INSTANTIATE_TEST_SUITE_P(
    AllCases, BadScenario,
    testing::Values(
        BadCase{"bad_malformed.xml", 5, "Opening and ending tag mismatch: experiment"},
        BadCase{"bad_schema.xml", 4, "attribute 'kind' is not allowed"},
        BadCase{"bad_unknown_type.xml", 4, "unknown component type 'quadcopter' for component 'plant'; known types are: baseline_attitude"},
        BadCase{"bad_unknown_variable.xml", 6, "connection target 'plant.thrust': component 'plant' (type quadrotor) has no variable 'thrust'; valid choices are: U1, U2"},
        BadCase{"bad_unknown_parameter.xml", 5, "has no parameter 'mass'; its parameters are: m, g,"},
        BadCase{"bad_input_to_input.xml", 6, "source 'tctrl.x' is an input; connections go from an output to an input"},
        BadCase{"bad_output_to_output.xml", 6, "target 'tctrl.U1' is an output"},
        BadCase{"bad_causality.xml", 6, "causality mismatch: target 'plant.m' is a parameter, expected an input"},
        BadCase{"bad_parameter_causality.xml", 5, "causality mismatch: 'plant.z' is an output"},
        BadCase{"bad_double_connection.xml", 8, "input 'plant.U1' is already connected (from 'a.y') at line 7"},
        BadCase{"bad_type_mismatch.xml", 6, "type mismatch: Boolean to Real"},
        BadCase{"bad_step.xml", 3, "communication step -0.01 must be positive"},
        BadCase{"bad_stop.xml", 3, "is not a whole number of communication steps"},
        BadCase{"bad_period.xml", 5, "component 'tctrl': period 0.015 s is not a whole multiple of the communication step 0.01 s"},
        BadCase{"bad_nan_parameter.xml", 5, "'plant.Jr': value nan is not a finite number"},
        BadCase{"bad_inf_parameter.xml", 5, "'plant.b': value inf is not a finite number"},
        BadCase{"bad_mass.xml", 5, "'plant.m': mass [kg] must be positive, got -0.65"},
        BadCase{"bad_inertia.xml", 5, "'plant.Ixx': inertia [kg m^2] must be positive, got 0"},
        BadCase{"bad_value_syntax.xml", 5, "'plant.m': '0.65kg' is not a valid Real"},
        BadCase{"bad_loop.xml", 6, "algebraic loop among direct-feedthrough outputs: tctrl.phi_d -> actrl.phi_d, actrl.U2 -> tctrl.psi_d"},
        BadCase{"bad_doctype.xml", 2, "DOCTYPE declarations are not allowed"},
        BadCase{"bad_dataset_period.xml", 5, "dataset 'translation': period 0.015 s is not a positive whole multiple of the communication step 0.01 s"},
        BadCase{"bad_dataset_variable.xml", 7, "dataset variable 'plant.thrust': component 'plant' (type quadrotor) has no variable 'thrust'"},
        BadCase{"bad_preview_short.xml", 6, "has no variable 'x_ref_2', nor 3 more that this line names (the last 'ref.x_dot_ref_3') (ref previews 1 samples: set its parameter preview to at least 3 (an MPC of horizon H needs preview >= H)); valid choices are: "},
        BadCase{"bad_horizon.xml", 5, "component 'tctrl': structural parameter 'horizon' = '0': expected an integer from 1 to 50"},
        BadCase{"bad_solver.xml", 5, "'actrl.solver': 'newton' is not a solver; valid solvers are: lbfgs, gauss_newton, slsqp, mma, steepest, bobyqa, cobyla, sbplx, neldermead"},
        BadCase{"bad_model_missing.xml", 5, "no_such_model.xml': No such file or directory"},
        BadCase{"bad_model_mismatch.xml", 5, "rotation.xml: the model's inputs are (phi,phi_dot,theta,theta_dot,psi,psi_dot,U2,U3,U4) and its targets (d_phi,d_phi_dot,d_theta,d_theta_dot,d_psi,d_psi_dot); gpmpc_translation needs the inputs (x,x_dot,y,y_dot,z,z_dot,U1,ux,uy; states it does not depend on may be left out)"},
        BadCase{"bad_model_period.xml", 5, "the model was trained for a sample period of 0.01 s, but sample_period is 0.02 s"},
        BadCase{"bad_preview_step.xml", 5, "'ref.preview_step': must be a positive time [s], got 0"},
        BadCase{"bad_curve.xml", 5, "'ref.radius': must be positive [m], got 0"},
        BadCase{"bad_mpc_parameters.xml", 6, "'tctrl.Q_x': must be >= 0, got -1"},
        BadCase{"bad_sample_period.xml", 4, "component 'actrl': it is stepped every 0.02 s, but its sample_period is 0.01 s; give it period=\"0.01\" or set sample_period to 0.02"}),
    [](const testing::TestParamInfo<BadCase>& param_info) {
      std::string name = param_info.param.file;
      return name.substr(0, name.find('.'));
    });

TEST(Scenario, EveryProblemIsReportedNotJustTheFirst) {
  // bad_double_connection has one problem; combine two overrides that are both wrong.
  LoadOptions options;
  options.overrides = {{"plant.m", "-1"}, {"plant.nothing", "1"}};
  const auto message = load_error("good_minimal.xml", options);
  EXPECT_NE(message.find("--set plant.m=-1: 'plant.m': mass [kg] must be positive"), std::string::npos) << message;
  EXPECT_NE(message.find("--set plant.nothing=1: component 'plant' (type quadrotor) has no parameter 'nothing'"),
            std::string::npos)
      << message;
}

// A bus whose horizon outruns a reference's preview fails on every preview variable
// past it, for one reason: that is one problem, with the largest preview it needs, not
// one per variable, each with the whole list of choices.
TEST(Scenario, APreviewTooShortForABusIsOneProblem) {
  const auto message = load_error("bad_preview_short.xml");
  EXPECT_EQ(std::count(message.begin(), message.end(), '\n'), 0) << "one problem only:\n" << message;
  EXPECT_EQ(message.find("valid choices are"), message.rfind("valid choices are")) << message;
}

TEST(Scenario, EveryBadParameterOfACurveOrAnMpcIsNamed) {
  const auto curve = load_error("bad_curve.xml");
  EXPECT_NE(curve.find(":6: 'ref.speed': must be >= 0 [m/s], got -1"), std::string::npos) << curve;
  const auto mpc = load_error("bad_mpc_parameters.xml");
  EXPECT_NE(mpc.find(":7: 'tctrl.propagation': 'cubic' is not a propagation mode; valid modes are: exact, taylor, mean"),
            std::string::npos)
      << mpc;
}

TEST(Scenario, ParsingNeverExpandsEntitiesOrReadsExternalFiles) {
  const auto message = load_error("bad_doctype.xml");
  EXPECT_EQ(message.find("root:"), std::string::npos) << "content of /etc/passwd leaked: " << message;
}

// Past libxml2's limits, the message is the project's own, with the file and line, and
// nothing of libxml2's reaches stderr (it prints some errors itself unless told not to).
TEST(Scenario, ParserLimitsAreReportedInOwnWordsAndNothingReachesStderr) {
  const auto dir = test::scratch_dir("parser_limits");
  const auto path = dir / "big_comment.xml";
  {
    std::ofstream out(path);
    out << "<scenario name=\"x\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n<!-- " << std::string(10'500'000, 'a')
        << " -->\n  <component name=\"s\" type=\"signal\"/>\n</scenario>\n";
  }
  testing::internal::CaptureStderr();
  std::string message;
  try {
    (void)load_scenario(path, registry(), {});
  } catch (const Error& e) {
    message = e.what();
  }
  const std::string stderr_text = testing::internal::GetCapturedStderr();
  EXPECT_NE(message.find("big_comment.xml:3:"), std::string::npos) << message;
  EXPECT_NE(message.find("a comment of more than 10,000,000 characters (the XML parser's limit)"), std::string::npos)
      << message;
  EXPECT_EQ(message.find("XML_PARSE_HUGE"), std::string::npos) << message;
  EXPECT_EQ(stderr_text, "");
}

// A component that fails to load is reported once: the connections, records and
// metrics that name it add nothing (no "no such component; components are: " lists).
TEST(Scenario, AComponentThatDoesNotLoadIsReportedOnce) {
  const auto dir = test::scratch_dir("failed_component");
  std::ofstream(dir / "bad.fmu") << "junk";
  for (const std::string component : {R"(fmu="bad.fmu")", R"(type="no_such_type")"}) {
    std::ofstream(dir / "s.xml") << "<scenario name=\"x\">\n  <experiment stop=\"1\" step=\"0.1\"/>\n"
                                 << "  <component name=\"f\" " << component << "/>\n"
                                 << "  <connection from=\"f.y\" to=\"f.u\"/>\n"
                                 << "  <output file=\"o.csv\"><record component=\"f\"/><record variable=\"f.y\"/></output>\n"
                                 << "  <metric name=\"e\" output=\"f.y\" reference=\"f.u\"/>\n</scenario>\n";
    std::string message;
    try {
      (void)load_scenario(dir / "s.xml", registry(), {});
    } catch (const Error& e) {
      message = e.what();
    }
    EXPECT_NE(message.find("s.xml:3: "), std::string::npos) << message;
    EXPECT_EQ(std::count(message.begin(), message.end(), '\n'), 0) << "one problem only:\n" << message;
    EXPECT_EQ(message.find("components are"), std::string::npos) << message;
  }
}

// Loops are found among variables, by each output's declared dependencies: two
// components that feed each other through outputs that do not depend on the inputs fed
// back are no algebraic loop. The cycle among components is broken at its component of
// lowest index, and the connection into it is listed as delayed. A real loop
// (bad_loop.xml) is still refused.
TEST(Scenario, ComponentsFeedingEachOtherWithoutAnAlgebraicLoopRun) {
  auto scenario = load_scenario(test::scenario_path("good_feedback_without_loop.xml"), registry(), {});
  EXPECT_TRUE(find_algebraic_loop(scenario.system).empty());
  Master master(scenario.system, scenario.experiment);
  ASSERT_EQ(master.step_order().size(), 2U);
  EXPECT_EQ(scenario.system.component(master.step_order()[0]).instance_name(), "plant");
  ASSERT_EQ(master.delayed_connections().size(), 1U);
  const auto& delayed = scenario.system.connections()[master.delayed_connections()[0]];
  EXPECT_EQ(scenario.system.name_of(delayed.from) + " -> " + scenario.system.name_of(delayed.to), "tctrl.U1 -> plant.eps_z");
  EXPECT_TRUE(master.run().completed);
  EXPECT_NE(load_error("bad_loop.xml").find("algebraic loop"), std::string::npos);
}

TEST(Scenario, MissingFileIsAClearError) {
  const auto message = load_error("does_not_exist.xml");
  EXPECT_NE(message.find("cannot read scenario file"), std::string::npos) << message;
}

TEST(Scenario, EmbeddedSchemaIsTheShippedFile) {
  EXPECT_EQ(std::string(kScenarioSchema), test::read_text(test::source_dir() / "scenarios" / "scenario.xsd"));
}

class ShippedScenario : public testing::TestWithParam<const char*> {};

TEST_P(ShippedScenario, LoadsAndSaysAtTheTopWhatItShows) {
  const auto path = test::source_dir() / "scenarios" / GetParam();
  const auto scenario = load_scenario(path, registry());
  EXPECT_FALSE(scenario.spec.description.empty());
  EXPECT_NE(test::read_text(path).find("what it shows"), std::string::npos);
  EXPECT_FALSE(scenario.metrics.empty());
  EXPECT_FALSE(scenario.recorded.empty());
}

INSTANTIATE_TEST_SUITE_P(All, ShippedScenario,
                         testing::Values("hover.xml", "step.xml", "lorenz_cascade.xml",
                                         "lorenz_gpmpc.xml", "lorenz_pmpc.xml", "lorenz_nmpc.xml"));

}  // namespace
}  // namespace gpmpc
