#include <cstdlib>
#include <string_view>
#include <vector>

#include "controllers/gp/kernels/kernels.hpp"

namespace gpmpc::gp::kernels {

#define GPMPC_DECLARE_VARIANT(ns)                     \
  namespace ns {                                      \
  PairResult moment_pair(const PairArgs&);            \
  EvidenceResult evidence(const EvidenceArgs&);       \
  PointResult point_moments(const PointArgs&);        \
  void moment_pair_vjp(const PairVjpArgs&);           \
  void kernel_vector(const KernelVectorArgs&);        \
  EvidenceResult sparse_evidence(const SparseEvidenceArgs&); \
  void quadratic_forms(const QuadraticFormArgs&);            \
  double inverse_quadratic(const InverseQuadraticArgs&);     \
  }
GPMPC_DECLARE_VARIANT(baseline)
GPMPC_DECLARE_VARIANT(v3)
GPMPC_DECLARE_VARIANT(v4)
#undef GPMPC_DECLARE_VARIANT

std::size_t panel_storage_size(std::ptrdiff_t n) {
  // Panel p is kPanelRows x (p + 1) kPanelRows.
  const auto panels = static_cast<std::size_t>(panel_padded(n) / kPanelRows);
  const auto rows = static_cast<std::size_t>(kPanelRows);
  return rows * rows * panels * (panels + 1) / 2;
}

void pack_triangle_panels(std::ptrdiff_t n, const double* L, double* out) {
  const std::ptrdiff_t panels = panel_padded(n) / kPanelRows;
  for (std::ptrdiff_t p = 0; p < panels; ++p) {
    for (std::ptrdiff_t tile = 0; tile <= p; ++tile) {
      for (std::ptrdiff_t r = 0; r < kPanelRows; ++r) {
        const std::ptrdiff_t i = p * kPanelRows + r;
        for (std::ptrdiff_t c = 0; c < kPanelRows; ++c) {
          const std::ptrdiff_t j = tile * kPanelRows + c;
          *out++ = i < n && j <= i ? L[j * n + i] : 0.0;
        }
      }
    }
  }
}

namespace {

const KernelTable kBaseline{"x86-64", &baseline::moment_pair, &baseline::evidence, &baseline::point_moments, &baseline::moment_pair_vjp, &baseline::kernel_vector, &baseline::sparse_evidence, &baseline::quadratic_forms, &baseline::inverse_quadratic};
const KernelTable kV3{"x86-64-v3", &v3::moment_pair, &v3::evidence, &v3::point_moments, &v3::moment_pair_vjp, &v3::kernel_vector, &v3::sparse_evidence, &v3::quadratic_forms, &v3::inverse_quadratic};
const KernelTable kV4{"x86-64-v4", &v4::moment_pair, &v4::evidence, &v4::point_moments, &v4::moment_pair_vjp, &v4::kernel_vector, &v4::sparse_evidence, &v4::quadratic_forms, &v4::inverse_quadratic};

std::vector<const KernelTable*> detect() {
  std::vector<const KernelTable*> tables{&kBaseline};
  __builtin_cpu_init();
  const bool v3 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                  __builtin_cpu_supports("bmi2");
  const bool v4 = v3 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                  __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
  if (v3) tables.push_back(&kV3);
  if (v4) tables.push_back(&kV4);
  return tables;
}

const std::vector<const KernelTable*>& tables() {
  static const std::vector<const KernelTable*> t = detect();
  return t;
}

}  // namespace

const KernelTable& active() {
  static const KernelTable* chosen = [] {
    const auto& t = tables();
    if (const char* forced = std::getenv("GPMPC_ISA")) {
      for (const auto* table : t) {
        if (table->name == std::string_view(forced)) return table;
      }
    }
    return t.back();
  }();
  return *chosen;
}

std::size_t available_count() { return tables().size(); }
const KernelTable& available(std::size_t index) { return *tables().at(index); }

}  // namespace gpmpc::gp::kernels
