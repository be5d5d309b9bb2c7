// The component interface: enforced call order, value access rules and messages.
#include <gtest/gtest.h>

#include <atomic>
#include <bit>
#include <cmath>
#include <limits>
#include <memory>
#include <thread>

#include "components/error.hpp"
#include "test_components_fixtures.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

/// Runs `call`, expecting Error(code) whose message contains every fragment.
template <class F>
void expect_error(F&& call, ErrorCode code, std::initializer_list<std::string> fragments) {
  try {
    call();
    ADD_FAILURE() << "no error thrown";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), code) << e.what();
    for (const auto& f : fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
  }
}

TEST(Component, DescriptionIsDeclaredOnceWithReferencesInOrder) {
  test::Gain g("g");
  ASSERT_EQ(g.variables().size(), 6u);
  EXPECT_EQ(g.variables()[1].name, "u");
  EXPECT_EQ(g.variables()[1].value_reference, 1u);
  EXPECT_EQ(g.variables()[1].causality, Causality::input);
  EXPECT_EQ(g.variables()[2].dependencies, std::vector<ValueReference>{1});
  EXPECT_EQ(std::get<double>(g.variables()[0].start), 2.0);
  EXPECT_TRUE(g.has_direct_feedthrough());
  EXPECT_FALSE(test::Clock("c").has_direct_feedthrough());
}

TEST(Component, EveryOutOfOrderCallNamesTheCallAndTheState) {
  test::Gain g("g");
  expect_error([&] { g.do_step(0, 0.1); }, ErrorCode::lifecycle_error,
               {"g: do_step: called in state 'instantiated' (allowed: stepping)"});
  expect_error([&] { g.exit_initialization_mode(); }, ErrorCode::lifecycle_error,
               {"exit_initialization_mode", "'instantiated'", "allowed: initialization"});
  expect_error([&] { g.terminate(); }, ErrorCode::lifecycle_error, {"terminate", "'instantiated'"});
  expect_error([&] { (void)g.get_real(2); }, ErrorCode::lifecycle_error, {"get_real(g.y)", "'instantiated'"});
  g.setup_experiment(0, 1.0, std::nullopt);
  g.enter_initialization_mode();
  expect_error([&] { g.setup_experiment(0, 1.0, std::nullopt); }, ErrorCode::lifecycle_error,
               {"setup_experiment", "'initialization'"});
  expect_error([&] { g.enter_initialization_mode(); }, ErrorCode::lifecycle_error,
               {"enter_initialization_mode", "'initialization'"});
  expect_error([&] { g.do_step(0, 0.1); }, ErrorCode::lifecycle_error, {"do_step", "'initialization'"});
  expect_error([&] { g.set_real(0, 3.0); }, ErrorCode::lifecycle_error,
               {"set_real(g.k)", "'initialization'", "allowed: instantiated"});
  g.exit_initialization_mode();
  expect_error([&] { g.exit_initialization_mode(); }, ErrorCode::lifecycle_error, {"'stepping'"});
  g.do_step(0, 0.1);
  g.terminate();
  expect_error([&] { g.do_step(0.1, 0.1); }, ErrorCode::lifecycle_error, {"do_step", "'terminated'"});
  expect_error([&] { g.set_real(1, 1.0); }, ErrorCode::lifecycle_error, {"set_real(g.u)", "'terminated'"});
  expect_error([&] { g.terminate(); }, ErrorCode::lifecycle_error, {"terminate", "'terminated'"});
  EXPECT_EQ(g.get_real(2), 0.0);  // outputs stay readable after terminate
}

TEST(Component, ValueAccessRules) {
  test::Gain g("g");
  expect_error([&] { g.set_real(2, 1.0); }, ErrorCode::bad_argument,
               {"set_real(g.y)", "output", "only parameters and inputs can be set"});
  expect_error([&] { g.set_integer(0, 1); }, ErrorCode::bad_argument, {"set_integer(g.k)", "Real, not Integer"});
  expect_error([&] { g.set_real(99, 1.0); }, ErrorCode::bad_argument, {"unknown value reference 99"});
  expect_error([&] { (void)g.value_reference("gain"); }, ErrorCode::bad_argument,
               {"has no variable 'gain'", "valid variables are: k, u, y, count, flag, label"});
  g.set_boolean(g.value_reference("flag"), true);
  g.set_string(g.value_reference("label"), "hello");
  g.set_value(g.value_reference("k"), Value{3.0});
  g.setup_experiment(0, std::nullopt, std::nullopt);
  g.enter_initialization_mode();
  g.set_real(1, 2.0);  // inputs are settable in initialization mode
  g.exit_initialization_mode();
  EXPECT_EQ(g.get_real(2), 6.0);
  EXPECT_EQ(g.get_boolean(g.value_reference("flag")), true);
  EXPECT_EQ(g.get_string(g.value_reference("label")), "hello");
  EXPECT_EQ(std::get<std::int32_t>(g.get_value(g.value_reference("count"))), 0);
}

TEST(Component, CommunicationPointMustMatchTheComponentsTime) {
  test::Clock c("c");
  c.setup_experiment(1.0, std::nullopt, std::nullopt);
  c.enter_initialization_mode();
  c.exit_initialization_mode();
  c.do_step(1.0, 0.25);
  expect_error([&] { c.do_step(1.5, 0.25); }, ErrorCode::bad_argument,
               {"communication point 1.5 does not match the component's time 1.25"});
  expect_error([&] { c.do_step(1.25, 0.0); }, ErrorCode::bad_argument, {"step size 0 must be positive"});
  c.do_step(1.25 + 1e-12, 0.25);  // rounding-level differences are accepted
  EXPECT_DOUBLE_EQ(c.time(), 1.5 + 1e-12);
}

TEST(Component, NonFiniteParametersAreRejectedBeforeInitialisation) {
  test::Gain g("g");
  g.set_real(0, std::numeric_limits<double>::quiet_NaN());
  const auto problems = g.check_parameters();
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_EQ(problems[0].variable, "k");
  g.setup_experiment(0, std::nullopt, std::nullopt);
  expect_error([&] { g.enter_initialization_mode(); }, ErrorCode::component_error,
               {"g.k: value nan is not a finite number"});
  EXPECT_EQ(g.state(), LifecycleState::instantiated);
}


// --- shared variable tables --------------------------------------------------------

/// How a Shaped instance declares: the defaults, or one difference from them.
struct Shape {
  double k_start = 2;
  std::string k_unit = "m";
  std::string k_description = "gain";
  Causality u_causality = Causality::input;
  bool extra = false;           ///< one more variable at the end
  bool drop_last = false;       ///< one variable fewer
  bool depends = true;          ///< y depends on u
  bool duplicate = false;       ///< the extra variable repeats the name "k"
  bool look_up_midway = false;  ///< the constructor looks "k" up between declarations
};

class Shaped final : public Component {
 public:
  Shaped(std::string name, const Shape& shape) : Component(std::move(name)), k_(shape.k_start) {
    declare("k", &k_, Causality::parameter, Variability::fixed, shape.k_unit, shape.k_description);
    if (shape.look_up_midway) {
      EXPECT_EQ(find_variable("k"), 0u);
    }
    declare("u", &u_, shape.u_causality, Variability::continuous, "", "input");
    declare("y", &y_, Causality::output, Variability::discrete, "", "k u");
    if (!shape.drop_last) declare("n", &n_, Causality::local, Variability::discrete, "count");
    if (shape.extra || shape.duplicate) {
      declare(shape.duplicate ? "k" : "z", &z_, Causality::local, Variability::discrete, "", "extra");
    }
    if (shape.depends && shape.u_causality == Causality::input) declare_dependencies("y", {"u"});
  }
  [[nodiscard]] std::string_view type_name() const override { return "shaped"; }

 private:
  void on_do_step(double, double) override { y_ = k_ * u_; }
  double k_, u_ = 0, y_ = 0, z_ = 0;
  std::int32_t n_ = 0;
};

/// The descriptions a Shaped instance must have, written out by hand from Shape.
std::vector<VariableDescription> expected_variables(const Shape& s) {
  std::vector<VariableDescription> v;
  v.push_back({"k", 0, ValueType::real, Causality::parameter, Variability::fixed, s.k_start, s.k_unit,
               s.k_description, {}});
  v.push_back({"u", 1, ValueType::real, s.u_causality, Variability::continuous, 0.0, "", "input", {}});
  v.push_back({"y", 2, ValueType::real, Causality::output, Variability::discrete, 0.0, "", "k u", {}});
  if (s.depends && s.u_causality == Causality::input) v.back().dependencies = {1};
  if (!s.drop_last) v.push_back({"n", 3, ValueType::integer, Causality::local, Variability::discrete, 0, "", "count", {}});
  if (s.extra) {
    v.push_back({"z", static_cast<ValueReference>(v.size()), ValueType::real, Causality::local,
                 Variability::discrete, 0.0, "", "extra", {}});
  }
  return v;
}

void expect_variables(const Component& c, const std::vector<VariableDescription>& expected) {
  const auto& got = c.variables();
  ASSERT_EQ(got.size(), expected.size()) << c.instance_name();
  for (std::size_t i = 0; i < got.size(); ++i) {
    const auto& g = got[i];
    const auto& e = expected[i];
    EXPECT_EQ(g.name, e.name);
    EXPECT_EQ(g.value_reference, e.value_reference) << e.name;
    EXPECT_EQ(g.type, e.type) << e.name;
    EXPECT_EQ(g.causality, e.causality) << e.name;
    EXPECT_EQ(g.variability, e.variability) << e.name;
    EXPECT_EQ(g.unit, e.unit) << e.name;
    EXPECT_EQ(g.description, e.description) << e.name;
    EXPECT_EQ(g.dependencies, e.dependencies) << e.name;
    ASSERT_EQ(g.start.index(), e.start.index()) << e.name;
    if (const auto* x = std::get_if<double>(&g.start)) {
      // Bit for bit: a table with start 0 must not serve an instance that starts at -0.
      EXPECT_EQ(std::bit_cast<std::uint64_t>(*x), std::bit_cast<std::uint64_t>(std::get<double>(e.start))) << e.name;
    } else {
      EXPECT_EQ(g.start, e.start) << e.name;
    }
    EXPECT_EQ(c.find_variable(e.name), e.value_reference) << e.name;
  }
}

TEST(ComponentTable, InstancesThatDeclareAlikeShareOneTable) {
  const Shape shape;
  auto a = std::make_unique<Shaped>("a", shape);
  expect_variables(*a, expected_variables(shape));
  Shaped b("b", shape);
  EXPECT_EQ(&a->variables(), &b.variables());
  expect_variables(b, expected_variables(shape));
  // The table outlives the instance that built it while another uses it.
  a.reset();
  expect_variables(b, expected_variables(shape));
  // Values stay per instance.
  b.set_real(0, 5);
  b.setup_experiment(0, 1, std::nullopt);
  b.enter_initialization_mode();
  b.exit_initialization_mode();
  b.set_real(1, 3);
  b.do_step(0, 0.1);
  EXPECT_EQ(b.get_real(2), 15.0);
}

TEST(ComponentTable, EveryDifferenceGivesTheInstanceItsOwnCorrectTable) {
  std::vector<std::pair<std::string, Shape>> variants;
  auto with = [&](std::string what, auto change) {
    Shape s;
    change(s);
    variants.emplace_back(std::move(what), s);
  };
  with("start", [](Shape& s) { s.k_start = 3; });
  with("negative zero start", [](Shape& s) { s.k_start = -0.0; });
  with("NaN start", [](Shape& s) { s.k_start = std::numeric_limits<double>::quiet_NaN(); });
  with("unit", [](Shape& s) { s.k_unit = "kg"; });
  with("description", [](Shape& s) { s.k_description = "another gain"; });
  with("causality", [](Shape& s) { s.u_causality = Causality::parameter; });
  with("one more variable", [](Shape& s) { s.extra = true; });
  with("one variable fewer", [](Shape& s) { s.drop_last = true; });
  with("no dependency", [](Shape& s) { s.depends = false; });
  const Shape plain;
  for (const auto& [what, variant] : variants) {
    SCOPED_TRACE(what);
    Shaped first("first", plain);
    expect_variables(first, expected_variables(plain));
    Shaped other("other", variant);
    if (!std::isnan(variant.k_start)) expect_variables(other, expected_variables(variant));
    EXPECT_NE(&first.variables(), &other.variables());
    expect_variables(first, expected_variables(plain));
    // The variant's table is now the one to share.
    Shaped other2("other2", variant);
    EXPECT_EQ(&other.variables(), &other2.variables());
    // And back: the plain shape again, after the variant finished last.
    Shaped again("again", plain);
    expect_variables(again, expected_variables(plain));
  }
  // A NaN start is kept as such (compared apart: NaN != NaN).
  Shape nan;
  nan.k_start = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(std::get<double>(Shaped("n", nan).variables()[0].start)));
}

TEST(ComponentTable, AConstructorThatLooksUpMidwayStillDeclaresEverything) {
  Shape midway;
  midway.look_up_midway = true;
  const auto expected = expected_variables(Shape{});  // the same variables as the plain shape
  Shaped plain("plain", Shape{});
  expect_variables(plain, expected);
  Shaped a("a", midway);
  expect_variables(a, expected);
  Shaped b("b", midway);
  expect_variables(b, expected);
  Shaped c("c", Shape{});
  expect_variables(c, expected);
  expect_variables(plain, expected);
}

TEST(ComponentTable, ADuplicateNameIsRefusedAfterASharedPrefix) {
  Shaped first("first", Shape{});
  (void)first.variables();
  Shape dup;
  dup.duplicate = true;
  expect_error([&] { Shaped bad("bad", dup); }, ErrorCode::bad_argument, {"duplicate variable name 'k' in shaped"});
}

TEST(ComponentTable, InstancesBuiltOnManyThreadsEachGetTheirDeclarations) {
  // Two shapes alternate, so the per-class cache changes hands all the time.
  Shape other;
  other.k_start = 7;
  other.extra = true;
  const Shape plain;
  std::vector<std::thread> threads;
  std::atomic<int> wrong{0};
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 500; ++i) {
        const bool odd = (i + t) % 2 == 1;
        Shaped c("c", odd ? other : plain);
        const auto& v = c.variables();
        const auto expected = expected_variables(odd ? other : plain);
        bool ok = v.size() == expected.size();
        for (std::size_t k = 0; ok && k < v.size(); ++k) {
          ok = v[k].name == expected[k].name && v[k].start == expected[k].start &&
               v[k].dependencies == expected[k].dependencies;
        }
        if (!ok) ++wrong;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(wrong.load(), 0);
}

}  // namespace
}  // namespace gpmpc
