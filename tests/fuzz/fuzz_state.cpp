// The saved-state reader (FMU state deserialisation) on arbitrary bytes: the first byte
// picks the component (the CVODE plant or the noise source), the rest is restored into
// a fresh, initialised one. A corrupt state must be an Error, and never a bool or enum
// read from an invalid byte.
#include <memory>
#include <string_view>

#include "components/error.hpp"
#include "controllers/builtin_components.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const gpmpc::Registry registry = [] {
    gpmpc::Registry r;
    gpmpc::register_builtin_components(r);
    return r;
  }();
  if (size == 0) return 0;
  const char* type = data[0] % 2 == 0 ? "quadrotor" : "gaussian_noise";
  auto c = registry.get(type).create("c", {});
  c->setup_experiment(0, std::nullopt, std::nullopt);
  c->enter_initialization_mode();
  c->exit_initialization_mode();
  try {
    c->restore_state(std::string_view(reinterpret_cast<const char*>(data + 1), size - 1));
    c->do_step(c->time(), 0.01);
  } catch (const gpmpc::Error&) {
  }
  return 0;
}
