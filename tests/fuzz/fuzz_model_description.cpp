// The FMU importer's modelDescription.xml parser on arbitrary bytes.
#include <string_view>

#include "components/error.hpp"
#include "components/fmi/fmu_import.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    (void)gpmpc::fmi::parse_model_description(std::string_view(reinterpret_cast<const char*>(data), size),
                                               "modelDescription.xml");
  } catch (const gpmpc::Error&) {
  }
  return 0;
}
