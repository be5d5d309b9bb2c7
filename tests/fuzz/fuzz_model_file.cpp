// The GP model-file reader (XML and text forms) on arbitrary bytes, and a prediction
// with every model it accepts (a model it accepts must predict finite numbers or throw).
#include <cmath>
#include <cstdlib>

#include "components/error.hpp"
#include "controllers/gp/model_file.hpp"
#include "fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = gpmpc::fuzz::as_file(data, size, "model.xml");
  try {
    const auto model = gpmpc::gp::read_model_file(path);
    const gpmpc::gp::Vector x = model.training_inputs().row(0).transpose();
    const auto p = model.predict(x, true, true);
    if (!p.mean.allFinite() || !p.variance.allFinite()) std::abort();
  } catch (const gpmpc::Error&) {
  }
  return 0;
}
