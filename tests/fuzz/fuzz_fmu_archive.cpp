// The FMU archive reader on arbitrary bytes: unpacking must stay inside its directory
// (checked after each input) and refuse what it cannot read with an Error.
#include <cstdlib>

#include "components/error.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto fmu = gpmpc::fuzz::as_file(data, size, "input.fmu");
  const auto into = gpmpc::fuzz::scratch() / "unpacked";
  std::error_code ec;
  std::filesystem::remove_all(into, ec);
  std::filesystem::create_directories(into);
  try {
    gpmpc::fmi::unpack_archive(fmu, into);
  } catch (const gpmpc::Error&) {
  }
  // Nothing may land beside the unpack directory: only the two entries of scratch().
  std::size_t entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(gpmpc::fuzz::scratch())) {
    (void)e;
    ++entries;
  }
  if (entries != 2) std::abort();
  return 0;
}
