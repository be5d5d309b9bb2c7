// Component state copies (save_state / restore_state, behind FMI get/set FMU state):
// a component rolled back to a saved communication point repeats its future exactly.

#include <gtest/gtest.h>

#include <cstring>
#include <map>
#include <string>
#include <tuple>

#include "components/error.hpp"
#include "components/random.hpp"
#include "components/state_bytes.hpp"
#include "controllers/builtin_components.hpp"
#include "test_support.hpp"

namespace gpmpc::test {
namespace {

std::unique_ptr<Component> started(const Registry& registry, const std::string& type) {
  auto c = registry.get(type).create("c");
  c->set_resource_directory(source_dir() / "scenarios");  // the GP controllers' shipped models
  c->setup_experiment(0.0, std::nullopt, std::nullopt);
  c->enter_initialization_mode();
  c->exit_initialization_mode();
  return c;
}

/// Inputs as a function of the step only (a plant near hover), so that a replay sees
/// the same ones; `vary` false holds them constant.
void drive(Component& c, int n, bool vary) {
  for (const auto& d : c.variables()) {
    if (d.causality != Causality::input || d.type != ValueType::real) continue;
    const double u = (vary ? 1e-3 * std::sin(0.7 * n + d.value_reference) : 1e-4) + (d.name == "U1" ? 6.3765 : 0.0);
    c.set_real(d.value_reference, u);
  }
}

std::vector<double> outputs(const Component& c) {
  std::vector<double> y;
  for (const auto& d : c.variables()) {
    if (d.causality == Causality::output && d.type == ValueType::real) y.push_back(c.get_real(d.value_reference));
  }
  return y;
}

std::vector<std::vector<double>> run(Component& c, int from, int steps, bool vary) {
  std::vector<std::vector<double>> rows;
  for (int n = from; n < from + steps; ++n) {
    drive(c, n, vary);
    c.do_step(n * 0.01, 0.01);
    rows.push_back(outputs(c));
  }
  return rows;
}

bool bitwise_equal(const std::vector<std::vector<double>>& a, const std::vector<std::vector<double>>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (a[k].size() != b[k].size() || std::memcmp(a[k].data(), b[k].data(), a[k].size() * sizeof(double)) != 0) {
      return false;
    }
  }
  return true;
}

TEST(StateCopy, EveryTypeThatCopiesItsStateRepeatsItsFutureBitForBit) {
  Registry registry;
  register_builtin_components(registry);
  int tested = 0;
  for (const auto& type : registry.names()) {
    SCOPED_TRACE(type);
    auto c = started(registry, type);
    if (!c->can_save_state()) {
      EXPECT_THROW((void)c->save_state(), Error);
      continue;
    }
    ++tested;
    run(*c, 0, 20, true);
    const std::string saved = c->save_state();
    const auto original = run(*c, 20, 30, true);
    c->restore_state(saved);
    EXPECT_DOUBLE_EQ(c->time(), 0.2);
    EXPECT_TRUE(bitwise_equal(run(*c, 20, 30, true), original)) << "rollback on the same instance";
    // Into another instance of the type.
    auto other = started(registry, type);
    other->restore_state(saved);
    EXPECT_TRUE(bitwise_equal(run(*other, 20, 30, true), original)) << "restored into another instance";
  }
  EXPECT_GE(tested, 6);
}

// When the inputs did not change at the saved point, the original plant went on with
// CVODE's history while the restored one restarts there: the same solution to within
// the integrator's tolerance, not the same bits.
TEST(StateCopy, PlantWithHeldInputsRepeatsItsFutureToTheSolverTolerance) {
  Registry registry;
  register_builtin_components(registry);
  auto c = started(registry, "quadrotor");
  run(*c, 0, 20, false);
  const std::string saved = c->save_state();
  const auto original = run(*c, 20, 30, false);
  c->restore_state(saved);
  const auto again = run(*c, 20, 30, false);
  ASSERT_EQ(again.size(), original.size());
  for (std::size_t k = 0; k < again.size(); ++k) {
    // rtol = atol = 1e-6: a restart changes the local errors, not their bound; over
    // 30 steps of a slow trajectory the global difference stays well below 1e-6.
    EXPECT_TRUE(all_near(again[k], original[k], 1e-6)) << "step " << k;
  }
}

TEST(StateCopy, BytesOfAnotherTypeOrTruncatedAreRejectedAndChangeNothing) {
  Registry registry;
  register_builtin_components(registry);
  auto plant = started(registry, "quadrotor");
  auto noise = started(registry, "gaussian_noise");
  run(*plant, 0, 5, true);
  const auto before = outputs(*plant);
  const std::string noise_state = noise->save_state();
  try {
    plant->restore_state(noise_state);
    ADD_FAILURE() << "accepted another type's state";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("another component type"), std::string::npos) << e.what();
  }
  const std::string plant_state = plant->save_state();
  EXPECT_THROW(plant->restore_state(plant_state.substr(0, plant_state.size() - 3)), Error);
  EXPECT_THROW(plant->restore_state(plant_state + "x"), Error);
  EXPECT_THROW(plant->restore_state("garbage"), Error);
  EXPECT_EQ(outputs(*plant), before);
  EXPECT_EQ(plant->state(), LifecycleState::stepping);
  // A running plant's state cannot go into a plant that has not been initialised.
  auto fresh = registry.get("quadrotor").create("c");
  EXPECT_THROW(fresh->restore_state(plant_state), Error);
}

// A corrupted state fails cleanly: every byte of a saved plant and noise state set to 2
// in turn (a bool's byte among them, which was bit-cast into a bool: undefined
// behaviour, flagged by UBSan) is either a valid state or refused, never used.
TEST(StateCopy, EveryCorruptedByteIsRefusedOrHarmless) {
  Registry registry;
  register_builtin_components(registry);
  for (const char* type : {"quadrotor", "gaussian_noise"}) {
    SCOPED_TRACE(type);
    auto component = started(registry, type);
    run(*component, 0, 3, true);
    const std::string state = component->save_state();
    // The same state saves to the same bytes (no padding bytes of a struct in it).
    EXPECT_EQ(component->save_state(), state);
    std::size_t refused = 0;
    for (std::size_t k = 0; k < state.size(); ++k) {
      std::string corrupt = state;
      corrupt[k] = '\2';
      auto target = started(registry, type);
      try {
        target->restore_state(corrupt);
        // Harmless: the restored component steps, or refuses the step cleanly.
        if (target->state() == LifecycleState::stepping) {
          drive(*target, 3, true);
          target->do_step(target->time(), 0.01);
        }
      } catch (const Error&) {
        ++refused;
      }
    }
    EXPECT_GT(refused, 0u);  // the header, the counts and the Booleans at least
  }
  StateReader reader(std::string_view("\2\1", 2), "test");
  EXPECT_THROW((void)reader.pod<bool>(), Error);
  StateReader good(std::string_view("\1\0", 2), "test");
  EXPECT_TRUE(good.pod<bool>());
  EXPECT_FALSE(good.pod<bool>());
  EXPECT_FALSE(Random::from_state({}).has_value());  // xoshiro's all-zero state gives only zeros
}

/// `state` with its lifecycle field (after the magic, the type name and the variable
/// count) set to `lifecycle`.
std::string with_lifecycle(std::string state, LifecycleState lifecycle) {
  StateReader header(state, "test");
  (void)header.text();
  (void)header.text();
  (void)header.pod<std::uint64_t>();
  const auto value = static_cast<std::int32_t>(lifecycle);
  std::memcpy(state.data() + header.position(), &value, sizeof value);
  return state;
}

// A state saved before initialisation whose lifecycle field is forged to a later one
// claims a running component without what a step needs (the noise generator, the
// plant's solver, the controller's warm start and cost). It is refused, into an
// initialised instance and into a fresh one; before, the noise source drew from a
// generator that was never made (undefined behaviour, found by fuzz_state in CI). The
// memoryless types restore it and step.
TEST(StateCopy, AForgedLifecycleAheadOfTheStateIsRefusedOrSteps) {
  Registry registry;
  register_builtin_components(registry);
  // Each type's refusal, as the message names it.
  const std::map<std::string, std::string> need_more = {
      {"gaussian_noise", "an initialised noise source's state without its random generator"},
      {"quadrotor", "an initialised plant's state without its solver's"},
      {"gpmpc_translation", "the warm start has 0 controls, expected 3 in an initialised controller"},
      {"gpmpc_rotation", "the warm start has 0 controls, expected 3 in an initialised controller"},
      {"nmpc_translation", "the warm start has 0 controls, expected 3 in an initialised controller"},
      {"nmpc_rotation", "the warm start has 0 controls, expected 3 in an initialised controller"}};
  std::size_t checked = 0;
  for (const auto& type : registry.names()) {
    SCOPED_TRACE(type);
    auto unstarted = registry.get(type).create("c");
    if (!unstarted->can_save_state()) continue;
    unstarted->set_resource_directory(source_dir() / "scenarios");
    const std::string saved = unstarted->save_state();
    for (const auto lifecycle : {LifecycleState::initialization, LifecycleState::stepping}) {
      const std::string forged = with_lifecycle(saved, lifecycle);
      for (const bool into_started : {true, false}) {
        SCOPED_TRACE(into_started ? "into an initialised instance" : "into a fresh instance");
        auto target = into_started ? started(registry, type) : registry.get(type).create("c");
        target->set_resource_directory(source_dir() / "scenarios");
        const auto before = target->state();
        if (const auto why = need_more.find(type); why != need_more.end()) {
          try {
            target->restore_state(forged);
            ADD_FAILURE() << "a forged state was restored";
          } catch (const Error& e) {
            EXPECT_NE(std::string(e.what()).find("not a saved state of this component (" + why->second + ")"),
                      std::string::npos)
                << e.what();
          }
          EXPECT_EQ(target->state(), before);
          continue;
        }
        target->restore_state(forged);
        EXPECT_EQ(target->state(), lifecycle);
        if (lifecycle == LifecycleState::stepping) {
          drive(*target, 0, true);
          target->do_step(target->time(), 0.01);
        }
      }
    }
    ++checked;
  }
  EXPECT_GE(checked, 8u);
}

// Restoring writes the saved parameters before the type's own part: a fresh controller
// builds its cost from the saved weights, not its defaults, and repeats the original's
// future bit for bit. An initialised instance, whose cost was built from its own
// fixed parameters, refuses a state whose fixed parameters differ, naming the first.
TEST(StateCopy, SavedFixedParametersRebuildAFreshInstanceAndAreCheckedByAStartedOne) {
  Registry registry;
  register_builtin_components(registry);
  // A weight the cost is built from, and a noise level the draws are scaled by.
  for (const auto& [type, changed, value] :
       {std::tuple{"nmpc_translation", "Q_x", 7.0}, std::tuple{"gaussian_noise", "sigma1", 0.5}}) {
    SCOPED_TRACE(type);
    auto original = registry.get(type).create("c");
    const auto vr = original->value_reference(changed);
    ASSERT_NE(std::get<double>(original->variable(vr).start), value);
    original->set_real(vr, value);
    original->setup_experiment(0.0, std::nullopt, std::nullopt);
    original->enter_initialization_mode();
    original->exit_initialization_mode();
    run(*original, 0, 5, true);
    const std::string saved = original->save_state();
    const auto future = run(*original, 5, 10, true);

    auto fresh = registry.get(type).create("c");
    fresh->restore_state(saved);
    EXPECT_EQ(fresh->state(), LifecycleState::stepping);
    EXPECT_TRUE(bitwise_equal(run(*fresh, 5, 10, true), future)) << "restored into a fresh instance";

    auto other = started(registry, type);
    const auto before = outputs(*other);
    try {
      other->restore_state(saved);
      ADD_FAILURE() << "an initialised instance took another configuration's state";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(std::string("fixed ") + changed + " is "), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("in this stepping instance"), std::string::npos) << e.what();
    }
    EXPECT_EQ(outputs(*other), before);
    EXPECT_EQ(other->get_real(vr), std::get<double>(other->variable(vr).start));
  }
}

// One tagged encoding of a variable's value serves the component state and the FMU
// instance's recorded sets: every type round-trips, and a tag that names another type
// than the variable's, or none, is refused.
TEST(StateCopy, ValuesRoundTripWithTheirTypeAndAWrongTypeIsRefused) {
  StateWriter w;
  for (const Value& v : {Value(2.5), Value(std::int32_t{-7}), Value(true), Value(std::string("a\0b", 3))}) w.value(v);
  const std::string bytes = w.take();
  StateReader r(bytes, "test");
  EXPECT_EQ(r.value(), Value(2.5));
  EXPECT_EQ(r.value(), Value(std::int32_t{-7}));
  EXPECT_EQ(r.value(), Value(true));
  EXPECT_EQ(r.value(), Value(std::string("a\0b", 3)));
  r.expect_end();
  StateWriter bad;
  bad.pod(std::int32_t{4});
  const std::string bad_bytes = bad.take();  // the reader views its bytes: keep them alive
  StateReader unknown(bad_bytes, "test");
  EXPECT_THROW((void)unknown.value(), Error);

  // A plant state whose first variable (a Real) is stored with the Integer tag.
  Registry registry;
  register_builtin_components(registry);
  auto plant = started(registry, "quadrotor");
  std::string state = plant->save_state();
  // The header: magic, type name, variable count, lifecycle state, start time, time,
  // then the stop time and tolerance, each a flag and a real.
  StateReader header(state, "test");
  (void)header.text();
  (void)header.text();
  (void)header.pod<std::uint64_t>();
  (void)header.pod<std::int32_t>();
  for (int i = 0; i < 2; ++i) (void)header.pod<double>();
  for (int i = 0; i < 2; ++i) {
    (void)header.pod<bool>();
    (void)header.pod<double>();
  }
  const std::size_t first_tag = header.position();
  ASSERT_EQ(state[first_tag], '\0');  // a Real's tag, little-endian
  state[first_tag] = '\1';             // now an Integer's
  auto target = started(registry, "quadrotor");
  try {
    target->restore_state(state);
    ADD_FAILURE() << "a Real restored from an Integer's bytes";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("a value of another type than its variable's"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace gpmpc::test
