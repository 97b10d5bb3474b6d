// 2-D periodic db3 DWT of the `avx2` variant: one thread, AVX2 + FMA intrinsics, float.
// Same mathematics and Mallat layout as the reference (kernels/dwt.cpp, docs/mathematics.md, "Wavelets W and the prior D"); only the
// data layout and the order of the float additions differ.
//
// Data layout, per level m (an m x m block, m = n, n/2, ..., 2):
// - Column pass (along y): an output row is a combination of 6 whole input rows, so it is
//   vectorised across x, 8 columns per __m256, with FMAs (no transpose needed).
// - Row pass (along x), analysis: a[i] = sum_k h[k] x[(2i + 3 - k) mod m], in terms of the
//   periodic extension e[j] = x[(j - 2) mod m] split into even[p] = e[2p], odd[p] = e[2p + 1]:
//     a[i] = h5 even[i] + h4 odd[i] + h3 even[i+1] + h2 odd[i+1] + h1 even[i+2] + h0 odd[i+2].
//   Rows of m >= 16 compute a and d together in registers: 4 (a, d) pairs per vector, each
//   sample x[2i - 2 + s] duplicated into its lane pair (moveldup / movehdup of 3 loads), times
//   alternating {lo, hi} taps; two such vectors are de-interleaved into 8 a and 8 d (shuffle +
//   permute). Shorter rows are copied into the split extension and filtered from there.
// - Row pass, synthesis (the exact adjoint, in gather form): sample 2p + s gets the three taps
//   k = 1 - s, 3 - s, 5 - s of the coefficients p - 1, p, p + 1 (mod m/2), read as the extension
//   A[q] = a[(q - 1) mod m/2] (and D likewise) straight from the row: unaligned loads, and at the
//   row's two ends a lane rotation with the wrapped sample blended in. 8 even and 8 odd samples
//   are computed with FMAs and interleaved with unpack + permute2f128 into 16 outputs.
// The column synthesis uses the same gather form across whole rows, output rows 2p and 2p + 1
// together (they combine the same 6 coefficient rows: 6 loads for 12 FMAs), so every output
// element is written exactly once (no zero fill, no scatter). It reads the level's approximation
// and its details from two arrays, so W^-1 never copies its input.
// Lengths below the vector width (row halves of 1, 2, 4; rows of 2, 4) finish with scalar code
// on extended arrays, so every m >= 2 is exact.
//
// Scratch: the caller's work (dwt2_work_size(n) = n*n + 2n floats) holds the m x m intermediate
// and, after it, one extended line of m + 4 floats (fits for m >= 4; for m = 2 a 6-float stack
// array is used). Nothing is allocated, nothing is copied.
//
// variants/README.md: raw pointers only, no standard containers or inline std templates here;
// every helper has internal linkage. Invalid sizes are handed to the reference, which throws.
#include <immintrin.h>

#include <cstddef>

#include "kernels/dwt.hpp"
#include "kernels/dwt_filters.hpp"
#include "kernels/dwt_levels.hpp"
#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {
namespace {

// The db3 filters in float and the index helpers (kernels/dwt_filters.hpp: constexpr data and
// static constexpr functions only, safe under -mavx2): lo = dec_lo, hi[k] = (-1)^(k+1) lo[5 - k].
constexpr const float (&kLo)[6] = kernels::kDb3Lo<float>;
constexpr const float (&kHi)[6] = kernels::kDb3Hi<float>;
using kernels::dwt_wrap;

constexpr int kWidth = 8;  // floats per __m256

// ---- analysis --------------------------------------------------------------------------------

// even[p] = x[(2p - 2) mod m], odd[p] = x[(2p - 1) mod m] for p in [0, m/2 + 2).
void split_periodic_extension(int m, const float* x, float* even, float* odd) {
  const int half = m / 2;
  even[0] = x[m - 2];
  odd[0] = x[m - 1];
  int p = 0;
  for (; p + kWidth <= half; p += kWidth) {
    const __m256 lo = _mm256_loadu_ps(x + 2 * p);      // x[2p .. 2p+7]
    const __m256 hi = _mm256_loadu_ps(x + 2 * p + 8);  // x[2p+8 .. 2p+15]
    // Per 128-bit lane: {lo0, lo2, hi0, hi2 | lo4, lo6, hi4, hi6}; the 64-bit permute (0,2,1,3)
    // restores the order x0 x2 x4 ... x14 (likewise for the odd samples).
    const __m256 ev = _mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(2, 0, 2, 0));
    const __m256 od = _mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(3, 1, 3, 1));
    _mm256_storeu_ps(even + 1 + p, _mm256_castpd_ps(_mm256_permute4x64_pd(
                                       _mm256_castps_pd(ev), _MM_SHUFFLE(3, 1, 2, 0))));
    _mm256_storeu_ps(odd + 1 + p, _mm256_castpd_ps(_mm256_permute4x64_pd(
                                      _mm256_castps_pd(od), _MM_SHUFFLE(3, 1, 2, 0))));
  }
  for (; p < half; ++p) {
    even[1 + p] = x[2 * p];
    odd[1 + p] = x[2 * p + 1];
  }
  even[half + 1] = x[0];
  odd[half + 1] = x[1];
}

// One row of analysis from its split extension: a[0..half), d[0..half).
void analyse_extended_row(int half, const float* even, const float* odd, float* a, float* d) {
  int i = 0;
  if (half >= kWidth) {
    __m256 lo[6], hi[6];
    for (int k = 0; k < 6; ++k) {
      lo[k] = _mm256_set1_ps(kLo[k]);
      hi[k] = _mm256_set1_ps(kHi[k]);
    }
    for (; i + kWidth <= half; i += kWidth) {
      const __m256 e0 = _mm256_loadu_ps(even + i), o0 = _mm256_loadu_ps(odd + i);
      const __m256 e1 = _mm256_loadu_ps(even + i + 1), o1 = _mm256_loadu_ps(odd + i + 1);
      const __m256 e2 = _mm256_loadu_ps(even + i + 2), o2 = _mm256_loadu_ps(odd + i + 2);
      __m256 va = _mm256_mul_ps(lo[5], e0);
      __m256 vd = _mm256_mul_ps(hi[5], e0);
      va = _mm256_fmadd_ps(lo[4], o0, va);
      vd = _mm256_fmadd_ps(hi[4], o0, vd);
      va = _mm256_fmadd_ps(lo[3], e1, va);
      vd = _mm256_fmadd_ps(hi[3], e1, vd);
      va = _mm256_fmadd_ps(lo[2], o1, va);
      vd = _mm256_fmadd_ps(hi[2], o1, vd);
      va = _mm256_fmadd_ps(lo[1], e2, va);
      vd = _mm256_fmadd_ps(hi[1], e2, vd);
      va = _mm256_fmadd_ps(lo[0], o2, va);
      vd = _mm256_fmadd_ps(hi[0], o2, vd);
      _mm256_storeu_ps(a + i, va);
      _mm256_storeu_ps(d + i, vd);
    }
  }
  for (; i < half; ++i) {
    a[i] = kLo[5] * even[i] + kLo[4] * odd[i] + kLo[3] * even[i + 1] + kLo[2] * odd[i + 1] +
           kLo[1] * even[i + 2] + kLo[0] * odd[i + 2];
    d[i] = kHi[5] * even[i] + kHi[4] * odd[i] + kHi[3] * even[i + 1] + kHi[2] * odd[i + 1] +
           kHi[1] * even[i + 2] + kHi[0] * odd[i + 2];
  }
}

// x[off .. off + 8) of a periodic row of length m >= 16, for the offsets the row pass loads:
// inside the row, or off = -2 (x[m - 2], x[m - 1] first) or off = m - 6 (x[0], x[1] last).
inline __m256 load_periodic(const float* x, int m, int off) {
  if (off < 0) {  // {x[m-2], x[m-1], x[0 .. 6)}: rotate {x[0 .. 6), x[m-2], x[m-1]} right by 2
    const __m256 v = _mm256_blend_ps(_mm256_loadu_ps(x), _mm256_loadu_ps(x + m - 8), 0xC0);
    return _mm256_permutevar8x32_ps(v, _mm256_setr_epi32(6, 7, 0, 1, 2, 3, 4, 5));
  }
  if (off + kWidth > m) {  // {x[m-6 .. m), x[0], x[1]}: rotate {x[0], x[1], x[m-6 .. m)} left
    const __m256 v = _mm256_blend_ps(_mm256_loadu_ps(x + m - 8), _mm256_loadu_ps(x), 0x03);
    return _mm256_permutevar8x32_ps(v, _mm256_setr_epi32(2, 3, 4, 5, 6, 7, 0, 1));
  }
  return _mm256_loadu_ps(x + off);
}

// a[i + q] and d[i + q], q = 0..3, interleaved {a, d, a, d, ...}, straight from the row x:
// step s = 0..5 of both sums takes sample x[2(i + q) - 2 + s] (even[] and odd[] of the split
// extension in turn), duplicated into the lane pair (a, d) by moveldup / movehdup of the loads
// at 2i - 2, 2i, 2i + 2, times {lo[5 - s], hi[5 - s], ...}: the same products in the same order
// as analyse_extended_row.
inline __m256 analyse_quad(const float* x, int m, int i, const __m256 coef[6]) {
  const __m256 v0 = load_periodic(x, m, 2 * i - 2);
  const __m256 v2 = load_periodic(x, m, 2 * i);
  const __m256 v4 = load_periodic(x, m, 2 * i + 2);
  __m256 acc = _mm256_mul_ps(coef[0], _mm256_moveldup_ps(v0));
  acc = _mm256_fmadd_ps(coef[1], _mm256_movehdup_ps(v0), acc);
  acc = _mm256_fmadd_ps(coef[2], _mm256_moveldup_ps(v2), acc);
  acc = _mm256_fmadd_ps(coef[3], _mm256_movehdup_ps(v2), acc);
  acc = _mm256_fmadd_ps(coef[4], _mm256_moveldup_ps(v4), acc);
  return _mm256_fmadd_ps(coef[5], _mm256_movehdup_ps(v4), acc);
}

// Row pass: each of the m rows of src (stride src_stride) -> the same row of dst (stride m),
// low-pass half first. Rows of m >= 16 are filtered in registers (analyse_quad: no split copy,
// whose stores the filter's straddling loads would wait for); shorter ones through their split
// extension in `line` (m + 4 floats).
void analyse_rows(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                  float* line) {
  const int half = m / 2;
  if (m < 2 * kWidth) {
    float* even = line;
    float* odd = line + half + 2;
    for (int y = r0; y < r1; ++y) {
      split_periodic_extension(m, src + static_cast<std::size_t>(y) * src_stride, even, odd);
      float* out = dst + static_cast<std::size_t>(y) * m;
      analyse_extended_row(half, even, odd, out, out + half);
    }
    return;
  }
  __m256 coef[6];
  for (int s = 0; s < 6; ++s)
    coef[s] = _mm256_setr_ps(kLo[5 - s], kHi[5 - s], kLo[5 - s], kHi[5 - s], kLo[5 - s],
                             kHi[5 - s], kLo[5 - s], kHi[5 - s]);
  for (int y = r0; y < r1; ++y) {
    const float* x = src + static_cast<std::size_t>(y) * src_stride;
    float* a = dst + static_cast<std::size_t>(y) * m;
    float* d = a + half;
    for (int i = 0; i < half; i += kWidth) {  // half >= 8 is a power of two: whole vectors
      const __m256 first = analyse_quad(x, m, i, coef);
      const __m256 second = analyse_quad(x, m, i + 4, coef);
      // {a d a d | a d a d} x 2 -> a[i .. i+8), d[i .. i+8) (as split_periodic_extension).
      const __m256 va = _mm256_shuffle_ps(first, second, _MM_SHUFFLE(2, 0, 2, 0));
      const __m256 vd = _mm256_shuffle_ps(first, second, _MM_SHUFFLE(3, 1, 3, 1));
      _mm256_storeu_ps(a + i, _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(va),
                                                                     _MM_SHUFFLE(3, 1, 2, 0))));
      _mm256_storeu_ps(d + i, _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(vd),
                                                                     _MM_SHUFFLE(3, 1, 2, 0))));
    }
  }
}

// Column pass: output row i = sum_k h[k] src row (2i + 3 - k) mod m (src stride m), written to
// dst rows i (low-pass) and m/2 + i (high-pass), stride dst_stride.
void analyse_columns(int m, const float* src, float* dst, int dst_stride, int i0, int i1) {
  const int half = m / 2;
  __m256 lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = _mm256_set1_ps(kLo[k]);
    hi[k] = _mm256_set1_ps(kHi[k]);
  }
  for (int i = i0; i < i1; ++i) {
    const float* r[6];
    for (int k = 0; k < 6; ++k)
      r[k] = src + static_cast<std::size_t>(dwt_wrap(2 * i + 3 - k, m)) * m;
    float* a = dst + static_cast<std::size_t>(i) * dst_stride;
    float* d = dst + static_cast<std::size_t>(half + i) * dst_stride;
    int x = 0;
    for (; x + kWidth <= m; x += kWidth) {
      __m256 v = _mm256_loadu_ps(r[0] + x);
      __m256 va = _mm256_mul_ps(lo[0], v);
      __m256 vd = _mm256_mul_ps(hi[0], v);
      for (int k = 1; k < 6; ++k) {
        v = _mm256_loadu_ps(r[k] + x);
        va = _mm256_fmadd_ps(lo[k], v, va);
        vd = _mm256_fmadd_ps(hi[k], v, vd);
      }
      _mm256_storeu_ps(a + x, va);
      _mm256_storeu_ps(d + x, vd);
    }
    for (; x < m; ++x) {
      float sa = 0, sd = 0;
      for (int k = 0; k < 6; ++k) {
        sa += kLo[k] * r[k][x];
        sd += kHi[k] * r[k][x];
      }
      a[x] = sa;
      d[x] = sd;
    }
  }
}

// ---- synthesis (the adjoint, gather form) ----------------------------------------------------

// The three coefficient rows of output rows 2p and 2p + 1, shared by the even and the odd row:
// a rows i_j = (p - 1 + j) mod m/2, whose approximation half [0, m/2) comes from `approx` and
// detail half from `details`, and the d rows m/2 + i_j (all from `details`, stride src_stride).
struct SynthesisRows {
  const float* ar[3];  // a rows in approx: samples [0, m/2)
  const float* ad[3];  // a rows in details: samples [m/2, m)
  const float* dr[3];
};

SynthesisRows synthesis_rows(int m, const float* approx, const float* details, int src_stride,
                             int p) {
  const int half = m / 2;
  SynthesisRows r;
  for (int j = 0; j < 3; ++j) {
    const int i = dwt_wrap(p - 1 + j, half);
    r.ar[j] = approx + static_cast<std::size_t>(i) * src_stride;
    r.ad[j] = details + static_cast<std::size_t>(i) * src_stride;
    r.dr[j] = details + static_cast<std::size_t>(half + i) * src_stride;
  }
  return r;
}

// Samples [x0, x1) of output row 2p + s alone: sum over j of lo[1 - s + 2j] a_j + hi[1 - s + 2j]
// d_j, the a rows a_j taken from ar.
void synthesise_column_row_part(const float* const ar[3], const float* const dr[3], int s,
                                int x0, int x1, float* out) {
  float cl[3], ch[3];
  for (int j = 0; j < 3; ++j) {
    cl[j] = kLo[1 - s + 2 * j];
    ch[j] = kHi[1 - s + 2 * j];
  }
  int x = x0;
  if (x1 - x0 >= kWidth) {
    const __m256 l0 = _mm256_set1_ps(cl[0]), l1 = _mm256_set1_ps(cl[1]),
                 l2 = _mm256_set1_ps(cl[2]);
    const __m256 h0 = _mm256_set1_ps(ch[0]), h1 = _mm256_set1_ps(ch[1]),
                 h2 = _mm256_set1_ps(ch[2]);
    for (; x + kWidth <= x1; x += kWidth) {
      __m256 v = _mm256_mul_ps(l0, _mm256_loadu_ps(ar[0] + x));
      v = _mm256_fmadd_ps(h0, _mm256_loadu_ps(dr[0] + x), v);
      v = _mm256_fmadd_ps(l1, _mm256_loadu_ps(ar[1] + x), v);
      v = _mm256_fmadd_ps(h1, _mm256_loadu_ps(dr[1] + x), v);
      v = _mm256_fmadd_ps(l2, _mm256_loadu_ps(ar[2] + x), v);
      v = _mm256_fmadd_ps(h2, _mm256_loadu_ps(dr[2] + x), v);
      _mm256_storeu_ps(out + x, v);
    }
  }
  for (; x < x1; ++x) {
    out[x] = cl[0] * ar[0][x] + ch[0] * dr[0][x] + cl[1] * ar[1][x] + ch[1] * dr[1][x] +
             cl[2] * ar[2][x] + ch[2] * dr[2][x];
  }
}

// Samples [x0, x1) of output rows 2p (taps 1, 3, 5) and 2p + 1 (taps 0, 2, 4) together: each
// coefficient vector is loaded once for 2 FMAs. Each row's sum keeps synthesise_column_row_part's
// order (the same bits).
void synthesise_column_pair_part(const float* const ar[3], const float* const dr[3], int x0,
                                 int x1, float* even, float* odd) {
  const __m256 le0 = _mm256_set1_ps(kLo[1]), le1 = _mm256_set1_ps(kLo[3]),
               le2 = _mm256_set1_ps(kLo[5]);
  const __m256 he0 = _mm256_set1_ps(kHi[1]), he1 = _mm256_set1_ps(kHi[3]),
               he2 = _mm256_set1_ps(kHi[5]);
  const __m256 lo0 = _mm256_set1_ps(kLo[0]), lo1 = _mm256_set1_ps(kLo[2]),
               lo2 = _mm256_set1_ps(kLo[4]);
  const __m256 ho0 = _mm256_set1_ps(kHi[0]), ho1 = _mm256_set1_ps(kHi[2]),
               ho2 = _mm256_set1_ps(kHi[4]);
  int x = x0;
  for (; x + kWidth <= x1; x += kWidth) {
    const __m256 a0 = _mm256_loadu_ps(ar[0] + x), d0 = _mm256_loadu_ps(dr[0] + x);
    const __m256 a1 = _mm256_loadu_ps(ar[1] + x), d1 = _mm256_loadu_ps(dr[1] + x);
    const __m256 a2 = _mm256_loadu_ps(ar[2] + x), d2 = _mm256_loadu_ps(dr[2] + x);
    __m256 ve = _mm256_mul_ps(le0, a0);
    __m256 vo = _mm256_mul_ps(lo0, a0);
    ve = _mm256_fmadd_ps(he0, d0, ve);
    vo = _mm256_fmadd_ps(ho0, d0, vo);
    ve = _mm256_fmadd_ps(le1, a1, ve);
    vo = _mm256_fmadd_ps(lo1, a1, vo);
    ve = _mm256_fmadd_ps(he1, d1, ve);
    vo = _mm256_fmadd_ps(ho1, d1, vo);
    ve = _mm256_fmadd_ps(le2, a2, ve);
    vo = _mm256_fmadd_ps(lo2, a2, vo);
    ve = _mm256_fmadd_ps(he2, d2, ve);
    vo = _mm256_fmadd_ps(ho2, d2, vo);
    _mm256_storeu_ps(even + x, ve);
    _mm256_storeu_ps(odd + x, vo);
  }
  if (x < x1) {
    synthesise_column_row_part(ar, dr, 0, x, x1, even);
    synthesise_column_row_part(ar, dr, 1, x, x1, odd);
  }
}

// Output row 2p + s of an m = 8 level as one vector (the a rows' approximation in lanes 0-3,
// their details in lanes 4-7), the same sum as synthesise_column_row_part's vectors.
void synthesise_column_row8(const SynthesisRows& r, int s, float* out) {
  __m256 a[3];
  for (int j = 0; j < 3; ++j)
    a[j] = _mm256_blend_ps(_mm256_loadu_ps(r.ar[j]), _mm256_loadu_ps(r.ad[j]), 0xF0);
  __m256 v = _mm256_mul_ps(_mm256_set1_ps(kLo[1 - s]), a[0]);
  v = _mm256_fmadd_ps(_mm256_set1_ps(kHi[1 - s]), _mm256_loadu_ps(r.dr[0]), v);
  v = _mm256_fmadd_ps(_mm256_set1_ps(kLo[3 - s]), a[1], v);
  v = _mm256_fmadd_ps(_mm256_set1_ps(kHi[3 - s]), _mm256_loadu_ps(r.dr[1]), v);
  v = _mm256_fmadd_ps(_mm256_set1_ps(kLo[5 - s]), a[2], v);
  v = _mm256_fmadd_ps(_mm256_set1_ps(kHi[5 - s]), _mm256_loadu_ps(r.dr[2]), v);
  _mm256_storeu_ps(out, v);
}

// Column synthesis: sample row y = 2p + s of dst (stride m), y in [y0, y1), = sum over
// j = 0, 1, 2 of lo[1 - s + 2j] a_row(i_j) + hi[1 - s + 2j] d_row(i_j), i_j = (p - 1 + j) mod m/2;
// the a rows are rows [0, m/2), the d rows rows [m/2, m) of the block (stride src_stride), the
// approximation from approx and the rest from details. Rows 2p and 2p + 1 inside the range go in
// pairs; a tile may start or end between them.
void synthesise_columns(int m, const float* approx, const float* details, int src_stride,
                        float* dst, int y0, int y1) {
  const int half = m / 2;
  int y = y0;
  while (y < y1) {
    const SynthesisRows r = synthesis_rows(m, approx, details, src_stride, y / 2);
    float* out = dst + static_cast<std::size_t>(y) * m;
    if (m == kWidth) {  // one vector per row: its a rows blended from the two halves
      synthesise_column_row8(r, y % 2, out);
      ++y;
    } else if (y % 2 == 0 && y + 1 < y1) {
      synthesise_column_pair_part(r.ar, r.dr, 0, half, out, out + m);
      synthesise_column_pair_part(r.ad, r.dr, half, m, out, out + m);
      y += 2;
    } else {
      synthesise_column_row_part(r.ar, r.dr, y % 2, 0, half, out);
      synthesise_column_row_part(r.ad, r.dr, y % 2, half, m, out);
      ++y;
    }
  }
}

// A[q] = c[(q - 1) mod half] for q in [p, p + 8) (the row extension of the gather form), built
// from the row c itself: direct unaligned loads inside the row, a lane rotation + the wrapped
// sample at its two ends. a1 = c[p .. p + 8) is always inside (half >= 8).
struct ExtendedBlock {
  __m256 v0, v1, v2;  // A[p + j ..], j = 0, 1, 2
};

inline ExtendedBlock extended_block(const float* c, int half, int p) {
  ExtendedBlock b;
  b.v1 = _mm256_loadu_ps(c + p);
  if (p >= 1) {
    b.v0 = _mm256_loadu_ps(c + p - 1);
  } else {  // {c[half - 1], c[0 .. 7)}
    const __m256 right = _mm256_permutevar8x32_ps(b.v1, _mm256_setr_epi32(7, 0, 1, 2, 3, 4, 5, 6));
    b.v0 = _mm256_blend_ps(right, _mm256_set1_ps(c[half - 1]), 0x01);
  }
  if (p + kWidth + 1 <= half) {
    b.v2 = _mm256_loadu_ps(c + p + 1);
  } else {  // {c[p + 1 .. half), c[0]}
    const __m256 left = _mm256_permutevar8x32_ps(b.v1, _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 0));
    b.v2 = _mm256_blend_ps(left, _mm256_set1_ps(c[0]), 0x80);
  }
  return b;
}

// Row synthesis: each row of src (stride m: a in [0, m/2), d in [m/2, m)) -> the same row of dst
// (stride dst_stride). Rows with m/2 >= 8 read their coefficients in place (extended_block);
// shorter ones go through the extensions A and D in `line` (m + 4 floats).
void synthesise_rows(int m, const float* src, float* dst, int dst_stride, int y0, int y1,
                     float* line) {
  const int half = m / 2;
  __m256 lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = _mm256_set1_ps(kLo[k]);
    hi[k] = _mm256_set1_ps(kHi[k]);
  }
  for (int y = y0; y < y1; ++y) {
    const float* a = src + static_cast<std::size_t>(y) * m;
    const float* d = a + half;
    float* out = dst + static_cast<std::size_t>(y) * dst_stride;
    if (half < kWidth) {
      float* ext_a = line;             // ext_a[q] = a[(q - 1) mod half], q in [0, half + 2)
      float* ext_d = line + half + 2;  // likewise for d
      for (int q = 0; q < half + 2; ++q) {
        const int i = dwt_wrap(q - 1, half);
        ext_a[q] = a[i];
        ext_d[q] = d[i];
      }
      for (int p = 0; p < half; ++p) {
        out[2 * p] = kLo[1] * ext_a[p] + kHi[1] * ext_d[p] + kLo[3] * ext_a[p + 1] +
                     kHi[3] * ext_d[p + 1] + kLo[5] * ext_a[p + 2] + kHi[5] * ext_d[p + 2];
        out[2 * p + 1] = kLo[0] * ext_a[p] + kHi[0] * ext_d[p] + kLo[2] * ext_a[p + 1] +
                         kHi[2] * ext_d[p + 1] + kLo[4] * ext_a[p + 2] + kHi[4] * ext_d[p + 2];
      }
      continue;
    }
    for (int p = 0; p < half; p += kWidth) {  // half >= 8 is a power of two: whole vectors
      const ExtendedBlock ea = extended_block(a, half, p);
      const ExtendedBlock ed = extended_block(d, half, p);
      // even samples 2p: taps 1, 3, 5; odd samples 2p + 1: taps 0, 2, 4.
      __m256 ev = _mm256_mul_ps(lo[1], ea.v0);
      __m256 od = _mm256_mul_ps(lo[0], ea.v0);
      ev = _mm256_fmadd_ps(hi[1], ed.v0, ev);
      od = _mm256_fmadd_ps(hi[0], ed.v0, od);
      ev = _mm256_fmadd_ps(lo[3], ea.v1, ev);
      od = _mm256_fmadd_ps(lo[2], ea.v1, od);
      ev = _mm256_fmadd_ps(hi[3], ed.v1, ev);
      od = _mm256_fmadd_ps(hi[2], ed.v1, od);
      ev = _mm256_fmadd_ps(lo[5], ea.v2, ev);
      od = _mm256_fmadd_ps(lo[4], ea.v2, od);
      ev = _mm256_fmadd_ps(hi[5], ed.v2, ev);
      od = _mm256_fmadd_ps(hi[4], ed.v2, od);
      // Interleave: unpack gives {e0 o0 e1 o1 | e4 o4 e5 o5} and {e2 o2 e3 o3 | e6 o6 e7 o7};
      // the 128-bit permutes put the lanes in sample order.
      const __m256 first = _mm256_unpacklo_ps(ev, od);
      const __m256 second = _mm256_unpackhi_ps(ev, od);
      _mm256_storeu_ps(out + 2 * p, _mm256_permute2f128_ps(first, second, 0x20));
      _mm256_storeu_ps(out + 2 * p + 8, _mm256_permute2f128_ps(first, second, 0x31));
    }
  }
}

}  // namespace

void register_dwt(KernelTable<float>& table) {
  table.dwt2_forward = &kernels::dwt2_forward_by_levels<analyse_rows, analyse_columns>;
  table.dwt2_inverse = &kernels::dwt2_inverse_by_levels<synthesise_columns, synthesise_rows>;
  table.dwt_analyse_rows = &analyse_rows;
  table.dwt_analyse_columns = &analyse_columns;
  table.dwt_synthesise_columns = &synthesise_columns;
  table.dwt_synthesise_rows = &synthesise_rows;
}

}  // namespace fewha::variant_avx2
