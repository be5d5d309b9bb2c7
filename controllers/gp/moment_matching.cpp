#include "controllers/gp/moment_matching.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <utility>
#include <vector>

#include "components/error.hpp"
#include "controllers/gp/kernels/kernels.hpp"

namespace gpmpc::gp {

namespace {

/// The inverse and log-determinant of a small SPD matrix (D x D, D the GP's inputs), in
/// plain loops: Cholesky A = L L^T, then L^-1 by substitution, then A^-1 = L^-T L^-1.
/// At these sizes Eigen's dynamic-size factorisation and solves cost more in calls and
/// allocations than in arithmetic (the D x D algebra was half of a 25-point step).
/// A, inverse, L and W are D x D column-major, inv_diagonal D; N is D when it is known
/// at compile time (the loops then unroll, on local storage), 0 otherwise. False when A
/// is not positive definite.
template <int N>
bool spd_inverse_sized(const double* A, Eigen::Index size, double* inverse, double& log_det, double* L, double* W,
                       double* inv_diagonal) {
  const Eigen::Index D = N > 0 ? N : size;
  const auto at = [D](Eigen::Index i, Eigen::Index j) { return i + j * D; };
  // log |A| = sum log pivot, as the log of their product (one log, not D; the product
  // is folded into the sum before it could leave the range of a double).
  log_det = 0;
  double pivots = 1;
  // The reciprocals of L's diagonal: one division per row, not one per entry (the
  // divisions' latency was most of this function).
  for (Eigen::Index j = 0; j < D; ++j) {
    double diagonal = A[at(j, j)];
    for (Eigen::Index k = 0; k < j; ++k) diagonal -= L[at(j, k)] * L[at(j, k)];
    if (!(diagonal > 0)) return false;  // also NaN
    const double root = std::sqrt(diagonal);
    L[at(j, j)] = root;
    inv_diagonal[j] = 1.0 / root;
    pivots *= diagonal;
    if (pivots > 1e150 || pivots < 1e-150) {
      log_det += std::log(pivots);
      pivots = 1;
    }
    for (Eigen::Index i = j + 1; i < D; ++i) {
      double v = A[at(i, j)];
      for (Eigen::Index k = 0; k < j; ++k) v -= L[at(i, k)] * L[at(j, k)];
      L[at(i, j)] = v * inv_diagonal[j];
    }
  }
  log_det += std::log(pivots);
  // W = L^-1, lower triangular, by forward substitution on L W = I, column by column.
  for (Eigen::Index j = 0; j < D; ++j) {
    W[at(j, j)] = inv_diagonal[j];
    for (Eigen::Index i = j + 1; i < D; ++i) {
      double v = 0;
      for (Eigen::Index k = j; k < i; ++k) v -= L[at(i, k)] * W[at(k, j)];
      W[at(i, j)] = v * inv_diagonal[i];
    }
  }
  for (Eigen::Index j = 0; j < D; ++j) {
    for (Eigen::Index i = j; i < D; ++i) {
      double v = 0;
      for (Eigen::Index k = i; k < D; ++k) v += W[at(k, i)] * W[at(k, j)];
      inverse[at(i, j)] = v;
      inverse[at(j, i)] = v;
    }
  }
  return true;
}

/// f.template operator()<D>() when 1 <= D <= N, so that D is known at compile time
/// there, and f.template operator()<0>() for any other D.
template <int N, typename F>
decltype(auto) with_fixed_size(Eigen::Index D, F&& f) {
  if constexpr (N == 0) {
    return f.template operator()<0>();
  } else {
    if (D == N) return f.template operator()<N>();
    return with_fixed_size<N - 1>(D, std::forward<F>(f));
  }
}
constexpr int kFixedSizes = 12;  ///< inputs up to this many get unrolled D x D loops

/// spd_inverse_sized on local storage for D up to kFixedSizes, and on storage kept per
/// thread for any other D. Only the lower triangles of L and W are read.
bool spd_inverse(const Matrix& A, Matrix& inverse, double& log_det) {
  const Eigen::Index D = A.rows();
  inverse.resize(D, D);
  return with_fixed_size<kFixedSizes>(D, [&]<int N>() {
    if constexpr (N == 0) {
      thread_local std::vector<double> storage;
      const auto d = static_cast<std::size_t>(D);
      storage.resize(2 * d * d + d);
      return spd_inverse_sized<0>(A.data(), D, inverse.data(), log_det, storage.data(), storage.data() + d * d,
                                  storage.data() + 2 * d * d);
    } else {
      double L[N * N], W[N * N], inv_diagonal[N];
      return spd_inverse_sized<N>(A.data(), D, inverse.data(), log_det, L, W, inv_diagonal);
    }
  });
}

/// The per-target terms of exact moment matching at x ~ N(mu, Sigma), shared by the
/// forward step and its reverse pass. nu = X - 1 mu^T.
struct TargetTerms {
  Eigen::ArrayXd inv_lambda;  ///< 1 / l^2
  Matrix scaled;              ///< nu Lambda^-1
  Matrix P_inv;               ///< (Sigma + Lambda)^-1
  Matrix V;                   ///< nu (Sigma + Lambda)^-1
  Vector q;                   ///< q_i = E[k(x_i, x)]
  Vector w;                   ///< beta o q: the mean is its sum
  /// With R_self = Sigma Lambda^-1 + I and T_self = R_self^-1 Sigma = Lambda (Sigma +
  /// Lambda)^-1 Sigma: log k_i - log q_i = 1/2 log|R_self| - s_i, s_i = 1/2 a_i^T T_self a_i
  /// (a_i the rows of `scaled`), which centres a pair's exponent.
  Vector s;
  double log_det_self = 0;
  Matrix S_plus_L, T_self;  ///< scratch, reused from call to call
};

/// The inputs that exact moment matching integrates over. An input whose row and column
/// of Sigma are zero (a deterministic control, say) is fixed at its mean: its factor
/// exp(-1/2 nu_id^2 / l_d^2) of every kernel value is the same in k, q and Q, so the
/// formulas hold over the other r inputs with q scaled by it, and the pair kernels' D x D
/// and n x n x D work shrinks to r. All inputs when Sigma has no zero row.
struct Subspace {
  std::vector<Eigen::Index> kept;   ///< the r inputs integrated over
  std::vector<Eigen::Index> fixed;  ///< the D - r fixed ones
  Matrix nu;                        ///< n x r
  Matrix Sigma;                     ///< r x r
  Matrix nu_fixed;                  ///< n x (D - r)
};

Subspace full_space(Matrix nu, const Matrix& Sigma) {
  Subspace s;
  for (Eigen::Index d = 0; d < nu.cols(); ++d) s.kept.push_back(d);
  s.nu = std::move(nu);
  s.Sigma = Sigma;
  return s;
}

Subspace stochastic_space(Matrix nu, const Matrix& Sigma) {
  const Eigen::Index D = Sigma.rows();
  std::vector<Eigen::Index> kept, fixed;
  for (Eigen::Index d = 0; d < D; ++d) {
    const bool zero = (Sigma.row(d).array() == 0).all() && (Sigma.col(d).array() == 0).all();
    (zero ? fixed : kept).push_back(d);
  }
  if (fixed.empty() || kept.empty()) return full_space(std::move(nu), Sigma);
  Subspace s;
  s.kept = std::move(kept);
  s.fixed = std::move(fixed);
  s.nu = nu(Eigen::all, s.kept);
  s.Sigma = Sigma(s.kept, s.kept);
  s.nu_fixed = nu(Eigen::all, s.fixed);
  return s;
}

/// out = M N and c_i = m_i^T N m_i (the rows of M), M n x D, N D x D, in the dispatched
/// kernel: the n x D x D products of the target terms. out may be null.
void quadratic_forms(const Matrix& M, const Matrix& N, Matrix* out, Vector& c) {
  const Eigen::Index n = M.rows(), D = M.cols();
  thread_local Vector work;
  work.resize(kernels::quadratic_form_work_size(n, D));
  c.resize(n);
  if (out != nullptr) out->resize(n, D);
  kernels::QuadraticFormArgs args;
  args.n = n;
  args.d = D;
  args.M = M.data();
  args.T = N.data();
  args.out = out != nullptr ? out->data() : nullptr;
  args.c = c.data();
  args.work = work.data();
  kernels::active().quadratic_forms(args);
}

/// The target's terms into t, whose storage is reused from call to call (the
/// allocations of temporaries cost more than the arithmetic at these sizes).
void target_terms(const GaussianProcess& gp, const Subspace& space, TargetTerms& t) {
  const Matrix& nu = space.nu;
  const Matrix& Sigma = space.Sigma;
  const Eigen::Index r = nu.cols();
  const Eigen::ArrayXd& log_l = gp.hyperparameters().log_lengthscale.array();
  t.inv_lambda = (-2.0 * log_l(space.kept)).exp();
  t.scaled = nu.array().rowwise() * t.inv_lambda.transpose();
  // q_i = sf^2 |Sigma Lambda^-1 + I|^-1/2 exp(-1/2 nu_i^T (Sigma + Lambda)^-1 nu_i)
  t.S_plus_L = Sigma;
  t.S_plus_L.diagonal().array() += t.inv_lambda.inverse();
  double log_det_P = 0;
  require(spd_inverse(t.S_plus_L, t.P_inv, log_det_P), ErrorCode::bad_argument,
          "moment_match: Sigma + Lambda is not positive definite (is Sigma a covariance?)");
  quadratic_forms(nu, t.P_inv, &t.V, t.q);  // q: nu_i^T (Sigma + Lambda)^-1 nu_i for now
  // log |Sigma Lambda^-1 + I| = log |Sigma + Lambda| - log |Lambda|, log |Lambda| = 2 sum log l
  t.log_det_self = log_det_P - 2.0 * log_l(space.kept).sum();
  t.q.array() = std::log(gp.hyperparameters().signal_variance()) - 0.5 * t.log_det_self - 0.5 * t.q.array();
  for (std::size_t f = 0; f < space.fixed.size(); ++f) {
    const double inv_fixed = std::exp(-2.0 * log_l(space.fixed[f]));
    t.q.array() -= 0.5 * inv_fixed * space.nu_fixed.col(static_cast<Eigen::Index>(f)).array().square();
  }
  t.q.array() = t.q.array().exp();
  t.w = gp.beta().cwiseProduct(t.q);
  t.T_self.resize(r, r);
  for (Eigen::Index j = 0; j < r; ++j) {
    for (Eigen::Index i = 0; i < r; ++i) t.T_self(i, j) = t.P_inv.row(i).dot(Sigma.col(j)) / t.inv_lambda(i);
  }
  for (Eigen::Index j = 0; j < r; ++j) {
    for (Eigen::Index i = 0; i < j; ++i) t.T_self(i, j) = t.T_self(j, i) = 0.5 * (t.T_self(i, j) + t.T_self(j, i));
  }
  quadratic_forms(t.scaled, t.T_self, nullptr, t.s);
  t.s *= 0.5;
}

/// The D x D part of pair (a, b), with Delta = Lambda_a^-1 + Lambda_b^-1 (diagonal) and
/// R = Sigma Delta + I. R is not symmetric, but R = Delta^-1/2 C Delta^1/2 with the SPD
/// C = Delta^1/2 Sigma Delta^1/2 + I (all eigenvalues >= 1), so one Cholesky factor
/// serves: |R| = |C|, T = R^-1 Sigma = Delta^-1/2 C^-1 (Delta^1/2 Sigma Delta^1/2)
/// Delta^-1/2 (the product, not Delta^-1 - Delta^-1/2 C^-1 Delta^-1/2, which would cancel
/// at a small Sigma), and R^-T = Delta^1/2 C^-1 Delta^-1/2.
struct PairTerms {
  Vector root;   ///< Delta^1/2
  Matrix C_inv;  ///< C^-1
  Matrix T;
  double c0 = 0;
  Matrix S, C;  ///< scratch: Delta^1/2 Sigma Delta^1/2 and C
};

/// The pair's terms into p, whose storage is reused from pair to pair (at these sizes
/// the allocations of temporaries cost more than the D x D arithmetic), in plain loops.
void pair_terms(const TargetTerms& ta, const TargetTerms& tb, const Matrix& Sigma, PairTerms& p) {
  const Eigen::Index D = Sigma.rows();
  p.root = (ta.inv_lambda + tb.inv_lambda).sqrt().matrix();
  p.S.resize(D, D);
  for (Eigen::Index j = 0; j < D; ++j) {
    for (Eigen::Index i = 0; i < D; ++i) p.S(i, j) = p.root(i) * Sigma(i, j) * p.root(j);
  }
  p.C = p.S;
  p.C.diagonal().array() += 1.0;
  double log_det_C = 0;
  require(spd_inverse(p.C, p.C_inv, log_det_C), ErrorCode::bad_argument,
          "moment_match: Sigma (Lambda_a^-1 + Lambda_b^-1) + I is not positive definite (is Sigma a "
          "covariance?)");
  // T = Delta^-1/2 C^-1 S Delta^-1/2, symmetrised (it is symmetric in exact arithmetic).
  p.T.resize(D, D);
  with_fixed_size<kFixedSizes>(D, [&]<int N>() {
    const Eigen::Index d = N > 0 ? N : D;
    const double *C_inv = p.C_inv.data(), *S = p.S.data(), *root = p.root.data();
    double* const T = p.T.data();
    for (Eigen::Index j = 0; j < d; ++j) {
      for (Eigen::Index i = 0; i < d; ++i) {
        double v = 0;
        for (Eigen::Index k = 0; k < d; ++k) v += C_inv[i + k * d] * S[k + j * d];
        T[i + j * d] = v / (root[i] * root[j]);
      }
    }
    for (Eigen::Index j = 0; j < d; ++j) {
      for (Eigen::Index i = 0; i < j; ++i) T[i + j * d] = T[j + i * d] = 0.5 * (T[i + j * d] + T[j + i * d]);
    }
  });
  // Delta_ij = log Q_ij - log q_a,i - log q_b,j: -1/2 log|R| + 1/2 (a_i + b_j)^T T (a_i + b_j)
  // + 1/2 log|R_a| - s_a,i + the same for b.
  p.c0 = 0.5 * (ta.log_det_self + tb.log_det_self - log_det_C);
}

/// A pair's share of the input adjoint, added to mu_bar and Sigma_bar, from what its
/// reverse kernel made (at the pair's adjoint): m = A^T row + B^T col (D), Z (D x D,
/// symmetric) and G_sum. With R^-T = Delta^1/2 C^-1 Delta^-1/2 (root = Delta^1/2, C^-1
/// D x D, the identity on a fixed input's row and column):
///   mu_bar += R^-T m,
///   Sigma_bar += 1/2 R^-T Z R^-1 - 1/2 G_sum R^-T Delta
///              = 1/2 Delta^1/2 C^-1 (W C^-1 - G_sum I) Delta^1/2,  W = Delta^-1/2 Z Delta^-1/2,
/// in coefficient loops on local storage (at these sizes a product's temporaries and
/// packing cost more than its arithmetic). Sigma_bar is not symmetrised.
void add_pair_input_adjoint(const Vector& root, const Matrix& C_inv, const Vector& m, const Matrix& Z, double G_sum,
                            Vector& mu_bar, Matrix& Sigma_bar) {
  const Eigen::Index D = root.size();
  with_fixed_size<kFixedSizes>(D, [&]<int N>() {
    const Eigen::Index d = N > 0 ? N : D;
    thread_local std::vector<double> dynamic;
    double local[N > 0 ? 3 * N * N + N : 1];
    double* work = local;
    if constexpr (N == 0) {
      dynamic.resize(static_cast<std::size_t>(3 * d * d + d));
      work = dynamic.data();
    }
    double *const inv_root = work, *const W = work + d, *const X = W + d * d, *const Y = X + d * d;
    const double *const r = root.data(), *const Ci = C_inv.data(), *const z = Z.data();
    for (Eigen::Index i = 0; i < d; ++i) inv_root[i] = 1.0 / r[i];
    for (Eigen::Index i = 0; i < d; ++i) {
      double v = 0;
      for (Eigen::Index k = 0; k < d; ++k) v += Ci[i + k * d] * (m[k] * inv_root[k]);
      mu_bar[i] += r[i] * v;
    }
    for (Eigen::Index j = 0; j < d; ++j) {
      for (Eigen::Index i = 0; i < d; ++i) W[i + j * d] = z[i + j * d] * (inv_root[i] * inv_root[j]);
    }
    for (Eigen::Index j = 0; j < d; ++j) {
      for (Eigen::Index i = 0; i < d; ++i) {
        double v = 0;
        for (Eigen::Index k = 0; k < d; ++k) v += W[i + k * d] * Ci[k + j * d];
        X[i + j * d] = v;
      }
      X[j + j * d] -= G_sum;
    }
    for (Eigen::Index j = 0; j < d; ++j) {
      for (Eigen::Index i = 0; i < d; ++i) {
        double v = 0;
        for (Eigen::Index k = 0; k < d; ++k) v += Ci[i + k * d] * X[k + j * d];
        Y[i + j * d] = v;
      }
    }
    for (Eigen::Index j = 0; j < d; ++j) {
      for (Eigen::Index i = 0; i < d; ++i) Sigma_bar(i, j) += 0.5 * r[i] * Y[i + j * d] * r[j];
    }
  });
}

/// Zero outside the leading `size` rows and columns (size < 0: all kept).
void keep_leading_block(Matrix& M, Eigen::Index size) {
  if (size < 0 || size >= M.rows()) return;
  M.bottomRows(M.rows() - size).setZero();
  M.rightCols(M.cols() - size).setZero();
}

kernels::PairArgs pair_args(const TargetTerms& ta, const TargetTerms& tb, const PairTerms& p,
                            const GaussianProcess& gpa, const GaussianProcess& gpb, bool diagonal) {
  kernels::PairArgs args;
  args.n = ta.scaled.rows();
  args.d = ta.scaled.cols();
  args.A = ta.scaled.data();
  args.B = diagonal ? ta.scaled.data() : tb.scaled.data();
  args.T = p.T.data();
  args.s_a = ta.s.data();
  args.s_b = diagonal ? ta.s.data() : tb.s.data();
  args.c0 = p.c0;
  args.q_a = ta.q.data();
  args.q_b = diagonal ? ta.q.data() : tb.q.data();
  args.beta_a = gpa.beta().data();
  args.beta_b = gpb.beta().data();
  args.K_inv = diagonal ? gpa.inverse_kernel().data() : nullptr;
  return args;
}

/// The reverse kernel's arguments for `pair` at adjoint s_bar, its products over the
/// columns of PA and PB (n x pd each; the same matrix for a diagonal pair), its outputs
/// into row, col (n), Z (pd x pd) and G_sum.
kernels::PairVjpArgs reverse_args(const kernels::PairArgs& pair, const Matrix& PA, const Matrix& PB, double s_bar,
                                  Vector& row, Vector& col, Matrix& Z, double& G_sum) {
  kernels::PairVjpArgs v;
  v.pair = pair;
  v.product_A = PA.data();
  v.product_B = PB.data();
  v.product_d = PA.cols();
  v.s_bar = s_bar;
  v.row = row.data();
  v.col = col.data();
  v.G_sum = &G_sum;
  v.Z = Z.data();
  return v;
}

/// The pair loop's share of moment_match_vjp, made in moment_match's forward step
/// (Linearisation's exact-mode terms): each pair's reverse kernel runs there with a unit
/// adjoint and returns the forward sums too, from the same exponentials, bit for bit
/// moment_match's. The exponent is over the r inputs Sigma covers (the forward step's
/// subspace), the products over those and the fixed inputs whose Sigma adjoint is
/// wanted (moment_match_vjp's `product`); with R = Sigma Delta + I the identity on a
/// fixed input, R^-T is that block's solve and the identity elsewhere.
class PairKeeper {
 public:
  PairKeeper(std::span<const GaussianProcess> gps, const Subspace& space, const Matrix& nu, const Matrix& Sigma,
             Linearisation& keep)
      : space_(space), keep_(keep), n_(nu.rows()), D_(nu.cols()), r_(space.Sigma.rows()) {
    const auto E = gps.size();
    keep_.mu.resize(0);  // not usable until moment_match completes
    keep_.Sigma = Sigma;
    // Each pair's terms are made or marked not kept (pair_mu empty) by the pair loop;
    // their storage is reused from a step before.
    keep_.pair_mu.resize(E * (E + 1) / 2);
    keep_.pair_Sigma.resize(E * (E + 1) / 2);
    product_ = space.kept;
    for (const auto f : space.fixed) {
      if (keep_.sigma_inputs < 0 || f < keep_.sigma_inputs) product_.push_back(f);
    }
    inv_lambda_.resize(E);
    scaled_.resize(E);
    product_inputs_.resize(E);
    for (std::size_t a = 0; a < E; ++a) {
      inv_lambda_[a] = (-2.0 * gps[a].hyperparameters().log_lengthscale.array()).exp();
      scaled_[a] = nu.array().rowwise() * inv_lambda_[a].transpose();
      product_inputs_[a] = scaled_[a](Eigen::all, product_);
    }
  }

  [[nodiscard]] Eigen::Index work_size() const {
    return kernels::pair_vjp_work_size(n_, r_, static_cast<Eigen::Index>(product_.size()));
  }

  /// A pair whose terms are not kept.
  void skip(Eigen::Index a, Eigen::Index b) {
    keep_.pair_mu[static_cast<std::size_t>(a * (a + 1) / 2 + b)].resize(0);
  }

  /// The pair's forward sums, its unit reverse terms kept; `p`: its terms over the subspace.
  kernels::PairResult pair(Eigen::Index a, Eigen::Index b, const kernels::PairArgs& args, const PairTerms& p) {
    const auto ua = static_cast<std::size_t>(a), ub = static_cast<std::size_t>(b);
    const auto pd = static_cast<Eigen::Index>(product_.size());
    row_.resize(n_);
    col_.resize(n_);
    Zp_.resize(pd, pd);
    double G_sum = 0;
    auto v = reverse_args(args, product_inputs_[ua], product_inputs_[a == b ? ua : ub], 1.0, row_, col_, Zp_,
                          G_sum);
    kernels::PairResult forward;
    v.forward = &forward;
    kernels::active().moment_pair_vjp(v);
    // Over every input: a fixed input's C^-1 is the identity, its Delta^1/2 from the
    // lengthscales alone (R = Sigma Delta + I is the identity there).
    const Vector* root = &p.root;
    const Matrix* C_inv = &p.C_inv;
    if (!space_.fixed.empty()) {
      root_ = (inv_lambda_[ua] + inv_lambda_[ub]).sqrt().matrix();
      C_inv_.setIdentity(D_, D_);
      C_inv_(space_.kept, space_.kept) = p.C_inv;
      root = &root_;
      C_inv = &C_inv_;
    }
    m_.noalias() = scaled_[ua].transpose() * row_;
    m_.noalias() += scaled_[ub].transpose() * col_;
    Z_.setZero(D_, D_);
    Z_(product_, product_) = Zp_;
    const std::size_t index = ua * (ua + 1) / 2 + ub;
    keep_.pair_mu[index].setZero(D_);
    keep_.pair_Sigma[index].setZero(D_, D_);
    add_pair_input_adjoint(*root, *C_inv, m_, Z_, G_sum, keep_.pair_mu[index], keep_.pair_Sigma[index]);
    return forward;
  }

 private:
  const Subspace& space_;
  Linearisation& keep_;
  Eigen::Index n_, D_, r_;
  std::vector<Eigen::Index> product_;
  std::vector<Eigen::ArrayXd> inv_lambda_;
  std::vector<Matrix> scaled_, product_inputs_;  ///< per target: nu Lambda^-1 (n x D), its product columns
  Vector row_, col_, m_, root_;
  Matrix Zp_, Z_, C_inv_;
};

}  // namespace

GaussianPrediction moment_match(std::span<const GaussianProcess> gps, const Vector& mu,
                                const Matrix& Sigma, bool with_noise, Linearisation* keep) {
  const auto E = static_cast<Eigen::Index>(gps.size());
  require(E > 0, ErrorCode::bad_argument, "moment_match: no GP");
  const Matrix& X = gps[0].inputs();
  const Eigen::Index n = X.rows(), D = X.cols();
  require(mu.size() == D && Sigma.rows() == D && Sigma.cols() == D, ErrorCode::bad_argument,
          "moment_match: the input mean and covariance must have " + std::to_string(D) + " entries per side");

  GaussianPrediction out;
  out.mean.resize(E);
  out.covariance.resize(E, E);
  out.input_output_covariance.resize(D, E);

  const Matrix nu = X.rowwise() - mu.transpose();  // nu_i = x_i - mu
  const Subspace space = stochastic_space(nu, Sigma);
  const Eigen::Index r = space.Sigma.rows();
  thread_local std::vector<TargetTerms> terms;  // storage kept between calls (per thread)
  if (terms.size() < static_cast<std::size_t>(E)) terms.resize(static_cast<std::size_t>(E));
  out.input_output_covariance.setZero();  // a fixed input does not covary
  for (Eigen::Index a = 0; a < E; ++a) {
    auto& t = terms[static_cast<std::size_t>(a)];
    target_terms(gps[static_cast<std::size_t>(a)], space, t);
    out.mean(a) = t.w.sum();
    // Cov[x, f_a] = Sigma (Sigma + Lambda)^-1 sum_i beta_i q_i nu_i
    const Vector cross = space.Sigma * (t.V.transpose() * t.w);
    for (Eigen::Index k = 0; k < r; ++k) {
      out.input_output_covariance(space.kept[static_cast<std::size_t>(k)], a) = cross(k);
    }
  }

  // The pair kernel's buffer, kept between calls (per thread). The forward kernel needs
  // no n x n matrix.
  thread_local Matrix work;
  thread_local PairTerms p;
  std::optional<PairKeeper> keeper;
  if (keep != nullptr) keeper.emplace(gps, space, nu, Sigma, *keep);
  work.resize(keeper ? keeper->work_size() : kernels::pair_work_size(n, r), 1);
  const auto& kernel = kernels::active();
  for (Eigen::Index a = 0; a < E; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    for (Eigen::Index b = 0; b <= a; ++b) {
      const auto ub = static_cast<std::size_t>(b);
      const auto& gpa = gps[ua];
      pair_terms(terms[ua], terms[ub], space.Sigma, p);
      auto args = pair_args(terms[ua], terms[ub], p, gpa, gps[ub], a == b);
      args.work = work.data();
      const bool kept_here = keeper && (a == b || !keep->diagonal_pairs_only);
      if (keeper && !kept_here) keeper->skip(a, b);
      const auto pair = kept_here ? keeper->pair(a, b, args, p) : kernel.moment_pair(args);
      // Cov[f_a, f_b] = beta_a^T (Q - q_a q_b^T) beta_b, without the cancellation of
      // E[f_a f_b] - E[f_a] E[f_b].
      double cov = pair.quadratic;
      if (a == b) {
        // E_x[var f_a(x)] = sf^2 - tr(K^-1 Q) = sf^2 - q^T K^-1 q - tr(K^-1 (Q - q q^T)),
        // q^T K^-1 q through the Cholesky factor as in the deterministic variance.
        cov += gpa.hyperparameters().signal_variance() - gpa.inverse_quadratic(terms[ua].q) - pair.trace;
        if (with_noise) cov += gpa.hyperparameters().noise_variance();
      }
      out.covariance(a, b) = cov;
      out.covariance(b, a) = cov;
    }
  }
  if (keep != nullptr) keep->mu = mu;  // complete: moment_match_vjp may use it
  return out;
}

InputAdjoint moment_match_vjp(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma,
                              const PredictionAdjoint& adjoint, Eigen::Index sigma_inputs,
                              const Linearisation* kept) {
  const auto E = static_cast<Eigen::Index>(gps.size());
  const Matrix& X = gps[0].inputs();
  const Eigen::Index n = X.rows(), D = X.cols();
  require(mu.size() == D && Sigma.rows() == D && Sigma.cols() == D && adjoint.mean.size() == E &&
              adjoint.covariance.rows() == E && adjoint.covariance.cols() == E &&
              adjoint.input_output_covariance.rows() == D && adjoint.input_output_covariance.cols() == E,
          ErrorCode::bad_argument, "moment_match_vjp: sizes do not match the model");
  InputAdjoint out{Vector::Zero(D), Matrix::Zero(D, D)};
  // Over all D inputs: the adjoint of Sigma is wanted on the rows a deterministic input
  // has zero, too.
  const Subspace space = full_space(X.rowwise() - mu.transpose(), Sigma);
  const Matrix& nu = space.nu;  // x_i - mu; d nu_i = -d mu

  // Forward pass of the means, kept for the backward passes.
  thread_local std::vector<TargetTerms> targets;  // storage kept between calls (per thread)
  if (targets.size() < static_cast<std::size_t>(E)) targets.resize(static_cast<std::size_t>(E));
  Vector mean(E);
  for (Eigen::Index a = 0; a < E; ++a) {
    target_terms(gps[static_cast<std::size_t>(a)], space, targets[static_cast<std::size_t>(a)]);
    mean(a) = targets[static_cast<std::size_t>(a)].w.sum();
  }

  // Cov = E[f f^T] - mean mean^T: its adjoint reaches the means as well.
  const Matrix S_bar = adjoint.covariance + adjoint.covariance.transpose();
  const Vector mean_bar = adjoint.mean - S_bar * mean;

  // Backward through the means and the cross-covariances, target by target.
  for (Eigen::Index a = 0; a < E; ++a) {
    const auto& t = targets[static_cast<std::size_t>(a)];
    const Matrix& Pi = t.P_inv;  // a term of the Sigma-gradient itself
    // C_a = Sigma P^-1 g, g = nu^T w: dC = Lambda P^-1 dSigma h + Sigma P^-1 dg, h = P^-1 g.
    const Vector g = nu.transpose() * t.w;
    const Vector h = Pi * g;
    const Vector C_bar = adjoint.input_output_covariance.col(a);
    out.Sigma += (Pi * (t.inv_lambda.inverse().matrix().cwiseProduct(C_bar))) * h.transpose();
    const Vector g_bar = Pi * (Sigma * C_bar);
    out.mu -= t.w.sum() * g_bar;  // through d nu in g
    // w-bar, then w_i = beta_i q_i with d log q_i = V_i dmu + 1/2 tr((V_i^T V_i - P^-1) dSigma).
    const Vector ww = (Vector::Constant(n, mean_bar(a)) + nu * g_bar).cwiseProduct(t.w);
    out.mu += t.V.transpose() * ww;
    out.Sigma -= (0.5 * ww.sum()) * Pi;
    // V^T diag(ww) V, on the leading block alone when only that is wanted.
    const Eigen::Index k = sigma_inputs >= 0 && sigma_inputs < D ? sigma_inputs : D;
    const auto Vk = t.V.leftCols(k);
    out.Sigma.topLeftCorner(k, k).noalias() += 0.5 * (Vk.transpose() * ww.asDiagonal()).lazyProduct(Vk);
  }

  // Backward through E_ab = beta_a^T Q beta_b (- tr(K^-1 Q) when a = b), pair by pair.
  // From the forward step's kept pair terms, when made at this input for this block:
  // each is the pair's share at a unit adjoint, and the share is linear in it. A pair
  // with a non-zero adjoint and no kept terms is formed here.
  const auto block = [D](Eigen::Index k) { return k < 0 || k >= D ? Eigen::Index{-1} : k; };
  const auto pairs = static_cast<std::size_t>(E * (E + 1) / 2);
  const bool reuse = kept != nullptr && kept->mu.size() == D && kept->mu == mu && kept->Sigma.rows() == D &&
                     kept->Sigma.cols() == D && kept->Sigma == Sigma &&
                     block(kept->sigma_inputs) == block(sigma_inputs) && kept->pair_mu.size() == pairs &&
                     kept->pair_Sigma.size() == pairs;
  auto pair_adjoint = [&](Eigen::Index a, Eigen::Index b) { return a == b ? adjoint.covariance(a, a) : S_bar(a, b); };
  auto kept_pair = [&](Eigen::Index a, Eigen::Index b) {
    return reuse && kept->pair_mu[static_cast<std::size_t>(a * (a + 1) / 2 + b)].size() == D;
  };
  bool formed_here = false;
  for (Eigen::Index a = 0; a < E; ++a) {
    for (Eigen::Index b = 0; b <= a; ++b) {
      const double s_bar = pair_adjoint(a, b);
      if (s_bar == 0) continue;
      if (!kept_pair(a, b)) {
        formed_here = true;
        continue;
      }
      const auto index = static_cast<std::size_t>(a * (a + 1) / 2 + b);
      out.mu += s_bar * kept->pair_mu[index];
      out.Sigma += s_bar * kept->pair_Sigma[index];
    }
  }
  if (!formed_here) {
    out.Sigma = 0.5 * (out.Sigma + out.Sigma.transpose()).eval();
    keep_leading_block(out.Sigma, sigma_inputs);
    return out;
  }
  // The others here: the n x n part (the adjoint G of the exponent, a few columns at a
  // time, its row and column sums and A^T G B) in the dispatched kernel, the D x D
  // algebra in add_pair_input_adjoint, as PairKeeper does. The buffers are kept
  // between calls (per thread): no allocation per pair.
  //
  // The kernel forms the exponent over the inputs Sigma covers only (moment_match's
  // stochastic subspace): T's rows and columns of a deterministic input are exactly zero
  // (Sigma's are), so their terms of the exponent vanish. The products A^T G B and Z
  // run over the inputs whose Sigma adjoint is wanted and those Sigma couples them to:
  // R = Sigma Delta + I is the identity on a deterministic input, so the adjoint's
  // block on the leading sigma_inputs reads Z only on those and the covered ones.
  std::vector<Eigen::Index> covered, product;
  for (Eigen::Index d = 0; d < D; ++d) {
    const bool zero = (Sigma.row(d).array() == 0).all() && (Sigma.col(d).array() == 0).all();
    if (!zero) covered.push_back(d);
    if (!zero || sigma_inputs < 0 || d < sigma_inputs) product.push_back(d);
  }
  if (covered.empty()) {  // Sigma = 0: the exponents are all 0; over every input, as moment_match
    for (Eigen::Index d = 0; d < D; ++d) covered.push_back(d);
  }
  const auto r = static_cast<Eigen::Index>(covered.size()), pd = static_cast<Eigen::Index>(product.size());
  const bool exponent_all = r == D, product_all = pd == D;
  thread_local std::vector<Matrix> exponent_inputs, product_inputs;  // per target, n x r and n x pd
  if (exponent_inputs.size() < static_cast<std::size_t>(E)) {
    exponent_inputs.resize(static_cast<std::size_t>(E));
    product_inputs.resize(static_cast<std::size_t>(E));
  }
  for (Eigen::Index a = 0; a < E; ++a) {
    const auto& t = targets[static_cast<std::size_t>(a)];
    if (!exponent_all) exponent_inputs[static_cast<std::size_t>(a)] = t.scaled(Eigen::all, covered);
    if (!product_all) product_inputs[static_cast<std::size_t>(a)] = t.scaled(Eigen::all, product);
  }
  auto exponent_of = [&](Eigen::Index a) -> const Matrix& {
    return exponent_all ? targets[static_cast<std::size_t>(a)].scaled : exponent_inputs[static_cast<std::size_t>(a)];
  };
  auto product_of = [&](Eigen::Index a) -> const Matrix& {
    return product_all ? targets[static_cast<std::size_t>(a)].scaled : product_inputs[static_cast<std::size_t>(a)];
  };
  thread_local Matrix work;
  work.resize(kernels::pair_vjp_work_size(n, r, pd), 1);
  Vector row(n), col(n), m(D);
  Matrix Zp(pd, pd), Z = Matrix::Zero(D, D), T_covered(r, r);
  const auto& kernel = kernels::active();
  thread_local PairTerms p;
  for (Eigen::Index a = 0; a < E; ++a) {
    for (Eigen::Index b = 0; b <= a; ++b) {
      const double s_bar = pair_adjoint(a, b);
      if (s_bar == 0 || kept_pair(a, b)) continue;
      const auto& ta = targets[static_cast<std::size_t>(a)];
      const auto& tb = targets[static_cast<std::size_t>(b)];
      pair_terms(ta, tb, Sigma, p);
      double G_sum = 0;
      auto v = reverse_args(
          pair_args(ta, tb, p, gps[static_cast<std::size_t>(a)], gps[static_cast<std::size_t>(b)], a == b),
          product_of(a), product_of(a == b ? a : b), s_bar, row, col, Zp, G_sum);
      if (!exponent_all) {
        T_covered = p.T(covered, covered);
        v.pair.d = r;
        v.pair.A = exponent_of(a).data();
        v.pair.B = a == b ? v.pair.A : exponent_of(b).data();
        v.pair.T = T_covered.data();
      }
      v.pair.work = work.data();
      kernel.moment_pair_vjp(v);
      // With M_ij = log Q_ij = log k_a,i + log k_b,j - 1/2 log|R| + 1/2 z_ij^T T z_ij:
      // d M_ij / d mu = R^-T z_ij, with z_ij = a_i + b_j: summed with G, R^-T m,
      // m = A^T row + B^T col.
      m.noalias() = ta.scaled.transpose() * row;
      m.noalias() += tb.scaled.transpose() * col;
      // d M_ij / d Sigma = 1/2 R^-T z z^T R^-1 - 1/2 R^-T Delta (dT = R^-1 dSigma R^-T);
      // summed with G, z z^T gives the kernel's
      // Z = A^T diag(row) A + B^T diag(col) B + A^T G B + (A^T G B)^T, symmetric (on the
      // product inputs; zero elsewhere).
      if (product_all) {
        Z = Zp;
      } else {
        Z(product, product) = Zp;
      }
      add_pair_input_adjoint(p.root, p.C_inv, m, Z, G_sum, out.mu, out.Sigma);
    }
  }
  out.Sigma = 0.5 * (out.Sigma + out.Sigma.transpose()).eval();
  keep_leading_block(out.Sigma, sigma_inputs);
  return out;
}

MomentJacobians moment_match_jacobians(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma) {
  const auto E = static_cast<Eigen::Index>(gps.size());
  const Eigen::Index D = mu.size();
  MomentJacobians J;
  J.dmean_dmu.resize(E, D);
  J.dmean_dSigma.resize(E, D * D);
  J.dcov_dmu.resize(E * E, D);
  J.dcov_dSigma.resize(E * E, D * D);
  J.dcross_dmu.resize(D * E, D);
  J.dcross_dSigma.resize(D * E, D * D);
  auto zero = [&] { return PredictionAdjoint{Vector::Zero(E), Matrix::Zero(E, E), Matrix::Zero(D, E)}; };
  auto store = [&](Matrix& dmu, Matrix& dSigma, Eigen::Index row, const InputAdjoint& g) {
    dmu.row(row) = g.mu.transpose();
    dSigma.row(row) = Eigen::Map<const Vector>(g.Sigma.data(), D * D).transpose();
  };
  for (Eigen::Index a = 0; a < E; ++a) {
    auto adj = zero();
    adj.mean(a) = 1;
    store(J.dmean_dmu, J.dmean_dSigma, a, moment_match_vjp(gps, mu, Sigma, adj));
  }
  for (Eigen::Index b = 0; b < E; ++b) {
    for (Eigen::Index a = 0; a < E; ++a) {
      auto adj = zero();
      // cov is symmetric: the derivative of entry (a, b) is that of 1/2 (S_ab + S_ba).
      adj.covariance(a, b) += 0.5;
      adj.covariance(b, a) += 0.5;
      store(J.dcov_dmu, J.dcov_dSigma, b * E + a, moment_match_vjp(gps, mu, Sigma, adj));
    }
  }
  for (Eigen::Index a = 0; a < E; ++a) {
    for (Eigen::Index d = 0; d < D; ++d) {
      auto adj = zero();
      adj.input_output_covariance(d, a) = 1;
      store(J.dcross_dmu, J.dcross_dSigma, a * D + d, moment_match_vjp(gps, mu, Sigma, adj));
    }
  }
  return J;
}

namespace {

GaussianPrediction linearised(std::span<const GaussianProcess> gps, const Vector& mu,
                              const Matrix& Sigma, bool with_noise, bool propagate_input, Linearisation* keep) {
  const auto E = static_cast<Eigen::Index>(gps.size());
  const Eigen::Index D = mu.size();
  GaussianPrediction out;
  out.mean.resize(E);
  Matrix J(E, D);
  Vector var(E);
  if (keep != nullptr) {
    keep->mu = mu;
    keep->variance_jacobian.resize(E, D);
    keep->kernels.resize(static_cast<std::size_t>(E));
  }
  for (Eigen::Index a = 0; a < E; ++a) {
    Vector g, gv;
    const auto ua = static_cast<std::size_t>(a);
    // With `keep`, the variance gradient and the kernel vector come from the same pass
    // (its second half over the triangle), for the reverse pass.
    const auto m = keep != nullptr ? gps[ua].moments(mu, with_noise, &g, &gv, &keep->kernels[ua])
                                   : gps[ua].moments(mu, with_noise, &g, nullptr);
    out.mean(a) = m.mean;
    J.row(a) = g.transpose();
    if (keep != nullptr) keep->variance_jacobian.row(a) = gv.transpose();
    var(a) = m.variance;
  }
  if (keep != nullptr) keep->mean_jacobian = J;
  if (propagate_input) {
    out.covariance = J * Sigma * J.transpose();
    out.covariance.diagonal() += var;
    out.input_output_covariance = Sigma * J.transpose();
  } else {
    out.covariance = var.asDiagonal();
    out.input_output_covariance = Matrix::Zero(D, E);
  }
  return out;
}

/// Reverse mode of `linearised`: with J-bar = (S + S^T) J Sigma + X^T Sigma from the
/// covariance and cross adjoints (S, X), mu-bar = J^T m-bar + sum_a H_a J-bar_a +
/// sum_a S_aa grad var_a and Sigma-bar = J^T S J + X J (Taylor only).
InputAdjoint linearised_vjp(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma,
                            bool propagate_input, const PredictionAdjoint& adjoint, const Linearisation* kept) {
  const auto E = static_cast<Eigen::Index>(gps.size());
  const Eigen::Index D = mu.size();
  const bool reuse = kept != nullptr && kept->mu.size() == D && kept->mu == mu &&
                     static_cast<Eigen::Index>(kept->kernels.size()) == E;
  Matrix J(E, D);
  InputAdjoint out{Vector::Zero(D), Matrix::Zero(D, D)};
  for (Eigen::Index a = 0; a < E; ++a) {
    Vector gm, gv;
    if (reuse) {
      gm = kept->mean_jacobian.row(a).transpose();
      gv = kept->variance_jacobian.row(a).transpose();
    } else {
      (void)gps[static_cast<std::size_t>(a)].moments(mu, false, &gm, &gv);  // noise does not depend on mu
    }
    J.row(a) = gm.transpose();
    out.mu += adjoint.mean(a) * gm + adjoint.covariance(a, a) * gv;
  }
  if (!propagate_input) return out;
  const Matrix S = adjoint.covariance + adjoint.covariance.transpose();
  const Matrix J_bar = S * J * Sigma + adjoint.input_output_covariance.transpose() * Sigma;
  for (Eigen::Index a = 0; a < E; ++a) {
    if (J_bar.row(a).squaredNorm() == 0) continue;
    const auto ua = static_cast<std::size_t>(a);
    out.mu += gps[ua].mean_hessian_product(mu, J_bar.row(a).transpose(), reuse ? &kept->kernels[ua] : nullptr);
  }
  out.Sigma = J.transpose() * adjoint.covariance * J + adjoint.input_output_covariance * J;
  out.Sigma = 0.5 * (out.Sigma + out.Sigma.transpose()).eval();
  return out;
}

}  // namespace

GaussianPrediction predict_gaussian(std::span<const GaussianProcess> gps, const Vector& mu,
                                    const Matrix& Sigma, PropagationMode mode, bool with_noise,
                                    Linearisation* keep) {
  switch (mode) {
    case PropagationMode::exact: return moment_match(gps, mu, Sigma, with_noise, keep);
    case PropagationMode::taylor: return linearised(gps, mu, Sigma, with_noise, true, keep);
    case PropagationMode::mean: return linearised(gps, mu, Sigma, with_noise, false, keep);
  }
  return {};
}

InputAdjoint predict_gaussian_vjp(std::span<const GaussianProcess> gps, const Vector& mu, const Matrix& Sigma,
                                  PropagationMode mode, const PredictionAdjoint& adjoint,
                                  const Linearisation* kept, Eigen::Index sigma_inputs) {
  InputAdjoint out;
  switch (mode) {
    case PropagationMode::exact: return moment_match_vjp(gps, mu, Sigma, adjoint, sigma_inputs, kept);
    case PropagationMode::taylor: out = linearised_vjp(gps, mu, Sigma, true, adjoint, kept); break;
    case PropagationMode::mean: out = linearised_vjp(gps, mu, Sigma, false, adjoint, kept); break;
  }
  keep_leading_block(out.Sigma, sigma_inputs);
  return out;
}

std::optional<PropagationMode> parse_propagation_mode(std::string_view text) noexcept {
  if (text == "exact") return PropagationMode::exact;
  if (text == "taylor") return PropagationMode::taylor;
  if (text == "mean") return PropagationMode::mean;
  return std::nullopt;
}

}  // namespace gpmpc::gp
