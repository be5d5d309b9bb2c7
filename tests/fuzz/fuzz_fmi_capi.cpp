// The FMI 2.0 and 3.0 C APIs of an exported FMU, driven by a byte stream of calls: any
// order, any arguments (value references, NaN and infinite times, invalid Booleans,
// null pointers where the standard allows a caller to err, arbitrary serialized states).
// Each call must return a status of the standard's enumeration and never crash, leak
// or touch memory it does not own. The C functions are linked into the fuzzer itself
// (the fuzz build makes no shared FMU binaries), with the same types the binaries carry.
//
// Input: byte 0 picks the FMI version and the component type; then each call is one
// opcode byte followed by the arguments it reads (missing bytes read as zeros).
#include <cstdarg>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "components/fmi/fmi2_api.h"
#include "components/fmi/fmi3_api.h"
#include "components/fmi/fmu_config.hpp"

namespace {

constexpr const char* kTypes[] = {"quadrotor", "gaussian_noise", "baseline_translation", "lorenz_reference"};
constexpr int kTypeCount = 4;

/// resources/ directories, one per FMI version and type, made once.
const std::string& resources(int version, int type) {
  static const std::vector<std::string> dirs = [] {
    std::vector<std::string> out;
    const auto base = std::filesystem::temp_directory_path() / "gpmpc-fuzz-fmi-capi";
    for (int v : {2, 3}) {
      for (int t = 0; t < kTypeCount; ++t) {
        const auto dir = base / (std::to_string(v) + "_" + kTypes[t]);
        std::filesystem::create_directories(dir);
        gpmpc::fmi::FmuConfig config;
        config.fmi_version = v;
        config.type = kTypes[t];
        config.token = "{fuzz}";
        std::ofstream(dir / gpmpc::fmi::kConfigFileName) << gpmpc::fmi::format_config(config);
        out.push_back(dir.string());
      }
    }
    return out;
  }();
  return dirs[static_cast<std::size_t>((version - 2) * kTypeCount + type)];
}

class Bytes {
 public:
  Bytes(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  [[nodiscard]] bool empty() const { return pos_ >= size_; }
  std::uint8_t byte() { return pos_ < size_ ? data_[pos_++] : 0; }
  double real() {
    // Mostly small steps and times; sometimes the raw bits (NaN, Inf, subnormals).
    const std::uint8_t kind = byte();
    if (kind < 200) return (kind - 100) * 0.01;
    std::uint64_t bits = 0;
    for (int i = 0; i < 8; ++i) bits = bits << 8 | byte();
    double v;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  }
  std::uint32_t vr() {
    const std::uint8_t b = byte();
    return b < 250 ? b % 40 : 0xffffffffu - b;  // mostly real ones, sometimes far out
  }
  std::vector<std::uint8_t> blob() {
    const std::size_t n = byte() * 8u;
    std::vector<std::uint8_t> out;
    for (std::size_t i = 0; i < n && !empty(); ++i) out.push_back(byte());
    return out;
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

void logger2(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...) {}
void logger3(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String) {}

void check(int status, int highest) {
  if (status < 0 || status > highest) __builtin_trap();  // not a status of the standard
}

void drive2(Bytes& in, int type) {
  const std::string uri = "file://" + resources(2, type);
  const fmi2CallbackFunctions callbacks{logger2, nullptr, nullptr, nullptr, nullptr};
  fmi2Component c = fmi2Instantiate("fuzz", fmi2CoSimulation, "{fuzz}", uri.c_str(), &callbacks, fmi2False, fmi2False);
  if (c == nullptr) return;
  std::vector<fmi2FMUstate> states;
  for (int calls = 0; calls < 64 && !in.empty(); ++calls) {
    const std::uint8_t op = in.byte() % 16;
    switch (op) {
      case 0: {
        const fmi2Boolean tol = in.byte() % 3, stop = in.byte() % 3;
        check(fmi2SetupExperiment(c, tol, in.real(), in.real(), stop, in.real()), fmi2Pending);
        break;
      }
      case 1: check(fmi2EnterInitializationMode(c), fmi2Pending); break;
      case 2: check(fmi2ExitInitializationMode(c), fmi2Pending); break;
      case 3: {
        const double t = in.real(), h = in.real();
        check(fmi2DoStep(c, t, h, in.byte() % 3), fmi2Pending);
        break;
      }
      case 4: {
        const fmi2ValueReference vr = in.vr();
        const fmi2Real v = in.real();
        check(fmi2SetReal(c, &vr, 1, &v), fmi2Pending);
        break;
      }
      case 5: {
        fmi2ValueReference vrs[3] = {in.vr(), in.vr(), in.vr()};
        fmi2Real r[3];
        fmi2Integer i[3];
        fmi2Boolean b[3];
        fmi2String s[3];
        check(fmi2GetReal(c, vrs, 3, r), fmi2Pending);
        check(fmi2GetInteger(c, vrs, 3, i), fmi2Pending);
        check(fmi2GetBoolean(c, vrs, 3, b), fmi2Pending);
        check(fmi2GetString(c, vrs, 3, s), fmi2Pending);
        break;
      }
      case 6: {
        const fmi2ValueReference vr = in.vr();
        const fmi2Integer v = static_cast<fmi2Integer>(in.byte() << 24 | in.byte());
        check(fmi2SetInteger(c, &vr, 1, &v), fmi2Pending);
        break;
      }
      case 7: {
        const fmi2ValueReference vr = in.vr();
        const fmi2Boolean v = static_cast<fmi2Boolean>(in.byte()) - 1;  // -1, 0, 1, 2, ...
        check(fmi2SetBoolean(c, &vr, 1, &v), fmi2Pending);
        break;
      }
      case 8: {
        const fmi2ValueReference vr = in.vr();
        const auto blob = in.blob();
        const std::string text(blob.begin(), blob.end());
        const fmi2String v = in.byte() % 4 == 0 ? nullptr : text.c_str();
        check(fmi2SetString(c, &vr, 1, &v), fmi2Pending);
        break;
      }
      case 9: {
        fmi2FMUstate s = nullptr;
        if (fmi2GetFMUstate(c, &s) == fmi2OK && s != nullptr) states.push_back(s);
        break;
      }
      case 10:
        if (!states.empty()) check(fmi2SetFMUstate(c, states[in.byte() % states.size()]), fmi2Pending);
        break;
      case 11:
        if (!states.empty()) {
          const std::size_t k = in.byte() % states.size();
          check(fmi2FreeFMUstate(c, &states[k]), fmi2Pending);
          states.erase(states.begin() + static_cast<std::ptrdiff_t>(k));
        }
        break;
      case 12:
        if (!states.empty()) {
          fmi2FMUstate s = states[in.byte() % states.size()];
          std::size_t size = 0;
          if (fmi2SerializedFMUstateSize(c, s, &size) == fmi2OK && size < (1u << 24)) {
            std::vector<fmi2Byte> bytes(size);
            // Sometimes a buffer shorter than asked for.
            const std::size_t given = in.byte() % 8 == 0 && size > 0 ? size - 1 : size;
            check(fmi2SerializeFMUstate(c, s, bytes.data(), given), fmi2Pending);
            fmi2FMUstate copy = nullptr;
            if (in.byte() % 2 == 0 && !bytes.empty()) bytes[in.byte() % bytes.size()] ^= static_cast<char>(in.byte());
            if (fmi2DeSerializeFMUstate(c, bytes.data(), bytes.size(), &copy) == fmi2OK && copy != nullptr) {
              states.push_back(copy);
            }
          }
        }
        break;
      case 13: {
        const auto blob = in.blob();
        fmi2FMUstate s = nullptr;
        if (fmi2DeSerializeFMUstate(c, reinterpret_cast<const fmi2Byte*>(blob.data()), blob.size(), &s) == fmi2OK &&
            s != nullptr) {
          states.push_back(s);
        }
        break;
      }
      case 14: check(in.byte() % 2 == 0 ? fmi2Terminate(c) : fmi2Reset(c), fmi2Pending); break;
      case 15: {
        fmi2Status s = fmi2OK;
        fmi2Real r = 0;
        fmi2Integer i = 0;
        fmi2Boolean b = 0;
        // Only the enumeration's own values: making another one is undefined behaviour in
        // this C++ caller itself (test_fmu_c_api.cpp passes out-of-range kinds as a C
        // caller would, through the binary).
        const auto kind = static_cast<fmi2StatusKind>(in.byte() % 4);
        check(fmi2GetStatus(c, kind, &s), fmi2Pending);
        check(fmi2GetRealStatus(c, kind, &r), fmi2Pending);
        check(fmi2GetIntegerStatus(c, kind, &i), fmi2Pending);
        check(fmi2GetBooleanStatus(c, kind, &b), fmi2Pending);
        check(fmi2CancelStep(c), fmi2Pending);
        break;
      }
      default: break;
    }
  }
  for (auto& s : states) (void)fmi2FreeFMUstate(c, &s);
  fmi2FreeInstance(c);
}

void drive3(Bytes& in, int type) {
  const std::string& path = resources(3, type);
  fmi3Instance c = fmi3InstantiateCoSimulation("fuzz", "{fuzz}", path.c_str(), false, false, false,
                                               false, nullptr, 0, nullptr, logger3, nullptr);
  if (c == nullptr) return;
  std::vector<fmi3FMUState> states;
  for (int calls = 0; calls < 64 && !in.empty(); ++calls) {
    const std::uint8_t op = in.byte() % 14;
    switch (op) {
      case 0: {
        const fmi3Boolean tol = in.byte() % 2 == 1, stop = in.byte() % 2 == 1;
        const double tolerance = in.real(), start = in.real(), stop_time = in.real();
        check(fmi3EnterInitializationMode(c, tol, tolerance, start, stop, stop_time), fmi3Fatal);
        break;
      }
      case 1: check(fmi3ExitInitializationMode(c), fmi3Fatal); break;
      case 2: {
        const double t = in.real(), h = in.real();
        fmi3Boolean event = false, terminate = false, early = false;
        fmi3Float64 last = 0;
        check(fmi3DoStep(c, t, h, in.byte() % 2 == 1, &event, &terminate, &early, &last), fmi3Fatal);
        break;
      }
      case 3: {
        const fmi3ValueReference vr = in.vr();
        const fmi3Float64 v = in.real();
        check(fmi3SetFloat64(c, &vr, 1, &v, 1), fmi3Fatal);
        break;
      }
      case 4: {
        fmi3ValueReference vrs[3] = {in.vr(), in.vr(), in.vr()};
        fmi3Float64 r[3];
        fmi3Int32 i[3];
        fmi3Boolean b[3];
        fmi3String s[3];
        check(fmi3GetFloat64(c, vrs, 3, r, 3), fmi3Fatal);
        check(fmi3GetInt32(c, vrs, 3, i, 3), fmi3Fatal);
        check(fmi3GetBoolean(c, vrs, 3, b, 3), fmi3Fatal);
        check(fmi3GetString(c, vrs, 3, s, 3), fmi3Fatal);
        break;
      }
      case 5: {
        const fmi3ValueReference vr = in.vr();
        const fmi3Int32 v = static_cast<fmi3Int32>(in.byte() << 24 | in.byte());
        check(fmi3SetInt32(c, &vr, 1, &v, 1), fmi3Fatal);
        break;
      }
      case 6: {
        const fmi3ValueReference vr = in.vr();
        const fmi3Boolean v = in.byte() % 2 == 1;
        check(fmi3SetBoolean(c, &vr, 1, &v, 1), fmi3Fatal);
        break;
      }
      case 7: {
        const fmi3ValueReference vr = in.vr();
        const auto blob = in.blob();
        const std::string text(blob.begin(), blob.end());
        const fmi3String v = in.byte() % 4 == 0 ? nullptr : text.c_str();
        check(fmi3SetString(c, &vr, 1, &v, 1), fmi3Fatal);
        break;
      }
      case 8: {
        fmi3FMUState s = nullptr;
        if (fmi3GetFMUState(c, &s) == fmi3OK && s != nullptr) states.push_back(s);
        break;
      }
      case 9:
        if (!states.empty()) check(fmi3SetFMUState(c, states[in.byte() % states.size()]), fmi3Fatal);
        break;
      case 10:
        if (!states.empty()) {
          const std::size_t k = in.byte() % states.size();
          check(fmi3FreeFMUState(c, &states[k]), fmi3Fatal);
          states.erase(states.begin() + static_cast<std::ptrdiff_t>(k));
        }
        break;
      case 11:
        if (!states.empty()) {
          fmi3FMUState s = states[in.byte() % states.size()];
          std::size_t size = 0;
          if (fmi3SerializedFMUStateSize(c, s, &size) == fmi3OK && size < (1u << 24)) {
            std::vector<fmi3Byte> bytes(size);
            const std::size_t given = in.byte() % 8 == 0 && size > 0 ? size - 1 : size;
            check(fmi3SerializeFMUState(c, s, bytes.data(), given), fmi3Fatal);
            if (in.byte() % 2 == 0 && !bytes.empty()) bytes[in.byte() % bytes.size()] ^= in.byte();
            fmi3FMUState copy = nullptr;
            if (fmi3DeserializeFMUState(c, bytes.data(), bytes.size(), &copy) == fmi3OK && copy != nullptr) {
              states.push_back(copy);
            }
          }
        }
        break;
      case 12: {
        const auto blob = in.blob();
        fmi3FMUState s = nullptr;
        if (fmi3DeserializeFMUState(c, blob.data(), blob.size(), &s) == fmi3OK && s != nullptr) states.push_back(s);
        break;
      }
      case 13: check(in.byte() % 2 == 0 ? fmi3Terminate(c) : fmi3Reset(c), fmi3Fatal); break;
      default: break;
    }
  }
  for (auto& s : states) (void)fmi3FreeFMUState(c, &s);
  fmi3FreeInstance(c);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  Bytes in(data + 1, size - 1);
  const int type = (data[0] >> 1) % kTypeCount;
  if (data[0] % 2 == 0) {
    drive2(in, type);
  } else {
    drive3(in, type);
  }
  return 0;
}
