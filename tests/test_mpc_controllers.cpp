// The MPC controller components and the nominal model: the nominal equations against
// the plant's right-hand side, their RK4 sensitivities and the NMPC cost gradient
// against central differences, closed-loop hover, step and Lorenz flights against the
// baseline, the speed study's cascade model (its tilt prediction and its flight against the
// NMPC), the fallback on a non-finite cost, determinism, and the references' preview.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <functional>
#include <limits>

#include "components/error.hpp"
#include "components/master.hpp"
#include "components/random.hpp"
#include "components/recorders.hpp"
#include "components/scenario.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/gp/model_file.hpp"
#include "controllers/mpc/expected_cost.hpp"
#include "controllers/mpc/step_model.hpp"
#include "controllers/mpc_controller.hpp"
#include "controllers/position_reference.hpp"
#include "controllers/mpc/nominal_model.hpp"
#include "plant/quadrotor_model.hpp"
#include "builtin_registry.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

using mpc::Matrix;
using mpc::Subsystem;
using mpc::Vector;

const Registry& registry() { return test::builtin_registry(); }

// --- the nominal model ------------------------------------------------------------------

// The excitation inputs of the baseline controllers (for identification runs) add to
// the commanded accelerations: at hover, az_excitation = a raises U1 by m a, ax = a
// tilts the thrust to ux = a / sqrt(a^2 + g^2), and phi_ddot_excitation = alpha adds
// Ixx alpha / l to U2. Closed forms at one rounding or so.
TEST(BaselineExcitation, AddsToTheCommandedAccelerations) {
  auto t = test::builtin_registry().get("baseline_translation").create("t");
  auto a = test::builtin_registry().get("baseline_attitude").create("a");
  for (auto* c : {t.get(), a.get()}) {
    c->setup_experiment(0, std::nullopt, std::nullopt);
    c->enter_initialization_mode();
  }
  test::set(*t, "z", 2.0);
  test::set(*t, "z_ref", 2.0);
  test::set(*t, "az_excitation", 1.5);
  test::set(*t, "ax_excitation", 0.5);
  test::set(*a, "phi_ddot_excitation", 10.0);
  for (auto* c : {t.get(), a.get()}) {
    c->exit_initialization_mode();
    c->do_step(0, 0.01);
  }
  const double m = test::get(*t, "m"), g = test::get(*t, "g");
  const double T = m * std::hypot(0.5, g + 1.5);
  EXPECT_NEAR(test::get(*t, "U1"), T, 1e-14 * T);
  EXPECT_NEAR(test::get(*t, "ux"), 0.5 / std::hypot(0.5, g + 1.5), 1e-15);
  EXPECT_EQ(test::get(*t, "uy"), 0.0);
  EXPECT_NEAR(test::get(*a, "U2"), test::get(*a, "Ixx") * 10.0 / test::get(*a, "l"), 1e-15);
  EXPECT_EQ(test::get(*a, "U3"), 0.0);
}

TEST(NominalModel, TranslationIsThePlantsRightHandSideAtTheInvertedAttitude) {
  plant::QuadrotorParameters p;
  const mpc::NominalStepModel model(Subsystem::translation, p, 0.01, 4);
  const Vector x = (Vector(6) << 0.3, 0.4, -0.2, -0.5, 2.0, 0.1).finished();
  for (double psi : {0.0, 0.7}) {
    // An attitude and the (ux, uy) it gives by eq. (6).
    const double phi = 0.12, theta = -0.2;
    const double ux = std::cos(phi) * std::sin(theta) * std::cos(psi) + std::sin(phi) * std::sin(psi);
    const double uy = std::cos(phi) * std::sin(theta) * std::sin(psi) - std::sin(phi) * std::cos(psi);
    const Vector u = (Vector(3) << 7.1, ux, uy).finished();
    Vector f;
    model.derivative(x, u, f, nullptr, nullptr);
    plant::State s{};
    for (int i = 0; i < 6; ++i) s[static_cast<std::size_t>(i)] = x(i);
    s[plant::kPhi] = phi;
    s[plant::kTheta] = theta;
    s[plant::kPsi] = psi;
    plant::State sd{};
    plant::quadrotor_rhs(p, s.data(), {u(0), 0, 0, 0}, 0, {}, sd.data());
    // sqrt(1 - ux^2 - uy^2) = cos(phi) cos(theta): one identity, round-off only.
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(f(i), sd[static_cast<std::size_t>(i)], 1e-13) << "psi " << psi << " i " << i;
  }
}

TEST(NominalModel, RotationIsThePlantsRightHandSideAtHoverRotorSpeeds) {
  plant::QuadrotorParameters p;
  const mpc::NominalStepModel model(Subsystem::rotation, p, 0.01, 4);
  const Vector x = (Vector(6) << 0.1, 0.8, -0.05, -1.1, 0.3, 0.6).finished();
  const Vector u = (Vector(3) << 0.05, -0.03, 0.004).finished();
  Vector f;
  model.derivative(x, u, f, nullptr, nullptr);
  plant::State s{};
  for (int i = 0; i < 6; ++i) s[static_cast<std::size_t>(6 + i)] = x(i);
  plant::State sd{};
  plant::quadrotor_rhs(p, s.data(), {6.3765, u(0), u(1), u(2)}, 0.0, {}, sd.data());  // Omega_R = 0
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(f(i), sd[static_cast<std::size_t>(6 + i)], 1e-12) << i;
}

TEST(NominalModel, JacobiansAndRk4SensitivitiesMatchCentralDifferences) {
  plant::QuadrotorParameters p;
  for (auto subsystem : {Subsystem::translation, Subsystem::rotation}) {
    const mpc::NominalStepModel model(subsystem, p, 0.02, 3);
    const Vector x = (Vector(6) << 0.3, 0.4, -0.2, -0.5, 0.2, 0.9).finished();
    const Vector u = subsystem == Subsystem::translation ? Vector((Vector(3) << 7.1, 0.1, -0.15).finished())
                                                         : Vector((Vector(3) << 0.05, -0.03, 0.004).finished());
    Matrix A, B;
    const Vector next = model.sample(x, u, &A, &B);
    EXPECT_EQ(next, model.sample(x, u, nullptr, nullptr));
    const double e = 1e-6;
    for (int j = 0; j < 6; ++j) {
      Vector xp = x, xm = x;
      xp(j) += e;
      xm(j) -= e;
      const Vector fd = (model.sample(xp, u, nullptr, nullptr) - model.sample(xm, u, nullptr, nullptr)) / (2 * e);
      // Central differences: truncation e^2 |f'''| ~ 1e-12, round-off 1e-16 / 1e-6.
      for (int i = 0; i < 6; ++i) EXPECT_NEAR(A(i, j), fd(i), 1e-8) << i << j;
    }
    for (int j = 0; j < 3; ++j) {
      Vector up = u, um = u;
      up(j) += e;
      um(j) -= e;
      const Vector fd = (model.sample(x, up, nullptr, nullptr) - model.sample(x, um, nullptr, nullptr)) / (2 * e);
      for (int i = 0; i < 6; ++i) EXPECT_NEAR(B(i, j), fd(i), 1e-8 * std::max(1.0, std::abs(fd(i)))) << i << j;
    }
  }
}

// The box bounds on ux, uy reach past the disc ux^2 + uy^2 <= 1 that attitudes give. The
// vertical thrust factor c continues there along its tangent: finite, continuous with
// a continuous derivative at the seam s0 = 0.96, and still falling (the solver turns back).
TEST(NominalModel, ThrustDirectionPastTheAttitudeDiscStaysSmoothAndFinite) {
  plant::QuadrotorParameters p;
  p.Kt = {0, 0, 0};
  const mpc::NominalStepModel model(Subsystem::translation, p, 0.01, 1);
  const Vector x = Vector::Zero(6);
  auto z_acceleration = [&](double ux, double uy, Matrix* B) {
    Vector f;
    model.derivative(x, (Vector(3) << 8.0, ux, uy).finished(), f, nullptr, B);
    return f(5);
  };
  // c at the seam, from both sides: the closed form sqrt(1 - s0) = 0.2.
  const double seam = std::sqrt(0.96 / 2), e = 1e-9;
  const double below = z_acceleration(seam - e, seam - e, nullptr), above = z_acceleration(seam + e, seam + e, nullptr);
  EXPECT_NEAR(below, -p.g + 0.2 * 8.0 / p.m, 1e-7);  // 2e-9 of s moves c by 1e-8
  // The two points are 5.5e-9 apart in s; the slope dz_ddot/ds = U1 / (2 c0 m) is about 31.
  EXPECT_NEAR(above, below, 3e-7);
  // Past the disc (s = 1.5): a finite value, and a Jacobian equal to central differences.
  for (const double ux : {0.9, seam}) {
    const double uy = std::sqrt(1.5 - ux * ux) * (ux == seam ? 1.0 : -1.0);
    Matrix B;
    const double f = z_acceleration(ux, uy, &B);
    EXPECT_TRUE(std::isfinite(f));
    EXPECT_LT(f, below);  // less vertical thrust than at the seam
    const double h = 1e-6;
    // Linear in s there, so the differences are exact up to round-off 1e-16 / 1e-6.
    EXPECT_NEAR(B(5, 1), (z_acceleration(ux + h, uy, nullptr) - z_acceleration(ux - h, uy, nullptr)) / (2 * h), 1e-7);
    EXPECT_NEAR(B(5, 2), (z_acceleration(ux, uy + h, nullptr) - z_acceleration(ux, uy - h, nullptr)) / (2 * h), 1e-7);
  }
  // The derivative is continuous across the seam: dc/dux = -ux / c0 on both sides.
  Matrix B_below, B_above;
  (void)z_acceleration(seam - e, seam - e, &B_below);
  (void)z_acceleration(seam + e, seam + e, &B_above);
  // Inside, 1/c itself moves by 7e-8 of its value over those 5.5e-9 of s: 3e-6 of 42.
  EXPECT_NEAR(B_below(5, 1), B_above(5, 1), 1e-5);
}

TEST(NominalModel, ExpectedCostGradientMatchesCentralDifferences) {
  const mpc::NominalStepModel model(Subsystem::translation, plant::QuadrotorParameters{}, 0.01, 4);
  for (int H : {1, 3, 10}) {
    mpc::ExpectedCost cost(model, {Vector::Constant(6, 50.0), (Vector(3) << 0.1, 2.0, 2.0).finished(),
                                   (Vector(3) << 6.3765, 0, 0).finished()}, H);
    cost.set_initial_state({(Vector(6) << 0, 0.2, 0, -0.1, 1, 0).finished(), Matrix::Zero(6, 6)});
    Matrix r(H, 6);
    for (int i = 0; i < H; ++i) r.row(i) << 0.01 * i, 0.1, 0, 0, 1 + 0.005 * i, 0.05;
    cost.set_reference(r);
    std::vector<double> u;
    for (int i = 0; i < H; ++i) u.insert(u.end(), {6.5 + 0.1 * std::sin(i), 0.02 * std::cos(i), -0.01 * i});
    std::vector<double> g(u.size());
    const double J = cost.evaluate(u, g);
    for (std::size_t j = 0; j < u.size(); ++j) {
      const double e = 1e-5;
      auto up = u, um = u;
      up[j] += e;
      um[j] -= e;
      const double fd = (cost.evaluate(up, {}) - cost.evaluate(um, {})) / (2 * e);
      // Smooth polynomial-like cost: truncation ~e^2, round-off 1e-16 |J| / e.
      EXPECT_NEAR(g[j], fd, 1e-6 * std::abs(fd) + 1e-10 * std::abs(J) / e) << "H=" << H << " u" << j;
    }
  }
}

TEST(NominalModel, RefusesAnUncertainState) {
  const mpc::NominalStepModel model(Subsystem::rotation, plant::QuadrotorParameters{}, 0.01, 1);
  EXPECT_THROW((void)model.step({Vector::Zero(6), Matrix::Identity(6, 6)}, Vector::Zero(3)), Error);
  EXPECT_THROW(mpc::NominalStepModel(Subsystem::rotation, plant::QuadrotorParameters{}, 0.0, 1), Error);
}

// --- the references' preview -------------------------------------------------------------

TEST(Preview, EachPreviewSampleIsTheLaterCurrentValue) {
  for (const char* type : {"lorenz_reference", "step_reference", "circle_reference", "lemniscate_reference",
                           "helix_reference"}) {
    SCOPED_TRACE(type);
    auto ref = registry().get(type).create("ref", {{"preview", "4"}});
    ref->set_real(ref->value_reference("preview_step"), 0.01);
    if (std::string(type) == "step_reference") test::set(*ref, "step_time", 0.05);
    ref->setup_experiment(0, std::nullopt, std::nullopt);
    ref->enter_initialization_mode();
    ref->exit_initialization_mode();
    std::vector<std::array<double, 6>> current, preview3;
    auto read = [&] {
      std::array<double, 6> c{}, p{};
      int i = 0;
      for (const char* a : {"x", "y", "z"}) {
        c[static_cast<std::size_t>(i)] = test::get(*ref, std::string(a) + "_ref");
        c[static_cast<std::size_t>(3 + i)] = test::get(*ref, std::string(a) + "_dot_ref");
        p[static_cast<std::size_t>(i)] = test::get(*ref, std::string(a) + "_ref_3");
        p[static_cast<std::size_t>(3 + i)] = test::get(*ref, std::string(a) + "_dot_ref_3");
        ++i;
      }
      current.push_back(c);
      preview3.push_back(p);
    };
    read();
    for (int n = 0; n < 40; ++n) {
      ref->do_step(n * 0.01, 0.01);
      read();
    }
    // The preview 3 samples ahead is, to the bit, what the reference later publishes.
    for (std::size_t k = 0; k + 3 < current.size(); ++k) EXPECT_EQ(preview3[k], current[k + 3]) << "sample " << k;
  }
}

TEST(Preview, CurvesReachTheirTopSpeedAndTheirVelocityIsTheDerivative) {
  for (const char* type : {"circle_reference", "lemniscate_reference", "helix_reference"}) {
    SCOPED_TRACE(type);
    auto ref = registry().get(type).create("ref");
    test::set(*ref, "radius", 5);
    test::set(*ref, "speed", 8);
    test::set(*ref, "ramp_time", 2);
    ref->setup_experiment(0, std::nullopt, std::nullopt);
    ref->enter_initialization_mode();
    ref->exit_initialization_mode();
    const double h = 1e-3;
    double top = 0;
    std::array<double, 3> prev{}, prev_v{};
    for (int n = 0; n < 8000; ++n) {
      ref->do_step(n * h, h);
      std::array<double, 3> p{}, v{};
      int i = 0;
      for (const char* a : {"x", "y", "z"}) {
        p[static_cast<std::size_t>(i)] = test::get(*ref, std::string(a) + "_ref");
        v[static_cast<std::size_t>(i)] = test::get(*ref, std::string(a) + "_dot_ref");
        ++i;
      }
      if (n > 0) {
        for (std::size_t j = 0; j < 3; ++j) {
          // Backward difference against the mean of the two velocities: exact for a
          // quadratic, ~h^2 |p'''| (< 1e-4 m/s at these speeds) otherwise.
          EXPECT_NEAR((p[j] - prev[j]) / h, 0.5 * (v[j] + prev_v[j]), 1e-3) << "step " << n << " axis " << j;
        }
      }
      top = std::max(top, std::hypot(v[0], v[1], v[2]));
      prev = p;
      prev_v = v;
    }
    EXPECT_NEAR(top, 8.0, 1e-9 * 8.0 + 1e-6) << "top speed";
  }
}

// --- closed loop ---------------------------------------------------------------------------

/// Loads a shipped scenario with overrides and a shorter stop time, runs it and returns
/// the summary's tracking metrics by name.
struct Flight {
  std::map<std::string, double> rms;
  RunReport report;
  std::vector<std::vector<double>> controls;  ///< every output of tctrl and actrl per sample
  std::vector<std::vector<double>> watched;   ///< the `watch` variables per sample
};
Flight fly(const std::filesystem::path& scenario, std::vector<Override> overrides, double stop_time,
           const std::vector<std::string>& watch = {}) {
  LoadOptions options;
  options.overrides = std::move(overrides);
  auto s = load_scenario(scenario, registry(), options);
  s.experiment.stop_time = stop_time;
  Master master(s.system, s.experiment);
  RunSummary summary(s.metrics, nullptr);
  master.add_observer(summary);
  std::vector<VariableRef> recorded;
  for (const char* c : {"tctrl", "actrl"}) {
    const auto i = *s.system.find_component(c);
    for (const auto& d : s.system.component(i).variables()) {
      if (d.causality == Causality::output && d.type == ValueType::real) recorded.push_back({i, d.value_reference});
    }
  }
  MemoryRecorder memory(recorded);
  master.add_observer(memory);
  std::vector<VariableRef> watched;
  for (const auto& w : watch) watched.push_back(s.system.resolve(w));
  MemoryRecorder watcher(watched);
  master.add_observer(watcher);
  Flight f;
  f.report = master.run();
  for (const auto& r : summary.results()) f.rms[r.label] = std::sqrt(r.mse);
  f.controls = memory.rows();
  f.watched = watcher.rows();
  return f;
}
std::filesystem::path shipped(const std::string& name) { return test::source_dir() / "scenarios" / name; }

TEST(ClosedLoop, GpAndNominalMpcHoldHoverAndTrackAStep) {
  // From the Lorenz start point, a 0.2 m step in x and z at 1 s, inside the GP's data.
  std::vector<Override> step = {{"ref.step_time", "1"}};
  for (const char* axis_value : {"x_initial=-0.245", "x_final=-0.045", "y_initial=-0.187", "y_final=-0.187",
                                 "z_initial=1.985", "z_final=2.185"}) {
    const std::string a = axis_value;
    step.push_back({"ref." + a.substr(0, a.find('=')), a.substr(a.find('=') + 1)});
  }
  for (const char* variant : {"gpmpc/lbfgs", "gpmpc/bobyqa", "nmpc/lbfgs"}) {
    SCOPED_TRACE(variant);
    const std::string v = variant;
    auto o = step;
    o.push_back({"tctrl.solver", v.substr(v.find('/') + 1)});
    o.push_back({"actrl.solver", v.substr(v.find('/') + 1)});
    const auto f = fly(test::scenario_path(v.rfind("gpmpc", 0) == 0 ? "good_step_gpmpc.xml" : "good_step_nmpc.xml"), o, 6.0,
                       {"plant.x", "plant.y", "plant.z"});
    ASSERT_TRUE(f.report.completed) << f.report.failure;
    // Hover before the step (t < 1 s) and settled after it (the last second), each
    // axis's mean error within a bound: 2 cm for the nominal model (exact here, the
    // error is the R term's); 4 cm for the GP models, whose bias (measured: 1.1 cm in x
    // after the step; ~2.5 cm with the models of before --hyper-points) is an
    // acceleration error of the model over kp ~ 12 / s^2 plus the tr(Q Sigma) pull
    // toward the data. Diverging is metres.
    const double bound = v.rfind("gpmpc", 0) == 0 ? 0.04 : 0.02;
    const std::array<double, 3> before{-0.245, -0.187, 1.985}, after{-0.045, -0.187, 2.185};
    for (std::size_t axis = 0; axis < 3; ++axis) {
      double hover = 0, settled = 0;
      for (std::size_t k = 0; k < 100; ++k) hover += std::abs(f.watched[k][axis] - before[axis]) / 100;
      for (std::size_t k = 500; k < 600; ++k) settled += std::abs(f.watched[k][axis] - after[axis]) / 100;
      EXPECT_LT(hover, bound) << "axis " << axis;
      EXPECT_LT(settled, bound) << "axis " << axis;
      RecordProperty(v.substr(0, v.find('/')) + "_" + v.substr(v.find('/') + 1) + "_settled_" + "xyz"[axis],
                     format_real(settled));
    }
  }
}

// A translation model that reads no position (generalisation/lemniscate.xml) flies the
// figure-8 alike wherever it is centred, and as well as the shipped model does where
// the data were taken; the shipped model, which reads the position, flies another
// flight 3 m away. 15 s of each flight, seed 1.
TEST(ClosedLoop, APositionFreeModelFliesTheSameEverywhere) {
  const auto scenario = shipped("generalisation/lemniscate.xml");
  auto at = [&](const char* cx, const char* model) {
    return fly(scenario, {{"ref.cx", cx}, {"plant.x_start", cx}, {"tctrl.model", model}}, 15.0);
  };
  const auto home = at("0", "../models/translation_velocity.xml");
  const auto away = at("3", "../models/translation_velocity.xml");
  const auto shipped_home = at("0", "../models/translation.xml");
  const auto shipped_away = at("3", "../models/translation.xml");
  for (const auto* f : {&home, &away, &shipped_home, &shipped_away}) ASSERT_TRUE(f->report.completed) << f->report.failure;
  for (const char* axis : {"x", "y", "z"}) {
    SCOPED_TRACE(axis);
    // The same flight shifted by 3 m: equal but for the rounding of the shifted
    // positions, which the closed loop carries along (measured: 4 digits); 1 %.
    EXPECT_NEAR(away.rms.at(axis), home.rms.at(axis), 0.01 * home.rms.at(axis));
    // As good as the position model at home, within 50 % (measured 0.71-1.08 of it).
    RecordProperty(std::string("velocity_model_over_position_model_") + axis,
                                  std::to_string(home.rms.at(axis) / shipped_home.rms.at(axis)));
    EXPECT_LT(home.rms.at(axis), 1.5 * shipped_home.rms.at(axis));
  }
  // The position model 3 m from its data flies another flight, not the same one shifted:
  // its largest change of RMS over the axes, measured 4.1 % (x 4 % worse, y and z 4 %
  // better), against the position-free model's 4 digits. How much, and whether better
  // or worse, depends on how it extrapolates: its model of before, hyperparameters from
  // the 170 rows alone, was 19 / 28 / 65 % worse in x / y / z. 2 %: half the measured.
  double largest_change = 0;
  for (const char* axis : {"x", "y", "z"}) {
    const double ratio = shipped_away.rms.at(axis) / shipped_home.rms.at(axis);
    RecordProperty(std::string("position_model_away_over_home_") + axis, std::to_string(ratio));
    largest_change = std::max(largest_change, std::abs(ratio - 1));
  }
  EXPECT_GT(largest_change, 0.02);
}

// The speed study's attitude-aware translation model (speed/models/cascade.xml, states
// x..z_dot and phi, phi_dot, theta, theta_dot; controls the commanded U1, ux, uy)
// predicts the attitude loop's lag: from states of a flight it was not trained on
// (collect_cascade.xml, seed 2, 30 s), its 15-sample mean rollout under the recorded
// commands lands near the flown tilt, while the instant-tilt assumption of eq. (5) (the
// tilt is the one commanded) misses by several times as much. The truth is the plant.
// The exact expected cost is smooth to round-off on the shipped models, as the Taylor
// one is, so that a line search can use it: over 12 directions its deviation from its
// linearisation at a step of 1e-9 stays below 1e-10 of J. (Measured at H = 3, exact:
// 3.2e-13 of J on speed/models/cascade.xml, 9e-12 on its model of before the lifted
// lengthscale curb, 2.4e-13 on models/translation_velocity.xml (4.9e-13 with its d_z
// from 3 starts, 1.9e-13 on its model of before --hyper-points). The textbook
// E[f f] - E[f]^2 covariance left 7e-8 and 2.3e-10 here, and up to 6e-5 at other
// states, which stopped lbfgs.)
TEST(ClosedLoop, TheExactCostIsSmoothToRoundOffOnTheShippedModels) {
  struct Case {
    const char* file;
    std::vector<Eigen::Index> states;  // the state each leading model input is
    Eigen::Index state_size;
  };
  for (const Case& c : {Case{"models/translation_velocity.xml", {1, 3, 5}, 6},
                        Case{"speed/models/cascade.xml", {1, 3, 5, 6, 7, 8, 9}, 10}}) {
    SCOPED_TRACE(c.file);
    const auto model = gp::read_model_file(shipped(c.file));
    const mpc::GpStepModel step(model, gp::PropagationMode::exact, true, c.states);
    Vector q = Vector::Zero(c.state_size);
    q.head(6).setConstant(1.0);
    const int H = 3;
    mpc::ExpectedCost cost(step, {q, Vector::Constant(3, 0.01), (Vector(3) << 6.4, 0.0, 0.0).finished()}, H);
    // From a training state, with its controls held, towards a reference 5 cm ahead in x.
    const Vector row = model.training_inputs().row(7).transpose();
    Vector x0 = Vector::Zero(c.state_size);
    for (std::size_t j = 0; j < c.states.size(); ++j) x0(c.states[j]) = row(static_cast<Eigen::Index>(j));
    cost.set_initial_state({x0, Matrix::Zero(c.state_size, c.state_size)});
    Matrix r = x0.transpose().replicate(H, 1);
    r.col(0).array() += 0.05;
    cost.set_reference(r);
    std::vector<double> u(3 * H), g(3 * H);
    for (int i = 0; i < H; ++i) {
      for (Eigen::Index k = 0; k < 3; ++k) u[static_cast<std::size_t>(3 * i + k)] = row(static_cast<Eigen::Index>(c.states.size()) + k);
    }
    const double J = cost.evaluate(u, g);
    Random rnd(5);
    double worst = 0;
    for (int k = 0; k < 12; ++k) {
      std::vector<double> d(u.size()), moved(u.size());
      double norm = 0;
      for (auto& x : d) {
        x = rnd.normal();
        norm += x * x;
      }
      double slope = 0;
      for (std::size_t i = 0; i < u.size(); ++i) {
        d[i] /= std::sqrt(norm);
        moved[i] = u[i] + 1e-9 * d[i];
        slope += g[i] * d[i];
      }
      worst = std::max(worst, std::abs(cost.evaluate(moved, {}) - J - 1e-9 * slope));
    }
    const std::string which = c.state_size == 10 ? "cascade" : "velocity";
    RecordProperty("worst_over_J_" + which, format_real(worst / J));
    EXPECT_LT(worst, 1e-10 * J) << "J = " << J;
  }
}

TEST(ClosedLoop, TheCascadeModelPredictsTheAttitudeLoopsLag) {
  const std::vector<std::string> watch = {"plant.x",     "plant.x_dot",      "plant.y",  "plant.y_dot",
                                          "plant.z",     "plant.z_dot",      "plant.phi", "plant.phi_dot",
                                          "plant.theta", "plant.theta_dot",  "plant.U1_applied",
                                          "tctrl.ux",    "tctrl.uy",         "tctrl.phi_d", "tctrl.theta_d"};
  const auto f = fly(shipped("speed/collect_cascade.xml"), {}, 30.0, watch);
  ASSERT_TRUE(f.report.completed) << f.report.failure;
  // Row n holds the state at t_n and the commands computed at t_(n-1), held over
  // [t_(n-1), t_n): the control applied over step n is in row n + 1.
  const auto& rows = f.watched;
  const auto model = gp::read_model_file(shipped("speed/models/cascade.xml"));
  const mpc::GpStepModel step(model, gp::PropagationMode::mean, false, {1, 3, 5, 6, 7, 8, 9});
  constexpr int kAhead = 15;
  double gp_error = 0, instant_error = 0, one_step_error = 0;
  int starts = 0;
  for (std::size_t n = 200; n + kAhead + 1 < rows.size(); n += 50, ++starts) {
    mpc::StateDistribution x{Vector::Map(rows[n].data(), 10), Matrix::Zero(10, 10)};
    for (int j = 0; j < kAhead; ++j) {
      const auto& applied = rows[n + static_cast<std::size_t>(j) + 1];
      x = step.step(x, Vector::Map(&applied[10], 3));
      x.covariance.setZero();  // a mean rollout
      if (j == 0) one_step_error += std::pow(x.mean(6) - rows[n + 1][6], 2) + std::pow(x.mean(8) - rows[n + 1][8], 2);
    }
    const auto& flown = rows[n + kAhead];
    gp_error += std::pow(x.mean(6) - flown[6], 2) + std::pow(x.mean(8) - flown[8], 2);
    instant_error += std::pow(flown[13] - flown[6], 2) + std::pow(flown[14] - flown[8], 2);
  }
  ASSERT_GT(starts, 40);
  gp_error = std::sqrt(gp_error / (2 * starts));
  instant_error = std::sqrt(instant_error / (2 * starts));
  one_step_error = std::sqrt(one_step_error / (2 * starts));
  RecordProperty("tilt_rms_gp_15", std::to_string(gp_error));
  RecordProperty("tilt_rms_instant", std::to_string(instant_error));
  RecordProperty("tilt_rms_gp_1", std::to_string(one_step_error));
  // One sample ahead: about the hold-out RMSE of d_phi, d_theta (1.2e-4 to 1.8e-4 rad,
  // gpmpc evaluate); a misaligned control would be off by the tilt's change per sample.
  EXPECT_LT(one_step_error, 5e-4);
  // Measured: 1.3e-3 rad against 0.054 rad (one sample ahead 1.35e-4). Stated: below a
  // fifth, which a model that ignores the lag cannot reach (it is the reference here).
  EXPECT_LT(gp_error, 0.2 * instant_error) << "GP " << gp_error << " rad, instant tilt " << instant_error << " rad";
}

// The speed study's claim at test scale: the first second of the 8 m/s circle
// (accelerating to 2 m/s), GP-MPC on the cascade model (gpmpc_cascade.xml) against the
// NMPC over the same PD attitude loop (nmpc_pd.xml), seed 1. Measured 3-D position RMS
// 0.45 cm against 5.75 cm (0.079x; the model of before the lifted lengthscale curb
// 0.43 cm; 2 s would take minutes under the sanitizers); stated: the study's target,
// 0.45x.
TEST(ClosedLoop, TheCascadeModelBeatsTheNominalMpcOverTheSameAttitudeLoop) {
  const auto gp = fly(shipped("speed/gpmpc_cascade.xml"), {}, 1.0);
  const auto nominal = fly(shipped("speed/nmpc_pd.xml"), {}, 1.0);
  ASSERT_TRUE(gp.report.completed) << gp.report.failure;
  ASSERT_TRUE(nominal.report.completed) << nominal.report.failure;
  auto rms3 = [](const Flight& f) { return std::hypot(f.rms.at("x"), f.rms.at("y"), f.rms.at("z")); };
  RecordProperty("rms3_gp", format_real(rms3(gp)));
  RecordProperty("rms3_nominal", format_real(rms3(nominal)));
  EXPECT_LT(rms3(gp), 0.45 * rms3(nominal)) << rms3(gp) << " m against " << rms3(nominal) << " m";
}

// The speed study's translation-only GP-MPC (speed/gpmpc.xml, H = 1, 8 m/s, seed 1)
// holds its altitude through the ramp. A 400-point model of the same data, retrained
// after the trainer changed, fitted d_z_dot as pure noise (sigma_f -> 0): its predicted
// vertical acceleration ignored U1, and the vehicle fell 1.1 m by t = 5 s. The shipped
// model is a sparse GP on all 10,000 rows.
TEST(ClosedLoop, TheSpeedStudysTranslationOnlyModelHoldsItsAltitudeAtEightMetresPerSecond) {
  const auto f = fly(shipped("speed/gpmpc.xml"), {}, 6.0);
  ASSERT_TRUE(f.report.completed) << f.report.failure;
  // Measured z RMS over the 6 s: 4.0 cm (4.1 cm before the sparse K_mm jitter floor);
  // the 400-point model of before the trainer changed 5.7 cm, the retrained one 40 cm.
  // Stated: 10 cm, between them.
  EXPECT_LT(f.rms.at("z"), 0.10) << f.rms.at("z") << " m";
}

TEST(ClosedLoop, OnTheLorenzReferenceGpMpcStaysWithinAFewTimesTheBaselinesError) {
  // 20 s of the paper's task under its unit-variance noise. The cascade baseline (PD with
  // feed-forward) tracks to about 1.3 cm RMS; G-PMPC and PMPC at H = 1 on the 170-point
  // GP models to about 3-5 cm over 100 s. Stated tolerance: each axis within 6x the
  // baseline's RMS (a controller that loses the vehicle is metres off).
  std::vector<Override> unit_noise;
  for (int k = 1; k <= 6; ++k) unit_noise.push_back({"noise.sigma" + std::to_string(k), "1"});
  const auto baseline = fly(shipped("lorenz_cascade.xml"), unit_noise, 20.0);
  ASSERT_TRUE(baseline.report.completed);
  for (const char* scenario : {"lorenz_gpmpc.xml", "lorenz_pmpc.xml", "lorenz_nmpc.xml"}) {
    SCOPED_TRACE(scenario);
    const auto f = fly(shipped(scenario), {}, 20.0);
    ASSERT_TRUE(f.report.completed) << f.report.failure;
    for (const char* axis : {"x", "y", "z"}) {
      EXPECT_LT(f.rms.at(axis), 6 * baseline.rms.at(axis)) << axis << ": " << f.rms.at(axis) << " vs baseline "
                                                           << baseline.rms.at(axis);
    }
  }
}

TEST(ClosedLoop, TheSameScenarioAndSeedGiveBitIdenticalControls) {
  const auto a = fly(shipped("lorenz_gpmpc.xml"), {}, 2.0);
  const auto b = fly(shipped("lorenz_gpmpc.xml"), {}, 2.0);
  ASSERT_TRUE(a.report.completed);
  ASSERT_EQ(a.controls.size(), b.controls.size());
  for (std::size_t k = 0; k < a.controls.size(); ++k) {
    ASSERT_EQ(0, std::memcmp(a.controls[k].data(), b.controls[k].data(), a.controls[k].size() * sizeof(double)))
        << "sample " << k;
  }
}

// --- the component ------------------------------------------------------------------------

std::unique_ptr<Component> started(const std::string& type, const StructuralValues& structural = {}) {
  auto c = registry().get(type).create("c", structural);
  c->set_resource_directory(test::source_dir() / "scenarios");
  c->setup_experiment(0, std::nullopt, std::nullopt);
  c->enter_initialization_mode();
  c->exit_initialization_mode();
  return c;
}

TEST(MpcComponent, ANonFiniteCostHoldsThePreviousControlAndIsCounted) {
  for (const char* type : {"gpmpc_rotation", "nmpc_rotation"}) {
    SCOPED_TRACE(type);
    auto c = started(type);
    test::set(*c, "theta_d", 0.02);
    c->do_step(0, 0.01);
    ASSERT_EQ(c->get_integer(c->value_reference("fallback")), 0);
    const double U3 = test::get(*c, "U3");
    ASSERT_NE(U3, 0.0);
    test::set(*c, "phi", std::numeric_limits<double>::quiet_NaN());  // an injected NaN
    c->do_step(0.01, 0.01);
    EXPECT_EQ(c->get_integer(c->value_reference("fallback")), 1);
    EXPECT_EQ(test::get(*c, "U3"), U3) << "the previous control is held";
    EXPECT_TRUE(std::isnan(test::get(*c, "cost")));
    test::set(*c, "phi", 0.0);
    c->do_step(0.02, 0.01);
    EXPECT_EQ(c->get_integer(c->value_reference("fallback")), 0) << "and it recovers";
    double fallbacks = -1;
    for (const auto& s : c->statistics()) {
      if (s.name == "fallbacks") fallbacks = s.value;
    }
    EXPECT_EQ(fallbacks, 1.0);
  }
}

TEST(MpcComponent, TheHorizonShapesTheInputsAndTheSampleIsChecked) {
  auto c = started("gpmpc_translation", {{"horizon", "3"}});
  EXPECT_TRUE(c->find_variable("x_ref_3").has_value());
  EXPECT_TRUE(c->find_variable("z_dot_ref_3").has_value());
  EXPECT_FALSE(c->find_variable("x_ref_4").has_value());
  EXPECT_EQ(c->get_integer(c->value_reference("horizon")), 3);
  // Stepped at another period than its sample period: an error naming the fix.
  try {
    c->do_step(0, 0.02);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("stepped by 0.02 s, but its sample_period is 0.01 s"), std::string::npos)
        << e.what();
  }
}

// attitude_states = 1 (gpmpc_translation only) adds the attitude inputs and asks for a
// model of the cascade; the default translation model is refused with the inputs and
// targets it would need, and the flag is structural.
TEST(MpcComponent, AttitudeStatesAddInputsAndNeedACascadeModel) {
  EXPECT_FALSE(registry().get("gpmpc_translation").create("c")->find_variable("phi_dot").has_value());
  EXPECT_FALSE(registry().get("nmpc_translation").create("c")->find_variable("attitude_states").has_value());
  try {
    (void)started("gpmpc_translation", {{"attitude_states", "1"}});
    FAIL() << "the 6-state model was accepted";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("needs the inputs (x,x_dot,y,y_dot,z,z_dot,phi,phi_dot,theta,theta_dot,U1,ux,uy"), std::string::npos)
        << m;
    EXPECT_NE(m.find("d_theta_dot)"), std::string::npos) << m;
  }
  try {
    (void)registry().get("gpmpc_translation").create("c", {{"attitude_states", "2"}});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'attitude_states' = '2': expected an integer from 0 to 1"), std::string::npos)
        << e.what();
  }
  // On the cascade model, with Taylor propagation (exact would take seconds a solve
  // here) and Gauss-Newton; qvar on all four attitude variances.
  const std::array<const char*, 4> variance_weights = {"Qvar_phi", "Qvar_phi_dot", "Qvar_theta", "Qvar_theta_dot"};
  const auto cascade_controller = [&variance_weights](const char* name, double qvar) {
    auto k = registry().get("gpmpc_translation").create(name, {{"attitude_states", "1"}, {"horizon", "3"}});
    k->set_resource_directory(test::source_dir() / "scenarios" / "speed");
    k->set_string(k->value_reference("model"), "models/cascade.xml");
    k->set_string(k->value_reference("propagation"), "taylor");
    k->set_string(k->value_reference("solver"), "gauss_newton");
    for (const char* v : variance_weights) test::set(*k, v, qvar);
    k->setup_experiment(0, std::nullopt, std::nullopt);
    k->enter_initialization_mode();
    k->exit_initialization_mode();
    return k;
  };
  auto c = cascade_controller("c", 0.0);
  for (const char* v : {"phi", "phi_dot", "theta", "theta_dot"}) EXPECT_TRUE(c->find_variable(v).has_value()) << v;
  c->do_step(0, 0.01);
  EXPECT_EQ(c->get_integer(c->value_reference("fallback")), 0);
  // At rest and level on the reference: the thrust within 5 % of the hover trim (the
  // GP's bias at rest, not a lost solve, which would hold the 6.38 N trim exactly or
  // saturate).
  EXPECT_NEAR(test::get(*c, "U1"), 6.3765, 0.3);
  // The variance weights reach the cost: the same step with V on the attitude costs
  // more (J + V . diag(Sigma), Sigma > 0 after a step, at a plan no better for J than
  // J's own).
  {
    auto cv = cascade_controller("cv", 1e3);
    cv->do_step(0, 0.01);
    EXPECT_GT(test::get(*cv, "cost"), test::get(*c, "cost"));
  }
  // The attitude states' variance weights exist with them, and only with them; they
  // must be >= 0, and a bad one is named.
  for (const char* v : variance_weights) {
    EXPECT_TRUE(c->find_variable(v).has_value()) << v;
    EXPECT_FALSE(registry().get("gpmpc_translation").create("e")->find_variable(v).has_value()) << v;
  }
  EXPECT_FALSE(c->find_variable("Qvar_x").has_value());
  {
    auto e = registry().get("gpmpc_translation").create("e", {{"attitude_states", "1"}});
    e->set_resource_directory(test::source_dir() / "scenarios" / "speed");
    e->set_string(e->value_reference("model"), "models/cascade.xml");
    test::set(*e, "Qvar_theta_dot", -2.0);
    const auto bad = e->check_parameters();
    std::string all;
    for (const auto& p : bad) all += p.variable + ": " + p.message + "\n";
    ASSERT_EQ(bad.size(), 1u) << all;
    EXPECT_EQ(bad.front().variable, "Qvar_theta_dot");
    EXPECT_NE(bad.front().message.find("must be >= 0, got -2"), std::string::npos) << bad.front().message;
  }
  // The flag cannot change after instantiation.
  auto d = registry().get("gpmpc_translation").create("d", {{"attitude_states", "1"}});
  d->set_integer(d->value_reference("attitude_states"), 0);
  const auto problems = d->check_parameters();
  ASSERT_FALSE(problems.empty());
  EXPECT_EQ(problems.front().variable, "attitude_states");
  EXPECT_NE(problems.front().message.find("is structural"), std::string::npos) << problems.front().message;
}

TEST(MpcComponent, DesiredAttitudeInvertsEquationSix) {
  auto c = started("nmpc_translation");
  // Demand an acceleration: a reference ahead in x and y.
  test::set(*c, "x_ref_1", 0.01);
  test::set(*c, "y_ref_1", -0.01);
  for (double psi : {0.0, 0.6}) {
    test::set(*c, "psi_d", psi);
    c->do_step(c->time(), 0.01);
    const double ux = test::get(*c, "ux"), uy = test::get(*c, "uy");
    const double phi = test::get(*c, "phi_d"), theta = test::get(*c, "theta_d");
    ASSERT_GT(std::abs(ux) + std::abs(uy), 1e-4);
    // Eq. (6) forward from the published attitude returns the intermediate controls.
    EXPECT_NEAR(std::cos(phi) * std::sin(theta) * std::cos(psi) + std::sin(phi) * std::sin(psi), ux, 1e-12);
    EXPECT_NEAR(std::cos(phi) * std::sin(theta) * std::sin(psi) - std::sin(phi) * std::cos(psi), uy, 1e-12);
  }
}

}  // namespace
}  // namespace gpmpc
