// The quadrotor component's CVODE integration against independent answers: closed-form
// motions, a very tight reference run, the two methods against each other, and the
// zero-order-hold coupling error against the communication step.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "components/error.hpp"
#include "components/master.hpp"
#include "components/recorders.hpp"
#include "components/sources.hpp"
#include "plant/quadrotor_component.hpp"
#include "test_support.hpp"

namespace gpmpc::plant {
namespace {

using test::get;
using test::set;

constexpr double kMass = 0.65, kG = 9.81, kIzz = 1.3e-2;

/// Drives one plant through the component API; `inputs(t)` sets the held inputs at t.
class PlantRig {
 public:
  explicit PlantRig(const std::function<void(Component&)>& configure = {}) : plant_("plant") {
    if (configure) configure(plant_);
  }
  Component& plant() { return plant_; }
  void start() {
    plant_.setup_experiment(0, std::nullopt, std::nullopt);
    plant_.enter_initialization_mode();
    plant_.exit_initialization_mode();
  }
  /// Steps n times with step h, calling inputs(t_k) before each step.
  void run(int n, double h, const std::function<void(Component&, double)>& inputs = {}) {
    for (int k = 0; k < n; ++k) {
      const double t = static_cast<double>(k) * h;
      if (inputs) inputs(plant_, t);
      plant_.do_step(t, h);
    }
  }
  std::vector<double> state() const {
    std::vector<double> x;
    for (const char* name : {"x", "x_dot", "y", "y_dot", "z", "z_dot", "phi", "phi_dot", "theta",
                             "theta_dot", "psi", "psi_dot"}) {
      x.push_back(get(plant_, name));
    }
    return x;
  }

 private:
  QuadrotorComponent plant_;
};

void tight(Component& c, const char* method = "adams", double tol = 1e-11) {
  c.set_string(c.value_reference("solver"), method);
  set(c, "rtol", tol);
  set(c, "atol", tol);
  c.set_integer(c.value_reference("max_num_steps"), 100000);
}

TEST(Integrator, HoverStaysAtRest) {
  PlantRig rig([](Component& c) {
    tight(c);
    set(c, "z_start", 1.0);
    set(c, "U1", kMass * kG);
  });
  rig.start();
  rig.run(500, 0.01);
  std::vector<double> expected(12, 0.0);
  expected[4] = 1.0;
  // U1 = m g is exact only to one rounding of m*g (~1e-16 relative), an acceleration
  // error of ~1e-15 m/s^2: after 5 s that is < 1e-13 m. 1e-12 is round-off level.
  EXPECT_TRUE(test::all_near(rig.state(), expected, 1e-12));
  EXPECT_FALSE(rig.plant().get_boolean(rig.plant().value_reference("saturated")));
}

TEST(Integrator, FreeFallWithoutDragMatchesClosedForm) {
  PlantRig rig([](Component& c) {
    tight(c);
    set(c, "z_start", 100.0);
    set(c, "z_dot_start", 2.0);
    set(c, "Kt_z", 0.0);
  });
  rig.start();
  rig.run(200, 0.01);
  const double t = 2.0;
  // CVODE starts at order 1, which is not exact for a quadratic; the error it keeps
  // is bounded by its local control, rtol * |z| ~ 1e-9 m per step: 1e-8 m (measured
  // 1.7e-9) still fails a wrong gravity term by seven orders of magnitude.
  EXPECT_NEAR(get(rig.plant(), "z"), 100.0 + 2.0 * t - 0.5 * kG * t * t, 1e-8);
  EXPECT_NEAR(get(rig.plant(), "z_dot"), 2.0 - kG * t, 1e-8);
}

TEST(Integrator, FreeFallWithDragMatchesClosedForm) {
  const double Kt = 0.1;
  PlantRig rig([](Component& c) {
    tight(c);
    set(c, "z_start", 100.0);
  });
  rig.start();
  rig.run(300, 0.01);
  const double t = 3.0, tau = kMass / Kt, v_inf = kMass * kG / Kt;
  const double z = 100.0 - v_inf * (t - tau * (1 - std::exp(-t / tau)));
  const double v = -v_inf * (1 - std::exp(-t / tau));
  // rtol = atol = 1e-11 on |z| ~ 100: the global error stays within a few hundred
  // local tolerances, ~1e-8 m. A wrong drag sign or factor shows up at 1e-2.
  EXPECT_NEAR(get(rig.plant(), "z"), z, 1e-7);
  EXPECT_NEAR(get(rig.plant(), "z_dot"), v, 1e-8);
}

// The outputs ux, uy are the thrust direction of eq. (6) for the current attitude: at
// a fixed tilt (no torque, no rates, so the attitude holds) the horizontal velocities
// follow m v' = U1 u - Kt v, the closed form v(t) = (U1 u / Kt)(1 - exp(-Kt t / m)).
TEST(Integrator, ThrustDirectionOutputsDriveTheHorizontalMotion) {
  const double phi = 0.1, theta = -0.2, psi = 0.7, U1 = 7.0, Kt = 0.1;
  PlantRig rig([&](Component& c) {
    tight(c);
    set(c, "z_start", 100.0);
    set(c, "phi_start", phi);
    set(c, "theta_start", theta);
    set(c, "psi_start", psi);
    set(c, "U1", U1);
  });
  rig.start();
  const double ux = std::cos(phi) * std::sin(theta) * std::cos(psi) + std::sin(phi) * std::sin(psi);
  const double uy = std::cos(phi) * std::sin(theta) * std::sin(psi) - std::sin(phi) * std::cos(psi);
  // The same formula, evaluated in another order: equal to a few roundings.
  EXPECT_NEAR(get(rig.plant(), "ux"), ux, 1e-15);
  EXPECT_NEAR(get(rig.plant(), "uy"), uy, 1e-15);
  rig.run(200, 0.01);
  EXPECT_NEAR(get(rig.plant(), "phi"), phi, 1e-14);  // no torque, no rate: the attitude holds
  EXPECT_NEAR(get(rig.plant(), "ux"), ux, 1e-14);
  EXPECT_NEAR(get(rig.plant(), "uy"), uy, 1e-14);
  const double decay = 1 - std::exp(-Kt * 2.0 / kMass);
  // rtol = atol = 1e-11 over 2 s: the velocity's global error is ~1e-9 m/s; an ux of
  // another convention (a sign, sin/cos swapped) is off by 0.1 m/s or more.
  EXPECT_NEAR(get(rig.plant(), "x_dot"), U1 * ux / Kt * decay, 1e-8);
  EXPECT_NEAR(get(rig.plant(), "y_dot"), U1 * uy / Kt * decay, 1e-8);
}

TEST(Integrator, ConstantYawTorqueWithoutDragMatchesClosedForm) {
  const double U4 = 2e-3;
  PlantRig rig([&](Component& c) {
    tight(c);
    set(c, "z_start", 5.0);
    set(c, "Kr_psi", 0.0);
    set(c, "U1", kMass * kG);
    set(c, "U4", U4);
  });
  rig.start();
  rig.run(100, 0.01);
  const double t = 1.0;
  EXPECT_FALSE(rig.plant().get_boolean(rig.plant().value_reference("saturated")));
  // psi is quadratic in t: integrated exactly up to round-off (1e-12 on values ~0.1).
  EXPECT_NEAR(get(rig.plant(), "psi"), 0.5 * U4 / kIzz * t * t, 1e-11);
  EXPECT_NEAR(get(rig.plant(), "psi_dot"), U4 / kIzz * t, 1e-11);
  // No other axis moves: the yaw torque alone touches neither thrust nor tilt.
  EXPECT_NEAR(get(rig.plant(), "z"), 5.0, 1e-11);
  EXPECT_NEAR(get(rig.plant(), "phi"), 0.0, 1e-14);
}

/// A general open-loop manoeuvre: every input varies, held over each 10 ms step.
void manoeuvre(Component& c, double t) {
  set(c, "U1", kMass * kG * (1.0 + 0.2 * std::sin(1.3 * t)));
  set(c, "U2", 0.02 * std::sin(2.0 * t));
  set(c, "U3", 0.015 * std::cos(3.0 * t));
  set(c, "U4", 1e-3 * std::sin(t));
  set(c, "eps_x", 0.05 * std::cos(0.7 * t));
}

std::vector<double> manoeuvre_state(const char* method, double rtol) {
  PlantRig rig([&](Component& c) {
    tight(c, method, rtol);
    set(c, "z_start", 2.0);
  });
  rig.start();
  rig.run(300, 0.01, manoeuvre);
  return rig.state();
}

double max_abs_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

TEST(Integrator, ErrorShrinksWithToleranceAndStaysWithinAMultipleOfIt) {
  const auto reference = manoeuvre_state("bdf", 1e-12);
  double previous = 1e300;
  for (double rtol : {1e-3, 1e-5, 1e-7, 1e-9}) {
    for (const char* method : {"adams", "bdf"}) {
      const double error = max_abs_difference(manoeuvre_state(method, rtol), reference);
      SCOPED_TRACE(std::string(method) + " rtol=" + std::to_string(rtol));
      // CVODE controls the local error (with atol = rtol); every one of the 300 restarts
      // adds up to about one tolerance, so the global error is bounded by about their
      // number (measured: 6x to 330x rtol over rtol = 1e-3..1e-9). Bound: 1000x.
      EXPECT_LT(error, 1000 * rtol);
      if (std::string(method) == "adams") {
        EXPECT_LT(error, previous);
        previous = error;
      }
    }
  }
}

TEST(Integrator, LongTightRunAdvancesOnEveryStep) {
  // 3000 restarts at rtol = 1e-12, where error-test failures come in most intervals:
  // the restart's initial-step hint must not decay (it once fell to a denormal, and
  // CVODE then reported success without advancing the state).
  for (const char* method : {"bdf", "adams"}) {
    SCOPED_TRACE(method);
    PlantRig rig([&](Component& c) {
      tight(c, method, 1e-12);
      set(c, "z_start", 2.0);
    });
    rig.start();
    std::vector<double> previous = rig.state();
    int frozen = 0;
    for (int k = 0; k < 3000; ++k) {
      const double t = 0.01 * k;
      manoeuvre(rig.plant(), t);
      rig.plant().do_step(t, 0.01);
      const auto now = rig.state();
      if (now == previous) ++frozen;
      previous = now;
    }
    EXPECT_EQ(frozen, 0);
  }
}

TEST(Integrator, BdfAndAdamsAgree) {
  const auto adams = manoeuvre_state("adams", 1e-10);
  const auto bdf = manoeuvre_state("bdf", 1e-10);
  // Both within ~1e-8 of the truth at this tolerance (see the test above).
  EXPECT_TRUE(test::all_near(adams, bdf, 1e-7));
}

TEST(Integrator, SolverRestartsExactlyWhenHeldInputsJump) {
  PlantRig rig([](Component& c) {
    set(c, "z_start", 1.0);
    set(c, "U1", kMass * kG);
  });
  rig.start();
  // Inputs constant for 10 steps, then changed once: two starts in all.
  rig.run(20, 0.01, [](Component& c, double t) {
    if (t > 0.095) set(c, "U1", kMass * kG * 1.01);
  });
  double restarts = -1;
  for (const auto& s : rig.plant().statistics()) {
    if (s.name == "solver_restarts") restarts = s.value;
  }
  EXPECT_EQ(restarts, 2);
}

TEST(Integrator, CvodeFailureNamesTheFlagAndTheTime) {
  PlantRig rig([](Component& c) {
    tight(c, "bdf", 1e-12);
    c.set_integer(c.value_reference("max_num_steps"), 1);
    set(c, "z_start", 1.0);
  });
  rig.start();
  try {
    rig.run(10, 0.01, manoeuvre);
    FAIL() << "expected a solver error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::solver_error);
    const std::string what = e.what();
    EXPECT_NE(what.find("CV_TOO_MUCH_WORK"), std::string::npos) << what;
    EXPECT_NE(what.find("at t = "), std::string::npos) << what;
    EXPECT_NE(what.find("plant"), std::string::npos) << what;
  }
  EXPECT_EQ(rig.plant().state(), LifecycleState::error);
}

/// phi(1 s) when a sine roll force is sampled and held every h seconds by the master.
double roll_after_one_second(double h) {
  System system;
  auto plant = std::make_unique<QuadrotorComponent>("plant");
  tight(*plant);
  set(*plant, "z_start", 10.0);
  set(*plant, "U1", kMass * kG);
  auto source = std::make_unique<SignalSource>("src");
  set(*source, "amplitude", 0.01);
  set(*source, "frequency", 1.0);
  const auto p = system.add_component(std::move(plant));
  const auto s = system.add_component(std::move(source));
  system.connect(system.resolve("src.y"), system.resolve("plant.U2"));
  Experiment e;
  e.stop_time = 1.0;
  e.step_size = h;
  Master master(system, e);
  const auto report = master.run();
  EXPECT_TRUE(report.completed) << report.failure;
  (void)s;
  return system.component(p).get_real(system.resolve("plant.phi").vr);
}

TEST(Integrator, CouplingErrorIsFirstOrderInTheCommunicationStep) {
  // Zero-order hold of a smooth input makes an O(h) error in the state. The reference
  // uses h = 1e-4, whose own error (~1e-4 relative) is 1/50 of the smallest one below.
  const double reference = roll_after_one_second(1e-4);
  std::vector<double> errors;
  for (double h : {0.04, 0.02, 0.01, 0.005}) errors.push_back(std::abs(roll_after_one_second(h) - reference));
  for (std::size_t i = 1; i < errors.size(); ++i) {
    const double ratio = errors[i - 1] / errors[i];
    // First order: halving h halves the error; 1.7..2.3 allows the O(h^2) remainder.
    EXPECT_GT(ratio, 1.7) << "h ratio " << i;
    EXPECT_LT(ratio, 2.3) << "h ratio " << i;
  }
}

}  // namespace
}  // namespace gpmpc::plant
