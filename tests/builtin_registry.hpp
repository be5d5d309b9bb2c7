#pragma once
// The registry of every shipped component type, made once per test program.

#include "controllers/builtin_components.hpp"

namespace gpmpc::test {

inline const Registry& builtin_registry() {
  static const Registry r = [] {
    Registry reg;
    register_builtin_components(reg);
    return reg;
  }();
  return r;
}

}  // namespace gpmpc::test
