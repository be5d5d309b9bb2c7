// Every instruction-set variant of the GP kernels this CPU can run gives the baseline
// x86-64 variant's results.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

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

TEST(Kernels, EveryVariantMatchesTheBaseline) {
  const std::ptrdiff_t n = 37, d = 5;
  const auto A = random_vector(n * d, 1, 1.0), B = random_vector(n * d, 2, 1.0);
  auto T = random_vector(d * d, 3, 0.1);
  const auto ca = random_vector(n, 4, 1.0), cb = random_vector(n, 5, 1.0);
  const auto ba = random_vector(n, 6, 2.0), bb = random_vector(n, 7, 2.0), Kinv = random_vector(n * n, 8, 1.0);
  for (std::ptrdiff_t i = 0; i < d; ++i) {
    for (std::ptrdiff_t j = 0; j < i; ++j) T[j * d + i] = T[i * d + j];  // symmetric
  }
  std::vector<double> Q(n * n), work(2 * n * d + 2 * n);
  PairArgs p{n, d, A.data(), B.data(), T.data(), ca.data(), cb.data(), -0.3, ba.data(), bb.data(), Kinv.data(), Q.data(), work.data()};
  PairArgs diagonal = p;
  diagonal.B = p.A;
  diagonal.log_k_b = p.log_k_a;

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
  // The reverse pass of a pair: its G sum against the forward kernel's numbers
  // (1^T (s (beta_a beta_b^T - K_inv) o Q) 1 = s (quadratic - trace)), and the variants.
  std::vector<double> row0(n), col0(n), AGB0(d * d), row(n), col(n), AGB(d * d);
  double sum0 = 0, sum = 0;
  PairVjpArgs v0{diagonal, 0.7, row0.data(), col0.data(), AGB0.data(), &sum0};
  base.moment_pair_vjp(v0);
  EXPECT_NEAR(sum0, 0.7 * (diagonal0.quadratic - diagonal0.trace), 1e-12 * (std::abs(diagonal0.quadratic) + std::abs(diagonal0.trace)));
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

TEST(Kernels, PointMomentsOfEveryVariantMatchTheBaseline) {
  const std::ptrdiff_t n = 41, d = 6;
  const auto X = random_vector(n * d, 11, 1.0), x = random_vector(d, 12, 0.5), beta = random_vector(n, 13, 3.0);
  auto L = random_vector(n * n, 14, 0.2);
  for (std::ptrdiff_t j = 0; j < n; ++j) {
    for (std::ptrdiff_t i = 0; i < j; ++i) L[j * n + i] = 0;  // lower triangular
    L[j * n + j] = 1.5;
  }
  std::vector<double> inv_l2(d, 0.8), work(4 * n), gm0(d), gv0(d), gm(d), gv(d);
  PointArgs a;
  a.n = n;
  a.d = d;
  a.X = X.data();
  a.x = x.data();
  a.inv_l2 = inv_l2.data();
  a.log_sf2 = 0.3;
  a.beta = beta.data();
  a.L_inv = L.data();
  a.work = work.data();
  a.mean_gradient = gm0.data();
  a.variance_gradient = gv0.data();
  const auto r0 = available(0).point_moments(a);
  // The mean without gradients is the same number.
  PointArgs value_only = a;
  value_only.mean_gradient = value_only.variance_gradient = nullptr;
  EXPECT_EQ(available(0).point_moments(value_only).mean, r0.mean);
  for (std::size_t v = 0; v < available_count(); ++v) {
    SCOPED_TRACE(std::string(available(v).name));
    a.mean_gradient = gm.data();
    a.variance_gradient = gv.data();
    const auto r = available(v).point_moments(a);
    // Other vector widths sum in other orders: 1e-12 of the summed magnitudes.
    EXPECT_NEAR(r.mean, r0.mean, 1e-12 * (1 + std::abs(r0.mean)));
    EXPECT_NEAR(r.variance, r0.variance, 1e-12 * (1 + std::abs(r0.variance)));
    for (std::ptrdiff_t c = 0; c < d; ++c) {
      EXPECT_NEAR(gm[static_cast<std::size_t>(c)], gm0[static_cast<std::size_t>(c)], 1e-12 * (1 + std::abs(gm0[static_cast<std::size_t>(c)])));
      EXPECT_NEAR(gv[static_cast<std::size_t>(c)], gv0[static_cast<std::size_t>(c)], 1e-12 * (1 + std::abs(gv0[static_cast<std::size_t>(c)])));
    }
  }
}

}  // namespace
}  // namespace gpmpc::gp::kernels
