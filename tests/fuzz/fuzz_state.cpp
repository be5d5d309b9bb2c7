// The saved-state reader (FMU state deserialisation) on arbitrary bytes: the first byte
// picks the component (the CVODE plant, the noise source or the nominal-model MPC), the
// rest is restored into a fresh, initialised one, which then steps. A corrupt state
// must be an Error, and never a bool or enum read from an invalid byte, nor a step
// without what it uses (a state forged to step mode without the noise generator was).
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
  static constexpr const char* kTypes[] = {"quadrotor", "gaussian_noise", "nmpc_translation"};
  const char* type = kTypes[data[0] % 3];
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
