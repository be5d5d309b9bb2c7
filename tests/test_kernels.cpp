// Every instruction-set variant of the GP kernels this CPU can run gives the baseline
// x86-64 variant's results, and the point kernel gives a plain evaluation's.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>
#if defined(__x86_64__)
#include <xmmintrin.h>
#endif

#include "components/random.hpp"
#include "controllers/gp/kernels/kernels.hpp"

namespace gpmpc::gp::kernels {
namespace {

std::vector<double> random_vector(std::size_t size, std::uint64_t seed, double scale) {
  Random r(seed);
  std::vector<double> v(size);
  for (auto& x : v) x = scale * (2 * r.uniform() - 1);
  return v;
}

// A random symmetric n x n matrix (column-major), as K^-1 is: a diagonal pair's kernel
// sums only the lower half of E against it.
std::vector<double> symmetric_matrix(std::ptrdiff_t n, std::uint64_t seed, double scale) {
  auto M = random_vector(static_cast<std::size_t>(n * n), seed, scale);
  for (std::ptrdiff_t j = 0; j < n; ++j) {
    for (std::ptrdiff_t i = 0; i < j; ++i) M[static_cast<std::size_t>(j * n + i)] = M[static_cast<std::size_t>(i * n + j)];
  }
  return M;
}

// A pair's random terms for the long-double tests, from seeds seed .. seed + 9: rows
// A, B (n x d), a symmetric T scaled by `size`, s scaled by `size`, q > 0, beta and a
// symmetric K_inv. general() and diagonal() point PairArgs at them; diagonal() passes
// A's terms twice, the symmetric shortcut.
struct PairData {
  std::ptrdiff_t n, d;
  std::vector<double> A, B, T, sa, sb, qa, qb, ba, bb, Kinv;
  PairData(std::ptrdiff_t rows, std::ptrdiff_t inputs, std::uint64_t seed, double size)
      : n(rows), d(inputs), A(random_vector(n * d, seed, 1.5)), B(random_vector(n * d, seed + 1, 1.5)),
        T(random_vector(d * d, seed + 2, 0.8 * size)), sa(random_vector(n, seed + 3, 2.0 * size)),
        sb(random_vector(n, seed + 4, 2.0 * size)), qa(random_vector(n, seed + 5, 0.4)),
        qb(random_vector(n, seed + 6, 0.4)), ba(random_vector(n, seed + 7, 3.0)), bb(random_vector(n, seed + 8, 3.0)),
        Kinv(symmetric_matrix(n, seed + 9, 2.0)) {
    for (std::ptrdiff_t i = 0; i < d; ++i) {
      for (std::ptrdiff_t j = 0; j < i; ++j) T[static_cast<std::size_t>(j * d + i)] = T[static_cast<std::size_t>(i * d + j)];
    }
    for (auto* q : {&qa, &qb}) {
      for (auto& x : *q) x += 0.5;
    }
  }
  PairArgs general(double c0, bool with_k, double* work) const {
    return {n, d, A.data(), B.data(), T.data(), sa.data(), sb.data(), c0, qa.data(), qb.data(),
            ba.data(), bb.data(), with_k ? Kinv.data() : nullptr, work};
  }
  PairArgs diagonal(double c0, bool with_k, double* work) const {
    return {n, d, A.data(), A.data(), T.data(), sa.data(), sa.data(), c0, qa.data(), qa.data(),
            ba.data(), ba.data(), with_k ? Kinv.data() : nullptr, work};
  }
  /// Entry (row, col) of the column-major M of `rows` rows, in long double.
  static long double at(const std::vector<double>& M, std::ptrdiff_t row, std::ptrdiff_t col, std::ptrdiff_t rows) {
    return static_cast<long double>(M[static_cast<std::size_t>(col * rows + row)]);
  }
  /// Delta_ij of kernels.hpp in plain long-double loops; `diag`: the diagonal pair's.
  long double exponent(double c0, bool diag, std::ptrdiff_t i, std::ptrdiff_t j) const {
    const auto& Bm = diag ? A : B;
    long double delta = c0 - at(sa, i, 0, n) - at(diag ? sa : sb, j, 0, n);
    for (std::ptrdiff_t r = 0; r < d; ++r) {
      for (std::ptrdiff_t c = 0; c < d; ++c) {
        delta += 0.5L * at(A, i, r, n) * at(T, r, c, d) * at(A, i, c, n) +
                 0.5L * at(Bm, j, r, n) * at(T, r, c, d) * at(Bm, j, c, n) + at(A, i, r, n) * at(T, r, c, d) * at(Bm, j, c, n);
      }
    }
    return delta;
  }
};

TEST(Kernels, EveryVariantMatchesTheBaseline) {
  const std::ptrdiff_t n = 37, d = 5;
  const auto A = random_vector(n * d, 1, 1.0), B = random_vector(n * d, 2, 1.0);
  auto T = random_vector(d * d, 3, 0.1);
  const auto ba = random_vector(n, 6, 2.0), bb = random_vector(n, 7, 2.0);
  const auto Kinv = symmetric_matrix(n, 8, 1.0);
  for (std::ptrdiff_t i = 0; i < d; ++i) {
    for (std::ptrdiff_t j = 0; j < i; ++j) T[j * d + i] = T[i * d + j];  // symmetric
  }
  const auto sa = random_vector(n, 4, 0.1), sb = random_vector(n, 5, 0.1);
  auto qa = random_vector(n, 13, 0.5), qb = random_vector(n, 14, 0.5);
  for (auto* q : {&qa, &qb}) {
    for (auto& x : *q) x += 0.6;  // q = E[k] > 0
  }
  std::vector<double> work(static_cast<std::size_t>(pair_vjp_work_size(n, d, d)));
  PairArgs p{n, d, A.data(), B.data(), T.data(), sa.data(), sb.data(), -0.3, qa.data(), qb.data(),
             ba.data(), bb.data(), Kinv.data(), work.data()};
  PairArgs diagonal = p;
  diagonal.B = p.A;
  diagonal.s_b = p.s_a;
  diagonal.q_b = p.q_a;
  diagonal.beta_b = p.beta_a;  // the same pointers throughout: the symmetric shortcut

  // Evidence inputs: squared differences of random points, a target, hyperparameters.
  const auto X = random_vector(n * d, 9, 1.0);
  std::vector<std::vector<double>> S(d, std::vector<double>(n * n));
  std::vector<const double*> Sp;
  for (std::ptrdiff_t k = 0; k < d; ++k) {
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      for (std::ptrdiff_t j = 0; j < n; ++j) {
        const double diff = X[k * n + i] - X[k * n + j];
        S[k][j * n + i] = diff * diff;
      }
    }
    Sp.push_back(S[k].data());
  }
  const auto y = random_vector(n, 10, 1.0);
  std::vector<double> theta{-0.2, 0.1, 0.3, -0.4, 0.0, 0.2, -2.0};
  std::vector<double> Kf(n * n), K(n * n), W(n * n), scratch(n * n), alpha(n), gradient(d + 2);
  EvidenceArgs e{n, d, Sp.data(), y.data(), theta.data(), gradient.data(), Kf.data(), K.data(), W.data(), scratch.data(), alpha.data()};

  const auto& base = available(0);
  ASSERT_EQ(base.name, "x86-64");
  const auto pair0 = base.moment_pair(p);
  const auto diagonal0 = base.moment_pair(diagonal);
  // The symmetric shortcut against the general path on the same (symmetric) data.
  PairArgs general = diagonal;
  std::vector<double> A_copy = A;
  general.B = A_copy.data();
  const auto general0 = base.moment_pair(general);
  EXPECT_NEAR(diagonal0.quadratic, general0.quadratic, 1e-12 * std::abs(general0.quadratic));
  EXPECT_NEAR(diagonal0.trace, general0.trace, 1e-12 * std::abs(general0.trace));
  const auto evidence0 = base.evidence(e);
  const auto gradient0 = gradient;
  ASSERT_TRUE(evidence0.factorised);
  for (std::size_t v = 0; v < available_count(); ++v) {
    SCOPED_TRACE(std::string(available(v).name));
    const auto pair = available(v).moment_pair(p);
    // Different vector widths sum in different orders: agreement to ~1e-15 relative
    // of the summed magnitudes; 1e-12 relative is a safe bound.
    EXPECT_NEAR(pair.quadratic, pair0.quadratic, 1e-12 * std::abs(pair0.quadratic));
    EXPECT_NEAR(pair.trace, pair0.trace, 1e-12 * std::abs(pair0.trace) + 1e-12);
    const auto diag = available(v).moment_pair(diagonal);
    EXPECT_NEAR(diag.quadratic, diagonal0.quadratic, 1e-12 * std::abs(diagonal0.quadratic));
    const auto ev = available(v).evidence(e);
    EXPECT_TRUE(ev.factorised);
    EXPECT_NEAR(ev.value, evidence0.value, 1e-11 * std::abs(evidence0.value));
    for (std::size_t i = 0; i < gradient.size(); ++i) {
      EXPECT_NEAR(gradient[i], gradient0[i], 1e-9 * std::max(1.0, std::abs(gradient0[i]))) << i;
    }
  }
  EXPECT_FALSE(active().name.empty());
  // The reverse pass of a pair: its G sum against the forward kernel's numbers. With the
  // uncentred Q = q q^T o (1 + E): 1^T (s (beta beta^T - K_inv) o Q) 1 = s (quadratic +
  // (beta_a^T q)(beta_b^T q) - trace - q^T K_inv q), and the variants.
  double bq = 0, bbq = 0, qKq = 0;
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    bq += ba[static_cast<std::size_t>(i)] * qa[static_cast<std::size_t>(i)];
    bbq += diagonal.beta_b[i] * qa[static_cast<std::size_t>(i)];
    for (std::ptrdiff_t j = 0; j < n; ++j)
      qKq += qa[static_cast<std::size_t>(i)] * Kinv[static_cast<std::size_t>(j * n + i)] * qa[static_cast<std::size_t>(j)];
  }
  std::vector<double> row0(n), col0(n), AGB0(d * d), row(n), col(n), AGB(d * d);
  double sum0 = 0, sum = 0;
  PairVjpArgs v0{diagonal, 0.7, row0.data(), col0.data(), AGB0.data(), &sum0};
  base.moment_pair_vjp(v0);
  const double expected_sum = 0.7 * (diagonal0.quadratic + bq * bbq - diagonal0.trace - qKq);
  EXPECT_NEAR(sum0, expected_sum, 1e-12 * (std::abs(diagonal0.quadratic) + std::abs(bq * bbq) + std::abs(diagonal0.trace) + std::abs(qKq)));
  for (std::size_t k = 0; k < available_count(); ++k) {
    SCOPED_TRACE(std::string(available(k).name));
    PairVjpArgs vk{diagonal, 0.7, row.data(), col.data(), AGB.data(), &sum};
    available(k).moment_pair_vjp(vk);
    EXPECT_NEAR(sum, sum0, 1e-12 * (1 + std::abs(sum0)));
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      EXPECT_NEAR(row[static_cast<std::size_t>(i)], row0[static_cast<std::size_t>(i)], 1e-12 * (1 + std::abs(row0[static_cast<std::size_t>(i)])));
      EXPECT_NEAR(col[static_cast<std::size_t>(i)], col0[static_cast<std::size_t>(i)], 1e-12 * (1 + std::abs(col0[static_cast<std::size_t>(i)])));
    }
    for (std::size_t i = 0; i < AGB.size(); ++i) EXPECT_NEAR(AGB[i], AGB0[i], 1e-11 * (1 + std::abs(AGB0[i])));
  }
}

// A pair's centred sums against plain long-double loops with expm1l, in every variant:
// exponents Delta up to |Delta| = 11.9 (the range reduction's k up to 17); scaled by
// 0.02, exponents all below 0.34, where the kernel skips the range reduction (the
// polynomial then spans most of its interval); scaled by 0.002 and 2e-4, exponents
// where the polynomial's lower degrees (8 and below) take over, their column groups
// crossing from one degree's range into the next's; and scaled by 1e-9, exponents near
// zero, where exp(Delta) - 1 would keep only seven digits of each entry (that form fails
// this test).
TEST(Kernels, PairSumsOfEveryVariantMatchLongDoubleExpm1) {
  const std::ptrdiff_t n = 29, d = 4;
  for (const double size : {1.0, 0.02, 0.002, 2e-4, 1e-9}) {
    SCOPED_TRACE(size);
    const PairData data(n, d, 21, size);
    const double c0 = 0.4 * size;
    std::vector<double> work(static_cast<std::size_t>(pair_work_size(n, d)));
    const PairArgs general = data.general(c0, true, work.data()), diagonal = data.diagonal(c0, true, work.data());
    for (const PairArgs* args : {&general, &diagonal}) {
      const bool diag = args == &diagonal;
      SCOPED_TRACE(diag ? "diagonal" : "general");
      const auto at = PairData::at;
      const auto& qbm = diag ? data.qa : data.qb;
      const auto& bbm = diag ? data.ba : data.bb;
      long double quadratic = 0, trace = 0, quadratic_size = 0, trace_size = 0, largest = 0;
      for (std::ptrdiff_t i = 0; i < n; ++i) {
        for (std::ptrdiff_t j = 0; j < n; ++j) {
          const long double delta = data.exponent(c0, diag, i, j);
          largest = std::max(largest, std::abs(delta));
          const long double e = std::expm1(delta);
          const long double w = at(data.ba, i, 0, n) * at(data.qa, i, 0, n) * at(bbm, j, 0, n) * at(qbm, j, 0, n);
          const long double k = at(data.Kinv, i, j, n) * at(data.qa, i, 0, n) * at(qbm, j, 0, n);
          quadratic += w * e;
          trace += k * e;
          quadratic_size += std::abs(w * e);
          trace_size += std::abs(k * e);
        }
      }
      if (size == 1.0) {
        EXPECT_GT(largest, 6.0);  // measured 11.9: the range reduction reaches |k| = 17
      } else if (size == 0.02) {
        // every exponent on the path without range reduction, most of its interval used
        EXPECT_LT(largest, 0.34L);
        EXPECT_GT(largest, 0.15L);
      } else if (size == 0.002) {
        EXPECT_LT(largest, 0.038L);  // degree 8 covers every group
        EXPECT_GT(largest, 0.0174L);  // and degree 7 not all
      } else if (size == 2e-4) {
        EXPECT_LT(largest, 0.00626L);  // degree 6
        EXPECT_GT(largest, 0.00153L);  // and not 5
      }
      for (std::size_t v = 0; v < available_count(); ++v) {
        SCOPED_TRACE(std::string(available(v).name));
        const auto r = available(v).moment_pair(*args);
        // Each entry to a few ulp, summed: 1e-14 of the summed magnitudes.
        EXPECT_NEAR(r.quadratic, static_cast<double>(quadratic), 1e-14 * static_cast<double>(quadratic_size));
        EXPECT_NEAR(r.trace, static_cast<double>(trace), 1e-14 * static_cast<double>(trace_size));
      }
    }
  }
}

// The reverse pass of a pair, in every variant, against plain long-double loops over
// the whole n x n G: row and column sums, G's sum, and A^T G B and Z over product
// matrices that are not the exponent's (as moment_match_vjp passes the exponent over
// the inputs Sigma covers and the products over the ones whose adjoint it wants). A
// general pair without K_inv and a diagonal one with it (the symmetric path, which
// keeps G's lower triangle); exponents up to 11.9 (the general expm1) and scaled by
// 0.002 (the polynomial in registers); n = 29 is not a whole number of blocks.
TEST(Kernels, PairReversePassOfEveryVariantMatchesPlainLoops) {
  const std::ptrdiff_t n = 29, d = 4, pd = 5;
  for (const double size : {1.0, 0.002}) {
    SCOPED_TRACE(size);
    const PairData data(n, d, 41, size);
    const auto PA = random_vector(n * pd, 51, 1.0), PB = random_vector(n * pd, 52, 1.0);
    const double c0 = 0.4 * size, s_bar = -0.7;
    // The workspace starts as NaN: a kernel that read a padded entry it had not written
    // would turn its products into NaN.
    std::vector<double> work(static_cast<std::size_t>(pair_vjp_work_size(n, d, pd)),
                             std::numeric_limits<double>::quiet_NaN());
    const PairArgs general = data.general(c0, false, work.data()), diagonal = data.diagonal(c0, true, work.data());
    for (const PairArgs* args : {&general, &diagonal}) {
      const bool diag = args == &diagonal;
      SCOPED_TRACE(diag ? "diagonal" : "general");
      const auto at = PairData::at;
      const auto& PBm = diag ? PA : PB;
      const auto& qbm = diag ? data.qa : data.qb;
      const auto& bbm = diag ? data.ba : data.bb;
      std::vector<long double> G(static_cast<std::size_t>(n * n));
      long double magnitude = 0;
      for (std::ptrdiff_t i = 0; i < n; ++i) {
        for (std::ptrdiff_t j = 0; j < n; ++j) {
          const long double q = at(data.qa, i, 0, n) * at(qbm, j, 0, n) * std::exp(data.exponent(c0, diag, i, j));
          const long double k = diag ? at(data.Kinv, i, j, n) : 0.0L;
          const long double g = s_bar * (at(data.ba, i, 0, n) * at(bbm, j, 0, n) - k) * q;
          G[static_cast<std::size_t>(j * n + i)] = g;
          magnitude += std::abs(g);
        }
      }
      std::vector<long double> row(static_cast<std::size_t>(n)), col(static_cast<std::size_t>(n));
      long double sum = 0;
      for (std::ptrdiff_t i = 0; i < n; ++i) {
        for (std::ptrdiff_t j = 0; j < n; ++j) {
          const long double g = G[static_cast<std::size_t>(j * n + i)];
          row[static_cast<std::size_t>(i)] += g;
          col[static_cast<std::size_t>(j)] += g;
          sum += g;
        }
      }
      std::vector<long double> AGB(static_cast<std::size_t>(pd * pd)), Z(static_cast<std::size_t>(pd * pd));
      long double product_size = 0;
      for (std::ptrdiff_t r = 0; r < pd; ++r) {
        for (std::ptrdiff_t c = 0; c < pd; ++c) {
          long double v = 0, z = 0;
          for (std::ptrdiff_t i = 0; i < n; ++i) {
            z += at(PA, i, r, n) * row[static_cast<std::size_t>(i)] * at(PA, i, c, n) +
                 at(PBm, i, r, n) * col[static_cast<std::size_t>(i)] * at(PBm, i, c, n);
            for (std::ptrdiff_t j = 0; j < n; ++j) {
              const long double g = G[static_cast<std::size_t>(j * n + i)];
              v += at(PA, i, r, n) * g * at(PBm, j, c, n);
              product_size += std::abs(at(PA, i, r, n) * g * at(PBm, j, c, n));
            }
          }
          AGB[static_cast<std::size_t>(c * pd + r)] = v;
          Z[static_cast<std::size_t>(c * pd + r)] = z;
        }
      }
      for (std::ptrdiff_t r = 0; r < pd; ++r) {
        for (std::ptrdiff_t c = 0; c < pd; ++c) {
          Z[static_cast<std::size_t>(c * pd + r)] += AGB[static_cast<std::size_t>(c * pd + r)] + AGB[static_cast<std::size_t>(r * pd + c)];
        }
      }
      for (std::size_t k = 0; k < available_count(); ++k) {
        SCOPED_TRACE(std::string(available(k).name));
        std::vector<double> rv(static_cast<std::size_t>(n)), cv(static_cast<std::size_t>(n)), agb(static_cast<std::size_t>(pd * pd)),
            zv(static_cast<std::size_t>(pd * pd));
        double gs = 0;
        PairVjpArgs v{*args, s_bar, rv.data(), cv.data(), agb.data(), &gs, zv.data(), PA.data(), PBm.data(), pd};
        available(k).moment_pair_vjp(v);
        // With the forward sums asked for too: moment_pair's bits, and the same reverse
        // terms bit for bit (the same exponentials, whichever expm1 path).
        {
          std::vector<double> rf(rv.size()), cf(cv.size()), agbf(agb.size()), zf(zv.size());
          double gsf = 0;
          PairResult forward{-1, -1};
          PairVjpArgs vf{*args, s_bar, rf.data(), cf.data(), agbf.data(), &gsf, zf.data(), PA.data(), PBm.data(), pd,
                         &forward};
          available(k).moment_pair_vjp(vf);
          const PairResult expected = available(k).moment_pair(*args);
          EXPECT_EQ(forward.quadratic, expected.quadratic);
          EXPECT_EQ(forward.trace, expected.trace);
          EXPECT_EQ(gsf, gs);
          EXPECT_EQ(rf, rv);
          EXPECT_EQ(cf, cv);
          EXPECT_EQ(agbf, agb);
          EXPECT_EQ(zf, zv);
        }
        // Without AGB (the moment-matching callers read Z alone): the same Z, bit for bit.
        {
          std::vector<double> rz(rv.size()), cz(cv.size()), zz(zv.size());
          double gsz = 0;
          PairVjpArgs vz{*args, s_bar, rz.data(), cz.data(), nullptr, &gsz, zz.data(), PA.data(), PBm.data(), pd};
          available(k).moment_pair_vjp(vz);
          EXPECT_EQ(zz, zv);
          EXPECT_EQ(rz, rv);
        }
        // Round-off: a few ulp of the summed magnitudes (the sums reorder by vector
        // width, and exp against expm1 + 1 differ by an ulp of Q); 1e-13 of them.
        const double tolerance = 1e-13 * static_cast<double>(magnitude);
        EXPECT_NEAR(gs, static_cast<double>(sum), tolerance);
        for (std::ptrdiff_t i = 0; i < n; ++i) {
          EXPECT_NEAR(rv[static_cast<std::size_t>(i)], static_cast<double>(row[static_cast<std::size_t>(i)]), tolerance) << i;
          EXPECT_NEAR(cv[static_cast<std::size_t>(i)], static_cast<double>(col[static_cast<std::size_t>(i)]), tolerance) << i;
        }
        // The products sum n^2 terms of |PA g PB| (product_size over all pd^2 entries).
        for (std::size_t e = 0; e < agb.size(); ++e) {
          EXPECT_NEAR(agb[e], static_cast<double>(AGB[e]), 1e-13 * static_cast<double>(product_size)) << e;
          EXPECT_NEAR(zv[e], static_cast<double>(Z[e]), 3e-13 * static_cast<double>(product_size)) << e;
        }
      }
    }
  }
}

// The pair kernel takes expm1 at the lowest polynomial degree that covers a column
// group's exponents, guessed from the group before and taken again when the guess is
// too low. Each degree at the top of its range, through that second pass: a pair of 8
// rows and columns whose first group of columns has Delta = 0 (expm1 exactly 0 at any
// degree, so that the second group's guess is the lowest degree) and whose second has
// Delta = x; the sum is then 32 expm1(x), against long double. A degree whose range were
// too wide, by one degree at the low end or two at the top, misses 4 ulp.
TEST(Kernels, EveryExpm1DegreeIsExactToAFewUlpAtTheTopOfItsRange) {
  const std::ptrdiff_t n = 8, d = 1;
  const std::vector<double> zeros(n, 0.0), ones(n, 1.0), T{0.0};
  // The ranges of the kernel's degrees 4 to 13 (kernels_impl.inc, kDegrees), and just
  // below them.
  for (const double range : {1.94e-4, 1.53e-3, 6.26e-3, 0.0174, 0.0380, 0.0705, 0.116, 0.178, 0.254, 0.34}) {
    for (const double x : {0.999 * range, -0.999 * range}) {
      SCOPED_TRACE(x);
      std::vector<double> s_b(n, 0.0);
      for (std::ptrdiff_t j = 4; j < n; ++j) s_b[static_cast<std::size_t>(j)] = -x;  // Delta_ij = c0 - s_b,j
      std::vector<double> work(static_cast<std::size_t>(pair_work_size(n, d)));
      const PairArgs args{n, d, zeros.data(), zeros.data(), T.data(), zeros.data(), s_b.data(), 0.0, ones.data(),
                          ones.data(), ones.data(), ones.data(), nullptr, work.data()};
      const long double expected = 32.0L * std::expm1(static_cast<long double>(x));
      for (std::size_t v = 0; v < available_count(); ++v) {
        SCOPED_TRACE(std::string(available(v).name));
        const auto r = available(v).moment_pair(args);
        // 4 ulp: the polynomial's own rounding (about 1 ulp) and the sums' (32 equal terms).
        EXPECT_NEAR(r.quadratic, static_cast<double>(expected), 4 * 2.2e-16 * std::abs(static_cast<double>(expected)));
      }
    }
  }
}

// The target terms' products: out = M T and c_i = m_i^T T m_i against plain loops, in
// every variant, with n not a whole number of the kernel's 8-row blocks.
TEST(Kernels, QuadraticFormsOfEveryVariantMatchPlainLoops) {
  for (const std::ptrdiff_t n : {std::ptrdiff_t{1}, std::ptrdiff_t{8}, std::ptrdiff_t{37}}) {
    SCOPED_TRACE(n);
    const std::ptrdiff_t d = 5;
    const auto M = random_vector(static_cast<std::size_t>(n * d), 41, 2.0), T = random_vector(d * d, 42, 1.0);
    std::vector<double> out_plain(static_cast<std::size_t>(n * d)), c_plain(static_cast<std::size_t>(n));
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      for (std::ptrdiff_t k = 0; k < d; ++k) {
        double v = 0;
        for (std::ptrdiff_t l = 0; l < d; ++l) v += M[static_cast<std::size_t>(l * n + i)] * T[static_cast<std::size_t>(k * d + l)];
        out_plain[static_cast<std::size_t>(k * n + i)] = v;
        c_plain[static_cast<std::size_t>(i)] += v * M[static_cast<std::size_t>(k * n + i)];
      }
    }
    for (std::size_t v = 0; v < available_count(); ++v) {
      SCOPED_TRACE(std::string(available(v).name));
      std::vector<double> out(static_cast<std::size_t>(n * d), -1.0), c(static_cast<std::size_t>(n), -1.0), c_only(c);
      std::vector<double> work(static_cast<std::size_t>(quadratic_form_work_size(n, d)), std::nan(""));
      QuadraticFormArgs args{n, d, M.data(), T.data(), out.data(), c.data(), work.data()};
      available(v).quadratic_forms(args);
      args.out = nullptr;
      args.c = c_only.data();
      available(v).quadratic_forms(args);
      // Sums of 5 and 25 products of O(1) terms in another order (and fused): 1e-14.
      for (std::size_t i = 0; i < out.size(); ++i) EXPECT_NEAR(out[i], out_plain[i], 1e-14 * (1 + std::abs(out_plain[i]))) << i;
      for (std::size_t i = 0; i < c.size(); ++i) {
        EXPECT_NEAR(c[i], c_plain[i], 1e-13 * (1 + std::abs(c_plain[i]))) << i;
        EXPECT_EQ(c_only[i], c[i]) << i;
      }
    }
  }
}

#if defined(__x86_64__)
TEST(Kernels, SubnormalsAreFlushedInsideAndTheCallersFloatingPointStateIsKept) {
  // One input on [0, 1] with l = 0.01: the exponents -1/2 (dx / l)^2 run to -5000, and the
  // pairs with dx in about (0.376, 0.386) give kernel entries between 1e-324 and 1e-308,
  // subnormal in double precision.
  const std::ptrdiff_t n = 80;
  const auto x = random_vector(n, 12, 0.5);
  std::vector<double> S(n * n);
  std::ptrdiff_t subnormal = 0;
  const double l = 0.01;
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    for (std::ptrdiff_t j = 0; j < n; ++j) {
      S[j * n + i] = (x[i] - x[j]) * (x[i] - x[j]);
      const double k = std::exp(-0.5 * S[j * n + i] / (l * l));
      if (k != 0 && std::fpclassify(k) == FP_SUBNORMAL) ++subnormal;
    }
  }
  ASSERT_GT(subnormal, 0) << "the data must make subnormal kernel entries";
  const double* Sp = S.data();
  const auto y = random_vector(n, 13, 1.0);
  std::vector<double> theta{std::log(l), 0.0, std::log(0.1)};
  std::vector<double> Kf(n * n), K(n * n), W(n * n), scratch(n * n), alpha(n), gradient(3);
  EvidenceArgs e{n, 1, &Sp, y.data(), theta.data(), gradient.data(), Kf.data(), K.data(), W.data(), scratch.data(), alpha.data()};
  // A plain evaluation, subnormals and all (this test runs with the default MXCSR).
  Eigen::MatrixXd Kd(n, n);
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    for (std::ptrdiff_t j = 0; j < n; ++j) Kd(i, j) = std::exp(-0.5 * S[j * n + i] / (l * l)) + (i == j ? 0.01 : 0.0);
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(Kd);
  const Eigen::Map<const Eigen::VectorXd> yv(y.data(), n);
  const double plain = 0.5 * yv.dot(llt.solve(yv)) + Eigen::MatrixXd(llt.matrixL()).diagonal().array().log().sum() +
                       0.5 * static_cast<double>(n) * std::log(2 * std::numbers::pi);
  const unsigned caller = _mm_getcsr();
  for (std::size_t v = 0; v < available_count(); ++v) {
    SCOPED_TRACE(std::string(available(v).name));
    const unsigned before = _mm_getcsr();
    const auto r = available(v).evidence(e);
    EXPECT_EQ(_mm_getcsr(), before);
    ASSERT_TRUE(r.factorised);
    // The kernel matrix it formed (Kf, lower triangle) holds no subnormal: flushed to 0.
    std::ptrdiff_t left = 0;
    for (std::ptrdiff_t j = 0; j < n; ++j) {
      for (std::ptrdiff_t i = j; i < n; ++i) left += std::fpclassify(Kf[j * n + i]) == FP_SUBNORMAL ? 1 : 0;
    }
    EXPECT_EQ(left, 0);
    // Entries below 1e-308 against a diagonal of 1.01: flushing them moves nothing a
    // double can hold; 1e-12 relative covers the summation order.
    EXPECT_NEAR(r.value, plain, 1e-12 * std::abs(plain));
    // A caller that runs with flush-to-zero itself keeps it.
    _mm_setcsr(caller | (1U << 15));
    (void)available(v).evidence(e);
    EXPECT_EQ(_mm_getcsr(), caller | (1U << 15));
    _mm_setcsr(caller);
  }
}
#endif

TEST(Kernels, PanelFormHoldsTheLowerTriangleTileByTile) {
  // n = 11: two panels, the second one cut by the padding.
  const std::ptrdiff_t n = 11, np = panel_padded(n);
  ASSERT_EQ(np, 16);
  ASSERT_EQ(panel_storage_size(n), std::size_t{8 * 8 + 8 * 16});
  const auto value = [](std::ptrdiff_t i, std::ptrdiff_t j) { return 100.0 * static_cast<double>(i) + static_cast<double>(j); };
  std::vector<double> L(n * n);
  for (std::ptrdiff_t j = 0; j < n; ++j)
    for (std::ptrdiff_t i = 0; i < n; ++i) L[j * n + i] = value(i, j);  // upper part too: must be dropped
  std::vector<double> packed(panel_storage_size(n), -1.0);
  pack_triangle_panels(n, L.data(), packed.data());
  std::size_t at = 0;
  for (std::ptrdiff_t p = 0; p < np / kPanelRows; ++p) {
    for (std::ptrdiff_t tile = 0; tile <= p; ++tile) {
      for (std::ptrdiff_t r = 0; r < kPanelRows; ++r) {
        for (std::ptrdiff_t c = 0; c < kPanelRows; ++c, ++at) {
          const std::ptrdiff_t i = p * kPanelRows + r, j = tile * kPanelRows + c;
          EXPECT_EQ(packed[at], i < n && j <= i ? value(i, j) : 0.0) << "panel " << p << " row " << r << " col " << j;
        }
      }
    }
  }
  EXPECT_EQ(at, packed.size());
}

// The panel kernel against the formulas of kernels.hpp written out plainly, for sizes
// below, at and past a panel, then every variant against it.
TEST(Kernels, PointMomentsOfEveryVariantMatchAPlainEvaluation) {
  for (const std::ptrdiff_t n : {1, 8, 41, 64}) {
    SCOPED_TRACE("n = " + std::to_string(n));
    const std::ptrdiff_t d = 6;
    const auto X = random_vector(n * d, 11, 1.0), x = random_vector(d, 12, 0.5), beta = random_vector(n, 13, 3.0);
    // Lower triangular, scaled so that |L k|^2 stays below sf^2 (no clamp).
    const double size = static_cast<double>(n);
    auto L = random_vector(n * n, 14, 0.2 / size);
    for (std::ptrdiff_t j = 0; j < n; ++j) {
      for (std::ptrdiff_t i = 0; i < j; ++i) L[j * n + i] = 0;
      L[j * n + j] = 0.5 / std::sqrt(size);
    }
    const double log_sf2 = 0.3;
    std::vector<double> inv_l2(d, 0.8), dk(n * d);
    // Plain: k, mean, h = L k, variance, v = L^T h, and both gradients by the chain rule.
    std::vector<double> k(n), h(n, 0.0), v(n, 0.0), gm_plain(d, 0.0), gv_plain(d, 0.0);
    double mean = 0, squared = 0;
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      double e = 0;
      for (std::ptrdiff_t c = 0; c < d; ++c) e += inv_l2[c] * std::pow(X[c * n + i] - x[c], 2);
      k[i] = std::exp(log_sf2 - 0.5 * e);
      mean += k[i] * beta[i];
      for (std::ptrdiff_t c = 0; c < d; ++c) dk[i * d + c] = -k[i] * inv_l2[c] * (x[c] - X[c * n + i]);
    }
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      for (std::ptrdiff_t j = 0; j <= i; ++j) h[i] += L[j * n + i] * k[j];
      squared += h[i] * h[i];
    }
    for (std::ptrdiff_t j = 0; j < n; ++j)
      for (std::ptrdiff_t i = j; i < n; ++i) v[j] += L[j * n + i] * h[i];
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      for (std::ptrdiff_t c = 0; c < d; ++c) {
        gm_plain[c] += beta[i] * dk[i * d + c];
        gv_plain[c] -= 2 * v[i] * dk[i * d + c];  // d(sf^2 - k^T K^-1 k) = -2 (K^-1 k)^T dk
      }
    }
    const double variance = std::exp(log_sf2) - squared;
    ASSERT_GT(variance, 0);  // the clamp is not what is tested here

    std::vector<double> panels(panel_storage_size(n)), work(4 * panel_padded(n)), gm(d), gv(d);
    pack_triangle_panels(n, L.data(), panels.data());
    PointArgs a;
    a.n = n;
    a.d = d;
    a.X = X.data();
    a.x = x.data();
    a.inv_l2 = inv_l2.data();
    a.log_sf2 = log_sf2;
    a.beta = beta.data();
    a.L_inv_panels = panels.data();
    a.work = work.data();
    PointArgs value_only = a;
    for (std::size_t variant = 0; variant < available_count(); ++variant) {
      SCOPED_TRACE(std::string(available(variant).name));
      a.mean_gradient = gm.data();
      a.variance_gradient = gv.data();
      const auto r = available(variant).point_moments(a);
      // Other summation orders and vector widths: 1e-12 of the summed magnitudes.
      EXPECT_NEAR(r.mean, mean, 1e-12 * (1 + std::abs(mean)));
      EXPECT_NEAR(r.variance, variance, 1e-12 * (1 + std::exp(log_sf2)));
      for (std::ptrdiff_t c = 0; c < d; ++c) {
        EXPECT_NEAR(gm[c], gm_plain[c], 1e-12 * (1 + std::abs(gm_plain[c])));
        EXPECT_NEAR(gv[c], gv_plain[c], 1e-12 * (1 + std::abs(gv_plain[c])));
      }
      std::vector<double> k_out(static_cast<std::size_t>(n));
      KernelVectorArgs kv;
      static_cast<KernelPoint&>(kv) = a;
      kv.out = k_out.data();
      available(variant).kernel_vector(kv);
      for (std::ptrdiff_t i = 0; i < n; ++i) EXPECT_NEAR(k_out[i], k[i], 1e-14 * k[i]) << i;  // a few ulps of exp
      // Without gradients (the second pass skipped) the values are the same numbers.
      const auto bare = available(variant).point_moments(value_only);
      EXPECT_EQ(bare.mean, r.mean);
      EXPECT_EQ(bare.variance, r.variance);
      // k^T K^-1 k alone (moment matching's q^T K^-1 q), of the variant's own k: the
      // plain |L k|^2 to round-off, and the variance's own walk over the panels, so sf^2
      // less it is the variance bit for bit.
      std::vector<double> iq_work(static_cast<std::size_t>(panel_padded(n)), std::numeric_limits<double>::quiet_NaN());
      InverseQuadraticArgs iq;
      iq.n = n;
      iq.L_inv_panels = panels.data();
      iq.v = k_out.data();
      iq.work = iq_work.data();
      const double kKk = available(variant).inverse_quadratic(iq);
      EXPECT_NEAR(kKk, squared, 1e-12 * (1 + squared));
      EXPECT_EQ(std::max(std::exp(log_sf2) - kKk, 0.0), r.variance);
    }
  }
}

}  // namespace
}  // namespace gpmpc::gp::kernels
