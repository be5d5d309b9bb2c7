#pragma once
// Runs the gpmpc command line in-process with the built-in types and the GP commands,
// capturing its output and exit code.

#include <sstream>
#include <string>
#include <vector>

#include "components/cli/cli.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/cli/gp_commands.hpp"

namespace gpmpc::test {

struct CliResult {
  int code;
  std::string out;
  std::string err;
};

inline CliResult cli(std::vector<std::string> args) {
  Registry registry;
  register_builtin_components(registry);
  args.insert(args.begin(), "gpmpc");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  std::ostringstream out, err;
  const int code = run_cli(static_cast<int>(argv.size()), argv.data(), registry, out, err, gp::gp_commands());
  return {code, out.str(), err.str()};
}

}  // namespace gpmpc::test
