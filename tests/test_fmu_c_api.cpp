// The exported binaries through their C API, as another tool would call them: the
// lifecycle is enforced call by call (each out-of-order call returns an error status,
// logs a message naming the instance, and leaves a usable instance), instantiation
// refuses a wrong GUID/token or interface type, and instances are independent.

#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cstdarg>
#include <cstring>
#include <functional>
#include <memory>

#include "components/fmi/fmi2_api.h"
#include "components/fmi/fmi3_api.h"
#include "components/fmi/fmu_archive.hpp"
#include "fmu_test_support.hpp"

namespace gpmpc::test {
namespace {

struct Log {
  std::vector<std::string> messages;
  std::string all() const {
    std::string s;
    for (const auto& m : messages) s += m + "\n";
    return s;
  }
};

void logger2(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status, fmi2String, fmi2String message, ...) {
  va_list args;
  va_start(args, message);
  char buffer[4096];
  std::vsnprintf(buffer, sizeof buffer, message, args);
  va_end(args);
  static_cast<Log*>(env)->messages.push_back(std::string(instance) + ": " + buffer);
}

void logger3(fmi3InstanceEnvironment env, fmi3Status, fmi3String, fmi3String message) {
  static_cast<Log*>(env)->messages.emplace_back(message);
}

/// An unpacked export of `type` and its binary, loaded with dlopen.
struct Unpacked {
  std::filesystem::path dir;
  std::unique_ptr<void, int (*)(void*)> lib{nullptr, &dlclose};
  std::string token;
  template <class F>
  F* fn(const char* name) const {
    auto* f = reinterpret_cast<F*>(dlsym(lib.get(), name));
    EXPECT_NE(f, nullptr) << name;
    return f;
  }
};

Unpacked unpack(const std::string& type, int version) {
  Unpacked u;
  const auto* test = testing::UnitTest::GetInstance()->current_test_info();
  u.dir = scratch_dir(std::string("capi_") + test->test_suite_name() + "_" + test->name());
  const auto fmu = export_type(type, u.dir, version, "m");
  fmi::unpack_archive(fmu, u.dir / "x");
  const auto so = u.dir / "x" / "binaries" / (version == 2 ? "linux64" : "x86_64-linux") / "m.so";
  u.lib.reset(dlopen(so.c_str(), RTLD_NOW | RTLD_LOCAL));
  EXPECT_TRUE(u.lib) << dlerror();
  const std::string cfg = read_text(u.dir / "x" / "resources" / "gpmpc-fmu.cfg");
  const auto at = cfg.find("token ");
  u.token = cfg.substr(at + 6, cfg.find('\n', at) - at - 6);
  return u;
}

#define F2(name) u.fn<decltype(name)>(#name)
#define F3(name) u.fn<decltype(name)>(#name)

/// A co-simulation instance of the unpacked FMI 2 export `u` (resources in u.dir/x).
fmi2Component instantiate2(const Unpacked& u, const char* name, const fmi2CallbackFunctions& callbacks) {
  const std::string uri = "file://" + (u.dir / "x" / "resources").string();
  return F2(fmi2Instantiate)(name, fmi2CoSimulation, u.token.c_str(), uri.c_str(), &callbacks, fmi2False, fmi2False);
}

TEST(FmiCApi2, EveryOutOfOrderCallReturnsAnErrorAndTheInstanceSurvives) {
  const auto u = unpack("quadrotor", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  const std::string uri = "file://" + (u.dir / "x" / "resources").string();
  auto instantiate = F2(fmi2Instantiate);
  fmi2Component c = instantiate("plant1", fmi2CoSimulation, u.token.c_str(), uri.c_str(), &callbacks, fmi2False, fmi2False);
  ASSERT_NE(c, nullptr) << log.all();

  const fmi2ValueReference vr_m = 0, vr_x = 44, vr_u1 = 34, vr_bad = 9999;
  fmi2Real value = 0;
  fmi2Integer integer = 0;
  fmi2FMUstate state = nullptr;
  int calls = 0;
  auto expect_error = [&](const char* what, fmi2Status s) {
    ++calls;
    EXPECT_EQ(s, fmi2Error) << what;
    ASSERT_FALSE(log.messages.empty()) << what << ": no message logged";
    EXPECT_EQ(log.messages.back().rfind("plant1: ", 0), 0u) << "the message names the instance: " << log.messages.back();
    log.messages.clear();
  };
  // instantiated
  // FMI 2.0 4.2.4 allows the FMU state calls from instantiation on.
  EXPECT_EQ(F2(fmi2GetFMUstate)(c, &state), fmi2OK) << log.all();
  EXPECT_EQ(F2(fmi2FreeFMUstate)(c, &state), fmi2OK) << log.all();
  expect_error("DoStep before initialisation", F2(fmi2DoStep)(c, 0, 0.01, fmi2True));
  expect_error("ExitInitializationMode before Enter", F2(fmi2ExitInitializationMode)(c));
  expect_error("Terminate before initialisation", F2(fmi2Terminate)(c));
  expect_error("GetReal before initialisation", F2(fmi2GetReal)(c, &vr_x, 1, &value));
  expect_error("SetReal of an output", F2(fmi2SetReal)(c, &vr_x, 1, &value));
  expect_error("SetReal of an unknown reference", F2(fmi2SetReal)(c, &vr_bad, 1, &value));
  expect_error("SetInteger of a Real", F2(fmi2SetInteger)(c, &vr_m, 1, &integer));
  expect_error("SetRealInputDerivatives (not supported)",
               F2(fmi2SetRealInputDerivatives)(c, &vr_u1, 1, &integer, &value));
  expect_error("CancelStep (not asynchronous)", F2(fmi2CancelStep)(c));
  expect_error("SetupExperiment with stop before start", F2(fmi2SetupExperiment)(c, fmi2False, 0, 1.0, fmi2True, 0.5));
  ASSERT_EQ(F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0), fmi2OK);
  ASSERT_EQ(F2(fmi2EnterInitializationMode)(c), fmi2OK);
  // initialization mode
  expect_error("EnterInitializationMode twice", F2(fmi2EnterInitializationMode)(c));
  expect_error("SetupExperiment in initialization mode", F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0));
  expect_error("DoStep in initialization mode", F2(fmi2DoStep)(c, 0, 0.01, fmi2True));
  expect_error("Terminate in initialization mode", F2(fmi2Terminate)(c));
  // A parameter set in initialization mode is legal (fixed parameters, initial=exact), also
  // after a get: the instance rebuilds its component.
  ASSERT_EQ(F2(fmi2GetReal)(c, &vr_x, 1, &value), fmi2OK);
  const fmi2Real m = 0.8;
  ASSERT_EQ(F2(fmi2SetReal)(c, &vr_m, 1, &m), fmi2OK) << log.all();
  ASSERT_EQ(F2(fmi2GetReal)(c, &vr_m, 1, &value), fmi2OK);
  EXPECT_EQ(value, 0.8);
  const fmi2Real hover = 0.8 * 9.81;
  ASSERT_EQ(F2(fmi2SetReal)(c, &vr_u1, 1, &hover), fmi2OK);
  ASSERT_EQ(F2(fmi2ExitInitializationMode)(c), fmi2OK) << log.all();
  // step mode
  expect_error("ExitInitializationMode twice", F2(fmi2ExitInitializationMode)(c));
  expect_error("EnterInitializationMode in step mode", F2(fmi2EnterInitializationMode)(c));
  expect_error("SetupExperiment in step mode", F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0));
  expect_error("SetReal of a fixed parameter in step mode", F2(fmi2SetReal)(c, &vr_m, 1, &m));
  expect_error("DoStep at the wrong communication point", F2(fmi2DoStep)(c, 0.5, 0.01, fmi2True));
  expect_error("DoStep with a zero step", F2(fmi2DoStep)(c, 0, 0, fmi2True));
  expect_error("DoStep with a negative step", F2(fmi2DoStep)(c, 0, -0.01, fmi2True));
  expect_error("GetInteger of a Real", F2(fmi2GetInteger)(c, &vr_x, 1, &integer));
  expect_error("GetReal with a NULL array", F2(fmi2GetReal)(c, &vr_x, 1, nullptr));
  const fmi2ValueReference vr_saturated = 65;
  expect_error("GetBoolean with a NULL array", F2(fmi2GetBoolean)(c, &vr_saturated, 1, nullptr));
  expect_error("GetStringStatus (no such status)", F2(fmi2GetStringStatus)(c, fmi2PendingStatus, nullptr));
  // A status kind outside the enumeration: an error, without loading it as the enum.
  fmi2StatusKind bogus{};
  const int ninety_nine = 99;
  std::memcpy(&bogus, &ninety_nine, sizeof bogus);
  fmi2Status status_value = fmi2OK;
  fmi2Real real_value = 0;
  expect_error("GetStatus of kind 99", F2(fmi2GetStatus)(c, bogus, &status_value));
  expect_error("GetRealStatus of kind 99", F2(fmi2GetRealStatus)(c, bogus, &real_value));
  // Still usable after all that: a hover step keeps it at rest.
  ASSERT_EQ(F2(fmi2DoStep)(c, 0, 0.01, fmi2True), fmi2OK) << log.all();
  ASSERT_EQ(F2(fmi2GetReal)(c, &vr_x, 1, &value), fmi2OK);
  fmi2Real last = -1;
  ASSERT_EQ(F2(fmi2GetRealStatus)(c, fmi2LastSuccessfulTime, &last), fmi2OK);
  EXPECT_DOUBLE_EQ(last, 0.01);
  ASSERT_EQ(F2(fmi2Terminate)(c), fmi2OK);
  // terminated
  expect_error("Terminate twice", F2(fmi2Terminate)(c));
  expect_error("DoStep after Terminate", F2(fmi2DoStep)(c, 0.01, 0.01, fmi2True));
  expect_error("SetReal after Terminate", F2(fmi2SetReal)(c, &vr_u1, 1, &hover));
  ASSERT_EQ(F2(fmi2GetReal)(c, &vr_x, 1, &value), fmi2OK) << "results stay readable";
  // Reset returns to instantiated.
  ASSERT_EQ(F2(fmi2Reset)(c), fmi2OK);
  expect_error("DoStep after Reset", F2(fmi2DoStep)(c, 0, 0.01, fmi2True));
  F2(fmi2FreeInstance)(c);
  EXPECT_GE(calls, 20);

  // NULL instances do not crash.
  EXPECT_EQ(F2(fmi2DoStep)(nullptr, 0, 0.01, fmi2True), fmi2Error);
  EXPECT_EQ(F2(fmi2GetReal)(nullptr, &vr_x, 1, &value), fmi2Error);
  F2(fmi2FreeInstance)(nullptr);
}

TEST(FmiCApi2, InstantiateRefusesAWrongGuidInterfaceOrResourceLocation) {
  const auto u = unpack("baseline_attitude", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  const std::string uri = "file://" + (u.dir / "x" / "resources").string();
  auto instantiate = F2(fmi2Instantiate);
  EXPECT_EQ(instantiate("a", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", uri.c_str(), &callbacks,
                        fmi2False, fmi2False),
            nullptr);
  EXPECT_NE(log.all().find("GUID"), std::string::npos) << log.all();
  log.messages.clear();
  EXPECT_EQ(instantiate("a", fmi2ModelExchange, u.token.c_str(), uri.c_str(), &callbacks, fmi2False, fmi2False), nullptr);
  EXPECT_NE(log.all().find("co-simulation only"), std::string::npos) << log.all();
  log.messages.clear();
  EXPECT_EQ(instantiate("a", fmi2CoSimulation, u.token.c_str(), "http://example.com/r", &callbacks, fmi2False, fmi2False),
            nullptr);
  EXPECT_NE(log.all().find("file: URI"), std::string::npos) << log.all();
  log.messages.clear();
  EXPECT_EQ(instantiate("a", fmi2CoSimulation, u.token.c_str(), "file:///no/such/dir", &callbacks, fmi2False, fmi2False),
            nullptr);
  EXPECT_NE(log.all().find("gpmpc-fmu.cfg"), std::string::npos) << log.all();
  // Percent-encoded and localhost forms of the same location are accepted.
  const std::string localhost = "file://localhost" + (u.dir / "x" / "resources").string();
  fmi2Component c = instantiate("a", fmi2CoSimulation, u.token.c_str(), localhost.c_str(), &callbacks, fmi2False, fmi2False);
  EXPECT_NE(c, nullptr) << log.all();
  F2(fmi2FreeInstance)(c);
}

TEST(FmiCApi2, InstancesInOneProcessAreIndependent) {
  const auto u = unpack("quadrotor", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  const std::string uri = "file://" + (u.dir / "x" / "resources").string();
  const fmi2ValueReference vr_u1 = 34, vr_z = 48;
  auto run = [&](std::vector<double> thrusts) {
    std::vector<fmi2Component> cs;
    for (std::size_t k = 0; k < thrusts.size(); ++k) {
      const std::string name = "p" + std::to_string(k);
      cs.push_back(F2(fmi2Instantiate)(name.c_str(), fmi2CoSimulation, u.token.c_str(), uri.c_str(), &callbacks,
                                       fmi2False, fmi2False));
      EXPECT_NE(cs.back(), nullptr);
      F2(fmi2SetupExperiment)(cs.back(), fmi2False, 0, 0, fmi2False, 0);
      F2(fmi2EnterInitializationMode)(cs.back());
      F2(fmi2SetReal)(cs.back(), &vr_u1, 1, &thrusts[k]);
      F2(fmi2ExitInitializationMode)(cs.back());
    }
    for (int n = 0; n < 20; ++n) {
      for (auto* c : cs) EXPECT_EQ(F2(fmi2DoStep)(c, n * 0.05, 0.05, fmi2True), fmi2OK);
    }
    std::vector<double> z(cs.size());
    for (std::size_t k = 0; k < cs.size(); ++k) {
      F2(fmi2GetReal)(cs[k], &vr_z, 1, &z[k]);
      F2(fmi2FreeInstance)(cs[k]);
    }
    return z;
  };
  const auto together = run({7.0, 5.0, 6.3765});
  EXPECT_EQ(together[0], run({7.0})[0]);
  EXPECT_EQ(together[1], run({5.0})[0]);
  EXPECT_EQ(together[2], run({6.3765})[0]);
  EXPECT_GT(together[0], 0.0);
  EXPECT_LT(together[1], 0.0);
}

TEST(FmiCApi3, EveryOutOfOrderCallReturnsAnErrorAndTheInstanceSurvives) {
  const auto u = unpack("baseline_translation", 3);
  Log log;
  const std::string resources = (u.dir / "x" / "resources").string() + "/";
  auto instantiate = F3(fmi3InstantiateCoSimulation);
  fmi3Instance c = instantiate("t1", u.token.c_str(), resources.c_str(), false, false, false, false, nullptr, 0, &log,
                               &logger3, nullptr);
  ASSERT_NE(c, nullptr) << log.all();
  // time is the value reference after the last variable (35 variables).
  const fmi3ValueReference vr_kp = 0, vr_x = 11, vr_u1 = 27, vr_time = 35, vr_bad = 777;
  double value = 0;
  fmi3Int32 integer = 0;
  fmi3Boolean event = false, terminate = false, early = false;
  double last = 0;
  int calls = 0;
  auto expect_error = [&](const char* what, fmi3Status s) {
    ++calls;
    EXPECT_EQ(s, fmi3Error) << what;
    ASSERT_FALSE(log.messages.empty()) << what << ": no message logged";
    EXPECT_EQ(log.messages.back().rfind("instance 't1': ", 0), 0u) << "names the instance: " << log.messages.back();
    log.messages.clear();
  };
  auto step = [&](double t, double h) {
    return F3(fmi3DoStep)(c, t, h, true, &event, &terminate, &early, &last);
  };
  expect_error("DoStep when instantiated", step(0, 0.01));
  expect_error("ExitInitializationMode when instantiated", F3(fmi3ExitInitializationMode)(c));
  expect_error("Terminate when instantiated", F3(fmi3Terminate)(c));
  expect_error("GetFloat64 when instantiated", F3(fmi3GetFloat64)(c, &vr_u1, 1, &value, 1));
  expect_error("SetFloat64 of an output", F3(fmi3SetFloat64)(c, &vr_u1, 1, &value, 1));
  expect_error("SetFloat64 of time", F3(fmi3SetFloat64)(c, &vr_time, 1, &value, 1));
  expect_error("SetFloat64 of an unknown reference", F3(fmi3SetFloat64)(c, &vr_bad, 1, &value, 1));
  expect_error("SetFloat64 with nValues != nValueReferences", F3(fmi3SetFloat64)(c, &vr_kp, 1, &value, 2));
  expect_error("SetInt32 of a Float64", F3(fmi3SetInt32)(c, &vr_kp, 1, &integer, 1));
  expect_error("GetUInt8 (no such variable)", F3(fmi3GetUInt8)(c, &vr_kp, 1, nullptr, 1));
  expect_error("EnterEventMode (no event mode)", F3(fmi3EnterEventMode)(c));
  expect_error("EnterConfigurationMode", F3(fmi3EnterConfigurationMode)(c));
  expect_error("EnterContinuousTimeMode (Model Exchange)", F3(fmi3EnterContinuousTimeMode)(c));
  expect_error("GetFMUState with a NULL pointer", F3(fmi3GetFMUState)(c, nullptr));
  ASSERT_EQ(F3(fmi3EnterInitializationMode)(c, false, 0, 0, false, 0), fmi3OK) << log.all();
  expect_error("EnterInitializationMode twice", F3(fmi3EnterInitializationMode)(c, false, 0, 0, false, 0));
  expect_error("DoStep in initialization mode", step(0, 0.01));
  expect_error("EnterStepMode (no event mode)", F3(fmi3EnterStepMode)(c));
  const double x = 0.25;
  ASSERT_EQ(F3(fmi3SetFloat64)(c, &vr_x, 1, &x, 1), fmi3OK);
  ASSERT_EQ(F3(fmi3ExitInitializationMode)(c), fmi3OK) << log.all();
  expect_error("ExitInitializationMode twice", F3(fmi3ExitInitializationMode)(c));
  expect_error("SetFloat64 of a fixed parameter in step mode", F3(fmi3SetFloat64)(c, &vr_kp, 1, &value, 1));
  expect_error("DoStep at the wrong time", step(3.0, 0.01));
  expect_error("DoStep with NULL outputs", F3(fmi3DoStep)(c, 0, 0.01, true, nullptr, nullptr, nullptr, nullptr));
  ASSERT_EQ(step(0, 0.01), fmi3OK) << log.all();
  EXPECT_DOUBLE_EQ(last, 0.01);
  ASSERT_EQ(F3(fmi3GetFloat64)(c, &vr_time, 1, &value, 1), fmi3OK);
  EXPECT_DOUBLE_EQ(value, 0.01);
  ASSERT_EQ(F3(fmi3Terminate)(c), fmi3OK);
  expect_error("Terminate twice", F3(fmi3Terminate)(c));
  expect_error("DoStep after Terminate", step(0.01, 0.01));
  F3(fmi3FreeInstance)(c);
  EXPECT_GE(calls, 20);

  // Wrong token, event mode requested, and the other interface types: NULL.
  EXPECT_EQ(instantiate("t", "{bad}", resources.c_str(), false, false, false, false, nullptr, 0, &log, &logger3, nullptr),
            nullptr);
  EXPECT_NE(log.all().find("instantiation token"), std::string::npos) << log.all();
  EXPECT_EQ(instantiate("t", u.token.c_str(), resources.c_str(), false, false, true, false, nullptr, 0, &log, &logger3,
                        nullptr),
            nullptr);
  EXPECT_EQ(F3(fmi3InstantiateModelExchange)("t", u.token.c_str(), resources.c_str(), false, false, &log, &logger3),
            nullptr);
  EXPECT_EQ(F3(fmi3DoStep)(nullptr, 0, 0.01, true, &event, &terminate, &early, &last), fmi3Error);
}


// Rollback through the C API: get, set, serialize and deserialize the FMU state; the
// future after a restore repeats the original bit for bit.
TEST(FmiCApi2, FmuStateRollsBackAndSerializes) {
  const auto u = unpack("quadrotor", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  fmi2Component c = instantiate2(u, "p", callbacks);
  ASSERT_NE(c, nullptr) << log.all();
  const fmi2ValueReference vr_u1 = 34, vr_u2 = 35, vr_z = 48, vr_phi = 50;
  ASSERT_EQ(F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0), fmi2OK);
  ASSERT_EQ(F2(fmi2EnterInitializationMode)(c), fmi2OK);
  ASSERT_EQ(F2(fmi2ExitInitializationMode)(c), fmi2OK);
  auto steps = [&](int from, int count) {
    std::vector<double> z;
    for (int n = from; n < from + count; ++n) {
      const double thrust = 6.5 + 0.1 * std::sin(n), torque = 1e-4 * std::cos(n);
      F2(fmi2SetReal)(c, &vr_u1, 1, &thrust);
      F2(fmi2SetReal)(c, &vr_u2, 1, &torque);
      EXPECT_EQ(F2(fmi2DoStep)(c, n * 0.01, 0.01, fmi2False), fmi2OK) << log.all();
      double v[2];
      const fmi2ValueReference vrs[2] = {vr_z, vr_phi};
      F2(fmi2GetReal)(c, vrs, 2, v);
      z.insert(z.end(), v, v + 2);
    }
    return z;
  };
  steps(0, 10);
  fmi2FMUstate state = nullptr;
  ASSERT_EQ(F2(fmi2GetFMUstate)(c, &state), fmi2OK) << log.all();
  const auto original = steps(10, 15);
  ASSERT_EQ(F2(fmi2SetFMUstate)(c, state), fmi2OK) << log.all();
  EXPECT_EQ(steps(10, 15), original);
  size_t size = 0;
  ASSERT_EQ(F2(fmi2SerializedFMUstateSize)(c, state, &size), fmi2OK);
  std::vector<fmi2Byte> bytes(size);
  ASSERT_EQ(F2(fmi2SerializeFMUstate)(c, state, bytes.data(), bytes.size()), fmi2OK);
  EXPECT_EQ(F2(fmi2SerializeFMUstate)(c, state, bytes.data(), bytes.size() - 1), fmi2Error) << "buffer too small";
  ASSERT_EQ(F2(fmi2FreeFMUstate)(c, &state), fmi2OK);
  EXPECT_EQ(state, nullptr);
  fmi2FMUstate restored = nullptr;
  ASSERT_EQ(F2(fmi2DeSerializeFMUstate)(c, bytes.data(), bytes.size(), &restored), fmi2OK);
  ASSERT_EQ(F2(fmi2SetFMUstate)(c, restored), fmi2OK) << log.all();
  EXPECT_EQ(steps(10, 15), original);
  // A corrupted state is refused and the instance goes on.
  bytes[20] = static_cast<fmi2Byte>(bytes[20] ^ 0x55);
  fmi2FMUstate corrupt = nullptr;
  ASSERT_EQ(F2(fmi2DeSerializeFMUstate)(c, bytes.data(), bytes.size() / 2, &corrupt), fmi2OK);
  EXPECT_EQ(F2(fmi2SetFMUstate)(c, corrupt), fmi2Error);
  F2(fmi2FreeFMUstate)(c, &corrupt);
  F2(fmi2FreeFMUstate)(c, &restored);
  EXPECT_EQ(F2(fmi2DoStep)(c, 0.25, 0.01, fmi2False), fmi2OK) << log.all();
  F2(fmi2FreeInstance)(c);
}

TEST(FmiCApi2, FmuStateIsRefusedByATypeThatCannotCopyIt) {
  const auto u = unpack("lorenz_reference", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  fmi2Component c = instantiate2(u, "r", callbacks);
  ASSERT_NE(c, nullptr);
  F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0);
  F2(fmi2EnterInitializationMode)(c);
  F2(fmi2ExitInitializationMode)(c);
  fmi2FMUstate state = nullptr;
  EXPECT_EQ(F2(fmi2GetFMUstate)(c, &state), fmi2Error);
  EXPECT_NE(log.all().find("canGetAndSetFMUstate=\"false\""), std::string::npos) << log.all();
  F2(fmi2FreeInstance)(c);
}

TEST(FmiCApi3, FmuStateRollsBackAndSerializes) {
  const auto u = unpack("gaussian_noise", 3);
  Log log;
  const std::string resources = (u.dir / "x" / "resources").string() + "/";
  fmi3Instance c = F3(fmi3InstantiateCoSimulation)("n", u.token.c_str(), resources.c_str(), false, false, false, false,
                                                   nullptr, 0, &log, &logger3, nullptr);
  ASSERT_NE(c, nullptr) << log.all();
  const fmi3ValueReference vr_sigma1 = 0, vr_w1 = 13;
  const double sigma = 1.0;
  ASSERT_EQ(F3(fmi3SetFloat64)(c, &vr_sigma1, 1, &sigma, 1), fmi3OK) << log.all();
  ASSERT_EQ(F3(fmi3EnterInitializationMode)(c, false, 0, 0, false, 0), fmi3OK) << log.all();
  ASSERT_EQ(F3(fmi3ExitInitializationMode)(c), fmi3OK) << log.all();
  fmi3Boolean event = false, terminate = false, early = false;
  double last = 0;
  auto draws = [&](int from, int count) {
    std::vector<double> w;
    for (int n = from; n < from + count; ++n) {
      EXPECT_EQ(F3(fmi3DoStep)(c, n * 0.1, 0.1, false, &event, &terminate, &early, &last), fmi3OK) << log.all();
      double v = 0;
      F3(fmi3GetFloat64)(c, &vr_w1, 1, &v, 1);
      w.push_back(v);
    }
    return w;
  };
  draws(0, 5);
  fmi3FMUState state = nullptr;
  ASSERT_EQ(F3(fmi3GetFMUState)(c, &state), fmi3OK) << log.all();
  const auto original = draws(5, 10);
  EXPECT_NE(original[0], original[1]) << "the noise moves";
  size_t size = 0;
  ASSERT_EQ(F3(fmi3SerializedFMUStateSize)(c, state, &size), fmi3OK);
  std::vector<fmi3Byte> bytes(size);
  ASSERT_EQ(F3(fmi3SerializeFMUState)(c, state, bytes.data(), size), fmi3OK);
  ASSERT_EQ(F3(fmi3SetFMUState)(c, state), fmi3OK) << log.all();
  EXPECT_EQ(draws(5, 10), original);
  ASSERT_EQ(F3(fmi3FreeFMUState)(c, &state), fmi3OK);
  fmi3FMUState restored = nullptr;
  ASSERT_EQ(F3(fmi3DeserializeFMUState)(c, bytes.data(), size, &restored), fmi3OK);
  ASSERT_EQ(F3(fmi3SetFMUState)(c, restored), fmi3OK) << log.all();
  EXPECT_EQ(draws(5, 10), original);
  F3(fmi3FreeFMUState)(c, &restored);
  F3(fmi3FreeInstance)(c);
}

// A tool's resume (fmusim's): run to t = 1 and serialize, then in a new instance, still
// instantiated, deserialize and set that state and run 1 -> 2. The result is the
// uninterrupted 0 -> 2 run's, bit for bit: the plant's inputs change at every step, so
// CVODE restarts there in both runs (README, "Using the controllers in other tools").
std::vector<double> plant_steps2(const Unpacked& u, fmi2Component c, int from, int count) {
  const fmi2ValueReference vr_u1 = 34, vr_u2 = 35, vrs[3] = {44, 48, 50};  // U1, U2; x, z, phi
  std::vector<double> out;
  for (int n = from; n < from + count; ++n) {
    const double thrust = 6.5 + 0.1 * std::sin(n), torque = 1e-4 * std::cos(n);
    F2(fmi2SetReal)(c, &vr_u1, 1, &thrust);
    F2(fmi2SetReal)(c, &vr_u2, 1, &torque);
    EXPECT_EQ(F2(fmi2DoStep)(c, n * 0.01, 0.01, fmi2True), fmi2OK);
    double v[3];
    F2(fmi2GetReal)(c, vrs, 3, v);
    out.insert(out.end(), v, v + 3);
  }
  return out;
}

TEST(FmiCApi2, AStateSavedInStepModeResumesInANewInstance) {
  const auto u = unpack("quadrotor", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  auto started = [&](const char* name) {
    fmi2Component c = instantiate2(u, name, callbacks);
    EXPECT_NE(c, nullptr) << log.all();
    EXPECT_EQ(F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0), fmi2OK);
    EXPECT_EQ(F2(fmi2EnterInitializationMode)(c), fmi2OK);
    EXPECT_EQ(F2(fmi2ExitInitializationMode)(c), fmi2OK);
    return c;
  };
  fmi2Component whole = started("whole");
  (void)plant_steps2(u, whole, 0, 100);
  const auto reference = plant_steps2(u, whole, 100, 100);
  F2(fmi2FreeInstance)(whole);

  fmi2Component first = started("first");
  (void)plant_steps2(u, first, 0, 100);
  fmi2FMUstate state = nullptr;
  ASSERT_EQ(F2(fmi2GetFMUstate)(first, &state), fmi2OK) << log.all();
  size_t size = 0;
  ASSERT_EQ(F2(fmi2SerializedFMUstateSize)(first, state, &size), fmi2OK);
  std::vector<fmi2Byte> bytes(size);
  ASSERT_EQ(F2(fmi2SerializeFMUstate)(first, state, bytes.data(), size), fmi2OK);
  F2(fmi2FreeFMUstate)(first, &state);
  F2(fmi2FreeInstance)(first);

  fmi2Component second = instantiate2(u, "second", callbacks);
  ASSERT_NE(second, nullptr);
  fmi2FMUstate restored = nullptr;
  ASSERT_EQ(F2(fmi2DeSerializeFMUstate)(second, bytes.data(), size, &restored), fmi2OK) << log.all();
  ASSERT_EQ(F2(fmi2SetFMUstate)(second, restored), fmi2OK) << log.all();
  EXPECT_EQ(plant_steps2(u, second, 100, 100), reference);
  F2(fmi2FreeFMUstate)(second, &restored);
  F2(fmi2FreeInstance)(second);
}

TEST(FmiCApi2, StatesOfEveryModeRoundTripAndRestoreTheirMode) {
  const auto u = unpack("quadrotor", 2);
  Log log;
  const fmi2CallbackFunctions callbacks{&logger2, &std::calloc, &std::free, nullptr, &log};
  fmi2Component c = instantiate2(u, "p", callbacks);
  ASSERT_NE(c, nullptr);
  const fmi2ValueReference vr_m = 0;
  const double mass = 0.8;
  ASSERT_EQ(F2(fmi2SetReal)(c, &vr_m, 1, &mass), fmi2OK) << log.all();
  // Saved while instantiated (with the mass set) and in initialisation mode.
  fmi2FMUstate instantiated = nullptr, initialising = nullptr;
  ASSERT_EQ(F2(fmi2GetFMUstate)(c, &instantiated), fmi2OK) << log.all();
  ASSERT_EQ(F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0), fmi2OK);
  ASSERT_EQ(F2(fmi2EnterInitializationMode)(c), fmi2OK);
  ASSERT_EQ(F2(fmi2GetFMUstate)(c, &initialising), fmi2OK) << log.all();
  ASSERT_EQ(F2(fmi2ExitInitializationMode)(c), fmi2OK);
  const auto run = plant_steps2(u, c, 0, 30);
  // Back to initialisation mode: exit, then the same run.
  ASSERT_EQ(F2(fmi2SetFMUstate)(c, initialising), fmi2OK) << log.all();
  EXPECT_EQ(F2(fmi2DoStep)(c, 0, 0.01, fmi2True), fmi2Error) << "in initialisation mode again";
  ASSERT_EQ(F2(fmi2ExitInitializationMode)(c), fmi2OK) << log.all();
  EXPECT_EQ(plant_steps2(u, c, 0, 30), run);
  // Back to instantiated: the whole lifecycle again, with the mass that was set.
  ASSERT_EQ(F2(fmi2SetFMUstate)(c, instantiated), fmi2OK) << log.all();
  double m = 0;
  EXPECT_EQ(F2(fmi2GetReal)(c, &vr_m, 1, &m), fmi2Error) << "instantiated: no getting yet";
  ASSERT_EQ(F2(fmi2SetupExperiment)(c, fmi2False, 0, 0, fmi2False, 0), fmi2OK);
  ASSERT_EQ(F2(fmi2EnterInitializationMode)(c), fmi2OK);
  ASSERT_EQ(F2(fmi2GetReal)(c, &vr_m, 1, &m), fmi2OK);
  EXPECT_EQ(m, mass);
  ASSERT_EQ(F2(fmi2ExitInitializationMode)(c), fmi2OK);
  EXPECT_EQ(plant_steps2(u, c, 0, 30), run);
  F2(fmi2FreeFMUstate)(c, &instantiated);
  F2(fmi2FreeFMUstate)(c, &initialising);
  F2(fmi2FreeInstance)(c);
}

TEST(FmiCApi3, AStateSavedInStepModeResumesInANewInstance) {
  const auto u = unpack("quadrotor", 3);
  Log log;
  const std::string resources = (u.dir / "x" / "resources").string() + "/";
  const fmi3ValueReference vr_u1 = 34, vr_u2 = 35, vrs[3] = {44, 48, 50};
  auto instantiate = [&](const char* name) {
    fmi3Instance c = F3(fmi3InstantiateCoSimulation)(name, u.token.c_str(), resources.c_str(), false, false, false,
                                                     false, nullptr, 0, &log, &logger3, nullptr);
    EXPECT_NE(c, nullptr) << log.all();
    return c;
  };
  auto started = [&](const char* name) {
    fmi3Instance c = instantiate(name);
    EXPECT_EQ(F3(fmi3EnterInitializationMode)(c, false, 0, 0, false, 0), fmi3OK) << log.all();
    EXPECT_EQ(F3(fmi3ExitInitializationMode)(c), fmi3OK) << log.all();
    return c;
  };
  auto steps = [&](fmi3Instance c, int from, int count) {
    fmi3Boolean event = false, terminate = false, early = false;
    double last = 0;
    std::vector<double> out;
    for (int n = from; n < from + count; ++n) {
      const double thrust = 6.5 + 0.1 * std::sin(n), torque = 1e-4 * std::cos(n);
      F3(fmi3SetFloat64)(c, &vr_u1, 1, &thrust, 1);
      F3(fmi3SetFloat64)(c, &vr_u2, 1, &torque, 1);
      EXPECT_EQ(F3(fmi3DoStep)(c, n * 0.01, 0.01, true, &event, &terminate, &early, &last), fmi3OK) << log.all();
      double v[3];
      F3(fmi3GetFloat64)(c, vrs, 3, v, 3);
      out.insert(out.end(), v, v + 3);
    }
    return out;
  };
  fmi3Instance whole = started("whole");
  (void)steps(whole, 0, 100);
  const auto reference = steps(whole, 100, 100);
  F3(fmi3FreeInstance)(whole);
  fmi3Instance first = started("first");
  (void)steps(first, 0, 100);
  fmi3FMUState state = nullptr;
  ASSERT_EQ(F3(fmi3GetFMUState)(first, &state), fmi3OK) << log.all();
  size_t size = 0;
  ASSERT_EQ(F3(fmi3SerializedFMUStateSize)(first, state, &size), fmi3OK);
  std::vector<fmi3Byte> bytes(size);
  ASSERT_EQ(F3(fmi3SerializeFMUState)(first, state, bytes.data(), size), fmi3OK);
  F3(fmi3FreeFMUState)(first, &state);
  F3(fmi3FreeInstance)(first);
  fmi3Instance second = instantiate("second");
  fmi3FMUState restored = nullptr;
  ASSERT_EQ(F3(fmi3DeserializeFMUState)(second, bytes.data(), size, &restored), fmi3OK) << log.all();
  ASSERT_EQ(F3(fmi3SetFMUState)(second, restored), fmi3OK) << log.all();
  EXPECT_EQ(steps(second, 100, 100), reference);
  F3(fmi3FreeFMUState)(second, &restored);
  F3(fmi3FreeInstance)(second);
}

}  // namespace
}  // namespace gpmpc::test
