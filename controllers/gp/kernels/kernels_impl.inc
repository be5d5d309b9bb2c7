// The kernels of kernels.hpp, included by one .cpp per instruction set. That file
// defines GPMPC_KERNEL_NAMESPACE and is compiled with -DEigen=<unique name>, so every
// Eigen instantiation here is private to its variant.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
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

/// Rows of a pair are padded to np, a whole number of blocks of kBlock rows, and taken
/// a vector at a time: every loop over a column is whole vectors, with no scalar tail.
/// (A 50-point column has 2 rows past the last whole block, and a scalar tail of 2
/// expm1s costs as much as 6 vectors of them.) A vector is a GCC vector of kLane
/// doubles, the instruction set's own width (8 for AVX-512, 4 for AVX2, 2 for SSE2):
/// on plain double[8] arrays or Eigen's fixed-size arrays GCC kept the block loops
/// scalar, and a vector wider than the registers came out as scalar compares and
/// spills (3.4x slower on AVX2). C++ contracts Lane a * b + c into an FMA where the set
/// has one (GCC's default -ffp-contract=fast outside ISO C).
constexpr std::ptrdiff_t kBlock = kPaddedRows;
#if defined(__AVX512F__)
constexpr std::ptrdiff_t kLane = 8;
#elif defined(__AVX__)
constexpr std::ptrdiff_t kLane = 4;
#else
constexpr std::ptrdiff_t kLane = 2;
#endif
static_assert(kBlock % kLane == 0, "a block is whole vectors");
using Lane = double __attribute__((vector_size(kLane * sizeof(double))));
inline Lane load(const double* p) {
  Lane v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store(double* p, Lane v) { std::memcpy(p, &v, sizeof v); }
/// |v|, by clearing the sign bits (one bitwise and; GCC makes v < 0 ? -v : v a compare,
/// a negation and a blend). A NaN stays NaN.
inline Lane magnitude_of(Lane v) {
  using Bits = std::int64_t __attribute__((vector_size(sizeof(Lane))));
  constexpr std::int64_t kMagnitudeBits = std::numeric_limits<std::int64_t>::max();
  return (Lane)((Bits)v & kMagnitudeBits);  // a GCC vector cast keeps the bits
}

/// a * b + c, fused where the instruction set has FMA (std::fma says so explicitly,
/// not leaving it to the compiler's contraction), plain otherwise: a software fma on
/// the baseline would cost more than the rest of the loop. On Lane, a * b + c, which
/// GCC contracts the same way (the forward pair's bits were checked to be those of
/// the scalar polynomial on all three variants).
inline double madd(double a, double b, double c) {
#if defined(__FMA__)
  return std::fma(a, b, c);
#else
  return a * b + c;
#endif
}
inline Lane madd(Lane a, Lane b, Lane c) { return a * b + c; }
inline Lane madd(Lane a, Lane b, double c) { return a * b + c; }
inline Lane madd(Lane a, double b, double c) { return a * b + c; }

/// expm1(r) = r + r^2 P(r), P the Taylor polynomial of degree M - 2 (the series to r^M),
/// for |r| <= ln 2 / 2. V is double or Lane, with the same operations lane by lane.
/// At M = 13 the truncation is 1.2e-17 of expm1(r) at |r| = ln 2 / 2; a smaller |r|
/// keeps that truncation with fewer terms (kDegrees).
constexpr double kTaylor[] = {1.0 / 6227020800, 1.0 / 479001600, 1.0 / 39916800, 1.0 / 3628800,
                               1.0 / 362880,     1.0 / 40320,     1.0 / 5040,       1.0 / 720,
                               1.0 / 120,        1.0 / 24,        1.0 / 6,          1.0 / 2};  // 1/13! .. 1/2!
constexpr int kTaylorTerms = static_cast<int>(std::size(kTaylor));
constexpr int kMaxPower = kTaylorTerms + 1;  // 13
template <int M, typename V>
inline V expm1_taylor(V r) {
  static_assert(M >= 3 && M <= kMaxPower, "a degree of the table");
  constexpr int first = kMaxPower - M;  // kTaylor[first] = 1 / M!
  V p = madd(r, kTaylor[first], kTaylor[first + 1]);
  for (int t = first + 2; t < kTaylorTerms; ++t) p = madd(p, r, kTaylor[t]);
  return madd(r * r, p, r);
}
/// expm1_taylor of C vectors, step by step across them, so that their C chains of
/// dependent FMAs overlap (one chain alone waits on each FMA's latency).
template <int M, int C>
inline void expm1_taylor(const Lane (&r)[C], Lane (&out)[C]) {
  constexpr int first = kMaxPower - M;
  for (int c = 0; c < C; ++c) out[c] = madd(r[c], kTaylor[first], kTaylor[first + 1]);
  for (int t = first + 2; t < kTaylorTerms; ++t) {
    for (int c = 0; c < C; ++c) out[c] = madd(out[c], r[c], kTaylor[t]);
  }
  for (int c = 0; c < C; ++c) out[c] = madd(r[c] * r[c], out[c], r[c]);
}

/// The exponents below which expm1 needs no range reduction (see expm1_in_place).
constexpr double kPolynomialRange = 0.34;

/// The degrees of expm1_taylor that moment matching uses, each with the |r| below which
/// its truncation, r^M / (M + 1)!, is at most that of degree 13 at ln 2 / 2 (1.2e-17 of
/// expm1(r)); the ranges are rounded down. Exponents of a moderate input covariance
/// are small: in a 3 s H = 5 flight of lorenz_gpmpc.xml all but 0.03 % of the column
/// groups had every |Delta| below 0.0063 (degree 6), in the sparse M = 50 benchmark
/// below 0.038 (degree 8) and in the full 170-point one below 0.117 (degree 10),
/// against 13 multiply-adds a value at degree 13.
struct Degree {
  int power;
  double range;
};
constexpr Degree kDegrees[] = {{4, 1.94e-4}, {5, 1.53e-3}, {6, 6.26e-3}, {7, 0.0174}, {8, 0.0380},
                               {9, 0.0705},  {10, 0.116},  {11, 0.178},  {12, 0.254}, {13, kPolynomialRange}};
constexpr int kDegreeCount = static_cast<int>(std::size(kDegrees));
static_assert(kDegrees[kDegreeCount - 1].power == kMaxPower, "the last degree is the whole polynomial");

/// The index in kDegrees of the lowest degree for exponents of magnitude below
/// `largest`; kDegreeCount when `largest` is kPolynomialRange or more (or NaN).
inline int degree_index(double largest) {
  int k = 0;
  while (k < kDegreeCount && !(largest < kDegrees[k].range)) ++k;
  return k;
}

/// f.template operator()<kDegrees[index].power>(), index < kDegreeCount.
template <typename F>
decltype(auto) with_degree(int index, F&& f) {
  switch (index) {
    case 0: return f.template operator()<kDegrees[0].power>();
    case 1: return f.template operator()<kDegrees[1].power>();
    case 2: return f.template operator()<kDegrees[2].power>();
    case 3: return f.template operator()<kDegrees[3].power>();
    case 4: return f.template operator()<kDegrees[4].power>();
    case 5: return f.template operator()<kDegrees[5].power>();
    case 6: return f.template operator()<kDegrees[6].power>();
    case 7: return f.template operator()<kDegrees[7].power>();
    case 8: return f.template operator()<kDegrees[8].power>();
    default: return f.template operator()<kDegrees[9].power>();
  }
}
static_assert(kDegreeCount == 10, "with_degree's cases");

/// x[i] = expm1(x[i]) over count values, count a whole number of kBlock blocks, in
/// loops that the compiler vectorises (the libm expm1 is scalar, and Eigen 3.4 has no
/// vectorised expm1 for double). x = k ln 2 + r with |r| <= ln 2 / 2 (Cody-Waite, ln 2
/// in two parts), expm1(r) from expm1_taylor, then expm1(x) = 2^k expm1(r) + (2^k - 1),
/// 2^k from its exponent bits. k = 0 (|x| <= 0.35, where exp(x) - 1 would cancel) leaves
/// expm1(r) itself, to about an ulp. Exponents are clamped to [-700, 700]: expm1(-700) is
/// -1 to the last digit, and an exponent above 700 is far outside any Gaussian moment.
/// NaN stays NaN. The loops have no branch and no inner loop, so that they vectorise.
///
/// When every |x| is below kPolynomialRange = 0.34 (largest, from the caller), k is 0
/// for all of them (|x| log2 e < 1/2 rounds to 0), so the reduction is the identity and
/// is skipped, and the polynomial is of the lowest degree that covers `largest`
/// (kDegrees). Moment matching at a moderate input covariance is in this case (the
/// exponents are of the order of Sigma / l^2): every column group of a 10 s H = 5
/// flight of lorenz_gpmpc.xml (92 million) and of the benchmarks was.
void expm1_in_place(double* x, std::ptrdiff_t count, double largest) {
  // A NaN may hide from the maximum; it stays NaN on either path.
  if (largest < kPolynomialRange) {
    with_degree(degree_index(largest), [&]<int M>() {
      for (std::ptrdiff_t i = 0; i < count; ++i) x[i] = expm1_taylor<M>(x[i]);
    });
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
    x[i] = madd(s, expm1_taylor<kMaxPower>(r), s - 1.0);  // a NaN exponent stays NaN through the clamp and r
  }
}

/// Columns of E are formed kColumns at a time: each block of A T is loaded once for
/// all of them, and their chains through the d products are independent (one chain
/// alone waits on each FMA's latency). The group shares one range test for expm1.
constexpr std::ptrdiff_t kColumns = 4;

/// The row and column terms of a pair, in PairArgs::work, padded with zero rows to np:
///   AT = A T (np x d), ca_i = 1/2 a_i^T T a_i - s_a,i (and cb from B the same way),
///   w_a = beta_a o q_a, w_b = beta_b o q_b, `valid` (1 on the n rows, 0 past them),
///   kColumns columns of np for E (or, on the fused path, for K_inv's columns times
///   q_a), one of np for K_inv's column times q_a, and np x d of scratch for
///   row_terms' tail. A padded row has zero weights, so it adds nothing, and `valid`
///   keeps it out of the range test.
struct PairPrep {
  std::ptrdiff_t n, np, d;
  bool symmetric;  ///< A = B, s_a = s_b, q_a = q_b, beta_a = beta_b: E and the weights are symmetric
  const double* AT;
  const double* ca;
  const double* cb;
  const double* wa;
  const double* wb;
  const double* valid;
  double* columns;
  double* k_column;
};

/// Products of kRowGroup columns of T at a time in row_terms, on V vectors of rows:
/// each vector of M's rows is loaded once for all the columns, each entry of T once
/// for all the vectors, and their K V chains through the d products overlap.
constexpr int kRowGroup = 4;

/// Columns [k, k + K) of out = M T on the V vectors of rows from i (M's column l at
/// rows[v] + l stride[v]), and quadratic[v] += m^T (M T)_(:, k..k+K) in order of the
/// columns.
template <int K, int V>
inline void row_group(std::ptrdiff_t d, const double* const (&rows)[V], const std::ptrdiff_t (&stride)[V],
                      const double* T, std::ptrdiff_t k, std::ptrdiff_t np, std::ptrdiff_t i, double* out,
                      Lane (&quadratic)[V]) {
  Lane product[V][K]{};
  for (std::ptrdiff_t l = 0; l < d; ++l) {
    Lane m[V];
    for (int v = 0; v < V; ++v) m[v] = load(rows[v] + l * stride[v]);
    for (int g = 0; g < K; ++g) {
      const double t = T[(k + g) * d + l];
      for (int v = 0; v < V; ++v) product[v][g] = m[v] * t + product[v][g];
    }
  }
  for (int g = 0; g < K; ++g) {
    for (int v = 0; v < V; ++v) {
      store(out + (k + g) * np + i + v * kLane, product[v][g]);
      quadratic[v] = product[v][g] * load(rows[v] + (k + g) * stride[v]) + quadratic[v];
    }
  }
}

/// row_terms on the V vectors of rows from i.
template <int V>
inline void row_vectors(std::ptrdiff_t n, std::ptrdiff_t d, const double* M, const double* T, std::ptrdiff_t np,
                        const double* tail, std::ptrdiff_t whole, std::ptrdiff_t i, double* out, double* c) {
  const double* rows[V];
  std::ptrdiff_t stride[V];
  for (int v = 0; v < V; ++v) {
    const std::ptrdiff_t r = i + v * kLane;
    rows[v] = r < whole ? M + r : tail + (r - whole);
    stride[v] = r < whole ? n : np - whole;
  }
  Lane quadratic[V]{};
  for (std::ptrdiff_t k = 0; k < d; k += kRowGroup) {
    switch (std::min<std::ptrdiff_t>(kRowGroup, d - k)) {
      case 4: row_group<4, V>(d, rows, stride, T, k, np, i, out, quadratic); break;
      case 3: row_group<3, V>(d, rows, stride, T, k, np, i, out, quadratic); break;
      case 2: row_group<2, V>(d, rows, stride, T, k, np, i, out, quadratic); break;
      default: row_group<1, V>(d, rows, stride, T, k, np, i, out, quadratic); break;
    }
  }
  for (int v = 0; v < V; ++v) store(c + i + v * kLane, quadratic[v]);
}

/// M T into out (np x d, zero rows past n) and c_i = m_i^T T m_i into c (np), M n x d
/// and T d x d column-major, two vectors of rows at a time. The whole vectors of rows
/// are read from M in place; the rows past the last of them are copied into `tail` (up
/// to np x d) with zero rows past n, so that every load is a whole vector.
void row_terms(std::ptrdiff_t n, std::ptrdiff_t d, const double* M, const double* T, std::ptrdiff_t np,
               double* tail, double* out, double* c) {
  const std::ptrdiff_t whole = n / kLane * kLane, rest = np - whole;
  for (std::ptrdiff_t k = 0; k < d; ++k) {
    std::copy(M + k * n + whole, M + (k + 1) * n, tail + k * rest);
    std::fill(tail + k * rest + (n - whole), tail + (k + 1) * rest, 0.0);
  }
  std::ptrdiff_t i = 0;
  for (; i + 2 * kLane <= np; i += 2 * kLane) row_vectors<2>(n, d, M, T, np, tail, whole, i, out, c);
  if (i < np) row_vectors<1>(n, d, M, T, np, tail, whole, i, out, c);
}
static_assert(kRowGroup == 4, "row_terms' cases");

PairPrep prepare_pair(const PairArgs& a) {
  const std::ptrdiff_t n = a.n, d = a.d, np = panel_padded(n);
  const bool symmetric = a.A == a.B && a.s_a == a.s_b && a.q_a == a.q_b && a.beta_a == a.beta_b;
  double* const at = a.work;
  double* const bt = at + np * d;
  double* const tail = bt + np * d;  // up to np x d
  double* const vectors = tail + np * d;
  double *ca = vectors, *cb = vectors + np, *wa = vectors + 2 * np, *wb = vectors + 3 * np, *valid = vectors + 4 * np;
  double* const k_column = vectors + 5 * np;
  double* const columns = vectors + 6 * np;
  // c_i = 1/2 m_i^T T m_i - s_i; the rows past n are 0 (M's and s's padding).
  row_terms(n, d, a.A, a.T, np, tail, at, ca);
  for (std::ptrdiff_t i = 0; i < n; ++i) ca[i] = 0.5 * ca[i] - a.s_a[i];
  if (symmetric) {
    std::copy(ca, ca + np, cb);
  } else {
    row_terms(n, d, a.B, a.T, np, tail, bt, cb);  // only cb is read; B T is its by-product
    for (std::ptrdiff_t i = 0; i < n; ++i) cb[i] = 0.5 * cb[i] - a.s_b[i];
  }
  for (std::ptrdiff_t i = 0; i < n; ++i) wa[i] = a.beta_a[i] * a.q_a[i];
  for (std::ptrdiff_t i = 0; i < n; ++i) wb[i] = a.beta_b[i] * a.q_b[i];
  std::fill(valid, valid + n, 1.0);
  for (double* v : {wa, wb, valid, k_column}) std::fill(v + n, v + np, 0.0);
  return {n, np, d, symmetric, at, ca, cb, wa, wb, valid, columns, k_column};
}

/// The exponents of columns [j, j + C) on one vector of rows i:
///   Delta_ij = ca_i + cb_j + c0 + (A T B^T)_ij,
/// with the C vectors in registers through the d products, and `largest` raised to
/// their largest |Delta| on the n rows (a NaN never wins; it stays NaN in E). The
/// padded rows get Delta = cb_j + c0, finite, and zero weights.
template <int C>
struct GroupExponents {
  const PairPrep& p;
  const double* b;  ///< b[k n + c] = B_(j+c),k
  double offset[C];
  GroupExponents(const PairArgs& a, const PairPrep& prep, std::ptrdiff_t j) : p(prep), b(a.B + j) {
    for (int c = 0; c < C; ++c) offset[c] = p.cb[j + c] + a.c0;
  }
  void form(std::ptrdiff_t i, Lane (&delta)[C], Lane& largest) const {
    const Lane row_part = load(p.ca + i);
    for (int c = 0; c < C; ++c) delta[c] = row_part + offset[c];
#pragma GCC unroll 4
    for (std::ptrdiff_t k = 0; k < p.d; ++k) {
      const Lane at = load(p.AT + k * p.np + i);
      for (int c = 0; c < C; ++c) delta[c] = at * b[k * p.n + c] + delta[c];
    }
    const Lane valid = load(p.valid + i);
    for (int c = 0; c < C; ++c) {
      const Lane magnitude = valid * magnitude_of(delta[c]);
      largest = magnitude > largest ? magnitude : largest;
    }
  }
};
inline double largest_lane(Lane v) {
  double most = 0;
  for (std::ptrdiff_t l = 0; l < kLane; ++l) most = std::max(most, v[l]);
  return most;
}

/// Columns [j, j + C) of E = expm1(Delta), rows [first, np), first a multiple of
/// kBlock, into p.columns (column c at c (np - first)), a vector of rows at a time.
template <int C>
double exponential_columns(const PairArgs& a, const PairPrep& p, std::ptrdiff_t j, std::ptrdiff_t first) {
  const std::ptrdiff_t np = p.np, length = np - first;
  const GroupExponents<C> group(a, p, j);
  Lane largest{};
  for (std::ptrdiff_t i = first; i < np; i += kLane) {
    Lane delta[C];
    group.form(i, delta, largest);
    for (int c = 0; c < C; ++c) store(p.columns + c * length + (i - first), delta[c]);
  }
  const double most = largest_lane(largest);
  expm1_in_place(p.columns, C * length, most);
  return most;
}

/// Columns [j, j + count) of E, count <= kColumns, as exponential_columns; their
/// largest |Delta|.
double exponential_group(const PairArgs& a, const PairPrep& p, std::ptrdiff_t j, std::ptrdiff_t count,
                         std::ptrdiff_t first) {
  switch (count) {
    case 4: return exponential_columns<4>(a, p, j, first);
    case 3: return exponential_columns<3>(a, p, j, first);
    case 2: return exponential_columns<2>(a, p, j, first);
    default: return exponential_columns<1>(a, p, j, first);
  }
}
static_assert(kColumns == 4 && kBlock % kColumns == 0, "exponential_group's cases; a group's columns share a first block");

/// A symmetric pair's weights on the first block of column j (row first + r, column
/// first + c): 0 above the diagonal, 1/2 on it, 1 below (see moment_pair).
struct TriangleWeights {
  double w[kBlock][kBlock];
  constexpr TriangleWeights() : w{} {
    for (std::ptrdiff_t c = 0; c < kBlock; ++c) {
      for (std::ptrdiff_t r = 0; r < kBlock; ++r) w[c][r] = r < c ? 0.0 : r == c ? 0.5 : 1.0;
    }
  }
};
constexpr TriangleWeights kTriangle{};

/// kcols = C columns of np: K_inv's columns [j, j + C) times q_a on rows [first, n),
/// zero past n (the fused paths' weights; nothing without K_inv).
template <int C>
void k_columns(const PairArgs& a, std::ptrdiff_t np, std::ptrdiff_t j, std::ptrdiff_t first, double* kcols) {
  if (a.K_inv == nullptr) return;
  const std::ptrdiff_t n = a.n;
  for (int c = 0; c < C; ++c) {
    const double* const column = a.K_inv + (j + c) * n;
    double* const out = kcols + c * np;
    for (std::ptrdiff_t i = first; i < n; ++i) out[i] = column[i] * a.q_a[i];
    std::fill(out + n, out + np, 0.0);
  }
}

/// Whether degree M of kDegrees covers exponents up to `largest`.
template <int M>
constexpr bool degree_covers(double largest) {
  constexpr int index = [] {
    int k = 0;
    while (kDegrees[k].power != M) ++k;
    return k;
  }();
  return largest < kDegrees[index].range;
}

/// The sums of moment_pair over columns [j, j + C), with E formed, exponentiated (at
/// degree M) and summed in registers, with no store of E: sums[c] = w_a^T e_c and
/// ksums[c] = (K_inv q_a)^T e_c, e_c column j + c of E (rows [first, np), weighted on
/// the first block as a symmetric pair needs), and `largest` the columns' largest
/// |Delta|. True when degree M covers it (kDegrees); false otherwise, and then the
/// sums are not to be used: the caller goes again at the degree `largest` needs, or,
/// past kPolynomialRange, takes the general path (whose exponents are formed again).
/// kcols: C columns of np, K_inv's columns times q_a, zero past n (unread without
/// K_inv).
template <int C, int M>
bool fused_columns(const PairArgs& a, const PairPrep& p, std::ptrdiff_t j, std::ptrdiff_t first, double* kcols,
                   Lane* sums, Lane* ksums, double& largest) {
  const std::ptrdiff_t np = p.np;
  const bool with_k = a.K_inv != nullptr;
  k_columns<C>(a, np, j, first, kcols);
  const GroupExponents<C> group(a, p, j);
  Lane most{}, q_sum[C]{}, k_sum[C]{};
  // One vector of rows; Triangle on a symmetric pair's first block.
  auto rows = [&]<bool Triangle>(std::ptrdiff_t i) {
    Lane delta[C];
    group.form(i, delta, most);
    Lane e[C];
    expm1_taylor<M>(delta, e);
    if constexpr (Triangle) {
      for (int c = 0; c < C; ++c) e[c] *= load(&kTriangle.w[j + c - first][i - first]);
    }
    const Lane wa = load(p.wa + i);
    for (int c = 0; c < C; ++c) q_sum[c] = wa * e[c] + q_sum[c];
    if (with_k) {
      for (int c = 0; c < C; ++c) k_sum[c] = load(kcols + c * np + i) * e[c] + k_sum[c];
    }
  };
  std::ptrdiff_t i = first;
  if (p.symmetric) {
    for (; i < first + kBlock; i += kLane) rows.template operator()<true>(i);
  }
  for (; i < np; i += kLane) rows.template operator()<false>(i);
  largest = largest_lane(most);
  for (int c = 0; c < C; ++c) {
    sums[c] = q_sum[c];
    ksums[c] = k_sum[c];
  }
  return degree_covers<M>(largest);
}

/// fused_columns over count <= kColumns columns at degree kDegrees[degree], kcols in
/// p.columns.
bool fused_group(const PairArgs& a, const PairPrep& p, std::ptrdiff_t j, std::ptrdiff_t count, std::ptrdiff_t first,
                 int degree, Lane* sums, Lane* ksums, double& largest) {
  return with_degree(degree, [&]<int M>() {
    switch (count) {
      case 4: return fused_columns<4, M>(a, p, j, first, p.columns, sums, ksums, largest);
      case 3: return fused_columns<3, M>(a, p, j, first, p.columns, sums, ksums, largest);
      case 2: return fused_columns<2, M>(a, p, j, first, p.columns, sums, ksums, largest);
      default: return fused_columns<1, M>(a, p, j, first, p.columns, sums, ksums, largest);
    }
  });
}

/// A group's degree is guessed from the group before it, whose largest |Delta| times
/// this margin picks it: the columns of a pair have exponents of one size, and a guess
/// too low costs the group a second pass.
constexpr double kGuessMargin = 1.5;
}  // namespace

PairResult moment_pair(const PairArgs& a) {
  const FlushSubnormals flush;
  const PairPrep p = prepare_pair(a);
  const std::ptrdiff_t n = p.n, np = p.np;
  // Per-lane sums, reduced once at the end: sum_j w_b,j sum_i w_a,i E_ij and
  // sum_j q_b,j sum_i K_inv_ij q_a,i E_ij. A symmetric pair sums the lower triangle,
  // its off-diagonal entries twice (E and K_inv are symmetric): the column's first
  // block is weighted 0 above the diagonal and 1/2 on it, and the column's sums 2.
  // The first group of columns is taken at the whole polynomial's degree, and each
  // next one at a degree guessed from the one before. (So a group's last bits depend on
  // the pair's other exponents, always the same way: the same pair gives the same bits.)
  Lane quadratic{}, trace{};
  const double column_scale = p.symmetric ? 2.0 : 1.0;
  int degree = kDegreeCount - 1;
  for (std::ptrdiff_t j0 = 0; j0 < n; j0 += kColumns) {
    const std::ptrdiff_t count = std::min(kColumns, n - j0);
    const std::ptrdiff_t first = p.symmetric ? j0 / kBlock * kBlock : 0, length = np - first;
    Lane q_sums[kColumns], k_sums[kColumns];
    double largest = 0;
    bool covered = fused_group(a, p, j0, count, first, degree, q_sums, k_sums, largest);
    if (!covered && largest < kPolynomialRange) {
      degree = degree_index(largest);  // the guess was too low: the degree the group needs
      covered = fused_group(a, p, j0, count, first, degree, q_sums, k_sums, largest);
    }
    if (covered) {
      degree = std::min(degree_index(kGuessMargin * largest), kDegreeCount - 1);
      for (std::ptrdiff_t c = 0; c < count; ++c) {
        quadratic = (column_scale * p.wb[j0 + c]) * q_sums[c] + quadratic;
        trace = (column_scale * a.q_b[j0 + c]) * k_sums[c] + trace;
      }
      continue;
    }
    exponential_group(a, p, j0, count, first);
    for (std::ptrdiff_t c = 0; c < count; ++c) {
      const std::ptrdiff_t j = j0 + c;
      double* const e = p.columns + c * length - first;  // e[i], i in [first, np)
      if (p.symmetric) {
        for (std::ptrdiff_t i = first; i <= j; ++i) e[i] *= i == j ? 0.5 : 0.0;
      }
      Lane q_sum{}, k_sum{};
      if (a.K_inv != nullptr) {
        for (std::ptrdiff_t i = first; i < n; ++i) p.k_column[i] = a.K_inv[j * n + i] * a.q_a[i];
        for (std::ptrdiff_t i = first; i < np; i += kLane) {
          const Lane ei = load(e + i);
          q_sum = load(p.wa + i) * ei + q_sum;
          k_sum = load(p.k_column + i) * ei + k_sum;
        }
      } else {
        for (std::ptrdiff_t i = first; i < np; i += kLane) q_sum = load(p.wa + i) * load(e + i) + q_sum;
      }
      quadratic = (column_scale * p.wb[j]) * q_sum + quadratic;
      trace = (column_scale * a.q_b[j]) * k_sum + trace;
    }
  }
  PairResult r;
  for (std::ptrdiff_t l = 0; l < kLane; ++l) {
    r.quadratic += quadratic[l];
    r.trace += trace[l];
  }
  return r;
}

namespace {
/// A symmetric pair's mask on the first block of column j in the reverse pass (row
/// first + r, column first + c): 1 on and below the diagonal, 0 above. The pass keeps
/// G's lower triangle.
struct LowerMask {
  double w[kBlock][kBlock];
  constexpr LowerMask() : w{} {
    for (std::ptrdiff_t c = 0; c < kBlock; ++c) {
      for (std::ptrdiff_t r = 0; r < kBlock; ++r) w[c][r] = r < c ? 0.0 : 1.0;
    }
  }
};
constexpr LowerMask kLower{};

inline double lane_sum(Lane v) {
  double total = 0;
  for (std::ptrdiff_t l = 0; l < kLane; ++l) total += v[l];
  return total;
}

/// Column j of the reverse pass's G on one vector of rows i, from that vector of E's
/// column (see moment_pair_vjp); kq: K_inv's column j times q_a (unread without K_inv).
/// As t + t e with t = s q_b,j (beta_b,j w_a,i - K_inv,ij q_a,i), the column's two
/// weights folded into scalars: two or three operations a vector.
template <bool Masked>
inline Lane gradient_entries(const PairArgs& a, const PairPrep& p, double s_bar, std::ptrdiff_t j,
                             std::ptrdiff_t first, std::ptrdiff_t i, Lane e, const double* kq) {
  const double scale = s_bar * a.q_b[j];
  Lane t = (scale * a.beta_b[j]) * load(p.wa + i);
  if (a.K_inv != nullptr) t = load(kq + i) * (-scale) + t;
  Lane g = t * e + t;
  if constexpr (Masked) g *= load(&kLower.w[j - first][i - first]);
  return g;
}

/// Columns [j, j + C) of G into `out` (column c at out + c np, rows [first, np)), with
/// E formed and exponentiated at degree M in registers, as fused_columns does for the
/// forward sums; true when degree M covers the columns' largest |Delta| (`largest`),
/// and otherwise the columns are not to be used. K_inv's columns times q_a go to
/// p.columns. Forward: fused_columns' sums as well (into sums, ksums), from the same
/// exponentials by the same operations, so the same bits.
template <int C, int M, bool Forward>
bool gradient_columns(const PairArgs& a, const PairPrep& p, double s_bar, std::ptrdiff_t j, std::ptrdiff_t first,
                      double* out, double& largest, Lane* sums, Lane* ksums) {
  const std::ptrdiff_t np = p.np;
  const bool with_k = a.K_inv != nullptr;
  double* const kcols = p.columns;
  k_columns<C>(a, np, j, first, kcols);
  const GroupExponents<C> group(a, p, j);
  Lane most{}, q_sum[C]{}, k_sum[C]{};
  auto rows = [&]<bool Masked>(std::ptrdiff_t i) {
    Lane delta[C];
    group.form(i, delta, most);
    Lane e[C];
    expm1_taylor<M>(delta, e);
    for (int c = 0; c < C; ++c) {
      store(out + c * np + i, gradient_entries<Masked>(a, p, s_bar, j + c, first, i, e[c], kcols + c * np));
    }
    if constexpr (Forward) {
      if constexpr (Masked) {
        for (int c = 0; c < C; ++c) e[c] *= load(&kTriangle.w[j + c - first][i - first]);
      }
      const Lane wa = load(p.wa + i);
      for (int c = 0; c < C; ++c) q_sum[c] = wa * e[c] + q_sum[c];
      if (with_k) {
        for (int c = 0; c < C; ++c) k_sum[c] = load(kcols + c * np + i) * e[c] + k_sum[c];
      }
    }
  };
  std::ptrdiff_t i = first;
  if (p.symmetric) {
    for (; i < first + kBlock; i += kLane) rows.template operator()<true>(i);
  }
  for (; i < np; i += kLane) rows.template operator()<false>(i);
  largest = largest_lane(most);
  if constexpr (Forward) {
    for (int c = 0; c < C; ++c) {
      sums[c] = q_sum[c];
      ksums[c] = k_sum[c];
    }
  }
  return degree_covers<M>(largest);
}

/// gradient_columns over count <= kColumns columns at degree kDegrees[degree], with
/// the forward sums when `sums` is not null.
bool gradient_group(const PairArgs& a, const PairPrep& p, double s_bar, std::ptrdiff_t j, std::ptrdiff_t count,
                    std::ptrdiff_t first, int degree, double* out, double& largest, Lane* sums, Lane* ksums) {
  return with_degree(degree, [&]<int M>() {
    auto run = [&]<bool Forward>() {
      switch (count) {
        case 4: return gradient_columns<4, M, Forward>(a, p, s_bar, j, first, out, largest, sums, ksums);
        case 3: return gradient_columns<3, M, Forward>(a, p, s_bar, j, first, out, largest, sums, ksums);
        case 2: return gradient_columns<2, M, Forward>(a, p, s_bar, j, first, out, largest, sums, ksums);
        default: return gradient_columns<1, M, Forward>(a, p, s_bar, j, first, out, largest, sums, ksums);
      }
    };
    return sums != nullptr ? run.template operator()<true>() : run.template operator()<false>();
  });
}

/// A group of C columns of G (at g, column c at g + c np, rows [first, np)), added
/// where they go: rows += their sum across, col[j + c] = their sums down, and
/// GB += G_(:, j..j+C) B_(j..j+C, :), a rank-C update of the np x pd GB (leading
/// dimension np; B n x pd column-major). The columns and GB stay in L1. A general
/// pair's columns are whole (first = 0).
template <int C>
void gradient_update(std::ptrdiff_t n, std::ptrdiff_t np, std::ptrdiff_t pd, std::ptrdiff_t j, std::ptrdiff_t first,
                     const double* g, const double* B, double* rows, double* col, double* GB) {
  Lane sum[C]{};
  for (std::ptrdiff_t i = first; i < np; i += kLane) {
    Lane gi[C];
    for (int c = 0; c < C; ++c) gi[c] = load(g + c * np + i);
    Lane across = gi[0];
    for (int c = 1; c < C; ++c) across += gi[c];
    store(rows + i, load(rows + i) + across);
    for (int c = 0; c < C; ++c) sum[c] += gi[c];
    for (std::ptrdiff_t k = 0; k < pd; ++k) {
      Lane acc = load(GB + k * np + i);
      for (int c = 0; c < C; ++c) acc = gi[c] * B[k * n + j + c] + acc;
      store(GB + k * np + i, acc);
    }
  }
  for (int c = 0; c < C; ++c) col[j + c] = lane_sum(sum[c]);
}

/// A symmetric pair's group of C columns of its lower triangle L (at g, column c at
/// g + c np, rows [first, np) with zeros above the diagonal), added where they go, for
/// G = L + L^T - diag(L): gradient_update's sums and rank-C update of L's columns,
/// diag[j + c] = L_jj, and the mirrored part, GB_(j, :) += sum_(i > j) L_ij B_(i, :),
/// taken as L's columns against B's over the rows from `first` less the diagonal's term.
template <int C>
void symmetric_update(std::ptrdiff_t n, std::ptrdiff_t np, std::ptrdiff_t pd, std::ptrdiff_t j, std::ptrdiff_t first,
                      const double* g, const double* B, const double* B_padded, double* rows, double* col,
                      double* diag, double* GB) {
  gradient_update<C>(n, np, pd, j, first, g, B, rows, col, GB);
  for (int c = 0; c < C; ++c) diag[j + c] = g[c * np + j + c];
  // Up to 4 of L's columns against 2 of B's at a time: 8 accumulators, 4 + 1 loads, in
  // the registers of either vector width.
  constexpr int kHalf = C < 4 ? C : 4;
  constexpr std::ptrdiff_t kChunk = 2;
  for (int c0 = 0; c0 < C; c0 += kHalf) {
    for (std::ptrdiff_t k0 = 0; k0 < pd; k0 += kChunk) {
      const std::ptrdiff_t width = std::min(kChunk, pd - k0);
      Lane dot[kHalf][kChunk]{};
      for (std::ptrdiff_t i = first; i < np; i += kLane) {
        Lane gi[kHalf];
        for (int c = 0; c < kHalf; ++c) gi[c] = c0 + c < C ? load(g + (c0 + c) * np + i) : Lane{};
        for (std::ptrdiff_t k = 0; k < width; ++k) {
          const Lane b = load(B_padded + (k0 + k) * np + i);
          for (int c = 0; c < kHalf; ++c) dot[c][k] = gi[c] * b + dot[c][k];
        }
      }
      for (int c = 0; c < kHalf && c0 + c < C; ++c) {
        const std::ptrdiff_t jc = j + c0 + c;
        for (std::ptrdiff_t k = 0; k < width; ++k) {
          const std::ptrdiff_t column = k0 + k;
          GB[column * np + jc] += lane_sum(dot[c][k]) - diag[jc] * B[column * n + jc];
        }
      }
    }
  }
}

/// The pass's updates take this many columns of G at a time (two column groups), so
/// that GB is loaded and stored once per kUpdateColumns rank-one terms.
constexpr std::ptrdiff_t kUpdateColumns = 2 * kColumns;
static_assert(kUpdateColumns == 8 && kUpdateColumns <= kBlock, "with_update_count's cases; a symmetric pair's "
              "update shares one first block");

/// out(k0.., l0..) of out = L^T R, a KR x KC block: lanes down the columns, one
/// horizontal sum per entry (see transposed_product).
template <int KR, int KC>
void transposed_block(const double* L, const double* R, std::ptrdiff_t len, std::ptrdiff_t pd, std::ptrdiff_t k0,
                      std::ptrdiff_t l0, double* out) {
  Lane acc[KR][KC]{};
  for (std::ptrdiff_t i = 0; i < len; i += kLane) {
    Lane l[KR], r[KC];
    for (int k = 0; k < KR; ++k) l[k] = load(L + (k0 + k) * len + i);
    for (int c = 0; c < KC; ++c) r[c] = load(R + (l0 + c) * len + i);
    for (int k = 0; k < KR; ++k) {
      for (int c = 0; c < KC; ++c) acc[k][c] = l[k] * r[c] + acc[k][c];
    }
  }
  for (int k = 0; k < KR; ++k) {
    for (int c = 0; c < KC; ++c) out[(l0 + c) * pd + k0 + k] = lane_sum(acc[k][c]);
  }
}

/// out = L^T R (pd x pd), L and R len x pd column-major with leading dimension len, a
/// whole number of vectors: blocks of up to 3 x 3 entries, 9 accumulators and 6 loads
/// in the registers of any vector width.
void transposed_product(const double* L, const double* R, std::ptrdiff_t len, std::ptrdiff_t pd, double* out) {
  constexpr std::ptrdiff_t kEdge = 3;
  for (std::ptrdiff_t k0 = 0; k0 < pd; k0 += kEdge) {
    for (std::ptrdiff_t l0 = 0; l0 < pd; l0 += kEdge) {
      const std::ptrdiff_t rows = std::min(kEdge, pd - k0), cols = std::min(kEdge, pd - l0);
      const auto run = [&]<int KR>() {
        switch (cols) {
          case 3: transposed_block<KR, 3>(L, R, len, pd, k0, l0, out); break;
          case 2: transposed_block<KR, 2>(L, R, len, pd, k0, l0, out); break;
          default: transposed_block<KR, 1>(L, R, len, pd, k0, l0, out); break;
        }
      };
      switch (rows) {
        case 3: run.template operator()<3>(); break;
        case 2: run.template operator()<2>(); break;
        default: run.template operator()<1>(); break;
      }
    }
  }
}

/// f.template operator()<count>() for count in 1..kUpdateColumns.
template <typename F>
void with_update_count(std::ptrdiff_t count, F&& f) {
  switch (count) {
    case 8: f.template operator()<8>(); break;
    case 7: f.template operator()<7>(); break;
    case 6: f.template operator()<6>(); break;
    case 5: f.template operator()<5>(); break;
    case 4: f.template operator()<4>(); break;
    case 3: f.template operator()<3>(); break;
    case 2: f.template operator()<2>(); break;
    default: f.template operator()<1>(); break;
  }
}
}  // namespace

void moment_pair_vjp(const PairVjpArgs& v) {
  const FlushSubnormals flush;
  const PairArgs& a = v.pair;
  const std::ptrdiff_t n = a.n, d = a.d;
  const PairPrep p = prepare_pair(a);
  const std::ptrdiff_t np = p.np;
  const bool own = v.product_d < 0;
  const std::ptrdiff_t pd = own ? d : v.product_d;
  const CMapM A(own ? a.A : v.product_A, n, pd), B(own ? a.B : v.product_B, n, pd);
  // G = s (beta_a beta_b^T - K_inv) o Q, with Q = q_a q_b^T o (1 + E) = exp(M) the
  // pair's uncentred second-moment matrix, kColumns columns of np rows (zero past n) at
  // a time:
  //   G_ij = s q_b,j (beta_b,j w_a,i - K_inv,ij q_a,i) (1 + E_ij),  w_a = beta_a o q_a.
  // E is exponentiated in registers at a degree guessed as moment_pair guesses it, or,
  // past the polynomial's range, formed by exponential_group. kUpdateColumns columns at
  // a time go to a buffer, from which, still in L1, they are summed by row (into `rows`,
  // row_terms' tail, free after prepare_pair) and by column, and added to GB = G B as a
  // rank-kUpdateColumns update (gradient_update): G is never stored whole, and B's
  // product needs no packing of it. A symmetric pair forms the lower triangle of its
  // (symmetric) G only, and symmetric_update adds the mirrored part.
  double* const rows = a.work + 2 * np * d;
  double* const GB_store = a.work + pair_work_size(n, d);  // np x pd
  double* const group = GB_store + np * pd;                // kUpdateColumns x np
  double* const diag = group + np * kUpdateColumns;        // np: L's diagonal
  double* const B_padded = diag + np;                      // np x pd: B, zero past n; then Z's factors
  std::fill(rows, rows + np, 0.0);
  std::fill(GB_store, GB_store + np * pd, 0.0);
  if (p.symmetric) {
    for (std::ptrdiff_t k = 0; k < pd; ++k) {
      std::copy(B.data() + k * n, B.data() + (k + 1) * n, B_padded + k * np);
      std::fill(B_padded + k * np + n, B_padded + (k + 1) * np, 0.0);
    }
  }
  // With v.forward, moment_pair's sums too, group by group in its order and by its
  // operations (the same degrees, weights and accumulations), so the same bits.
  const bool forward = v.forward != nullptr;
  Lane quadratic{}, trace{};
  const double column_scale = p.symmetric ? 2.0 : 1.0;
  int degree = kDegreeCount - 1;
  for (std::ptrdiff_t u0 = 0; u0 < n; u0 += kUpdateColumns) {
    const std::ptrdiff_t first = p.symmetric ? u0 : 0, length = np - first;  // u0 is a whole block
    for (std::ptrdiff_t j0 = u0; j0 < std::min(u0 + kUpdateColumns, n); j0 += kColumns) {
      const std::ptrdiff_t count = std::min(kColumns, n - j0);
      double* const out = group + (j0 - u0) * np;
      double largest = 0;
      Lane q_sums[kColumns], k_sums[kColumns];
      Lane* const sums = forward ? q_sums : nullptr;
      bool covered = gradient_group(a, p, v.s_bar, j0, count, first, degree, out, largest, sums, k_sums);
      if (!covered && largest < kPolynomialRange) {
        degree = degree_index(largest);  // the guess was too low: the degree the group needs
        covered = gradient_group(a, p, v.s_bar, j0, count, first, degree, out, largest, sums, k_sums);
      }
      if (covered) {
        degree = std::min(degree_index(kGuessMargin * largest), kDegreeCount - 1);
        if (forward) {
          for (std::ptrdiff_t c = 0; c < count; ++c) {
            quadratic = (column_scale * p.wb[j0 + c]) * q_sums[c] + quadratic;
            trace = (column_scale * a.q_b[j0 + c]) * k_sums[c] + trace;
          }
        }
        continue;
      }
      exponential_group(a, p, j0, count, first);
      for (std::ptrdiff_t c = 0; c < count; ++c) {
        const std::ptrdiff_t j = j0 + c;
        const double* const e = p.columns + c * length - first;  // e[i], i in [first, np)
        if (a.K_inv != nullptr) {
          for (std::ptrdiff_t i = first; i < n; ++i) p.k_column[i] = a.K_inv[j * n + i] * a.q_a[i];
        }
        std::ptrdiff_t i = first;
        if (p.symmetric) {
          for (; i < first + kBlock; i += kLane)
            store(out + c * np + i, gradient_entries<true>(a, p, v.s_bar, j, first, i, load(e + i), p.k_column));
        }
        for (; i < np; i += kLane)
          store(out + c * np + i, gradient_entries<false>(a, p, v.s_bar, j, first, i, load(e + i), p.k_column));
        if (forward) {
          // moment_pair's general path: E weighted 0 above the diagonal and 1/2 on it.
          Lane q_sum{}, k_sum{};
          for (i = first; i < np; i += kLane) {
            Lane ei = load(e + i);
            if (p.symmetric && i < first + kBlock) ei *= load(&kTriangle.w[j - first][i - first]);
            q_sum = load(p.wa + i) * ei + q_sum;
            if (a.K_inv != nullptr) k_sum = load(p.k_column + i) * ei + k_sum;
          }
          quadratic = (column_scale * p.wb[j]) * q_sum + quadratic;
          trace = (column_scale * a.q_b[j]) * k_sum + trace;
        }
      }
    }
    with_update_count(std::min(kUpdateColumns, n - u0), [&]<int C>() {
      if (p.symmetric) {
        symmetric_update<C>(n, np, pd, u0, first, group, B.data(), B_padded, rows, v.col, diag, GB_store);
      } else {
        gradient_update<C>(n, np, pd, u0, 0, group, B.data(), rows, v.col, GB_store);
      }
    });
  }
  Eigen::Map<Eigen::VectorXd> row(v.row, n), col(v.col, n);
  const Eigen::Map<const Mat, 0, Eigen::OuterStride<>> GB(GB_store, n, pd, Eigen::OuterStride<>(np));
  if (p.symmetric) {
    // G = L + L^T - diag(L): a row of G sums its row of L and, past the diagonal, its
    // column of L.
    for (std::ptrdiff_t i = 0; i < n; ++i) row[i] = rows[i] + col[i] - diag[i];
    col = row;
  } else {
    row = Eigen::Map<const Eigen::VectorXd>(rows, n);
  }
  // In index order: Eigen's vectorised sum would depend on the caller's buffer alignment.
  double G_sum = 0;
  for (std::ptrdiff_t i = 0; i < n; ++i) G_sum += row[i];
  *v.G_sum = G_sum;
  if (forward) {
    *v.forward = {};
    for (std::ptrdiff_t l = 0; l < kLane; ++l) {
      v.forward->quadratic += quadratic[l];
      v.forward->trace += trace[l];
    }
  }
  if (v.AGB != nullptr) {
    // As coefficient loops: at these sizes a blocked product's packing of A^T costs
    // more than its arithmetic.
    MapM AGB(v.AGB, pd, pd);
    AGB.noalias() = A.transpose().lazyProduct(GB);
  }
  if (v.Z != nullptr) {
    // Z = P + P^T with one product P = L^T R over stacked columns, zero past n:
    //   L = [A; B], R = [G B + 1/2 diag(row) A; 1/2 diag(col) B],
    // P = A^T G B + 1/2 (A^T diag(row) A + B^T diag(col) B), the halves symmetric; a
    // symmetric pair's (B = A, col = row) L = A, R = G B + diag(row) A. One pd x 2n x pd
    // product in place of three pd x n x pd ones, each of whose entries was a dot
    // product with its own horizontal sum.
    // A symmetric pair's L = A is B_padded already (B = A, zero past n).
    const bool same = p.symmetric && A.data() == B.data();
    const std::ptrdiff_t len = same ? np : 2 * np;
    double* const stacked = B_padded + np * pd;  // L of a general pair, len x pd
    double* const R = stacked + 2 * np * pd;     // len x pd
    double* const P = R + 2 * np * pd;           // pd x pd
    const double half = same ? 1.0 : 0.5;
    for (std::ptrdiff_t k = 0; k < pd; ++k) {
      double* const r = R + k * len;
      const double *const ak = A.data() + k * n, *const gb = GB_store + k * np;
      for (std::ptrdiff_t i = 0; i < n; ++i) r[i] = gb[i] + half * row[i] * ak[i];
      std::fill(r + n, r + np, 0.0);
      if (!same) {
        double* const l = stacked + k * len;
        const double* const bk = B.data() + k * n;
        std::copy(ak, ak + n, l);
        std::fill(l + n, l + np, 0.0);
        std::copy(bk, bk + n, l + np);
        std::fill(l + np + n, l + 2 * np, 0.0);
        for (std::ptrdiff_t i = 0; i < n; ++i) r[np + i] = 0.5 * col[i] * bk[i];
        std::fill(r + np + n, r + 2 * np, 0.0);
      }
    }
    transposed_product(same ? B_padded : stacked, R, len, pd, P);
    for (std::ptrdiff_t c = 0; c < pd; ++c) {
      for (std::ptrdiff_t r = 0; r < pd; ++r) v.Z[c * pd + r] = P[c * pd + r] + P[r * pd + c];
    }
  }
}

void quadratic_forms(const QuadraticFormArgs& q) {
  const std::ptrdiff_t n = q.n, d = q.d, np = panel_padded(n);
  double* const tail = q.work;
  double* const product = tail + np * d;
  double* const c = product + np * d;
  row_terms(n, d, q.M, q.T, np, tail, product, c);
  std::copy(c, c + n, q.c);
  if (q.out != nullptr) {
    for (std::ptrdiff_t k = 0; k < d; ++k) std::copy(product + k * np, product + k * np + n, q.out + k * n);
  }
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

namespace {
/// |L_inv x|^2 over the panel form of L_inv (pack_triangle_panels), x padded with zeros
/// to np: panel by panel, h = L_inv x over the panel's rows (eight dot products, reduced
/// once per panel), and, with v not null, v += panel^T h while the panel is still in L1,
/// so that v (np, zeroed here) ends as L_inv^T L_inv x.
double panel_walk(const double* panels, std::ptrdiff_t np, const double* x, double* v_out) {
  using Block = Eigen::Matrix<double, kPanelRows, 1>;
  using Rows = Eigen::Matrix<double, kPanelRows, kPanelRows>;
  if (v_out != nullptr) std::fill(v_out, v_out + np, 0.0);
  double squared = 0;
  const double* panel = panels;
  for (std::ptrdiff_t p = 0; p < np / kPanelRows; ++p) {
    const std::ptrdiff_t width = (p + 1) * kPanelRows;
    Rows acc = Rows::Zero();  // column r: the partial sums of row r
    for (std::ptrdiff_t c = 0; c < width; c += kPanelRows) {
      const Block xc = Eigen::Map<const Block>(x + c);
      for (std::ptrdiff_t row = 0; row < kPanelRows; ++row)
        acc.col(row) += Eigen::Map<const Block>(panel + kPanelRows * (c + row)).cwiseProduct(xc);
    }
    const Block h = acc.colwise().sum().transpose();
    squared += h.squaredNorm();
    if (v_out != nullptr) {
      for (std::ptrdiff_t c = 0; c < width; c += kPanelRows) {
        Block vc = Eigen::Map<Block>(v_out + c);
        for (std::ptrdiff_t row = 0; row < kPanelRows; ++row)
          vc += h(row) * Eigen::Map<const Block>(panel + kPanelRows * (c + row));
        Eigen::Map<Block>(v_out + c) = vc;
      }
    }
    panel += kPanelRows * width;
  }
  return squared;
}
}  // namespace

double inverse_quadratic(const InverseQuadraticArgs& a) {
  const FlushSubnormals flush;
  const std::ptrdiff_t np = panel_padded(a.n);
  std::copy(a.v, a.v + a.n, a.work);
  std::fill(a.work + a.n, a.work + np, 0.0);
  return panel_walk(a.L_inv_panels, np, a.work, nullptr);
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
  const bool want_v = a.variance_gradient != nullptr;
  const double squared = panel_walk(a.L_inv_panels, np, a.work, want_v ? v.data() : nullptr);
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
  const double jitter = a.jitter_relative * sf2;
  Kj.diagonal().array() += jitter;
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
  Mat dF_dKmm = -0.5 * Palpha * Palpha.transpose() - (0.5 / sn2) * C * PAt.transpose();
  // The jitter moves with sf^2: d(jitter I)/d log sf = 2 jitter I.
  const double jitter_term = 2.0 * jitter * dF_dKmm.trace();
  Mat Emm = dF_dKmm.cwiseProduct(Kmm);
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
  g[D] = 2.0 * W.sum() + 2.0 * Emm.sum() + jitter_term - N * sf2 / sn2;
  const double trace_Binv = LB.solve(Mat::Identity(m, m)).trace();
  const double M = static_cast<double>(m);
  const double dF_dsn2 = 0.5 * (alpha.squaredNorm() - (N - M + trace_Binv) / sn2) + (N * sf2 - sn2 * AAt.trace()) / (2 * sn2 * sn2);
  g[D + 1] = 2.0 * sn2 * dF_dsn2;
  for (Eigen::Index d = 0; d < D + 2; ++d) g[d] = -g[d];
  return {-bound, true};
}

}  // namespace gpmpc::gp::kernels::GPMPC_KERNEL_NAMESPACE
