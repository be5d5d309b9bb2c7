// A small FMI 3.0 co-simulation binary written by hand, with variables of the types
// gpmpc converts (Float32, Int8, UInt16, UInt32, UInt64, Enumeration). It carries no
// gpmpc code; the tests pair it with a hand-written modelDescription.xml
// (test_fmu_bad.cpp, ForeignFmu3).
//
//   gain   Float32 parameter  vr 10   y(t+h)  = gain * u(t)
//   u      Float32 input      vr 1    k_next  = k + 1
//   y      Float32 output     vr 2    count   = number of steps
//   k      Int8 parameter     vr 3    big     = count * scale
//   k_next Int8 output        vr 4    mode    = count % 3
//   big    UInt64 output      vr 5
//   scale  UInt32 parameter   vr 6
//   count  UInt16 output      vr 7
//   mode   Enumeration output vr 8 (Int64 accessors)
//   vec    Float64[3] output  vr 20   vec     = count * (1, 2, 3)
//   w      Float32[n] param.  vr 21   wsum    = w[1] + w[2]
//   wsum   Float32 output     vr 22
//   n      UInt64 structural parameter, vr 30, start 2 (w's size)
//   tag    Binary parameter   vr 40   tag_rev = tag's bytes reversed
//   tag_rev Binary output     vr 41

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <vector>

#include "components/fmi/fmi3_api.h"

#define EXPORT extern "C" __attribute__((visibility("default")))

namespace {
struct Model {
  float gain = 2, u = 0, y = 0;
  float w[2] = {0.5F, 0.25F};
  std::vector<std::uint8_t> tag{0x0a, 0x0b}, tag_rev;
  std::int8_t k = 0;
  std::uint32_t scale = 1;
  std::uint16_t count = 0;
};
Model* m(fmi3Instance c) { return static_cast<Model*>(c); }

/// Each variable's address by value reference and type tag; nullptr: none of that type.
void* address(Model* model, fmi3ValueReference vr, char tag) {
  switch (vr) {
    case 10: return tag == 'f' ? &model->gain : nullptr;
    case 1: return tag == 'f' ? &model->u : nullptr;
    case 2: return tag == 'f' ? &model->y : nullptr;
    case 3: return tag == 'b' ? &model->k : nullptr;
    case 6: return tag == 'U' ? &model->scale : nullptr;
    default: return nullptr;
  }
}
}  // namespace

EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String, fmi3String token, fmi3String, fmi3Boolean, fmi3Boolean,
                                                fmi3Boolean, fmi3Boolean, const fmi3ValueReference[], size_t,
                                                fmi3InstanceEnvironment, fmi3LogMessageCallback,
                                                fmi3IntermediateUpdateCallback) {
  if (std::strcmp(token, "{f0f0f0f0-0000-0000-0000-000000000003}") != 0) return nullptr;
  return new Model;
}
EXPORT void fmi3FreeInstance(fmi3Instance c) { delete m(c); }
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean,
                                              fmi3Float64) {
  return fmi3OK;
}
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance) { return fmi3OK; }
EXPORT fmi3Status fmi3Terminate(fmi3Instance) { return fmi3OK; }
EXPORT fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Boolean* event,
                             fmi3Boolean* terminate, fmi3Boolean* early, fmi3Float64* last) {
  Model* model = m(c);
  model->y = model->gain * model->u;
  ++model->count;
  *event = false;
  *terminate = false;
  *early = false;
  *last = 0;
  return fmi3OK;
}

// Stored variables: get and set by address; the computed outputs are read below.
#define STORED(Name, Type, tag)                                                                              \
  EXPORT fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const Type v[],  \
                                  size_t) {                                                                   \
    for (size_t i = 0; i < n; ++i) {                                                                          \
      void* p = address(m(c), vr[i], tag);                                                                    \
      if (p == nullptr || vr[i] == 2) return fmi3Error;                                                       \
      std::memcpy(p, &v[i], sizeof(Type));                                                                    \
    }                                                                                                         \
    return fmi3OK;                                                                                            \
  }
STORED(Int8, fmi3Int8, 'b')
STORED(UInt32, fmi3UInt32, 'U')
#undef STORED

// Float32: scalars and the array w, whose two values follow each other in v.
EXPORT fmi3Status fmi3SetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float32 v[],
                                 size_t nv) {
  size_t at = 0;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] == 21) {
      if (at + 2 > nv) return fmi3Error;
      m(c)->w[0] = v[at++];
      m(c)->w[1] = v[at++];
      continue;
    }
    void* p = address(m(c), vr[i], 'f');
    if (p == nullptr || vr[i] == 2 || at >= nv) return fmi3Error;
    std::memcpy(p, &v[at++], sizeof(float));
  }
  return at == nv ? fmi3OK : fmi3Error;
}
EXPORT fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float32 v[], size_t nv) {
  size_t at = 0;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] == 21) {
      if (at + 2 > nv) return fmi3Error;
      v[at++] = m(c)->w[0];
      v[at++] = m(c)->w[1];
      continue;
    }
    if (at >= nv) return fmi3Error;
    if (vr[i] == 22) {
      v[at++] = m(c)->w[0] + m(c)->w[1];
      continue;
    }
    void* p = address(m(c), vr[i], 'f');
    if (p == nullptr) return fmi3Error;
    std::memcpy(&v[at++], p, sizeof(float));
  }
  return at == nv ? fmi3OK : fmi3Error;
}
EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
  size_t at = 0;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] != 20 || at + 3 > nv) return fmi3Error;
    for (int e = 1; e <= 3; ++e) v[at++] = static_cast<double>(m(c)->count) * e;
  }
  return at == nv ? fmi3OK : fmi3Error;
}
EXPORT fmi3Status fmi3GetInt8(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int8 v[], size_t) {
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] == 3) v[i] = m(c)->k;
    else if (vr[i] == 4) v[i] = static_cast<fmi3Int8>(m(c)->k + 1);
    else return fmi3Error;
  }
  return fmi3OK;
}
// The outputs of one variable each, computed when read.
#define COMPUTED(Name, Type, reference, expression)                                                        \
  EXPORT fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t n, Type v[], size_t) { \
    for (size_t i = 0; i < n; ++i) {                                                                          \
      if (vr[i] != (reference)) return fmi3Error;                                                             \
      v[i] = static_cast<Type>(expression);                                                                   \
    }                                                                                                         \
    return fmi3OK;                                                                                            \
  }
COMPUTED(UInt32, fmi3UInt32, 6, m(c)->scale)
COMPUTED(UInt64, fmi3UInt64, 5, static_cast<fmi3UInt64>(m(c)->count) * m(c)->scale)
COMPUTED(UInt16, fmi3UInt16, 7, m(c)->count)
COMPUTED(Int64, fmi3Int64, 8, m(c)->count % 3)
#undef COMPUTED

// Types it has no variables of: every call is an error.
#define ABSENT_GET(Name, Type)                                                                                \
  EXPORT fmi3Status fmi3Get##Name(fmi3Instance, const fmi3ValueReference[], size_t n, Type[], size_t) {     \
    return n == 0 ? fmi3OK : fmi3Error;                                                                       \
  }
#define ABSENT_SET(Name, Type)                                                                                \
  EXPORT fmi3Status fmi3Set##Name(fmi3Instance, const fmi3ValueReference[], size_t n, const Type[], size_t) { \
    return n == 0 ? fmi3OK : fmi3Error;                                                                       \
  }
ABSENT_SET(Float64, fmi3Float64)
ABSENT_GET(Int32, fmi3Int32)
ABSENT_SET(Int32, fmi3Int32)
ABSENT_GET(Boolean, fmi3Boolean)
ABSENT_SET(Boolean, fmi3Boolean)
ABSENT_GET(String, fmi3String)
ABSENT_SET(String, fmi3String)
ABSENT_GET(UInt8, fmi3UInt8)
ABSENT_SET(UInt8, fmi3UInt8)
ABSENT_GET(Int16, fmi3Int16)
ABSENT_SET(Int16, fmi3Int16)
ABSENT_SET(UInt16, fmi3UInt16)
ABSENT_SET(Int64, fmi3Int64)
ABSENT_SET(UInt64, fmi3UInt64)
#undef ABSENT_GET
#undef ABSENT_SET

EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                                const fmi3Binary v[], size_t nv) {
  if (n != nv) return fmi3Error;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] != 40) return fmi3Error;
    m(c)->tag.assign(v[i], v[i] + sizes[i]);
  }
  return fmi3OK;
}
EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                                fmi3Binary v[], size_t nv) {
  if (n != nv) return fmi3Error;
  Model* model = m(c);
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] == 40) {
      v[i] = model->tag.data();
      sizes[i] = model->tag.size();
    } else if (vr[i] == 41) {
      model->tag_rev.assign(model->tag.rbegin(), model->tag.rend());
      v[i] = model->tag_rev.data();
      sizes[i] = model->tag_rev.size();
    } else {
      return fmi3Error;
    }
  }
  return fmi3OK;
}
