// The scenario loader on arbitrary bytes: parsing (libxml2, no network, no entities),
// the schema, and building the system. Bad input must be an Error, never a crash.
#include "components/error.hpp"
#include "components/master.hpp"
#include "components/scenario.hpp"
#include "controllers/builtin_components.hpp"
#include "fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const gpmpc::Registry registry = [] {
    gpmpc::Registry r;
    gpmpc::register_builtin_components(r);
    return r;
  }();
  const auto path = gpmpc::fuzz::as_file(data, size, "scenario.xml");
  try {
    auto scenario = gpmpc::load_scenario(path, registry, {});
    gpmpc::Master master(scenario.system, scenario.experiment);
    (void)scenario.system.unconnected_inputs();
  } catch (const gpmpc::Error&) {
  }
  return 0;
}
