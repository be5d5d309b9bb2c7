#include "components/error.hpp"
#include "components/fmi/exported_instance.hpp"
#include "controllers/builtin_components.hpp"
#include "controllers/gp/model_text.hpp"
#include "controllers/mpc_controller.hpp"

namespace gpmpc::fmi {

// The gpmpc_mpc FMU binaries: every built-in type, the MPC controllers included. Their
// GP models come in the text form `gpmpc export` writes into resources/ (the binary
// links no XML library).
void register_fmu_types(Registry& registry) {
  register_fmu_exportable_components(registry);
  controllers::register_mpc_components(registry, [](const std::filesystem::path& path) {
    const std::string text = gp::read_model_bytes(path);
    if (!gp::is_model_text(text)) {
      throw Error(ErrorCode::bad_model_file,
                  path.string() + ": an FMU reads GP models in the text form (" + std::string(gp::kModelTextHeader) +
                      ") that gpmpc export writes; export the FMU with --set model=FILE to convert this one");
    }
    return gp::parse_model_text(text, path.string());
  });
}

}  // namespace gpmpc::fmi
