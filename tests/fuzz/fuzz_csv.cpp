// The CSV reader (training data, points, studies) on arbitrary bytes.
#include "components/csv.hpp"
#include "components/error.hpp"
#include "fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = gpmpc::fuzz::as_file(data, size, "data.csv");
  try {
    (void)gpmpc::read_csv(path);
  } catch (const gpmpc::Error&) {
  }
  return 0;
}
