#pragma once
/// @file
/// Evidence maximisation for SE-ARD GPs: the negative log marginal likelihood with its
/// analytic gradient, minimised by NLopt's L-BFGS from several deterministic starts.

#include <cstdint>
#include <functional>
#include <vector>

#include "controllers/gp/gaussian_process.hpp"
#include "controllers/gp/sparse.hpp"

namespace gpmpc::gp {

/// The squared differences (X_id - X_jd)^2, one n x n matrix per input d. They depend
/// on the inputs only, so every target of a subsystem shares one instance.
class PairwiseDifferences {
 public:
  explicit PairwiseDifferences(const Matrix& X);
  [[nodiscard]] const Matrix& squared(Eigen::Index d) const { return squared_[static_cast<std::size_t>(d)]; }
  [[nodiscard]] Eigen::Index size() const noexcept { return n_; }
  [[nodiscard]] Eigen::Index dimensions() const noexcept { return static_cast<Eigen::Index>(squared_.size()); }

 private:
  Eigen::Index n_;
  std::vector<Matrix> squared_;
};

/// -log p(y | X, theta) for packed log hyperparameters theta = [log l, log sf, log sn];
/// with `gradient`, its gradient with respect to theta.
double negative_log_marginal_likelihood(const PairwiseDifferences& differences, const Vector& y,
                                        const Vector& theta, Vector* gradient = nullptr);

/// The same, evaluated repeatedly without allocating: the n x n buffers live here.
class EvidenceWorkspace {
 public:
  explicit EvidenceWorkspace(Eigen::Index n);
  double evaluate(const PairwiseDifferences& differences, const Vector& y, const Vector& theta,
                  Vector* gradient);

 private:
  Matrix Kf_, K_, W_, scratch_;
  Vector alpha_;
};

/// The default optimiser starts of a full GP. 6, not 3: with 3, one shipped target (the
/// Lorenz velocity model's d_z, on its 600 hyperparameter rows) ended 0.124 nats of log
/// posterior below 50 starts, and its sixth start reaches it (README, "Training").
inline constexpr int kDefaultRestarts = 6;
/// The default of a sparse GP, whose every evaluation costs O(N M^2) on all N rows (16 ms
/// at N = 10,000 and M = 100, README "Sparse performance"): on the shipped sparse model
/// 3 starts reach the bound of 50 on every target, and 6 took its training past 10 s.
inline constexpr int kDefaultSparseRestarts = 3;

struct TrainingOptions {
  /// Optimiser starts: the data-driven guess, a short-lengthscale start, a
  /// long-lengthscale start, then starts spread over the lengthscale box (see
  /// train_hyperparameters). 0: the default, kDefaultRestarts, or kDefaultSparseRestarts
  /// for a sparse model (GpModel::train).
  int restarts = 0;
  std::uint64_t seed = 1;       ///< for the spread starts
  double noise_floor = 1e-6;    ///< smallest sn, relative to the target's standard deviation
  int max_evaluations = 400;    ///< for each start that is run to convergence
  /// Screening: every start but the first gets this many objective evaluations. It
  /// is then run to convergence when its screened value ranks among the best
  /// `converged_candidates` of the starts screened so far, the default start's value
  /// after as many evaluations included. The default start always converges. Because
  /// the decision for start r looks only at starts 0..r, the starts converged with R
  /// restarts include those converged with R - 1, so the evidence never falls as R grows.
  int screening_evaluations = 25;
  int converged_candidates = 2;
  /// Threads for GpModel::train, one optimiser run (a start's screening or convergence)
  /// each at a time. The runs are independent (each has its own seed, workspace and
  /// optimiser), so the result does not depend on it.
  int threads = 1;
  /// Soft limits, as smooth penalties ((log ratio) / log limit)^30 added to the
  /// objective (PILCO's curb): sf / sn beyond max_signal_to_noise makes beta and the
  /// moment-matching second moment lose their digits; l / std(x) beyond
  /// max_lengthscale_ratio (or below its inverse) is taken as a dimension made
  /// irrelevant in name only. max_lengthscale_ratio is also the lengthscale box:
  /// l / std(x) within [1 / ratio, ratio]. At a high signal-to-noise ratio the curb
  /// binds (README, "Calibration": 100 costs the cascade model's d_phi 53 nats).
  double max_signal_to_noise = 500;
  double max_lengthscale_ratio = 100;
  /// 0: the evidence alone (type-II maximum likelihood). s > 0: a log-normal prior on
  /// every lengthscale is added (MAP), log(l_d / std(x_d)) ~ N(mu_D, s^2) with
  /// mu_D = sqrt(2) + log(12 D) / 2: the dimension-scaled prior of Hvarfner et al. (2024,
  /// "Vanilla Bayesian optimization performs great in high dimensions") for inputs on
  /// the unit cube, whose standard deviation is 1/sqrt(12). It keeps the optimiser out
  /// of the basin where short lengthscales turn the noise into signal, which centred
  /// targets alone fall into (README, "Scaling"); 0.7 is the default for that reason.
  double lengthscale_prior_sd = 0.7;
  /// true (the default): the targets' offset is the training mean under every
  /// scaling, so that the GP's zero prior mean stands for it and far from the data the
  /// model predicts that mean. false: the targets are scaled as the inputs are (under
  /// minmax the prior mean then sits 0.1 of the way up from the targets' minimum).
  bool centre_targets = true;
  /// Per target (empty: none): true gives the target a linear prior mean, fitted to
  /// the training rows by least squares in the scaled inputs before the GP, which then
  /// models the residual (GpModel's linear_mean; the others get a zero row). For
  /// targets that are mostly linear in the inputs, as a position change is in the
  /// velocity: a squared-exponential GP with a constant mean follows a plane only
  /// approximately, and at a high signal-to-noise ratio its misfit lands in the noise
  /// estimate.
  std::vector<bool> linear_mean;
  /// 0: the full GP. M > 0: a sparse (VFE) GP on M inducing inputs chosen by
  /// `inducing` from the training inputs, shared by every target; the hyperparameters
  /// then maximise the VFE bound (sparse.hpp).
  Eigen::Index sparse_points = 0;
  InducingSelection inducing = InducingSelection::kmeans;
};

/// The starts GpModel::train runs for a target under `options`: `restarts`, or the
/// default for the model's kind when it is 0.
inline int effective_restarts(const TrainingOptions& options) {
  if (options.restarts > 0) return options.restarts;
  return options.sparse_points > 0 ? kDefaultSparseRestarts : kDefaultRestarts;
}

/// The penalty above plus the negative log lengthscale prior (without its constant),
/// with its gradient added into `gradient` when given.
double training_penalty(const Vector& theta, const Vector& log_input_spread, const TrainingOptions& options,
                        Vector* gradient);

/// Where a packed hyperparameter ended: inside its box, or on a bound.
enum class BoundState : signed char { lower = -1, inside = 0, upper = 1 };

/// One optimiser start, as the multi-start saw it.
struct StartRecord {
  double screened_objective = 0;  ///< penalised -log evidence after the screening budget
  bool converged = false;         ///< run on to convergence
  double final_objective = 0;     ///< after convergence (the screened value otherwise)
  double log_evidence = 0;        ///< at the end point, without the penalty; converged starts only
};

struct TrainingResult {
  Hyperparameters hyper;
  /// Log evidence at `hyper`, without the penalty: the highest of the converged starts
  /// (with the lengthscale prior: that of the start of the highest posterior).
  double log_marginal_likelihood = 0;
  /// The minimised objective at `hyper`: -log evidence plus the curbs' penalty and, with
  /// the lengthscale prior, minus its log density (up to its constant).
  double objective = 0;
  int evaluations = 0;                 ///< over all starts
  /// Norm of the optimised objective's gradient (-log evidence plus penalty, w.r.t. the
  /// log hyperparameters), with the components that push against an active bound
  /// removed: near 0 at a converged optimum.
  double projected_gradient_norm = 0;
  std::vector<BoundState> bounds;  ///< per packed hyperparameter [log l.., log sf, log sn]
  std::vector<StartRecord> starts;
};

/// The box train_hyperparameters searches for one target (packed log hyperparameters),
/// its data-driven start, and each input's log spread (what training_penalty compares
/// the lengthscales with).
struct HyperparameterBox {
  Vector lower, upper, guess;
  Vector log_input_spread;
};
HyperparameterBox hyperparameter_box(const Matrix& X, const Vector& y, const TrainingOptions& options);

/// Maximises the evidence of one target. Bounds, in the units of X and y:
/// l in [1e-2, 1e2] x the input's standard deviation, sf in [1e-3, 10] x std(y),
/// sn in [noise_floor, 1] x std(y). A parameter within 1e-6 (in log space) of a bound
/// counts as on it.
TrainingResult train_hyperparameters(const PairwiseDifferences& differences, const Matrix& X,
                                     const Vector& y, const TrainingOptions& options);

/// -log evidence (or -bound) and its gradient at packed log hyperparameters.
using NegativeEvidence = std::function<double(const Vector& theta, Vector* gradient)>;
/// The same multi-start on any evidence: the full GP's above, the sparse bound's.
/// `log_marginal_likelihood` and the start records then report -evidence(theta).
TrainingResult train_hyperparameters(const NegativeEvidence& evidence, const Matrix& X, const Vector& y,
                                     const TrainingOptions& options);

/// One target's problem for the many-target train_hyperparameters below.
/// `make_evidence` returns a new objective each call, one per optimiser run, so that
/// several runs can evaluate at once: each must own its workspace (or share only what
/// is read-only). X, y and the options are those of the one-target form.
struct TrainingProblem {
  std::function<NegativeEvidence()> make_evidence;
  const Matrix* X = nullptr;
  const Vector* y = nullptr;
  TrainingOptions options;
};
/// The multi-start of every problem at once, on `threads` threads. Each optimiser run
/// (a start's screening, the guess's run, a convergence) is one task, so the threads
/// stay busy until the last run rather than the last target. The result, one per
/// problem in order, is the same bit for bit whatever the thread count: every run is
/// deterministic from its start point, and every decision waits for the runs it reads.
/// The first failing problem's exception is rethrown once all have run.
std::vector<TrainingResult> train_hyperparameters(const std::vector<TrainingProblem>& problems, int threads);

/// Calls body(0) .. body(count - 1), at most `threads` at a time, one index per call:
/// the targets of a model are independent. The first failing index's exception is
/// rethrown once all have run, whatever the thread count.
void for_each_target(std::size_t count, int threads, const std::function<void(std::size_t)>& body);

/// For InducingSelection::optimised. From Z (M x D, the units of X) and each target's
/// trained hyperparameters (`results`, one per column of Y), maximises the sum over the
/// targets of the VFE bound less training_penalty, jointly over Z and every target's
/// hyperparameters, by L-BFGS with the bound's analytic gradients (at most
/// options.max_evaluations evaluations of the sum). Z stays within the box of the
/// training inputs, each target's hyperparameters within hyperparameter_box. The best
/// point evaluated is kept, so the sum never falls below its start; a point where K_mm
/// cannot be factorised ends the run there, any other error is rethrown. Z and every
/// result (hyperparameters, bound, gradient norm, bound states, evaluations) are updated.
void optimise_inducing_inputs(const Matrix& X, const Matrix& Y, Matrix& Z, std::vector<TrainingResult>& results,
                              const TrainingOptions& options);

}  // namespace gpmpc::gp
