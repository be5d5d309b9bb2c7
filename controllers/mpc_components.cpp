#include <tuple>

#include "controllers/builtin_components.hpp"
#include "controllers/mpc_controller.hpp"

namespace gpmpc {

void register_builtin_components(Registry& registry) {
  register_fmu_exportable_components(registry);
  using controllers::MpcController;
  using controllers::MpcModelKind;
  using mpc::Subsystem;
  for (const auto& [subsystem, kind, name, summary] :
       {std::tuple{Subsystem::translation, MpcModelKind::gp, "gpmpc_translation",
                   "GP-MPC translation controller (G-PMPC / PMPC): U1 and desired roll/pitch"},
        std::tuple{Subsystem::rotation, MpcModelKind::gp, "gpmpc_rotation",
                   "GP-MPC rotation controller (G-PMPC / PMPC): U2, U3, U4"},
        std::tuple{Subsystem::translation, MpcModelKind::nominal, "nmpc_translation",
                   "nominal-model MPC translation controller: U1 and desired roll/pitch"},
        std::tuple{Subsystem::rotation, MpcModelKind::nominal, "nmpc_rotation",
                   "nominal-model MPC rotation controller: U2, U3, U4"}}) {
    registry.add({name, summary,
                  [subsystem, kind](std::string instance, const StructuralValues& values) {
                    return std::make_unique<MpcController>(subsystem, kind, std::move(instance), values);
                  },
                  {"horizon"},
                  // The FMU binaries are linked with libc and libm only; these types need
                  // NLopt and the model file's XML reader inside the FMU as well.
                  "the FMU binaries do not carry NLopt and the GP model reader yet"});
  }
}

}  // namespace gpmpc
