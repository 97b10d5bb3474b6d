// Calls into one target's copy of the per-target code, for the HWY_ONCE part of a family file
// (after hwy/highway.h). A target this build did not compile yields false: the registry then
// reports the variant unavailable instead of calling code that does not exist.
#pragma once

#include "hwy/highway.h"
#include "variants/highway/highway_kernels.hpp"

#if HWY_TARGETS & HWY_AVX2
#define FEWHA_HWY_CALL_AVX2(FUNC, table) (N_AVX2::FUNC(table), true)
#else
#define FEWHA_HWY_CALL_AVX2(FUNC, table) false
#endif
#if HWY_TARGETS & HWY_AVX3
#define FEWHA_HWY_CALL_AVX3(FUNC, table) (N_AVX3::FUNC(table), true)
#else
#define FEWHA_HWY_CALL_AVX3(FUNC, table) false
#endif

// FUNC(table) of the namespace of `target` (Target::avx2 -> N_AVX2, Target::avx512 -> N_AVX3).
#define FEWHA_HWY_REGISTER(target, FUNC, table)                                           \
  ((target) == ::fewha::variant_highway::Target::avx2 ? FEWHA_HWY_CALL_AVX2(FUNC, table) \
                                                      : FEWHA_HWY_CALL_AVX3(FUNC, table))
