#pragma once
/// @file
/// Registers every component type the project ships.

#include "components/registry.hpp"

namespace gpmpc {

/// The types the FMU binaries carry: quadrotor, the references (lorenz, step, circle,
/// lemniscate, helix), baseline_translation, baseline_attitude, gaussian_noise and
/// signal.
void register_fmu_exportable_components(Registry& registry);

/// Every shipped type: the above plus the MPC controllers (gpmpc_translation,
/// gpmpc_rotation, nmpc_translation, nmpc_rotation).
void register_builtin_components(Registry& registry);

}  // namespace gpmpc
