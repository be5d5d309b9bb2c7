#pragma once
/// @file
/// `gpmpc train` and `gpmpc predict`: the command-line adapter over
/// controllers/gp, plugged into the generic CLI of components/cli as extensions.

#include <vector>

#include "components/cli/cli.hpp"

namespace gpmpc::gp {

std::vector<CommandExtension> gp_commands();

}  // namespace gpmpc::gp
