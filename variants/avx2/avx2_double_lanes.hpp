// Double-lane helpers shared by the avx2 vector operations and noise weighting (include only from
// files compiled with -mavx2 -mfma). `static inline`: every file gets its own copy with internal
// linkage, so the linker can never merge an AVX2-encoded copy into code that runs without AVX2
// (variants/README.md).
#pragma once

#include <immintrin.h>

namespace fewha::variant_avx2 {

// Sum of the four lanes, in a fixed order: (l0 + l2) + (l1 + l3).
static inline double horizontal_sum(__m256d v) {
  const __m128d pair = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
  return _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)));
}

// Four floats widened to double.
static inline __m256d load4_as_double(const float* p) {
  return _mm256_cvtps_pd(_mm_loadu_ps(p));
}

}  // namespace fewha::variant_avx2
