// Which Highway targets this build compiled and this CPU runs (Highway's own detection, the one
// its dispatch trusts), for the registry's availability check.
#include "hwy/highway.h"
#include "hwy/targets.h"
#include "variants/highway/highway_kernels.hpp"

namespace fewha::variant_highway {

namespace {
int64_t bit_of(Target target) { return target == Target::avx2 ? HWY_AVX2 : HWY_AVX3; }
}  // namespace

bool target_compiled(Target target) { return (HWY_TARGETS & bit_of(target)) != 0; }

bool target_supported(Target target) {
  return target_compiled(target) && (hwy::SupportedTargets() & bit_of(target)) != 0;
}

const char* target_features(Target target) {
  return target == Target::avx2 ? "avx2, fma, bmi2 and f16c (Highway's AVX2 target)"
                                : "avx512f, avx512vl, avx512dq and avx512bw (Highway's AVX3 target)";
}

}  // namespace fewha::variant_highway
