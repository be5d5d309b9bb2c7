#include "components/fmi/exported_instance.hpp"
#include "controllers/builtin_components.hpp"

namespace gpmpc::fmi {

// The shipped FMU binaries serve every built-in type.
void register_fmu_types(Registry& registry) { register_fmu_exportable_components(registry); }

}  // namespace gpmpc::fmi
