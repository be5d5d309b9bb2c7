// The kernels of kernels.hpp, included by one .cpp per instruction set. That file
// defines GPMPC_KERNEL_NAMESPACE and is compiled with -DEigen=<unique name>, so every
// Eigen instantiation here is private to its variant.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <vector>
#if defined(__x86_64__) || defined(__SSE2__)
#include <xmmintrin.h>
#endif

#include "controllers/gp/kernels/kernels.hpp"

namespace gpmpc::gp::kernels::GPMPC_KERNEL_NAMESPACE {

using Mat = Eigen::MatrixXd;
using MapM = Eigen::Map<Mat>;
using CMapM = Eigen::Map<const Mat>;
using CMapV = Eigen::Map<const Eigen::VectorXd>;

namespace {
/// Subnormal floats out of the kernels: flush-to-zero and denormals-are-zero for the
/// kernel's duration, then the caller's MXCSR exactly as it was (rounding, masks and
/// flags). Kernel entries below 1e-308 are e^-709 and smaller, far below any digit the
/// results keep, but on x86 every operation on them costs ~100 cycles: a training with
/// lengthscales at their lower bound ran 30x slower.
class FlushSubnormals {
 public:
#if defined(__x86_64__) || defined(__SSE2__)
  FlushSubnormals() noexcept : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | kFlushToZero | kDenormalsAreZero); }
  ~FlushSubnormals() { _mm_setcsr(saved_); }
  FlushSubnormals(const FlushSubnormals&) = delete;
  FlushSubnormals& operator=(const FlushSubnormals&) = delete;

 private:
  static constexpr unsigned kFlushToZero = 1U << 15, kDenormalsAreZero = 1U << 6;
  unsigned saved_;
#endif
};

/// a * b + c, fused where the instruction set has FMA (the variants are compiled in ISO
/// mode, where GCC does not contract on its own), plain otherwise: a software fma on
/// the baseline would cost more than the rest of the loop.
inline double madd(double a, double b, double c) {
#if defined(__FMA__)
  return std::fma(a, b, c);
#else
  return a * b + c;
#endif
}

/// expm1(r) = r + r^2 P(r) for |r| <= ln 2 / 2, P the Taylor polynomial to r^11 / 13!,
/// whose truncation is 1.2e-17 of expm1(r).
inline double expm1_reduced(double r) {
  double p = madd(1.0 / 6227020800, r, 1.0 / 479001600);
  p = madd(p, r, 1.0 / 39916800);
  p = madd(p, r, 1.0 / 3628800);
  p = madd(p, r, 1.0 / 362880);
  p = madd(p, r, 1.0 / 40320);
  p = madd(p, r, 1.0 / 5040);
  p = madd(p, r, 1.0 / 720);
  p = madd(p, r, 1.0 / 120);
  p = madd(p, r, 1.0 / 24);
  p = madd(p, r, 1.0 / 6);
  p = madd(p, r, 1.0 / 2);
  return madd(r * r, p, r);
}

/// x[i] = expm1(x[i] + shift[i] + offset), in loops that the compiler vectorises (the
/// libm expm1 is scalar, and Eigen 3.4 has no vectorised expm1 for double).
/// x = k ln 2 + r with |r| <= ln 2 / 2 (Cody-Waite, ln 2 in two parts), expm1(r) from
/// expm1_reduced, then expm1(x) = 2^k expm1(r) + (2^k - 1), 2^k from its exponent bits.
/// k = 0 (|x| <= 0.35, where exp(x) - 1 would cancel) leaves expm1(r) itself, to about
/// an ulp. Exponents are clamped to [-700, 700]: expm1(-700) is -1 to the last digit, and
/// an exponent above 700 is far outside any Gaussian moment. NaN stays NaN. The loops
/// have no branch and no inner loop, so that the compiler vectorises them.
///
/// When every |x| is below 0.34, k is 0 for all of them (|x| log2 e < 1/2 rounds to 0),
/// so the reduction is the identity and is skipped: the same bits at half the
/// operations. Moment matching at a moderate input covariance is mostly in this case
/// (the exponents are of the order of Sigma / l^2).
void expm1_in_place(double* x, const double* shift, double offset, std::ptrdiff_t count) {
  for (std::ptrdiff_t i = 0; i < count; ++i) x[i] = x[i] + shift[i] + offset;
  Eigen::Map<Eigen::ArrayXd> values(x, count);
  // A NaN may hide from the maximum; it stays NaN on either path.
  if (count > 0 && values.abs().maxCoeff() < 0.34) {
    for (std::ptrdiff_t i = 0; i < count; ++i) x[i] = expm1_reduced(x[i]);
    return;
  }
  constexpr double kLog2e = 1.4426950408889634074;
  constexpr double kLn2Hi = 6.93147180369123816490e-01;  // 32 significant bits: k ln2_hi is exact
  constexpr double kLn2Lo = 1.90821492927058770002e-10;
  constexpr double kRound = 6755399441055744.0;  // 1.5 * 2^52: adding it rounds to an integer
  const auto round_bits = std::bit_cast<std::int64_t>(kRound);
  for (std::ptrdiff_t i = 0; i < count; ++i) {
    const double v = std::min(std::max(x[i], -700.0), 700.0);
    const double t = madd(v, kLog2e, kRound);
    const double k = t - kRound;
    const std::int64_t ki = std::bit_cast<std::int64_t>(t) - round_bits;
    const double r = madd(-k, kLn2Lo, madd(-k, kLn2Hi, v));
    const double s = std::bit_cast<double>(static_cast<std::uint64_t>(ki + 1023) << 52);
    x[i] = madd(s, expm1_reduced(r), s - 1.0);  // a NaN exponent stays NaN through the clamp and r
  }
}

/// E = expm1(Delta) of a pair, into a.Q (full, mirrored for a diagonal pair), with
///   Delta_ij = ca_i + cb_j + c0 + (A T B^T)_ij,  ca_i = 1/2 a_i^T T a_i - s_a,i,
///   cb_j = 1/2 b_j^T T b_j - s_b,j,
/// and w_a = beta_a o q_a, w_b = beta_b o q_b into the work vectors (returned).
struct PairWork {
  const double* w_a;
  const double* w_b;
};
PairWork pair_exponentials(const PairArgs& a) {
  const std::ptrdiff_t n = a.n, d = a.d;
  const CMapM A(a.A, n, d), B(a.B, n, d), T(a.T, d, d);
  const bool symmetric = a.A == a.B && a.s_a == a.s_b;  // then E is symmetric
  MapM Q(a.Q, n, n);
  MapM AT(a.work, n, d), BT(a.work + n * d, n, d);
  double* const vectors = a.work + 2 * n * d;
  Eigen::Map<Eigen::VectorXd> ca(vectors, n), cb(vectors + n, n), wa(vectors + 2 * n, n), wb(vectors + 3 * n, n);
  // The n x d x d products are small: coefficient-based (lazy) products skip the GEMM's
  // packing, which costs more than the arithmetic at these sizes.
  AT.noalias() = A.lazyProduct(T);
  ca = 0.5 * AT.cwiseProduct(A).rowwise().sum() - CMapV(a.s_a, n);
  wa = CMapV(a.beta_a, n).cwiseProduct(CMapV(a.q_a, n));
  wb = CMapV(a.beta_b, n).cwiseProduct(CMapV(a.q_b, n));
  if (symmetric) {
    cb = ca;
  } else {
    BT.noalias() = B.lazyProduct(T);
    cb = 0.5 * BT.cwiseProduct(B).rowwise().sum() - CMapV(a.s_b, n);
  }
  Q.noalias() = AT * B.transpose();
  // One pass: add the row and column terms and take expm1. A diagonal pair has a
  // symmetric E: the lower triangle, mirrored.
  for (std::ptrdiff_t j = 0; j < n; ++j) {
    const std::ptrdiff_t first = symmetric ? j : 0;
    expm1_in_place(a.Q + j * n + first, ca.data() + first, cb(j) + a.c0, n - first);
  }
  if (symmetric) Q.triangularView<Eigen::StrictlyUpper>() = Q.transpose();
  return {wa.data(), wb.data()};
}
}  // namespace

PairResult moment_pair(const PairArgs& a) {
  const FlushSubnormals flush;
  const auto w = pair_exponentials(a);
  const std::ptrdiff_t n = a.n;
  const CMapM E(a.Q, n, n);
  PairResult r;
  r.quadratic = CMapV(w.w_a, n).dot(E * CMapV(w.w_b, n));
  if (a.K_inv != nullptr) {
    // sum_ij K_inv_ij q_a,i q_b,j E_ij, column by column (no n x n temporary).
    const CMapM K_inv(a.K_inv, n, n);
    const CMapV qa(a.q_a, n), qb(a.q_b, n);
    double trace = 0;
    for (std::ptrdiff_t j = 0; j < n; ++j) trace += qb(j) * K_inv.col(j).cwiseProduct(E.col(j)).dot(qa);
    r.trace = trace;
  }
  return r;
}

void moment_pair_vjp(const PairVjpArgs& v) {
  const FlushSubnormals flush;
  const PairArgs& a = v.pair;
  const std::ptrdiff_t n = a.n, d = a.d;
  pair_exponentials(a);
  // E, overwritten by G = s (beta_a beta_b^T - K_inv) o Q, with Q = q_a q_b^T o (1 + E)
  // = exp(M), the pair's uncentred second-moment matrix.
  MapM G(a.Q, n, n);
  const CMapV ba(a.beta_a, n), bb(a.beta_b, n), qa(a.q_a, n), qb(a.q_b, n);
  for (std::ptrdiff_t j = 0; j < n; ++j) {
    auto g = G.col(j).array();
    if (a.K_inv != nullptr) {
      g = (v.s_bar * qb(j)) * (bb(j) * ba.array() - CMapM(a.K_inv, n, n).col(j).array()) * qa.array() * (1.0 + g);
    } else {
      g = (v.s_bar * qb(j) * bb(j)) * ba.array() * qa.array() * (1.0 + g);
    }
  }
  Eigen::Map<Eigen::VectorXd> row(v.row, n), col(v.col, n);
  row = G.rowwise().sum();
  col = G.colwise().sum().transpose();
  MapM GB(a.work, n, d);  // the forward's A T workspace is free now
  GB.noalias() = G * CMapM(a.B, n, d);
  MapM(v.AGB, d, d).noalias() = CMapM(a.A, n, d).transpose() * GB;
  *v.G_sum = row.sum();
}

EvidenceResult evidence(const EvidenceArgs& a) {
  const FlushSubnormals flush;
  const std::ptrdiff_t n = a.n, D = a.d;
  MapM Kf(a.Kf, n, n), K(a.K, n, n), W(a.W, n, n), scratch(a.scratch, n, n);
  Eigen::Map<Eigen::VectorXd> alpha(a.alpha, n);
  const CMapV y(a.y, n);
  const double log_sf2 = 2 * a.theta[D], sn2 = std::exp(2 * a.theta[D + 1]);
  // Exponent in log space: log sf^2 - 1/2 sum_d S_d / l_d^2, then one exp; column by
  // column, so that each column of Kf stays in cache while the D inputs add to it.
  std::vector<double> half_inv_l2(static_cast<std::size_t>(D));
  for (std::ptrdiff_t d = 0; d < D; ++d) half_inv_l2[static_cast<std::size_t>(d)] = 0.5 * std::exp(-2 * a.theta[d]);
  // Everything here is symmetric, so only the lower triangle (rows >= j of column j)
  // is formed: the Cholesky reads no more, and the gradient sums it twice.
  for (std::ptrdiff_t j = 0; j < n; ++j) {
    const std::ptrdiff_t m = n - j;
    auto column = Kf.col(j).tail(m);
    column.setConstant(log_sf2);
    for (std::ptrdiff_t d = 0; d < D; ++d) {
      column -= half_inv_l2[static_cast<std::size_t>(d)] * Eigen::Map<const Eigen::VectorXd>(a.squared[d] + j * n + j, m);
    }
    column = column.array().exp().matrix();
  }
  K.triangularView<Eigen::Lower>() = Kf;
  K.diagonal().array() += sn2;
  const double scale = K.diagonal().mean();
  Eigen::LLT<Eigen::Ref<Mat>> llt(K);
  for (double relative = 1e-10; llt.info() != Eigen::Success; relative *= 10) {
    if (relative > 1e-4 * 1.0001) return {0, false};
    K.triangularView<Eigen::Lower>() = Kf;
    K.diagonal().array() += sn2 + relative * scale;
    llt.compute(K);
  }
  alpha = llt.solve(y);
  EvidenceResult r;
  r.factorised = true;
  r.value = 0.5 * y.dot(alpha) + K.diagonal().array().log().sum() +
            0.5 * static_cast<double>(n) * std::log(2 * 3.14159265358979323846);
  if (a.gradient != nullptr) {
    // d NLL/d theta = 1/2 tr(W dK/dtheta), W = K^-1 - alpha alpha^T, K^-1 = L^-T L^-1.
    // L^-1 block column by block column: block J of the identity is zero above row
    // j0, so only the trailing triangle L[j0:, j0:] is solved (n^3/3 flops, not n^3).
    constexpr std::ptrdiff_t nb = 32;
    scratch.setZero();
    for (std::ptrdiff_t j0 = 0; j0 < n; j0 += nb) {
      const std::ptrdiff_t jb = std::min(nb, n - j0), m = n - j0;
      auto X = scratch.block(j0, j0, m, jb);
      X.topRows(jb).setIdentity();
      K.block(j0, j0, m, m).triangularView<Eigen::Lower>().solveInPlace(X);
    }
    // K^-1 = (L^-1)^T L^-1, lower part: column block J needs rows >= j0 of L^-1 only.
    // Eigen's triangular product accumulates into its destination, so W starts at zero
    // (a workspace from recycled heap memory holds old values).
    W.setZero();
    for (std::ptrdiff_t j0 = 0; j0 < n; j0 += nb) {
      const std::ptrdiff_t jb = std::min(nb, n - j0), m = n - j0;
      W.block(j0, j0, m, jb).noalias() =
          scratch.block(j0, j0, m, m).triangularView<Eigen::Lower>().transpose() * scratch.block(j0, j0, m, jb);
    }
    W.triangularView<Eigen::Lower>() -= alpha * alpha.transpose();
    // Gradient sums over the strict lower triangle, doubled (S_d vanishes on the
    // diagonal; Kf's diagonal adds to the sf term once), column by column.
    for (std::ptrdiff_t d = 0; d < D + 2; ++d) a.gradient[d] = 0;
    Eigen::VectorXd wk(n);
    double sf_term = 0;
    for (std::ptrdiff_t j = 0; j < n; ++j) {
      const std::ptrdiff_t m = n - j - 1;
      sf_term += W(j, j) * Kf(j, j);
      if (m == 0) continue;
      auto w = wk.head(m);
      w = W.col(j).tail(m).cwiseProduct(Kf.col(j).tail(m));
      for (std::ptrdiff_t d = 0; d < D; ++d) {
        a.gradient[d] += w.dot(Eigen::Map<const Eigen::VectorXd>(a.squared[d] + j * n + j + 1, m));
      }
      sf_term += 2 * w.sum();
    }
    for (std::ptrdiff_t d = 0; d < D; ++d) a.gradient[d] *= 2 * half_inv_l2[static_cast<std::size_t>(d)];
    a.gradient[D] = sf_term;
    a.gradient[D + 1] = sn2 * W.trace();
  }
  return r;
}

void kernel_vector(const KernelVectorArgs& a) {
  const FlushSubnormals flush;
  const CMapM X(a.X, a.n, a.d);
  Eigen::Map<Eigen::VectorXd> k(a.out, a.n);
  k.setZero();
  for (std::ptrdiff_t c = 0; c < a.d; ++c) k.array() += a.inv_l2[c] * (X.col(c).array() - a.x[c]).square();
  k = (a.log_sf2 - 0.5 * k.array()).exp().matrix();
}

PointResult point_moments(const PointArgs& a) {
  const FlushSubnormals flush;
  const std::ptrdiff_t n = a.n, d = a.d, np = panel_padded(n);
  const CMapM X(a.X, n, d);
  const CMapV x(a.x, d), inv_l2(a.inv_l2, d), beta(a.beta, n);
  // k and K^-1 k padded with zeros to whole panels.
  Eigen::Map<Eigen::VectorXd> k_pad(a.work, np), v(a.work + np, np);
  auto k = k_pad.head(n);
  KernelVectorArgs kv;
  static_cast<KernelPoint&>(kv) = a;
  kv.out = a.work;
  kernel_vector(kv);
  k_pad.tail(np - n).setZero();
  PointResult r;
  r.mean = k.dot(beta);
  // Panel by panel: h = (L_inv k) over the panel's rows (eight dot products, reduced once
  // per panel), then v += panel^T h while the panel is still in L1. v ends as K^-1 k.
  using Block = Eigen::Matrix<double, kPanelRows, 1>;
  using Rows = Eigen::Matrix<double, kPanelRows, kPanelRows>;
  const bool want_v = a.variance_gradient != nullptr;
  if (want_v) v.setZero();
  double squared = 0;
  const double* panel = a.L_inv_panels;
  for (std::ptrdiff_t p = 0; p < np / kPanelRows; ++p) {
    const std::ptrdiff_t width = (p + 1) * kPanelRows;
    Rows acc = Rows::Zero();  // column r: the partial sums of row r
    for (std::ptrdiff_t c = 0; c < width; c += kPanelRows) {
      const Block kc = Eigen::Map<const Block>(a.work + c);
      for (std::ptrdiff_t row = 0; row < kPanelRows; ++row)
        acc.col(row) += Eigen::Map<const Block>(panel + kPanelRows * (c + row)).cwiseProduct(kc);
    }
    const Block h = acc.colwise().sum().transpose();
    squared += h.squaredNorm();
    if (want_v) {
      for (std::ptrdiff_t c = 0; c < width; c += kPanelRows) {
        Block vc = Eigen::Map<Block>(v.data() + c);
        for (std::ptrdiff_t row = 0; row < kPanelRows; ++row)
          vc += h(row) * Eigen::Map<const Block>(panel + kPanelRows * (c + row));
        Eigen::Map<Block>(v.data() + c) = vc;
      }
    }
    panel += kPanelRows * width;
  }
  r.variance = std::max(std::exp(a.log_sf2) - squared, 0.0);
  // d k_i / dx = -k_i Lambda^-1 (x - X_i): a gradient is Lambda^-1 (x sum w - X^T w), with
  // w = k o beta for the mean and w = k o K^-1 k for the variance. Each column of X is
  // read once for both.
  const bool want_mean = a.mean_gradient != nullptr;
  Eigen::Map<Eigen::VectorXd> w_mean(a.work + 2 * np, n), w_var(a.work + 3 * np, n);
  if (want_mean) w_mean = k.cwiseProduct(beta);
  if (want_v) w_var = k.cwiseProduct(v.head(n));
  const double sum_mean = want_mean ? w_mean.sum() : 0.0, sum_var = want_v ? w_var.sum() : 0.0;
  for (std::ptrdiff_t c = 0; c < d && (want_mean || want_v); ++c) {
    const auto column = X.col(c);
    if (want_mean) a.mean_gradient[c] = -inv_l2(c) * (x(c) * sum_mean - column.dot(w_mean));
    if (want_v) a.variance_gradient[c] = 2.0 * inv_l2(c) * (x(c) * sum_var - column.dot(w_var));
  }
  return r;
}


namespace {
/// sum_ij E_ij (a_id - b_jd)^2 for every d: E (rows of A x rows of B) weights.
void weighted_squared_differences(const Mat& E, const Mat& A, const Mat& B, double scale, const double* inv_l2,
                                  double* out) {
  const Eigen::VectorXd rows = E.rowwise().sum(), cols = E.colwise().sum().transpose();
  const Mat EB = E * B;
  for (Eigen::Index d = 0; d < A.cols(); ++d) {
    out[d] += scale * inv_l2[d] *
              (rows.dot(A.col(d).cwiseAbs2()) - 2.0 * A.col(d).dot(EB.col(d)) + cols.dot(B.col(d).cwiseAbs2()));
  }
}

/// k(P, Q) of rows, into K (resized): exp(log sf^2 - 1/2 |p/l - q/l|^2).
void se_kernel(const Mat& Ps, const Mat& Qs, double log_sf2, Mat& K) {
  K.noalias() = Ps * Qs.transpose();
  K *= -2.0;
  K.colwise() += Ps.rowwise().squaredNorm();
  K.rowwise() += Qs.rowwise().squaredNorm().transpose();
  K = (log_sf2 - 0.5 * K.array().max(0.0)).exp().matrix();
}
}  // namespace

EvidenceResult sparse_evidence(const SparseEvidenceArgs& a) {
  // -F, the VFE bound of controllers/gp/sparse.hpp, with its gradient (derived below).
  const FlushSubnormals flush;
  const Eigen::Index n = a.n, m = a.m, D = a.d;
  const CMapM X(a.X, n, D), Z(a.Z, m, D);
  const CMapV y(a.y, n);
  const double log_sf2 = 2 * a.theta[D], sf2 = std::exp(log_sf2);
  const double sn = std::exp(a.theta[D + 1]), sn2 = sn * sn;
  thread_local Mat Kmm, Kmn, A, AAt, W;
  Eigen::ArrayXd inv_l(D), inv_l2(D);
  for (Eigen::Index d = 0; d < D; ++d) {
    inv_l(d) = std::exp(-a.theta[d]);
    inv_l2(d) = inv_l(d) * inv_l(d);
  }
  const Mat Xs = X.array().rowwise() * inv_l.transpose();
  const Mat Zs = Z.array().rowwise() * inv_l.transpose();
  se_kernel(Zs, Zs, log_sf2, Kmm);
  se_kernel(Zs, Xs, log_sf2, Kmn);
  Mat Kj = Kmm;
  Kj.diagonal().array() += a.jitter;
  const Eigen::LLT<Mat> L(Kj);
  if (L.info() != Eigen::Success) return {0, false};
  A = Kmn / sn;
  L.matrixL().solveInPlace(A);  // A = L^-1 K_mn / sn
  AAt.setZero(m, m);
  AAt.selfadjointView<Eigen::Lower>().rankUpdate(A);
  AAt = AAt.selfadjointView<Eigen::Lower>();
  Mat B = AAt;
  B.diagonal().array() += 1.0;
  const Eigen::LLT<Mat> LB(B);
  if (LB.info() != Eigen::Success) return {0, false};
  const Eigen::VectorXd Ay = A * y;
  const Eigen::VectorXd c = LB.matrixL().solve(Ay) / sn;
  const double N = static_cast<double>(n);
  const double log_det_B = 2.0 * LB.matrixLLT().diagonal().array().log().sum();
  const double bound = -0.5 * N * std::log(2 * 3.14159265358979323846) - 0.5 * log_det_B - N * std::log(sn) -
                       0.5 * y.squaredNorm() / sn2 + 0.5 * c.squaredNorm() - 0.5 * N * sf2 / sn2 + 0.5 * AAt.trace();
  if (a.gradient == nullptr && a.z_gradient == nullptr) return {-bound, true};
  // dF/dK_mn = (P alpha) alpha^T + sn^-2 C A and dF/dK_mm = -1/2 (P alpha)(P alpha)^T -
  // 1/2 sn^-2 C (P A^T)^T, with P = sn L^-T A, C = (P A^T) B^-1.
  const auto LT = L.matrixU();
  const Eigen::VectorXd v = LB.solve(Ay);
  const Eigen::VectorXd alpha = (y - A.transpose() * v) / sn2;
  const Eigen::VectorXd Palpha = sn * LT.solve(A * alpha);
  const Mat PAt = sn * LT.solve(AAt);
  const Mat C = LB.solve(PAt.transpose()).transpose();
  W.noalias() = C * A;
  W /= sn2;
  W.noalias() += Palpha * alpha.transpose();
  W.array() *= Kmn.array();  // E_mn = W_mn o K_mn
  Mat Emm = (-0.5 * Palpha * Palpha.transpose() - (0.5 / sn2) * C * PAt.transpose()).cwiseProduct(Kmm);
  if (a.z_gradient != nullptr) {
    // dk(z, x)/dz_d = -k (z_d - x_d) / l_d^2. K_mn gives -l_d^-2 (rowsum(E) z_d - E x_d);
    // K_mm, whose entry (i, j) moves with z_i and z_j alike (Emm is symmetric), twice that
    // with E = Emm and x = z.
    MapM gz(a.z_gradient, m, D);
    const Eigen::VectorXd rows_mn = W.rowwise().sum(), rows_mm = Emm.rowwise().sum();
    gz.noalias() = W * X;
    gz.noalias() += 2.0 * (Emm * Z);
    gz -= (Z.array().colwise() * (rows_mn + 2.0 * rows_mm).array()).matrix();
    gz.array().rowwise() *= inv_l2.transpose();
    gz = -gz;  // of -F
  }
  if (a.gradient == nullptr) return {-bound, true};
  double* g = a.gradient;
  for (Eigen::Index d = 0; d < D + 2; ++d) g[d] = 0;
  weighted_squared_differences(W, Z, X, 1.0, inv_l2.data(), g);
  weighted_squared_differences(Emm, Z, Z, 1.0, inv_l2.data(), g);
  g[D] = 2.0 * W.sum() + 2.0 * Emm.sum() - N * sf2 / sn2;
  const double trace_Binv = LB.solve(Mat::Identity(m, m)).trace();
  const double M = static_cast<double>(m);
  const double dF_dsn2 = 0.5 * (alpha.squaredNorm() - (N - M + trace_Binv) / sn2) + (N * sf2 - sn2 * AAt.trace()) / (2 * sn2 * sn2);
  g[D + 1] = 2.0 * sn2 * dF_dsn2;
  for (Eigen::Index d = 0; d < D + 2; ++d) g[d] = -g[d];
  return {-bound, true};
}

}  // namespace gpmpc::gp::kernels::GPMPC_KERNEL_NAMESPACE
