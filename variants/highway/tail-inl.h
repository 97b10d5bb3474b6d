// Per-target helpers shared by the Highway kernel files: loads and stores of the first n lanes
// (the tails of rows and vectors), so that a tail runs through the same vector formula as the
// full blocks. Highway's MaskedLoad / BlendedStore may touch the masked-off lanes' memory on
// some targets (SSE4, NEON read or rewrite a whole vector); they are used only where the
// hardware suppresses faults (AVX2 vmaskmov, AVX-512 and SVE masks), otherwise the tail goes
// through an aligned stack copy.
//
// Included once per target after hwy/highway.h (Highway's per-target include-guard idiom).
#if defined(FEWHA_VARIANTS_HIGHWAY_TAIL_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef FEWHA_VARIANTS_HIGHWAY_TAIL_INL_H_
#undef FEWHA_VARIANTS_HIGHWAY_TAIL_INL_H_
#else
#define FEWHA_VARIANTS_HIGHWAY_TAIL_INL_H_
#endif

#include <cstddef>
#include <cstring>

#include "hwy/highway.h"

HWY_BEFORE_NAMESPACE();
namespace fewha::variant_highway::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

#undef FEWHA_HWY_FAULT_FREE_MASKS
#if HWY_TARGET == HWY_AVX2 || HWY_TARGET <= HWY_AVX3 || HWY_TARGET == HWY_SVE || \
    HWY_TARGET == HWY_SVE2 || HWY_TARGET == HWY_SVE_256 || HWY_TARGET == HWY_SVE2_128
#define FEWHA_HWY_FAULT_FREE_MASKS 1
#else
#define FEWHA_HWY_FAULT_FREE_MASKS 0
#endif

// Lanes [0, n) of p, 0 in the others (n < Lanes(d)); reads only p[0, n).
template <class D, typename T = hn::TFromD<D>>
HWY_INLINE hn::VFromD<D> LoadFirst(D d, const T* HWY_RESTRICT p, size_t n) {
#if FEWHA_HWY_FAULT_FREE_MASKS
  return hn::MaskedLoad(hn::FirstN(d, n), d, p);
#else
  HWY_ALIGN T buf[256 / sizeof(T)] = {};
  std::memcpy(buf, p, n * sizeof(T));
  return hn::Load(d, buf);
#endif
}

// Stores lanes [0, n) of v to p[0, n) (n < Lanes(d)); writes nothing else.
template <class D, typename T = hn::TFromD<D>>
HWY_INLINE void StoreFirst(hn::VFromD<D> v, D d, T* HWY_RESTRICT p, size_t n) {
#if FEWHA_HWY_FAULT_FREE_MASKS
  hn::BlendedStore(v, hn::FirstN(d, n), d, p);
#else
  HWY_ALIGN T buf[256 / sizeof(T)];
  hn::Store(v, d, buf);
  std::memcpy(p, buf, n * sizeof(T));
#endif
}

}  // namespace fewha::variant_highway::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#endif  // per-target include guard
