#pragma once
/// @file
/// The GP hot kernels behind one table of function pointers, compiled once per
/// instruction set (baseline x86-64, x86-64-v3 = AVX2/FMA, x86-64-v4 = AVX-512) and
/// chosen once at start-up from what the CPU supports, so that a portable binary (an
/// exported FMU, say) still uses the machine it runs on.
///
/// The interface passes raw column-major arrays only: each variant is compiled with
/// Eigen renamed into its own namespace, so no Eigen type may cross this boundary.

#include <cstddef>
#include <string_view>

namespace gpmpc::gp::kernels {

/// Every kernel pads its rows to whole blocks of 8 (one AVX-512 register of doubles):
/// the pair and quadratic-form kernels' vectors, point_moments' panels.
inline constexpr std::ptrdiff_t kPaddedRows = 8;
/// n rounded up to whole blocks: the length of the padded work vectors.
constexpr std::ptrdiff_t panel_padded(std::ptrdiff_t n) { return (n + kPaddedRows - 1) / kPaddedRows * kPaddedRows; }

/// One output pair (a, b) of exact moment matching, in the centred form that keeps the
/// round-off on the covariance and not on the second moment. With q_a,i = E[k_a(x_i, x)]
/// and the uncentred Q_ij = E[k_a(x_i, x) k_b(x_j, x)] = q_a,i q_b,j exp(Delta_ij),
///   Delta_ij = c_a[i] + c_b[j] + c0 + (A T B^T)_ij,
///   c_a[i] = 1/2 a_i^T T a_i - s_a[i],  c_b[j] = 1/2 b_j^T T b_j - s_b[j],
/// the kernel takes E = expm1(Delta) a column at a time and returns
///   quadratic = sum_ij beta_a,i q_a,i E_ij beta_b,j q_b,j = beta_a^T (Q - q_a q_b^T) beta_b
/// and, when K_inv is not null, trace = sum_ij K_inv_ij q_a,i q_b,j E_ij. Delta and its
/// terms are of the order of Sigma, so neither sum cancels against the means.
/// A, B are n x d (rows a_i, b_j), T is d x d symmetric, all column-major. A diagonal
/// pair passes the same A, s, q and beta twice (the same pointers), and then only the
/// lower half of E is evaluated; K_inv must then be symmetric, as K^-1 is.
struct PairArgs {
  std::ptrdiff_t n = 0;
  std::ptrdiff_t d = 0;
  const double* A = nullptr;
  const double* B = nullptr;
  const double* T = nullptr;
  const double* s_a = nullptr;  ///< n
  const double* s_b = nullptr;  ///< n
  double c0 = 0;
  const double* q_a = nullptr;
  const double* q_b = nullptr;
  const double* beta_a = nullptr;
  const double* beta_b = nullptr;
  const double* K_inv = nullptr;  ///< n x n, or null
  double* work = nullptr;         ///< pair_work_size(n, d) workspace
};
/// The workspace doubles PairArgs::work needs.
/// (n padded to whole blocks, and 4 columns of E at a time.)
constexpr std::ptrdiff_t pair_work_size(std::ptrdiff_t n, std::ptrdiff_t d) {
  const std::ptrdiff_t np = panel_padded(n);
  return 3 * np * d + 10 * np;
}
/// The doubles PairArgs::work needs in the reverse pass, whose products run over pd
/// inputs: moment_pair's, then G B (np x pd), a group of G's 8 columns, G's diagonal, a
/// padded copy of B (np x pd), Z's two stacked factors (2 np x pd each) and their
/// product (pd x pd).
constexpr std::ptrdiff_t pair_vjp_work_size(std::ptrdiff_t n, std::ptrdiff_t d, std::ptrdiff_t pd) {
  const std::ptrdiff_t np = panel_padded(n);
  return pair_work_size(n, d) + np * pd + np * 8 + np + np * pd + 4 * np * pd + pd * pd;
}
struct PairResult {
  double quadratic = 0;  ///< beta_a^T (Q - q_a q_b^T) beta_b
  double trace = 0;      ///< sum K_inv o (Q - q_a q_b^T) (0 without K_inv)
};

/// The reverse pass of one pair: with the uncentred Q of moment_pair and
///   G = s_bar (beta_a beta_b^T - K_inv) o Q   (K_inv term only when not null),
/// writes row = G 1, col = G^T 1 (n each) and G_sum = 1^T G 1, and, over the n x p
/// matrices product_A, product_B (product_d < 0: pair.A, pair.B, p = pair.d), where not
/// null, AGB = product_A^T G product_B and Z = product_A^T diag(row) product_A +
/// product_B^T diag(col) product_B + AGB + AGB^T (p x p each). The exponent reads pair.A,
/// B and T only, so a caller may pass there the inputs that Sigma covers, and the
/// products over other columns. pair.work is the workspace,
/// pair_vjp_work_size(n, pair.d, p) doubles: no n x n matrix is formed.
struct PairVjpArgs {
  PairArgs pair;
  double s_bar = 0;
  double* row = nullptr;
  double* col = nullptr;
  double* AGB = nullptr;
  double* G_sum = nullptr;
  double* Z = nullptr;
  const double* product_A = nullptr;
  const double* product_B = nullptr;
  std::ptrdiff_t product_d = -1;  ///< p, which may be 0; < 0: the pair's own A, B and d
  /// Not null: moment_pair's result as well, from the same exponentials, bit for bit
  /// what moment_pair(pair) returns (the forward step of a pass that keeps its pairs'
  /// reverse terms: they are linear in s_bar, so s_bar = 1 gives them all).
  PairResult* forward = nullptr;
};

/// out = M T and c_i = m_i^T T m_i (m_i the rows of M): M n x d, T d x d, out n x d
/// (or null, for c alone), all column-major. The n x d x d products of a moment-matching
/// step's per-target terms.
struct QuadraticFormArgs {
  std::ptrdiff_t n = 0;
  std::ptrdiff_t d = 0;
  const double* M = nullptr;
  const double* T = nullptr;
  double* out = nullptr;
  double* c = nullptr;     ///< n
  double* work = nullptr;  ///< quadratic_form_work_size(n, d)
};
constexpr std::ptrdiff_t quadratic_form_work_size(std::ptrdiff_t n, std::ptrdiff_t d) {
  const std::ptrdiff_t np = panel_padded(n);
  return 2 * np * d + np;
}

/// Negative log marginal likelihood of an SE-ARD GP and its gradient with respect to
/// theta = [log l_1..log l_d, log sf, log sn] (d + 2 entries).
struct EvidenceArgs {
  std::ptrdiff_t n = 0;
  std::ptrdiff_t d = 0;
  const double* const* squared = nullptr;  ///< d arrays, n x n: (X_id - X_jd)^2
  const double* y = nullptr;
  const double* theta = nullptr;
  double* gradient = nullptr;  ///< d + 2 entries, or null for the value only
  // n x n workspaces and one of n
  double* Kf = nullptr;
  double* K = nullptr;
  double* W = nullptr;
  double* scratch = nullptr;
  double* alpha = nullptr;
};
struct EvidenceResult {
  double value = 0;
  bool factorised = false;  ///< false: not positive definite even with 1e-4 jitter
};

/// -F, the negative VFE bound of a sparse GP (controllers/gp/sparse.hpp), with its
/// gradient with respect to theta = [log l, log sf, log sn]: O(n m^2) time, O(n m)
/// memory in per-thread buffers kept between calls.
struct SparseEvidenceArgs {
  std::ptrdiff_t n = 0;  ///< training points
  std::ptrdiff_t m = 0;  ///< inducing points
  std::ptrdiff_t d = 0;  ///< inputs
  const double* X = nullptr;  ///< n x d, column-major
  const double* Z = nullptr;  ///< m x d, column-major
  const double* y = nullptr;  ///< n
  const double* theta = nullptr;
  /// jitter_relative sf^2 is added to the diagonal of K_mm; the gradient treats it as
  /// the multiple of sf^2 it is
  double jitter_relative = 0;
  double* gradient = nullptr;   ///< d + 2 entries, or null for the value only
  double* z_gradient = nullptr; ///< m x d, column-major: d(-F)/dZ, or null
};

/// The inverse Cholesky factor L_inv (lower triangular) as point_moments reads it: row
/// panels of kPanelRows rows. Panel p holds rows [8p, 8p+8) and columns [0, 8p+8) as
/// p + 1 tiles of 8 x 8, one after the other, each row-major, with zeros above the
/// diagonal and past n: the kernel reads one stream. One pass over a panel gives both
/// its part of L_inv k and its contribution to L_inv^T (L_inv k), so the triangle is
/// read from memory once, not twice as by two triangular products.
inline constexpr std::ptrdiff_t kPanelRows = kPaddedRows;
/// Doubles of the panel form of an n x n triangle.
std::size_t panel_storage_size(std::ptrdiff_t n);
/// Writes the panel form of the lower triangle of the column-major n x n L into out.
void pack_triangle_panels(std::ptrdiff_t n, const double* L, double* out);

/// Mean and latent variance of an SE-ARD GP at a deterministic x, with their input
/// gradients when the gradient pointers are not null:
///   k_i = exp(log_sf2 - 1/2 sum_d inv_l2_d (X_id - x_d)^2),  mean = k^T beta,
///   variance = exp(log_sf2) - |L_inv k|^2  (clamped at 0), L_inv lower triangular,
///   d variance / dx from K^-1 k = L_inv^T (L_inv k).
/// The point x at which the kernel vector of an SE-ARD GP is taken.
struct KernelPoint {
  std::ptrdiff_t n = 0;
  std::ptrdiff_t d = 0;
  const double* X = nullptr;       ///< n x d, column-major
  const double* x = nullptr;       ///< d
  const double* inv_l2 = nullptr;  ///< d: 1 / l^2
  double log_sf2 = 0;
};
struct PointArgs : KernelPoint {
  const double* beta = nullptr;          ///< n
  const double* L_inv_panels = nullptr;  ///< L_inv in the panel form of pack_triangle_panels
  double* mean_gradient = nullptr;      ///< d, or null
  double* variance_gradient = nullptr;  ///< d, or null
  double* work = nullptr;               ///< 4 panel_padded(n) workspace; k is left in its first n
};
struct PointResult {
  double mean = 0;
  double variance = 0;  ///< latent, without noise
};

/// The kernel vector alone: out_i = k_i of PointArgs (n entries).
struct KernelVectorArgs : KernelPoint {
  double* out = nullptr;  ///< n
};

/// |L_inv v|^2 = v^T K^-1 v, L_inv in the panel form of pack_triangle_panels: the walk
/// over the factor that point_moments takes for the variance.
struct InverseQuadraticArgs {
  std::ptrdiff_t n = 0;
  const double* L_inv_panels = nullptr;
  const double* v = nullptr;  ///< n
  double* work = nullptr;     ///< panel_padded(n)
};

struct KernelTable {
  std::string_view name;  ///< "x86-64", "x86-64-v3" or "x86-64-v4"
  PairResult (*moment_pair)(const PairArgs&);
  EvidenceResult (*evidence)(const EvidenceArgs&);
  PointResult (*point_moments)(const PointArgs&);
  void (*moment_pair_vjp)(const PairVjpArgs&);
  void (*kernel_vector)(const KernelVectorArgs&);
  EvidenceResult (*sparse_evidence)(const SparseEvidenceArgs&);  ///< factorised false: K_mm needs more jitter
  void (*quadratic_forms)(const QuadraticFormArgs&);
  double (*inverse_quadratic)(const InverseQuadraticArgs&);
};

/// The table for this CPU (the best variant it supports). GPMPC_ISA=x86-64 |
/// x86-64-v3 | x86-64-v4 in the environment forces a variant (when supported).
const KernelTable& active();
/// Every variant this CPU can run, best last (for tests that compare them).
std::size_t available_count();
const KernelTable& available(std::size_t index);

}  // namespace gpmpc::gp::kernels
