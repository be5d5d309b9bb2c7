#include "controllers/gp/sparse.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "components/error.hpp"
#include "components/random.hpp"
#include "controllers/gp/kernels/kernels.hpp"

namespace gpmpc::gp {

std::string_view to_string(InducingSelection selection) noexcept {
  switch (selection) {
    case InducingSelection::kmeans: return "kmeans";
    case InducingSelection::greedy: return "greedy";
    case InducingSelection::optimised: return "optimise";
  }
  return "?";
}

std::optional<InducingSelection> parse_inducing_selection(std::string_view text) noexcept {
  if (text == "kmeans") return InducingSelection::kmeans;
  if (text == "greedy") return InducingSelection::greedy;
  if (text == "optimise") return InducingSelection::optimised;
  return std::nullopt;
}

namespace {

/// Squared distance of every row of X to `point`.
Vector squared_distances(const Matrix& X, const Eigen::Ref<const Vector>& point) {
  return (X.rowwise() - point.transpose()).rowwise().squaredNorm();
}

Matrix farthest_points(const Matrix& X, Eigen::Index M) {
  // Start at the row nearest the data mean; then each next point is the row farthest
  // from the points chosen so far (ties: the lowest row).
  Matrix Z(M, X.cols());
  Eigen::Index first = 0;
  squared_distances(X, X.colwise().mean().transpose()).minCoeff(&first);
  Z.row(0) = X.row(first);
  Vector nearest = squared_distances(X, X.row(first).transpose());
  for (Eigen::Index m = 1; m < M; ++m) {
    Eigen::Index next = 0;
    nearest.maxCoeff(&next);
    Z.row(m) = X.row(next);
    nearest = nearest.cwiseMin(squared_distances(X, X.row(next).transpose()));
  }
  return Z;
}

Matrix kmeans(const Matrix& X, Eigen::Index M, std::uint64_t seed) {
  const Eigen::Index N = X.rows();
  Random random(seed);
  // k-means++ seeding: each next centre a row drawn with probability proportional to
  // its squared distance from the nearest centre so far.
  Matrix Z(M, X.cols());
  Z.row(0) = X.row(std::min<Eigen::Index>(N - 1, static_cast<Eigen::Index>(random.uniform() * static_cast<double>(N))));
  Vector nearest = squared_distances(X, Z.row(0).transpose());
  for (Eigen::Index m = 1; m < M; ++m) {
    const double total = nearest.sum();
    Eigen::Index pick = 0;
    if (total > 0) {
      double u = random.uniform() * total;
      for (pick = 0; pick < N - 1; ++pick) {
        u -= nearest(pick);
        if (u < 0) break;
      }
    } else {
      pick = m % N;  // every row sits on a centre already: duplicates
    }
    Z.row(m) = X.row(pick);
    nearest = nearest.cwiseMin(squared_distances(X, Z.row(m).transpose()));
  }
  // Lloyd iterations until no assignment changes (at most 100). An emptied cluster
  // keeps its centre.
  std::vector<Eigen::Index> assignment(static_cast<std::size_t>(N), -1);
  for (int iteration = 0; iteration < 100; ++iteration) {
    bool changed = false;
    // |x - z|^2 = |x|^2 + |z|^2 - 2 x.z, one matrix product for every pair.
    const Matrix cross = X * Z.transpose();
    const Vector z2 = Z.rowwise().squaredNorm();
    for (Eigen::Index i = 0; i < N; ++i) {
      Eigen::Index best = 0;
      (z2.transpose() - 2.0 * cross.row(i)).minCoeff(&best);
      if (assignment[static_cast<std::size_t>(i)] != best) {
        assignment[static_cast<std::size_t>(i)] = best;
        changed = true;
      }
    }
    if (!changed) break;
    Matrix sums = Matrix::Zero(M, X.cols());
    Vector counts = Vector::Zero(M);
    for (Eigen::Index i = 0; i < N; ++i) {
      sums.row(assignment[static_cast<std::size_t>(i)]) += X.row(i);
      counts(assignment[static_cast<std::size_t>(i)]) += 1;
    }
    for (Eigen::Index m = 0; m < M; ++m) {
      if (counts(m) > 0) Z.row(m) = sums.row(m) / counts(m);
    }
  }
  return Z;
}

/// What the bound and the posterior share, at one set of hyperparameters.
struct VfeParts {
  Matrix Kmm;            ///< k(Z, Z), without jitter
  Matrix Kmn;            ///< k(Z, X)
  Eigen::LLT<Matrix> L;  ///< K_mm + jitter I = L L^T
  Matrix A;              ///< L^-1 K_mn / sn
  Matrix AAt;            ///< A A^T
  Eigen::LLT<Matrix> LB; ///< B = I + A A^T = LB LB^T
  Vector c;              ///< LB^-1 A y / sn
  double bound = 0;      ///< F
};

VfeParts vfe_parts(const Matrix& X, const Vector& y, const Matrix& Z, const Hyperparameters& hyper, double jitter_relative) {
  const auto N = static_cast<double>(X.rows());
  const Eigen::Index M = Z.rows();
  const double sn = std::exp(hyper.log_noise_std), sn2 = sn * sn, sf2 = hyper.signal_variance();
  VfeParts p;
  p.Kmm = kernel_matrix(Z, Z, hyper);
  p.Kmn = kernel_matrix(Z, X, hyper);
  require(p.Kmn.allFinite(), ErrorCode::bad_model_file,
          "sparse GP: the kernel matrix has entries that are not finite numbers; the hyperparameters are out of range");
  auto factor = factorise_with_jitter(p.Kmm, jitter_relative);
  p.L = std::move(factor.llt);
  p.A = p.L.matrixL().solve(p.Kmn) / sn;
  p.AAt = p.A * p.A.transpose();
  Matrix B = p.AAt;
  B.diagonal().array() += 1.0;
  p.LB.compute(B);
  require(p.LB.info() == Eigen::Success, ErrorCode::bad_model_file,
          "sparse GP: I + A A^T (" + std::to_string(M) + " x " + std::to_string(M) + ") is not positive definite");
  p.c = p.LB.matrixL().solve(p.A * y) / sn;
  const double log_det_B = 2.0 * p.LB.matrixLLT().diagonal().array().log().sum();
  p.bound = -0.5 * N * std::log(2 * std::numbers::pi) - 0.5 * log_det_B - N * std::log(sn) - 0.5 * y.squaredNorm() / sn2 +
            0.5 * p.c.squaredNorm() - 0.5 * N * sf2 / sn2 + 0.5 * p.AAt.trace();
  return p;
}

}  // namespace

Matrix select_inducing_inputs(const Matrix& X, Eigen::Index M, InducingSelection selection, std::uint64_t seed) {
  require(M >= 1 && M <= X.rows(), ErrorCode::bad_argument,
          "sparse GP: " + std::to_string(M) + " inducing points requested; expected 1 to the number of training points (" +
              std::to_string(X.rows()) + ")");
  return selection == InducingSelection::greedy ? farthest_points(X, M) : kmeans(X, M, seed);
}

SparseEvidence::SparseEvidence(const Matrix& X, const Vector& y, const Matrix& Z) : X_(X), y_(y), Z_(Z) {
  require(X.rows() == y.size() && X.rows() > 0 && Z.rows() > 0 && Z.cols() == X.cols(), ErrorCode::bad_argument,
          "sparse GP: inputs, targets and inducing inputs do not fit together");
}

double SparseEvidence::evaluate(const Vector& theta, Vector* gradient, Matrix* z_gradient) const {
  // In the dispatched kernel (kernels_impl.inc: the O(N M^2) products in the CPU's
  // widest instruction set), with K_mm's jitter from kSparseJitter up, escalated as
  // factorise_with_jitter does, so that the bound is the one make_sparse_gp conditions on.
  require(theta.size() == X_.cols() + 2, ErrorCode::bad_argument, "sparse GP: theta must hold D + 2 values");
  if (gradient != nullptr) gradient->resize(theta.size());
  kernels::SparseEvidenceArgs args;
  args.n = X_.rows();
  args.m = Z_.rows();
  args.d = X_.cols();
  args.X = X_.data();
  args.Z = Z_.data();
  args.y = y_.data();
  args.theta = theta.data();
  args.gradient = gradient != nullptr ? gradient->data() : nullptr;
  if (z_gradient != nullptr) {
    z_gradient->resize(Z_.rows(), Z_.cols());
    args.z_gradient = z_gradient->data();
  }
  for (double relative = kSparseJitter; relative <= 1e-4 * 1.0001; relative *= 10) {
    args.jitter_relative = relative;
    const auto r = kernels::active().sparse_evidence(args);
    if (r.factorised) return r.value;
  }
  throw not_positive_definite(Z_.rows());
}

GaussianProcess make_sparse_gp(const Matrix& X, const Vector& y, const Matrix& Z, const Hyperparameters& hyper,
                               double jitter_relative) {
  require(X.rows() == y.size() && X.rows() > 0 && Z.rows() > 0 && Z.cols() == X.cols() &&
              hyper.log_lengthscale.size() == X.cols(),
          ErrorCode::bad_argument, "sparse GP: inputs, targets, inducing inputs and lengthscales do not fit together");
  const auto p = vfe_parts(X, y, Z, hyper, jitter_relative);
  GaussianProcess gp;
  gp.X_ = Z;
  gp.hyper_ = hyper;
  gp.sparse_ = true;
  gp.lml_ = p.bound;
  // beta = L^-T LB^-T c; S = L^-T (I - B^-1) L^-1 with I - B^-1 = B^-1 A A^T, symmetrised.
  const auto LT = p.L.matrixU();
  gp.beta_ = LT.solve(p.LB.matrixU().solve(p.c));
  Matrix inner = p.LB.solve(p.AAt);
  inner = 0.5 * (inner + inner.transpose()).eval();
  const Matrix Linv = p.L.matrixL().solve(Matrix::Identity(Z.rows(), Z.rows()));
  gp.K_inv_ = Linv.transpose() * inner * Linv;
  gp.K_inv_ = 0.5 * (gp.K_inv_ + gp.K_inv_.transpose()).eval();
  return gp;
}

}  // namespace gpmpc::gp
