// The gpmpc executable: the generic command line over the built-in component types,
// plus the GP commands (train, predict).
#include <csignal>
#include <iostream>

#include "components/cli/cli.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/cli/gp_commands.hpp"

int main(int argc, char** argv) {
  // Past a file size limit, a write then fails with EFBIG, which gpmpc reports, instead
  // of the signal killing the process with a truncated file left behind.
  std::signal(SIGXFSZ, SIG_IGN);
  // An import interrupted by ^C or SIGTERM leaves no unpacked FMU behind.
  gpmpc::fmi::remove_temporary_directories_on_signals();
  gpmpc::Registry registry;
  gpmpc::register_builtin_components(registry);
  return gpmpc::run_cli(argc, argv, registry, std::cout, std::cerr, gpmpc::gp::gp_commands());
}
