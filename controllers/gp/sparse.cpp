#include "controllers/gp/sparse.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "components/error.hpp"
#include "components/random.hpp"

namespace gpmpc::gp {

std::string_view to_string(InducingSelection selection) noexcept {
  switch (selection) {
    case InducingSelection::kmeans: return "kmeans";
    case InducingSelection::greedy: return "greedy";
  }
  return "?";
}

std::optional<InducingSelection> parse_inducing_selection(std::string_view text) noexcept {
  if (text == "kmeans") return InducingSelection::kmeans;
  if (text == "greedy") return InducingSelection::greedy;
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
  const Eigen::Index N = X.rows();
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
  (void)N;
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

VfeParts vfe_parts(const Matrix& X, const Vector& y, const Matrix& Z, const Hyperparameters& hyper) {
  const auto N = static_cast<double>(X.rows());
  const Eigen::Index M = Z.rows();
  const double sn = std::exp(hyper.log_noise_std), sn2 = sn * sn, sf2 = hyper.signal_variance();
  VfeParts p;
  p.Kmm = kernel_matrix(Z, Z, hyper);
  p.Kmn = kernel_matrix(Z, X, hyper);
  require(p.Kmn.allFinite(), ErrorCode::bad_model_file,
          "sparse GP: the kernel matrix has entries that are not finite numbers; the hyperparameters are out of range");
  auto factor = factorise_with_jitter(p.Kmm);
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

/// sum_ij E_ij (a_id - b_jd)^2 for every d, E = M x N weights on rows of Amat and Bmat.
Vector weighted_squared_differences(const Matrix& E, const Matrix& Amat, const Matrix& Bmat) {
  const Vector rows = E.rowwise().sum(), cols = E.colwise().sum().transpose();
  const Matrix EB = E * Bmat;  // M x D
  Vector out(Amat.cols());
  for (Eigen::Index d = 0; d < Amat.cols(); ++d) {
    out(d) = rows.dot(Amat.col(d).cwiseAbs2()) - 2.0 * Amat.col(d).dot(EB.col(d)) + cols.dot(Bmat.col(d).cwiseAbs2());
  }
  return out;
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

double SparseEvidence::evaluate(const Vector& theta, Vector* gradient) const {
  const auto hyper = Hyperparameters::unpack(theta);
  const auto p = vfe_parts(X_, y_, Z_, hyper);
  if (gradient == nullptr) return -p.bound;
  // dF/dQ = G = 1/2 alpha alpha^T + 1/(2 sn^2) A^T B^-1 A (low rank: never formed),
  // alpha = (Q + sn^2 I)^-1 y. With P = K_mm^-1 K_mn = sn L^-T A:
  //   dF/dK_mn = 2 P G = (P alpha) alpha^T + sn^-2 (P A^T) B^-1 A,
  //   dF/dK_mm = -P G P^T = -1/2 (P alpha)(P alpha)^T - 1/2 sn^-2 (P A^T) B^-1 (P A^T)^T.
  const auto N = static_cast<double>(X_.rows());
  const auto M = static_cast<double>(Z_.rows());
  const double sn = std::exp(hyper.log_noise_std), sn2 = sn * sn, sf2 = hyper.signal_variance();
  const auto LT = p.L.matrixU();
  const Vector v = p.LB.solve(p.A * y_);                  // B^-1 A y
  const Vector alpha = (y_ - p.A.transpose() * v) / sn2;  // N
  const Vector Palpha = sn * LT.solve(p.A * alpha);       // M
  const Matrix PAt = sn * LT.solve(p.AAt);                // M x M
  const Matrix BinvA = p.LB.solve(p.A);                   // M x N
  const Matrix Wmn = Palpha * alpha.transpose() + (PAt * BinvA) / sn2;
  const Matrix Wmm = -0.5 * Palpha * Palpha.transpose() - 0.5 * (PAt * p.LB.solve(PAt.transpose())) / sn2;
  const Matrix Emn = Wmn.cwiseProduct(p.Kmn), Emm = Wmm.cwiseProduct(p.Kmm);
  const Eigen::ArrayXd inv_l2 = (-2.0 * hyper.log_lengthscale.array()).exp();
  gradient->resize(theta.size());
  const Eigen::Index D = X_.cols();
  gradient->head(D) = (inv_l2 * (weighted_squared_differences(Emn, Z_, X_) + weighted_squared_differences(Emm, Z_, Z_)).array())
                          .matrix();
  (*gradient)(D) = 2.0 * Emn.sum() + 2.0 * Emm.sum() - N * sf2 / sn2;
  // Explicit in sn^2 (Q fixed): 1/2 (|alpha|^2 - tr (Q + sn^2 I)^-1) + tr(K_nn - Q) / (2 sn^4),
  // tr (Q + sn^2 I)^-1 = (N - M + tr B^-1) / sn^2, tr Q = sn^2 tr(A A^T).
  const double trace_Binv = p.LB.solve(Matrix::Identity(Z_.rows(), Z_.rows())).trace();
  const double dF_dsn2 = 0.5 * (alpha.squaredNorm() - (N - M + trace_Binv) / sn2) +
                         (N * sf2 - sn2 * p.AAt.trace()) / (2 * sn2 * sn2);
  (*gradient)(D + 1) = 2.0 * sn2 * dF_dsn2;
  *gradient = -*gradient;
  return -p.bound;
}

GaussianProcess make_sparse_gp(const Matrix& X, const Vector& y, const Matrix& Z, const Hyperparameters& hyper) {
  require(X.rows() == y.size() && X.rows() > 0 && Z.rows() > 0 && Z.cols() == X.cols() &&
              hyper.log_lengthscale.size() == X.cols(),
          ErrorCode::bad_argument, "sparse GP: inputs, targets, inducing inputs and lengthscales do not fit together");
  const auto p = vfe_parts(X, y, Z, hyper);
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
