#include "controllers/builtin_components.hpp"
#include "controllers/gp/model_file.hpp"
#include "controllers/mpc_controller.hpp"

namespace gpmpc {

void register_builtin_components(Registry& registry) {
  register_fmu_exportable_components(registry);
  controllers::register_mpc_components(registry, [](const std::filesystem::path& path) {
    return gp::read_model_file(path);
  });
}

}  // namespace gpmpc
