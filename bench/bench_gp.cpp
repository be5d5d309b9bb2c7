// Benchmarks of the GP core. Run: build/bench/bench_gp
// (--benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians).
// D is the number of training points throughout; inputs = 9, targets = 6 as in the paper.
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>

#include "components/csv.hpp"
#include "components/master.hpp"
#include "components/random.hpp"
#include "components/scenario.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/sparse.hpp"
#include "controllers/gp/training.hpp"

namespace {

using namespace gpmpc;
using namespace gpmpc::gp;

constexpr int kInputs = 9, kTargets = 6;

/// Smooth synthetic data in [0, 1]^9 and fixed, plausible hyperparameters.
GpModel synthetic_model(Eigen::Index n) {
  Random r(3);
  Matrix X(n, kInputs), Y(n, kTargets);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int d = 0; d < kInputs; ++d) X(i, d) = r.uniform();
    for (int a = 0; a < kTargets; ++a) Y(i, a) = std::sin(3 * X(i, a) + X(i, (a + 3) % kInputs)) + 0.1 * X(i, 8);
  }
  std::vector<Hyperparameters> hyper;
  for (int a = 0; a < kTargets; ++a) {
    hyper.push_back({Vector::Constant(kInputs, std::log(0.6 + 0.1 * a)), 0.0, std::log(0.01)});
  }
  std::vector<std::string> in, out;
  for (int d = 0; d < kInputs; ++d) in.push_back("x" + std::to_string(d));
  for (int a = 0; a < kTargets; ++a) out.push_back("y" + std::to_string(a));
  return GpModel(in, out, Scaling::none, {Vector::Zero(kInputs), Vector::Ones(kInputs)},
                 {Vector::Zero(kTargets), Vector::Ones(kTargets)}, X, Y, std::move(hyper));
}

Matrix input_covariance() {
  Matrix S = Matrix::Zero(kInputs, kInputs);
  S.topLeftCorner(6, 6) = 0.01 * Matrix::Identity(6, 6);
  S(0, 1) = S(1, 0) = 0.004;
  return S;  // the controls (last three inputs) are deterministic
}

void BM_PredictDeterministic(benchmark::State& state) {
  const auto model = synthetic_model(state.range(0));
  const Vector x = Vector::Constant(kInputs, 0.5);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x, false));
  state.SetLabel("mean + variance, 6 targets");
}
BENCHMARK(BM_PredictDeterministic)->Arg(170)->Arg(50)->Arg(100)->Arg(200)->Arg(400)->Arg(1000)
    ->Unit(benchmark::kMicrosecond);

void BM_MomentMatchingStep(benchmark::State& state) {
  const auto n = state.range(0);
  const auto model = synthetic_model(n);
  const Vector mu = Vector::Constant(kInputs, 0.5);
  const Matrix S = input_covariance();
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(mu, S, PropagationMode::exact, false));
  // The floor of the issue: E(E+1)/2 pairs x n^2 x (2 x inputs) flops, plus n^2 exps a pair.
  const double pairs = kTargets * (kTargets + 1) / 2.0;
  const double flops = pairs * static_cast<double>(n * n) * 2 * kInputs;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["exps"] = pairs * static_cast<double>(n * n);
  state.SetLabel("mean, full covariance, cross-covariance");
}
BENCHMARK(BM_MomentMatchingStep)->Arg(170)->Arg(50)->Arg(100)->Arg(200)->Arg(400)->Arg(1000)
    ->Unit(benchmark::kMicrosecond);

/// Adjoints of a step's outputs, every one non-zero. `dense` false: a diagonal
/// covariance adjoint, as the cost's Q gives the horizon's last state (the reverse pass
/// then forms the E diagonal pairs only); true: a dense one, as every earlier state gets
/// (all E (E + 1) / 2 pairs).
PredictionAdjoint step_adjoint(bool dense) {
  Matrix cov_bar = Matrix::Identity(kTargets, kTargets);
  if (dense) cov_bar += 0.3 * (Matrix::Ones(kTargets, kTargets) - Matrix::Identity(kTargets, kTargets));
  return {Vector::Ones(kTargets), cov_bar, Matrix::Constant(kInputs, kTargets, 0.1)};
}

// Reverse mode through one step, with all of Sigma's adjoint. Arg 1: step_adjoint's `dense`.
void BM_MomentMatchingReverse(benchmark::State& state) {
  const auto model = synthetic_model(state.range(0));
  const Vector mu = Vector::Constant(kInputs, 0.5);
  const Matrix S = input_covariance();
  const PredictionAdjoint adjoint = step_adjoint(state.range(1) != 0);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict_vjp(mu, S, adjoint));
  state.SetLabel(state.range(1) != 0 ? "VJP, dense covariance adjoint" : "VJP, diagonal covariance adjoint");
}
BENCHMARK(BM_MomentMatchingReverse)
    ->ArgsProduct({{170, 50, 100, 200, 400, 1000}, {0, 1}})
    ->Unit(benchmark::kMicrosecond);

// A step and its reverse pass, as a cost and gradient take them inside a horizon: a
// dense covariance adjoint (every pair's is non-zero), the states' block of Sigma's
// adjoint. Arg 1: 0, the forward step keeps nothing and the reverse pass forms its
// pairs; 1, the forward step keeps its pair terms (gp::Linearisation) and the reverse
// pass scales them.
void step_and_reverse(benchmark::State& state, const GpModel& model, bool kept) {
  const Vector mu = Vector::Constant(kInputs, 0.5);
  const Matrix S = input_covariance();
  const PredictionAdjoint adjoint = step_adjoint(true);
  constexpr Eigen::Index states = 6;
  Linearisation keep;
  for (auto _ : state) {
    keep.sigma_inputs = states;
    benchmark::DoNotOptimize(model.predict(mu, S, PropagationMode::exact, false, kept ? &keep : nullptr));
    benchmark::DoNotOptimize(
        model.predict_vjp(mu, S, adjoint, PropagationMode::exact, kept ? &keep : nullptr, states));
  }
  state.SetLabel(kept ? "step keeping its pair terms + reverse from them" : "step + reverse forming its pairs");
}

void BM_MomentMatchingStepAndReverse(benchmark::State& state) {
  step_and_reverse(state, synthetic_model(state.range(0)), state.range(1) != 0);
}
BENCHMARK(BM_MomentMatchingStepAndReverse)
    ->ArgsProduct({{50, 100, 170, 200, 400, 1000}, {0, 1}})
    ->Unit(benchmark::kMicrosecond);

void BM_MomentMatchingFullJacobians(benchmark::State& state) {
  const auto model = synthetic_model(state.range(0));
  const Vector mu = Vector::Constant(kInputs, 0.5);
  const Matrix S = input_covariance();
  for (auto _ : state) benchmark::DoNotOptimize(moment_match_jacobians(model.gps(), mu, S));
  state.SetLabel("81 reverse passes (scaled units)");
}
BENCHMARK(BM_MomentMatchingFullJacobians)->Arg(170)->Unit(benchmark::kMillisecond);

/// Training all 12 GPs (translation and rotation) on 170 points of the Lorenz data of
/// scenarios/collect_lorenz.xml, collected once in memory-backed files.
struct LorenzData {
  CsvTable translation, rotation;
  LorenzData() {
    Registry registry;
    register_builtin_components(registry);
    auto scenario = load_scenario(std::filesystem::path(GPMPC_SOURCE_DIR) / "scenarios" / "collect_lorenz.xml", registry);
    Master master(scenario.system, scenario.experiment);
    const auto dir = std::filesystem::temp_directory_path() / "gpmpc_bench_collect";
    std::filesystem::create_directories(dir);
    std::vector<std::unique_ptr<TransitionRecorder>> recorders;
    for (const auto& d : scenario.datasets) {
      recorders.push_back(std::make_unique<TransitionRecorder>(dir, d));
      master.add_observer(*recorders.back());
    }
    (void)master.run();
    translation = read_csv(dir / "translation.csv");
    rotation = read_csv(dir / "rotation.csv");
  }
};

Matrix take(const CsvTable& t, std::size_t first_column, std::size_t count, std::size_t n) {
  Matrix m(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(count));
  for (std::size_t k = 0; k < n; ++k) {
    const auto& row = t.rows[k * t.rows.size() / n];
    for (std::size_t j = 0; j < count; ++j) m(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) = row[first_column + j];
  }
  return m;
}

// One evidence evaluation with its gradient, as training makes it. Arg 1 = 0: every
// lengthscale 1 (of standard-normal inputs); 1: input 0's lengthscale at 0.05, as a noisy
// target drives it to the lower bound, which puts a few percent of the kernel entries in
// the subnormal range (counter `subnormal_share`). The kernels flush subnormals to zero.
// Without the flush, a training at D = 1000 was reported 30x slower on a CPU with a
// subnormal penalty; on this project's AMD EPYC both builds time the same.
void BM_EvidenceWithSubnormalEntries(benchmark::State& state) {
  const auto n = static_cast<Eigen::Index>(state.range(0));
  Random r(8);
  Matrix X(n, kInputs);
  Vector y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int d = 0; d < kInputs; ++d) X(i, d) = r.normal();
    y(i) = std::sin(X(i, 0)) + 0.3 * r.normal();
  }
  Hyperparameters h{Vector::Zero(kInputs), 0.0, std::log(0.3)};
  if (state.range(1) == 1) h.log_lengthscale(0) = std::log(0.05);
  const PairwiseDifferences differences(X);
  const Vector theta = h.pack();
  double subnormal = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      double e = 0;
      for (int d = 0; d < kInputs; ++d) e -= 0.5 * differences.squared(d)(i, j) * std::exp(-2 * theta(d));
      subnormal += std::fpclassify(std::exp(e)) == FP_SUBNORMAL ? 1 : 0;
    }
  }
  EvidenceWorkspace workspace(n);
  Vector gradient;
  for (auto _ : state) benchmark::DoNotOptimize(workspace.evaluate(differences, y, theta, &gradient));
  state.counters["subnormal_share"] = subnormal / static_cast<double>(n * n);
}
BENCHMARK(BM_EvidenceWithSubnormalEntries)->Args({1000, 0})->Args({1000, 1})->Args({170, 0})->Args({170, 1})
    ->Unit(benchmark::kMillisecond);

void BM_TrainAllTwelveGps(benchmark::State& state) {
  static const LorenzData data;
  const auto n = static_cast<std::size_t>(state.range(0));
  TrainingOptions options;
  options.restarts = static_cast<int>(state.range(1));
  options.threads = static_cast<int>(state.range(2));
  std::vector<std::string> in(9), out(6);
  double log_ml = 0;
  for (auto _ : state) {
    log_ml = 0;
    for (const auto* t : {&data.translation, &data.rotation}) {
      std::vector<TrainingResult> results;
      (void)GpModel::train(in, out, take(*t, 0, 9, n), take(*t, 9, 6, n), Scaling::minmax, options, &results);
      for (const auto& r : results) log_ml += r.log_marginal_likelihood;
    }
  }
  state.counters["sum_log_ML"] = log_ml;
  state.SetLabel("restarts = " + std::to_string(state.range(1)) + ", threads = " + std::to_string(state.range(2)));
}
// Args: points, restarts (6 is the default, 3 the default of before), threads (each
// runs one optimiser run at a time). 600: the rows the shipped 170-point models take
// their hyperparameters from (train --hyper-points).
BENCHMARK(BM_TrainAllTwelveGps)
    ->Args({170, 6, 1})
    ->Args({170, 6, 2})
    ->Args({170, 3, 2})
    ->Args({170, 8, 2})
    ->Args({600, 6, 2})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3)
    ->UseRealTime();

// --- sparse (VFE) GPs ---------------------------------------------------------------

/// The synthetic model's data, as a sparse model on M k-means inducing points.
GpModel synthetic_sparse_model(Eigen::Index n, Eigen::Index m) {
  const auto full = synthetic_model(n);
  std::vector<Hyperparameters> hyper;
  for (const auto& g : full.gps()) hyper.push_back(g.hyperparameters());
  return GpModel(full.input_names(), full.target_names(), Scaling::none, full.input_scaling(), full.target_scaling(),
                 full.training_inputs(), full.training_targets(), std::move(hyper),
                 select_inducing_inputs(full.training_inputs(), m, InducingSelection::kmeans, 1));
}

// The VFE bound with its gradient, as training evaluates it: O(N M^2).
void BM_SparseEvidence(benchmark::State& state) {
  const auto n = state.range(0), m = state.range(1);
  Random r(5);
  Matrix X(n, kInputs);
  Vector y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int d = 0; d < kInputs; ++d) X(i, d) = r.uniform();
    y(i) = std::sin(3 * X(i, 0) + X(i, 3)) + 0.01 * r.normal();
  }
  const Matrix Z = select_inducing_inputs(X, m, InducingSelection::kmeans, 1);
  const SparseEvidence bound(X, y, Z);
  const Vector theta = Hyperparameters{Vector::Constant(kInputs, std::log(0.6)), 0.0, std::log(0.01)}.pack();
  Vector g;
  for (auto _ : state) benchmark::DoNotOptimize(bound.evaluate(theta, &g));
  state.counters["GFLOP/s"] = benchmark::Counter(4e-9 * static_cast<double>(n * m * m),
                                                 benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel("value + gradient, N x M");
}
BENCHMARK(BM_SparseEvidence)
    ->ArgsProduct({{1000, 10000}, {25, 50, 100, 200}})
    ->Unit(benchmark::kMillisecond);

// The case: 6 targets, 9 inputs, N = 10,000 Lorenz transitions, M = 100, the
// default multi-start, on two threads.
void BM_TrainSparseModel(benchmark::State& state) {
  static const LorenzData data;
  const auto n = static_cast<std::size_t>(state.range(0));
  TrainingOptions options;
  options.sparse_points = state.range(1);
  options.threads = static_cast<int>(state.range(2));
  if (state.range(3) != 0) options.inducing = InducingSelection::optimised;
  std::vector<std::string> in(9), out(6);
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        GpModel::train(in, out, take(data.translation, 0, 9, n), take(data.translation, 9, 6, n), Scaling::minmax, options));
  }
  state.SetLabel("translation, 6 targets, threads = " + std::to_string(state.range(2)) +
                 (state.range(3) != 0 ? ", inducing inputs optimised" : ", k-means inducing inputs"));
}
BENCHMARK(BM_TrainSparseModel)
    ->Args({10000, 100, 2, 0})
    ->Args({10000, 100, 1, 0})
    ->Args({1000, 100, 2, 0})
    ->Args({10000, 50, 2, 0})
    ->Args({1000, 100, 2, 1})
    ->Args({10000, 100, 2, 1})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->UseRealTime();

// One exact moment-matching step and its reverse pass on a sparse model: the full GP's
// code with the M inducing points in place of the training points.
void BM_SparseMomentMatchingStep(benchmark::State& state) {
  const auto model = synthetic_sparse_model(1000, state.range(0));
  const Vector mu = Vector::Constant(kInputs, 0.5);
  const Matrix S = input_covariance();
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(mu, S, PropagationMode::exact, false));
  state.SetLabel("M inducing points, N = 1000, 6 targets");
}
BENCHMARK(BM_SparseMomentMatchingStep)->Arg(25)->Arg(50)->Arg(100)->Arg(200)->Unit(benchmark::kMicrosecond);

// Arg 1: step_adjoint's `dense`.
void BM_SparseMomentMatchingReverse(benchmark::State& state) {
  const auto model = synthetic_sparse_model(1000, state.range(0));
  const Vector mu = Vector::Constant(kInputs, 0.5);
  const Matrix S = input_covariance();
  const PredictionAdjoint adjoint = step_adjoint(state.range(1) != 0);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict_vjp(mu, S, adjoint));
  state.SetLabel(state.range(1) != 0 ? "VJP, dense covariance adjoint, M inducing points"
                                     : "VJP, diagonal covariance adjoint, M inducing points");
}
BENCHMARK(BM_SparseMomentMatchingReverse)
    ->ArgsProduct({{25, 50, 100, 200}, {0, 1}})
    ->Unit(benchmark::kMicrosecond);

// As BM_MomentMatchingStepAndReverse on a sparse model (Arg 1: the step keeps its pair terms).
void BM_SparseMomentMatchingStepAndReverse(benchmark::State& state) {
  step_and_reverse(state, synthetic_sparse_model(1000, state.range(0)), state.range(1) != 0);
}
BENCHMARK(BM_SparseMomentMatchingStepAndReverse)
    ->ArgsProduct({{25, 50, 100, 200}, {0, 1}})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
