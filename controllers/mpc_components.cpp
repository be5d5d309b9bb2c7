#include <tuple>

#include "controllers/mpc_controller.hpp"

namespace gpmpc::controllers {

namespace {

/// The structural parameters of each MPC type: attitude_states is gpmpc_translation's.
std::vector<std::string> structural_parameters(mpc::Subsystem subsystem, MpcModelKind kind) {
  if (has_attitude_states(subsystem, kind)) return {"horizon", "attitude_states"};
  return {"horizon"};
}

}  // namespace

void register_mpc_components(Registry& registry, const ModelReader& reader) {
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
    ComponentType type{name, summary,
                       // (init-captures: clang 14 cannot capture structured bindings)
                       [subsystem = subsystem, kind = kind, reader](std::string instance, const StructuralValues& values) {
                         return std::make_unique<MpcController>(subsystem, kind, reader, std::move(instance), values);
                       },
                       structural_parameters(subsystem, kind)};
    type.fmu_binary = "gpmpc_mpc";
    type.export_additions = [](const Component& c) {
      return dynamic_cast<const MpcController&>(c).export_additions();
    };
    registry.add(std::move(type));
  }
}

}  // namespace gpmpc::controllers
