// Benchmarks of the GP-MPC core. Run: build/bench/bench_mpc
// (--benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians).
// On the shipped Lorenz models (D = 170 training points, 9 inputs, 6 targets) unless
// the name says otherwise; a state and reference from the Lorenz flight.
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>

#include "components/random.hpp"
#include "controllers/gp/model_file.hpp"
#include "controllers/mpc/solver.hpp"

namespace {

using namespace gpmpc;
using namespace gpmpc::mpc;

const gp::GpModel& translation_model() {
  static const auto m = gp::read_model(std::filesystem::path(GPMPC_SOURCE_DIR) / "scenarios/models/translation.xml");
  return m;
}
const gp::GpModel& rotation_model() {
  static const auto m = gp::read_model(std::filesystem::path(GPMPC_SOURCE_DIR) / "scenarios/models/rotation.xml");
  return m;
}

/// The same model on its first n data rows (n <= 170), or on synthetic rows beyond: the
/// scaling in D of the deterministic path.
gp::GpModel resized(const gp::GpModel& m, Eigen::Index n) {
  Matrix X(n, m.training_inputs().cols()), Y(n, m.training_targets().cols());
  Random r(5);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Index k = i % m.training_inputs().rows();
    // Rows past the data: the data perturbed by 1 % of each input's scale.
    for (Eigen::Index d = 0; d < X.cols(); ++d) {
      X(i, d) = m.training_inputs()(k, d) + (i >= m.training_inputs().rows() ? 0.01 * m.input_scaling().scale(d) * r.normal() : 0);
    }
    Y.row(i) = m.training_targets().row(k);
  }
  std::vector<gp::Hyperparameters> h;
  for (const auto& g : m.gps()) h.push_back(g.hyperparameters());
  return gp::GpModel(m.input_names(), m.target_names(), m.scaling(), m.input_scaling(), m.target_scaling(), X, Y, h,
                     std::nullopt, m.linear_mean());
}

const Vector& translation_state() {
  static const Vector x = (Vector(6) << -0.3, 0.05, -0.25, -0.08, 1.9, -0.1).finished();
  return x;
}

CostWeights translation_weights() {
  return {(Vector(6) << 2500, 20, 2500, 20, 2500, 20).finished(), (Vector(3) << 0.025, 1, 1).finished(),
          (Vector(3) << 6.3765, 0, 0).finished()};
}
CostWeights rotation_weights() {
  return {(Vector(6) << 4770, 2.9, 4770, 2.9, 2000, 2.5).finished(), Vector::Ones(3), Vector::Zero(3)};
}

Matrix translation_reference(int H) {
  Matrix r(H, 6);
  for (int i = 0; i < H; ++i) r.row(i) << -0.3 + 0.0005 * (i + 1), 0.05, -0.25 - 0.0008 * (i + 1), -0.08, 1.9 - 0.001 * (i + 1), -0.1;
  return r;
}

std::vector<double> repeated(const std::vector<double>& u, int H) {
  std::vector<double> out;
  for (int i = 0; i < H; ++i) out.insert(out.end(), u.begin(), u.end());
  return out;
}

gp::PropagationMode mode_of(std::int64_t k) {
  return k == 0 ? gp::PropagationMode::exact : k == 1 ? gp::PropagationMode::taylor : gp::PropagationMode::mean;
}
const char* mode_name(std::int64_t k) { return k == 0 ? "exact" : k == 1 ? "taylor" : "mean"; }

// --- the deterministic path -------------------------------------------------------------

void BM_DeterministicPredictionWithGradient(benchmark::State& state) {
  const auto model = resized(translation_model(), state.range(0));
  Vector x(9);
  x << translation_state(), 6.4, 0.01, -0.02;
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x, true, true));
  state.SetLabel("6 targets: mean, variance and both input Jacobians");
}
BENCHMARK(BM_DeterministicPredictionWithGradient)->Arg(170)->Arg(50)->Arg(100)->Arg(400)->Arg(1000)
    ->Unit(benchmark::kMicrosecond);

// --- cost and gradient over the horizon -----------------------------------------------

void cost_benchmark(benchmark::State& state, bool gradient) {
  const int H = static_cast<int>(state.range(0));
  const GpStepModel step(translation_model(), mode_of(state.range(1)), true);
  ExpectedCost cost(step, translation_weights(), H);
  cost.set_initial_state({translation_state(), Matrix::Zero(6, 6)});
  cost.set_reference(translation_reference(H));
  const auto u = repeated({6.4, 0.01, -0.02}, H);
  std::vector<double> g(gradient ? u.size() : 0);
  for (auto _ : state) benchmark::DoNotOptimize(cost.evaluate(u, g));
  state.SetLabel(std::string(mode_name(state.range(1))) + (gradient ? ", cost + adjoint gradient" : ", cost"));
}
void BM_Cost(benchmark::State& state) { cost_benchmark(state, false); }
void BM_CostAndGradient(benchmark::State& state) { cost_benchmark(state, true); }
void horizons(benchmark::internal::Benchmark* b) {
  for (int mode : {0, 1, 2}) {
    for (int H : {1, 2, 5, 10, 20}) b->Args({H, mode});
  }
  b->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_Cost)->Apply(horizons);
BENCHMARK(BM_CostAndGradient)->Apply(horizons);

// --- solves ----------------------------------------------------------------------------------

/// The solver of a benchmark argument: 0 lbfgs, 1 bobyqa, 2 gauss_newton.
Algorithm algorithm_of(std::int64_t k) {
  return k == 0 ? Algorithm::lbfgs : k == 1 ? Algorithm::bobyqa : Algorithm::gauss_newton;
}

/// One solve from the trim (a cold start: closed-loop solves start warm and take fewer
/// evaluations). Counters: evaluations per solve, and the cost found.
void solve_benchmark(benchmark::State& state, const gp::GpModel& model, const CostWeights& w, const Vector& x0,
                     const Matrix& reference, const std::vector<double>& trim, const std::vector<double>& lo,
                     const std::vector<double>& hi, int H, gp::PropagationMode mode, Algorithm algorithm) {
  const GpStepModel step(model, mode, true);
  ExpectedCost cost(step, w, H);
  cost.set_initial_state({x0, Matrix::Zero(6, 6)});
  cost.set_reference(reference);
  SolverOptions o;
  o.algorithm = algorithm;
  o.max_evaluations = 100;
  const auto lower = repeated(lo, H), upper = repeated(hi, H), start = repeated(trim, H);
  long evaluations = 0, solves = 0;
  double found = 0;
  for (auto _ : state) {
    const auto r = solve(cost, lower, upper, start, o);
    evaluations += r.evaluations;
    ++solves;
    found = r.cost;
    benchmark::DoNotOptimize(r.cost);
  }
  state.counters["evaluations"] = static_cast<double>(evaluations) / static_cast<double>(std::max(1L, solves));
  state.counters["cost"] = found;  // the solvers' answers, side by side
}

void BM_TranslationSolve(benchmark::State& state) {
  const int H = static_cast<int>(state.range(0));
  const auto algorithm = algorithm_of(state.range(2));
  solve_benchmark(state, translation_model(), translation_weights(), translation_state(), translation_reference(H),
                  {6.3765, 0, 0}, {5.5, -0.06, -0.09}, {7.3, 0.06, 0.09}, H, mode_of(state.range(1)), algorithm);
  state.SetLabel(std::string(mode_name(state.range(1))) + (uses_gradient(algorithm) ? ", G-PMPC (" : ", PMPC (") +
                 std::string(to_string(algorithm)) + ")");
}
void BM_RotationSolve(benchmark::State& state) {
  const int H = static_cast<int>(state.range(0));
  const auto algorithm = algorithm_of(state.range(2));
  const Vector x0 = (Vector(6) << 0.01, -0.05, -0.008, 0.04, 0.001, -0.02).finished();
  Matrix r(H, 6);
  for (int i = 0; i < H; ++i) r.row(i) << 0.015, 0, -0.01, 0, 0, 0;
  solve_benchmark(state, rotation_model(), rotation_weights(), x0, r, {0, 0, 0}, {-0.14, -0.17, -0.02},
                  {0.17, 0.13, 0.02}, H, mode_of(state.range(1)), algorithm);
  state.SetLabel(std::string(mode_name(state.range(1))) + (uses_gradient(algorithm) ? ", G-PMPC (" : ", PMPC (") +
                 std::string(to_string(algorithm)) + ")");
}
void solve_cases(benchmark::internal::Benchmark* b) {
  for (int algorithm : {0, 1, 2}) {
    for (int H : {1, 5, 10, 20}) b->Args({H, 0, algorithm});  // exact
    for (int H : {1, 5, 10, 20}) b->Args({H, 1, algorithm});  // taylor
  }
  b->Unit(benchmark::kMillisecond);
}
BENCHMARK(BM_TranslationSolve)->Apply(solve_cases);
BENCHMARK(BM_RotationSolve)->Apply(solve_cases);

/// One hierarchical control step: both G-PMPC solves, H = 1, exact. Cold starts from
/// the trim; warm starts from the previous step's solution, the state having moved by
/// one 10 ms sample (what the controllers do in closed loop).
void control_step(benchmark::State& state, bool warm) {
  SolverOptions o;
  o.algorithm = state.range(0) == 0 ? Algorithm::lbfgs : Algorithm::gauss_newton;
  const GpStepModel ts(translation_model(), gp::PropagationMode::exact, true);
  const GpStepModel rs(rotation_model(), gp::PropagationMode::exact, true);
  ExpectedCost tc(ts, translation_weights(), 1), rc(rs, rotation_weights(), 1);
  const Vector x_t = translation_state();
  const Vector x_r = (Vector(6) << 0.01, -0.05, -0.008, 0.04, 0.001, -0.02).finished();
  tc.set_reference(translation_reference(1));
  rc.set_reference((Matrix(1, 6) << 0.015, 0, -0.01, 0, 0, 0).finished());
  const std::vector<double> t_lower{5.5, -0.06, -0.09}, t_upper{7.3, 0.06, 0.09};
  const std::vector<double> r_lower{-0.14, -0.17, -0.02}, r_upper{0.17, 0.13, 0.02};
  std::vector<double> t_start{6.3765, 0, 0}, r_start{0, 0, 0};
  // The state one sample later: positions advanced by velocity x 10 ms.
  auto advanced = [](const Vector& x) {
    Vector next = x;
    for (int i = 0; i < 6; i += 2) next(i) += 0.01 * x(i + 1);
    return next;
  };
  if (warm) {
    tc.set_initial_state({x_t, Matrix::Zero(6, 6)});
    rc.set_initial_state({x_r, Matrix::Zero(6, 6)});
    t_start = solve(tc, t_lower, t_upper, t_start, o).controls;
    r_start = solve(rc, r_lower, r_upper, r_start, o).controls;
  }
  tc.set_initial_state({warm ? advanced(x_t) : x_t, Matrix::Zero(6, 6)});
  rc.set_initial_state({warm ? advanced(x_r) : x_r, Matrix::Zero(6, 6)});
  long t_evaluations = 0, r_evaluations = 0;
  for (auto _ : state) {
    const auto t = solve(tc, t_lower, t_upper, t_start, o);
    const auto r = solve(rc, r_lower, r_upper, r_start, o);
    t_evaluations = t.evaluations;
    r_evaluations = r.evaluations;
    benchmark::DoNotOptimize(t.cost + r.cost);
  }
  state.counters["translation_evaluations"] = static_cast<double>(t_evaluations);
  state.counters["rotation_evaluations"] = static_cast<double>(r_evaluations);
  state.SetLabel(std::string("translation + rotation, H = 1, exact, ") + std::string(to_string(o.algorithm)) + ", " +
                 (warm ? "warm-started from the previous step" : "from the trim"));
}
void BM_ControlStepBothSolves(benchmark::State& state) { control_step(state, false); }
void BM_ControlStepBothSolvesWarm(benchmark::State& state) { control_step(state, true); }
// Argument: 0 lbfgs, 1 gauss_newton.
BENCHMARK(BM_ControlStepBothSolves)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ControlStepBothSolvesWarm)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
