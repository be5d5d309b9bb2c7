/// @file
/// The 34 FMI 2.0 co-simulation functions of an exported FMU, over ExportedInstance.
/// A NULL instance returns fmi2Error (there is no logger to tell).

#include <cstdint>
#include <cstring>
#include <memory>
#include <new>
#include <string>

#include "components/fmi/exported_instance.hpp"
#include "components/fmi/fmi2_api.h"
#include "components/fmi/fmi_export.hpp"

using gpmpc::fmi::ExportedInstance;
using gpmpc::fmi::Status;

namespace {

struct Fmi2Instance {
  fmi2CallbackFunctions callbacks{};
  std::unique_ptr<ExportedInstance> core;
};

Fmi2Instance* cast(fmi2Component c) { return static_cast<Fmi2Instance*>(c); }
fmi2Status status(Status s) { return static_cast<fmi2Status>(s); }

void report(const fmi2CallbackFunctions& callbacks, const char* instance, Status s, const char* category,
            const std::string& message) {
  if (callbacks.logger != nullptr) {
    callbacks.logger(callbacks.componentEnvironment, instance, static_cast<fmi2Status>(s), category, "%s",
                     message.c_str());
  }
}

// Calls `f` on the instance's core; fmi2Error for NULL. Nothing escapes to the C
// caller: the core's calls catch everything already, and this catches what building
// a message outside them might throw (std::bad_alloc).
template <class F>
fmi2Status with(fmi2Component c, F&& f) noexcept {
  auto* self = cast(c);
  if (self == nullptr || !self->core) return fmi2Error;
  try {
    return status(f(*self->core));
  } catch (...) {
    return fmi2Error;
  }
}

static_assert(sizeof(fmi2ValueReference) == sizeof(std::uint32_t));
const std::uint32_t* refs(const fmi2ValueReference vr[]) { return reinterpret_cast<const std::uint32_t*>(vr); }

}  // namespace

GPMPC_FMI_EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
GPMPC_FMI_EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

GPMPC_FMI_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                                const fmi2String categories[]) {
  return with(c, [&](ExportedInstance& i) { return i.set_debug_logging(loggingOn != fmi2False, nCategories, categories); });
}

GPMPC_FMI_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                               fmi2String fmuResourceLocation,
                                               const fmi2CallbackFunctions* functions, fmi2Boolean /*visible*/,
                                               fmi2Boolean loggingOn) {
  if (functions == nullptr) return nullptr;
  const fmi2CallbackFunctions callbacks = *functions;
  const char* name = (instanceName != nullptr && *instanceName != '\0') ? instanceName : "?";
  try {
    if (instanceName == nullptr || *instanceName == '\0') {
      report(callbacks, name, Status::error, "logStatusError", "fmi2Instantiate: the instance name is empty");
      return nullptr;
    }
    if (fmuType != fmi2CoSimulation) {
      report(callbacks, name, Status::error, "logStatusError",
             "fmi2Instantiate: this FMU implements co-simulation only (fmuType must be fmi2CoSimulation)");
      return nullptr;
    }
    if (fmuGUID == nullptr || fmuResourceLocation == nullptr) {
      report(callbacks, name, Status::error, "logStatusError", "fmi2Instantiate: NULL GUID or resource location");
      return nullptr;
    }
    auto self = std::make_unique<Fmi2Instance>();
    self->callbacks = callbacks;
    const std::string instance = name;
    auto sink = [callbacks, instance](Status s, const char* category, const std::string& message) {
      report(callbacks, instance.c_str(), s, category, message);
    };
    self->core = std::make_unique<ExportedInstance>(instance, fmuGUID, gpmpc::fmi::path_from_file_uri(fmuResourceLocation),
                                                    2, sink, loggingOn != fmi2False);
    return self.release();
  } catch (const std::exception& e) {
    report(callbacks, name, Status::error, "logStatusError", std::string("fmi2Instantiate: ") + e.what());
  } catch (...) {
    report(callbacks, name, Status::error, "logStatusError", "fmi2Instantiate: unknown failure");
  }
  return nullptr;
}

GPMPC_FMI_EXPORT void fmi2FreeInstance(fmi2Component c) { delete cast(c); }

GPMPC_FMI_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                                fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  return with(c, [&](ExportedInstance& i) {
    return i.setup_experiment(toleranceDefined != fmi2False ? std::optional<double>(tolerance) : std::nullopt,
                              startTime, stopTimeDefined != fmi2False ? std::optional<double>(stopTime) : std::nullopt);
  });
}

GPMPC_FMI_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  return with(c, [](ExportedInstance& i) { return i.enter_initialization(); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  return with(c, [](ExportedInstance& i) { return i.exit_initialization(); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
  return with(c, [](ExportedInstance& i) { return i.terminate(); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
  return with(c, [](ExportedInstance& i) { return i.reset(); });
}

GPMPC_FMI_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  return with(c, [&](ExportedInstance& i) { return i.get_reals("fmi2GetReal", refs(vr), nvr, value); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                           fmi2Integer value[]) {
  static_assert(sizeof(fmi2Integer) == sizeof(std::int32_t));
  return with(c, [&](ExportedInstance& i) {
    return i.get_integers("fmi2GetInteger", refs(vr), nvr, reinterpret_cast<std::int32_t*>(value));
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                           fmi2Boolean value[]) {
  return with(c, [&](ExportedInstance& i) {
    return i.get_booleans("fmi2GetBoolean", refs(vr), nvr, value,
                          [&](std::size_t k, bool b) { value[k] = b ? fmi2True : fmi2False; });
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                          fmi2String value[]) {
  return with(c, [&](ExportedInstance& i) { return i.get_strings("fmi2GetString", refs(vr), nvr, value); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Real value[]) {
  return with(c, [&](ExportedInstance& i) { return i.set_reals("fmi2SetReal", refs(vr), nvr, value); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                           const fmi2Integer value[]) {
  return with(c, [&](ExportedInstance& i) {
    return i.set_integers("fmi2SetInteger", refs(vr), nvr, reinterpret_cast<const std::int32_t*>(value));
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                           const fmi2Boolean value[]) {
  return with(c, [&](ExportedInstance& i) {
    return i.set_booleans("fmi2SetBoolean", refs(vr), nvr, value, [&](std::size_t k) { return value[k] != fmi2False; });
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                          const fmi2String value[]) {
  return with(c, [&](ExportedInstance& i) { return i.set_strings("fmi2SetString", refs(vr), nvr, value); });
}

// --- optional capabilities this FMU declares absent in modelDescription.xml -------------
#define GPMPC_FMI2_UNSUPPORTED(function, reason)                                               \
  with(c, [](ExportedInstance& i) { return i.unsupported(function, reason); })

// FMU state (for the types that can copy it; canGetAndSetFMUstate says which).
GPMPC_FMI_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  return with(c, [&](ExportedInstance& i) { return i.get_state_handle("fmi2GetFMUstate", FMUstate); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  return with(c, [&](ExportedInstance& i) { return i.set_state_handle("fmi2SetFMUstate", FMUstate); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  return with(c, [&](ExportedInstance& i) { return i.free_state_handle("fmi2FreeFMUstate", FMUstate); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
  return with(c, [&](ExportedInstance& i) { return i.state_size("fmi2SerializedFMUstateSize", FMUstate, size); });
}
GPMPC_FMI_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                                  fmi2Byte serializedState[], size_t size) {
  return with(c, [&](ExportedInstance& i) {
    return i.serialize_state("fmi2SerializeFMUstate", FMUstate, reinterpret_cast<unsigned char*>(serializedState),
                             size);
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                                    fmi2FMUstate* FMUstate) {
  return with(c, [&](ExportedInstance& i) {
    return i.deserialize_state("fmi2DeSerializeFMUstate", reinterpret_cast<const unsigned char*>(serializedState),
                               size, FMUstate);
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference[], size_t,
                                                         const fmi2ValueReference[], size_t, const fmi2Real[],
                                                         fmi2Real[]) {
  return GPMPC_FMI2_UNSUPPORTED("fmi2GetDirectionalDerivative", "providesDirectionalDerivative=\"false\"");
}
GPMPC_FMI_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                                        const fmi2Integer[], const fmi2Real[]) {
  return GPMPC_FMI2_UNSUPPORTED("fmi2SetRealInputDerivatives", "canInterpolateInputs=\"false\"");
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                                         const fmi2Integer[], fmi2Real[]) {
  return GPMPC_FMI2_UNSUPPORTED("fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=\"0\"");
}
GPMPC_FMI_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
  return GPMPC_FMI2_UNSUPPORTED("fmi2CancelStep", "canRunAsynchronuously=\"false\": fmi2DoStep never returns fmi2Pending");
}

GPMPC_FMI_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                       fmi2Real communicationStepSize, fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/) {
  return with(c, [&](ExportedInstance& i) { return i.do_step(currentCommunicationPoint, communicationStepSize); });
}

// Status queries: doStep is synchronous, so only these kinds are meaningful. The kind is
// read as its bytes: an importer may pass any int, and loading a value outside the
// enumeration as an fmi2StatusKind would be undefined behaviour.
namespace {
int status_kind(const fmi2StatusKind& kind) {
  static_assert(sizeof(fmi2StatusKind) == sizeof(int));
  int value = 0;
  std::memcpy(&value, &kind, sizeof value);
  return value;
}
}  // namespace
GPMPC_FMI_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
  return with(c, [&](ExportedInstance& i) {
    if (value == nullptr) return i.fail("fmi2GetStatus", "NULL value");
    if (status_kind(s) != fmi2DoStepStatus) return i.fail("fmi2GetStatus", "only fmi2DoStepStatus is available");
    *value = i.mode() == gpmpc::fmi::Mode::error ? fmi2Error : fmi2OK;
    return Status::ok;
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
  return with(c, [&](ExportedInstance& i) {
    if (value == nullptr) return i.fail("fmi2GetRealStatus", "NULL value");
    if (status_kind(s) != fmi2LastSuccessfulTime) {
      return i.fail("fmi2GetRealStatus", "only fmi2LastSuccessfulTime is available");
    }
    *value = i.time();
    return Status::ok;
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind, fmi2Integer*) {
  return GPMPC_FMI2_UNSUPPORTED("fmi2GetIntegerStatus", "no integer status kind is defined");
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
  return with(c, [&](ExportedInstance& i) {
    if (value == nullptr) return i.fail("fmi2GetBooleanStatus", "NULL value");
    if (status_kind(s) != fmi2Terminated) return i.fail("fmi2GetBooleanStatus", "only fmi2Terminated is available");
    *value = fmi2False;  // the FMU never asks to end the simulation
    return Status::ok;
  });
}
GPMPC_FMI_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind, fmi2String*) {
  return GPMPC_FMI2_UNSUPPORTED("fmi2GetStringStatus", "fmi2PendingStatus needs asynchronous doStep");
}
