// The gpmpc executable: the generic command line over the built-in component types,
// plus the GP commands (train, predict).
#include <iostream>

#include "components/cli/cli.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/cli/gp_commands.hpp"

int main(int argc, char** argv) {
  gpmpc::Registry registry;
  gpmpc::register_builtin_components(registry);
  return gpmpc::run_cli(argc, argv, registry, std::cout, std::cerr, gpmpc::gp::gp_commands());
}
