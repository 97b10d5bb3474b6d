// Bilinear interpolation P (the geometric propagation) and its adjoint P^T of the `avx2` variant (docs/mathematics.md, "Geometric propagation P"), float only.
//
// The map is separable, P = Wy (x) Wx, so both kernels run as two 1-D passes, 8 floats wide:
//   P:   out += Wy in Wx^T. When kx moves by at most one node per sample
//        (Interp1D::window8, every MAORY plan), 8 samples read 9 consecutive columns, so an
//        input row is interpolated along x with unaligned loads and a lane permutation instead
//        of gathers, and each output row is out[i] += wy0 X[ky] + wy1 X[ky+1]. The output is
//        swept in column strips of 3 blocks: down a strip the windows, lane permutations and
//        x weights stay in registers, and so do the X blocks of the two input rows the current
//        output row reads (consecutive output rows mostly read the same ones, the cone scale
//        maps ~2 pupil rows onto one layer row), so an output block costs a multiply, an fma,
//        an add and a store, and an input row is interpolated once per strip.
//        Otherwise (or rows over kMaxOut) per output row and 8 samples: blend the two input
//        rows along y, then along x, with gathers unless window8.
//   P^T: in += Wy^T out Wx. Eight input rows r at a time: the y pass transposed,
//        V[r][j] = sum over the output rows i reading r of wy out[i][j], is contiguous over j
//        (two rows at a time where they share output rows, each shared block loaded once) and
//        is transposed in registers into V^T[j][r]; then the x pass transposed,
//        U^T[c][r] = sum over the samples j reading column c of wx V^T[j][r], is contiguous over
//        the 8 rows; U^T goes back through 8 x 8 register transposes into in[r][c]. No gathers
//        (slow on this project's machines), no scatter, every input element written once.
// A plan that only shifts (the ground layer on its own grid) is a block copy-add.
// Tails of rows not a multiple of 8 are handled exactly: masked loads, or a last block that
// overlaps the previous one with the lanes already done set to zero (masked stores are slow on
// AMD). Scratch lives on the stack; plans without the derived data of finalize_interp_1d, and
// P^T with rows over kMaxOut, go to the reference. Raw pointers only (variants/README.md).
#include <immintrin.h>

#include <cstddef>

#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {

namespace {

using kernels::BilinearPlan;
using kernels::Interp1D;

// Widest output row of P^T (pupil corners or actuators across) and its column chunk.
constexpr int kMaxOut = 1024;
constexpr int kColumnChunk = 256;

// Lanes [lo, hi) of an 8-lane block set.
inline __m256i lane_range(int lo, int hi) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i from_lo = _mm256_cmpgt_epi32(lane, _mm256_set1_epi32(lo - 1));
  const __m256i below_hi = _mm256_cmpgt_epi32(_mm256_set1_epi32(hi), lane);
  return _mm256_and_si256(from_lo, below_hi);
}

inline __m256 keep_lanes(__m256 v, __m256i lanes) {
  return _mm256_and_ps(v, _mm256_castsi256_ps(lanes));
}

// Output stores of P: dst += v, or dst = v for the overwriting entry (kOverwrite).
template <bool kOverwrite>
inline void put(float* dst, __m256 v) {
  _mm256_storeu_ps(dst, kOverwrite ? v : _mm256_add_ps(_mm256_loadu_ps(dst), v));
}
// The last block of a row, overlapping the previous one: only the lanes in `fresh` take v.
template <bool kOverwrite>
inline void put_fresh(float* dst, __m256 v, __m256i fresh) {
  const __m256 old = _mm256_loadu_ps(dst);
  _mm256_storeu_ps(dst, kOverwrite ? _mm256_blendv_ps(old, v, _mm256_castsi256_ps(fresh))
                                   : _mm256_add_ps(old, keep_lanes(v, fresh)));
}
// A row shorter than 8: lanes in `lanes` only.
template <bool kOverwrite>
inline void put_masked(float* dst, __m256 v, __m256i lanes) {
  _mm256_maskstore_ps(dst, lanes, kOverwrite ? v : _mm256_add_ps(_mm256_maskload_ps(dst, lanes), v));
}

// Output row i of P set to 0 (overwriting entry, a row off the input grid).
inline void zero_row(float* row, int n) {
  const __m256 zero = _mm256_setzero_ps();
  int j = 0;
  for (; j + 8 <= n; j += 8) _mm256_storeu_ps(row + j, zero);
  if (j < n) _mm256_maskstore_ps(row + j, lane_range(0, n - j), zero);
}

// r[q] lane p  <-  r[p] lane q
inline void transpose8x8(__m256 r[8]) {
  const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]);
  const __m256 t2 = _mm256_unpacklo_ps(r[2], r[3]), t3 = _mm256_unpackhi_ps(r[2], r[3]);
  const __m256 t4 = _mm256_unpacklo_ps(r[4], r[5]), t5 = _mm256_unpackhi_ps(r[4], r[5]);
  const __m256 t6 = _mm256_unpacklo_ps(r[6], r[7]), t7 = _mm256_unpackhi_ps(r[6], r[7]);
  const __m256 s0 = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s1 = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 s2 = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s3 = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 s4 = _mm256_shuffle_ps(t4, t6, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s5 = _mm256_shuffle_ps(t4, t6, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 s6 = _mm256_shuffle_ps(t5, t7, _MM_SHUFFLE(1, 0, 1, 0));
  const __m256 s7 = _mm256_shuffle_ps(t5, t7, _MM_SHUFFLE(3, 2, 3, 2));
  r[0] = _mm256_permute2f128_ps(s0, s4, 0x20);
  r[1] = _mm256_permute2f128_ps(s1, s5, 0x20);
  r[2] = _mm256_permute2f128_ps(s2, s6, 0x20);
  r[3] = _mm256_permute2f128_ps(s3, s7, 0x20);
  r[4] = _mm256_permute2f128_ps(s0, s4, 0x31);
  r[5] = _mm256_permute2f128_ps(s1, s5, 0x31);
  r[6] = _mm256_permute2f128_ps(s2, s6, 0x31);
  r[7] = _mm256_permute2f128_ps(s3, s7, 0x31);
}

inline bool axis_ready(const Interp1D& axis, int out_n, int in_n) {
  return axis.derived_for_size == out_n && axis.in_n == in_n;
}

inline bool plan_ready(const BilinearPlan& plan) {
  return axis_ready(plan.x, plan.out_n, plan.in_n) && axis_ready(plan.y, plan.out_n, plan.in_n);
}

// Output samples j .. j + 7 of row i: wy0 (wx0 row0[kx] + wx1 row0[kx+1]) + wy1 (...row1...),
// blended along y first: t(c) = wy0 row0[c] + wy1 row1[c] at the columns the samples read.
inline __m256 output_block(const float* row0, const float* row1, __m256 wy0, __m256 wy1,
                           const int* kx, const float* wx0, const float* wx1, bool window8,
                           int n_in, int j) {
  const __m256i k = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kx + j));
  __m256 t0, t1;  // t(kx[j]), t(kx[j] + 1)
  if (window8) {
    // Columns kx[j] .. kx[j] + 8 hold every column the 8 samples read; lanes past the end of
    // the row are not loaded (masked) and never selected.
    const int base = kx[j];
    const __m256i lane = _mm256_sub_epi32(k, _mm256_set1_epi32(base));
    __m256 a0, a1, b0, b1;
    if (base + 9 <= n_in) {
      a0 = _mm256_loadu_ps(row0 + base), a1 = _mm256_loadu_ps(row0 + base + 1);
      b0 = _mm256_loadu_ps(row1 + base), b1 = _mm256_loadu_ps(row1 + base + 1);
    } else {
      const __m256i in_row0 = lane_range(0, n_in - base), in_row1 = lane_range(0, n_in - base - 1);
      a0 = _mm256_maskload_ps(row0 + base, in_row0), a1 = _mm256_maskload_ps(row0 + base + 1, in_row1);
      b0 = _mm256_maskload_ps(row1 + base, in_row0), b1 = _mm256_maskload_ps(row1 + base + 1, in_row1);
    }
    t0 = _mm256_permutevar8x32_ps(_mm256_fmadd_ps(wy1, b0, _mm256_mul_ps(wy0, a0)), lane);
    t1 = _mm256_permutevar8x32_ps(_mm256_fmadd_ps(wy1, b1, _mm256_mul_ps(wy0, a1)), lane);
  } else {  // samples further apart than the nodes: gathers
    t0 = _mm256_fmadd_ps(wy1, _mm256_i32gather_ps(row1, k, 4),
                         _mm256_mul_ps(wy0, _mm256_i32gather_ps(row0, k, 4)));
    t1 = _mm256_fmadd_ps(wy1, _mm256_i32gather_ps(row1 + 1, k, 4),
                         _mm256_mul_ps(wy0, _mm256_i32gather_ps(row0 + 1, k, 4)));
  }
  return _mm256_fmadd_ps(_mm256_loadu_ps(wx1 + j), t1, _mm256_mul_ps(_mm256_loadu_ps(wx0 + j), t0));
}

// dst[i][j] += src[i][j] (or =, kOverwrite) for rows i in [i0, i1) of an n-column block (rows
// dst_stride and src_stride apart): P and P^T of a plan that is a unit shift on both axes
// (w0 = 1, w1 = 0), exactly what the general path gives.
template <bool kOverwrite = false>
void add_block(int n, int i0, int i1, const float* src, std::size_t src_stride, float* dst,
               std::size_t dst_stride) {
  const int full_end = n / 8 * 8;
  const int last_block = n - 8;
  const __m256i last_new_lanes = lane_range(full_end - last_block, 8);
  const __m256i tail = lane_range(0, n - full_end);
  for (int i = i0; i < i1; ++i) {
    const float* s = src + i * src_stride;
    float* d = dst + i * dst_stride;
    if (full_end < n && last_block < 0) {
      put_masked<kOverwrite>(d + full_end, _mm256_maskload_ps(s + full_end, tail), tail);
      continue;
    }
    // The overlapping last block first: its load then never waits for the store of the whole
    // block it overlaps (a store-forwarding stall). Bitwise the same: (a + 0) + b = (a + b) + 0,
    // signed zeros included.
    if (full_end < n)
      put_fresh<kOverwrite>(d + last_block, _mm256_loadu_ps(s + last_block), last_new_lanes);
    for (int j = 0; j < full_end; j += 8) put<kOverwrite>(d + j, _mm256_loadu_ps(s + j));
  }
}

// xr[j] = wx0[j] row[kx[j]] + wx1[j] row[kx[j] + 1] for j < n_padded (a multiple of 8; padded
// samples have zero weights): one input row interpolated along x, for a window8 axis.
void x_interpolate_row(const float* row, int n_in, const int* kx, const float* wx0,
                       const float* wx1, int n_padded, float* xr) {
  for (int j = 0; j < n_padded; j += 8) {
    const int base = kx[j];
    const __m256i lane = _mm256_sub_epi32(
        _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kx + j)), _mm256_set1_epi32(base));
    __m256 a0, a1;  // columns base .. base + 8; lanes past the row end are not loaded
    if (base + 9 <= n_in) {
      a0 = _mm256_loadu_ps(row + base);
      a1 = _mm256_loadu_ps(row + base + 1);
    } else {
      a0 = _mm256_maskload_ps(row + base, lane_range(0, n_in - base));
      a1 = _mm256_maskload_ps(row + base + 1, lane_range(0, n_in - base - 1));
    }
    _mm256_store_ps(xr + j, _mm256_fmadd_ps(_mm256_loadu_ps(wx1 + j), _mm256_permutevar8x32_ps(a1, lane),
                                            _mm256_mul_ps(_mm256_loadu_ps(wx0 + j),
                                                          _mm256_permutevar8x32_ps(a0, lane))));
  }
}

// The last two input rows interpolated along x: consecutive output rows mostly read the same
// input rows (the cone scale maps ~2 pupil rows onto one layer row), so each is done once.
struct XRowCache {
  alignas(32) float rows[2][kMaxOut + 8];
  int tag[2] = {-1, -1};
  // Row r interpolated, computed unless cached; never evicts row `keep`.
  const float* get(int r, int keep, const float* in, int n_in, const int* kx, const float* wx0,
                   const float* wx1, int n_padded) {
    if (tag[0] == r) return rows[0];
    if (tag[1] == r) return rows[1];
    const int slot = tag[0] == keep ? 1 : 0;
    x_interpolate_row(in + static_cast<std::size_t>(r) * n_in, n_in, kx, wx0, wx1, n_padded,
                      rows[slot]);
    tag[slot] = r;
    return rows[slot];
  }
};

// out += P in (or =, kOverwrite) for a window8 x axis: out[i] += wy0[i] X[ky[i]] + wy1[i]
// X[ky[i] + 1], X the input rows interpolated along x (XRowCache).
template <bool kOverwrite>
void apply_add_x_first(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const int n_padded = (n_out + 7) / 8 * 8;
  const int* kx = plan.x.k_padded.data();
  const float* wx0 = plan.x.w0f.data();
  const float* wx1 = plan.x.w1f.data();
  const int* ky = plan.y.k.data();
  const float* wy0 = plan.y.w0f.data();
  const float* wy1 = plan.y.w1f.data();
  const int full_end = n_out / 8 * 8;
  const int last_block = n_out - 8;  // see bilinear_apply_add_avx2
  const __m256i last_new_lanes = lane_range(full_end - last_block, 8);
  const __m256i tail = lane_range(0, n_out - full_end);
  XRowCache cache;
  const __m256 zero = _mm256_setzero_ps();
  for (int i = i0; i < i1; ++i) {
    if (wy0[i] == 0.0f && wy1[i] == 0.0f) {
      if (kOverwrite) zero_row(out + static_cast<std::size_t>(i) * n_out, n_out);
      continue;
    }
    // A zero weight's row is not needed: 0 * x adds exactly nothing.
    const float* x0 = wy0[i] != 0.0f ? cache.get(ky[i], ky[i] + 1, in, n_in, kx, wx0, wx1, n_padded)
                                     : nullptr;
    const float* x1 = wy1[i] != 0.0f ? cache.get(ky[i] + 1, ky[i], in, n_in, kx, wx0, wx1, n_padded)
                                     : nullptr;
    const __m256 a = _mm256_set1_ps(wy0[i]);
    const __m256 b = _mm256_set1_ps(wy1[i]);
    float* out_row = out + static_cast<std::size_t>(i) * n_out;
    const auto blend = [&](int j) {
      const __m256 v0 = x0 ? _mm256_mul_ps(a, _mm256_load_ps(x0 + j)) : zero;
      return x1 ? _mm256_fmadd_ps(b, _mm256_load_ps(x1 + j), v0) : v0;
    };
    for (int j = 0; j < full_end; j += 8) put<kOverwrite>(out_row + j, blend(j));
    if (full_end == n_out) continue;
    if (last_block >= 0) {
      // x rows are 8-aligned: the overlapping block reads them unaligned.
      const __m256 v0 = x0 ? _mm256_mul_ps(a, _mm256_loadu_ps(x0 + last_block)) : zero;
      const __m256 v = x1 ? _mm256_fmadd_ps(b, _mm256_loadu_ps(x1 + last_block), v0) : v0;
      put_fresh<kOverwrite>(out_row + last_block, v, last_new_lanes);
    } else {
      put_masked<kOverwrite>(out_row + full_end, blend(full_end), tail);
    }
  }
}

// How output row i of P blends its two x-interpolated input rows (the same cases as
// apply_add_x_first: a zero weight's row is not read, 0 * x adds exactly nothing).
enum RowKind : unsigned char { kRowSkip, kRowBoth, kRowOnly1, kRowOnly0 };

// Input columns [base, base + 8] of one block of samples on a window8 axis, everything that
// stays the same down a column strip: the window, the lane of each sample in it, its weights and
// (kMasked) the lanes of the window inside the row.
struct XWindow {
  int base;
  __m256i lane;
  __m256 w0, w1;
  __m256i in0, in1;
};

// X of the 8 samples of window `w` on one input row: x_interpolate_row's operations.
template <bool kMasked>
inline __m256 x_window(const float* row, const XWindow& w) {
  const __m256 a0 = kMasked ? _mm256_maskload_ps(row + w.base, w.in0) : _mm256_loadu_ps(row + w.base);
  const __m256 a1 =
      kMasked ? _mm256_maskload_ps(row + w.base + 1, w.in1) : _mm256_loadu_ps(row + w.base + 1);
  return _mm256_fmadd_ps(w.w1, _mm256_permutevar8x32_ps(a1, w.lane),
                         _mm256_mul_ps(w.w0, _mm256_permutevar8x32_ps(a0, w.lane)));
}

// Output columns [j0, j0 + 8 kB) of rows [i0, i1) of P on a window8 x axis, down the strip: the
// windows and weights of its kB blocks stay in registers, and so do the X blocks of the two input
// rows the current output row reads (consecutive output rows mostly read the same ones), so an
// input row is interpolated once per strip and each output block costs a multiply, an fma and
// its add and store. kFresh (kB = 1): the block overlapping the previous one at the row end,
// only the lanes in `fresh` taking values (put_fresh). The same operations per output element as
// apply_add_x_first.
template <int kB, bool kMasked, bool kOverwrite, bool kFresh>
void apply_strip(const BilinearPlan& plan, const float* in, float* out, const RowKind* kind,
                 int i0, int i1, int j0, __m256i fresh) {
  const int n_in = plan.in_n, n_out = plan.out_n;
  const int* kx = plan.x.k_padded.data();
  const int* ky = plan.y.k.data();
  const float* wy0 = plan.y.w0f.data();
  const float* wy1 = plan.y.w1f.data();
  XWindow win[kB];
  for (int b = 0; b < kB; ++b) {
    const int j = j0 + 8 * b;
    win[b].base = kx[j];
    win[b].lane = _mm256_sub_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(kx + j)),
                                   _mm256_set1_epi32(kx[j]));
    win[b].w0 = _mm256_loadu_ps(plan.x.w0f.data() + j);
    win[b].w1 = _mm256_loadu_ps(plan.x.w1f.data() + j);
    win[b].in0 = lane_range(0, n_in - kx[j]);
    win[b].in1 = lane_range(0, n_in - kx[j] - 1);
  }
  __m256 x0[kB], x1[kB];  // X of input rows r and r + 1 (none yet)
  for (int b = 0; b < kB; ++b) x0[b] = x1[b] = _mm256_setzero_ps();
  int r = -2;
  const auto x_row = [&](int row_index, __m256* x) {
    const float* row = in + static_cast<std::size_t>(row_index) * n_in;
    for (int b = 0; b < kB; ++b) x[b] = x_window<kMasked>(row, win[b]);
  };
  const auto store = [&](float* dst, int b, __m256 v) {
    if (kFresh)
      put_fresh<kOverwrite>(dst, v, fresh);
    else
      put<kOverwrite>(dst + 8 * b, v);
  };
  float* out_strip = out + j0;
  for (int i = i0; i < i1; ++i) {
    const RowKind kd = kind[i];
    if (kd == kRowSkip) continue;
    const int k = ky[i];
    if (k != r) {
      if (k == r + 1) {
        for (int b = 0; b < kB; ++b) x0[b] = x1[b];
      } else {
        x_row(k, x0);
      }
      x_row(k + 1, x1);
      r = k;
    }
    float* dst = out_strip + static_cast<std::size_t>(i) * n_out;
    const __m256 a = _mm256_set1_ps(wy0[i]);
    const __m256 c = _mm256_set1_ps(wy1[i]);
    if (kd == kRowBoth) {
      for (int b = 0; b < kB; ++b) store(dst, b, _mm256_fmadd_ps(c, x1[b], _mm256_mul_ps(a, x0[b])));
    } else if (kd == kRowOnly1) {
      for (int b = 0; b < kB; ++b) store(dst, b, _mm256_fmadd_ps(c, x1[b], _mm256_setzero_ps()));
    } else {
      for (int b = 0; b < kB; ++b) store(dst, b, _mm256_mul_ps(a, x0[b]));
    }
  }
}

// A strip of kB blocks at j0, with masked window loads if its last window passes the row end.
template <int kB, bool kOverwrite, bool kFresh = false>
void apply_strip_at(const BilinearPlan& plan, const float* in, float* out, const RowKind* kind,
                    int i0, int i1, int j0, __m256i fresh = _mm256_setzero_si256()) {
  if (plan.x.k_padded[j0 + 8 * (kB - 1)] + 9 > plan.in_n)
    apply_strip<kB, true, kOverwrite, kFresh>(plan, in, out, kind, i0, i1, j0, fresh);
  else
    apply_strip<kB, false, kOverwrite, kFresh>(plan, in, out, kind, i0, i1, j0, fresh);
}

// out += P in (or =, kOverwrite) for a window8 x axis and rows of at least 8 samples: strips of
// 3 blocks (24 columns), the rest in one strip of 1 or 2, then the overlapping last block.
template <bool kOverwrite>
void apply_add_strips(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  const int n_out = plan.out_n;
  const float* wy0 = plan.y.w0f.data();
  const float* wy1 = plan.y.w1f.data();
  RowKind kind[kMaxOut];
  for (int i = i0; i < i1; ++i) {
    const bool use0 = wy0[i] != 0.0f, use1 = wy1[i] != 0.0f;
    kind[i] = use0 ? (use1 ? kRowBoth : kRowOnly0) : (use1 ? kRowOnly1 : kRowSkip);
    if (kOverwrite && kind[i] == kRowSkip) zero_row(out + static_cast<std::size_t>(i) * n_out, n_out);
  }
  const int full_end = n_out / 8 * 8;
  int j = 0;
  for (; j + 24 <= full_end; j += 24) apply_strip_at<3, kOverwrite>(plan, in, out, kind, i0, i1, j);
  if (full_end - j == 16) apply_strip_at<2, kOverwrite>(plan, in, out, kind, i0, i1, j);
  if (full_end - j == 8) apply_strip_at<1, kOverwrite>(plan, in, out, kind, i0, i1, j);
  if (full_end < n_out) {
    const int last_block = n_out - 8;
    apply_strip_at<1, kOverwrite, true>(plan, in, out, kind, i0, i1, last_block,
                                        lane_range(full_end - last_block, 8));
  }
}

// out += P in (or out = P in, kOverwrite), output rows [i0, i1)
template <bool kOverwrite>
void apply_rows(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  if (!plan_ready(plan)) {
    if (kOverwrite)
      kernels::bilinear_apply_rows<float>(plan, in, out, i0, i1);
    else
      kernels::bilinear_apply_add_rows<float>(plan, in, out, i0, i1);
    return;
  }
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  const int* kx = ax.k_padded.data();
  const float* wx0 = ax.w0f.data();
  const float* wx1 = ax.w1f.data();
  const int* ky = ay.k.data();
  const float* wy0 = ay.w0f.data();
  const float* wy1 = ay.w1f.data();
  if (ax.unit_shift && ay.unit_shift) {
    add_block<kOverwrite>(n_out, i0, i1, in + static_cast<std::size_t>(ky[0]) * n_in + kx[0],
                          n_in, out, n_out);
    return;
  }
  if (ax.window8 && n_out <= kMaxOut) {
    if (n_out >= 8)
      apply_add_strips<kOverwrite>(plan, in, out, i0, i1);
    else
      apply_add_x_first<kOverwrite>(plan, in, out, i0, i1);
    return;
  }
  const bool window8 = ax.window8;
  const int full_end = n_out / 8 * 8;  // samples [0, full_end) in whole blocks
  // The rest: one block ending at n_out that overlaps the last whole one, its first lanes off.
  const int last_block = n_out - 8;
  const __m256i last_new_lanes = lane_range(full_end - last_block, 8);

  for (int i = i0; i < i1; ++i) {
    if (wy0[i] == 0.0f && wy1[i] == 0.0f) {  // a row off the input grid adds nothing
      if (kOverwrite) zero_row(out + static_cast<std::size_t>(i) * n_out, n_out);
      continue;
    }
    const __m256 a = _mm256_set1_ps(wy0[i]);
    const __m256 b = _mm256_set1_ps(wy1[i]);
    const float* row0 = in + static_cast<std::size_t>(ky[i]) * n_in;
    const float* row1 = row0 + n_in;
    float* out_row = out + static_cast<std::size_t>(i) * n_out;
    for (int j = 0; j < full_end; j += 8)
      put<kOverwrite>(out_row + j, output_block(row0, row1, a, b, kx, wx0, wx1, window8, n_in, j));
    if (full_end == n_out) continue;
    if (last_block >= 0) {
      put_fresh<kOverwrite>(out_row + last_block,
                            output_block(row0, row1, a, b, kx, wx0, wx1, window8, n_in, last_block),
                            last_new_lanes);
    } else {
      put_masked<kOverwrite>(out_row + full_end,
                             output_block(row0, row1, a, b, kx, wx0, wx1, window8, n_in, full_end),
                             lane_range(0, n_out - full_end));
    }
  }
}

void bilinear_apply_add_rows_avx2(const BilinearPlan& plan, const float* in, float* out, int i0,
                                  int i1) {
  apply_rows<false>(plan, in, out, i0, i1);
}

void bilinear_apply_rows_avx2(const BilinearPlan& plan, const float* in, float* out, int i0,
                              int i1) {
  apply_rows<true>(plan, in, out, i0, i1);
}

// Adds the 8 x 8 block tile[q] (lane p: row r0 + p, column c + q) of U^T to in[r0 + p][c + q]
// (or stores it, kOverwrite) for rows p < rows, columns with lanes in `columns` (all 8 when
// `all_columns`).
template <bool kOverwrite>
inline void add_transposed_block(__m256 tile[8], float* in, std::size_t n_in, int r0, int rows,
                                 int c, bool all_columns, __m256i columns) {
  transpose8x8(tile);  // tile[p] lane q: row r0 + p, column c + q
  for (int p = 0; p < rows; ++p) {
    float* dst = in + (r0 + p) * n_in + c;
    if (all_columns)
      _mm256_storeu_ps(dst, kOverwrite ? tile[p] : _mm256_add_ps(_mm256_loadu_ps(dst), tile[p]));
    else
      _mm256_maskstore_ps(dst, columns,
                          kOverwrite ? tile[p]
                                     : _mm256_add_ps(_mm256_maskload_ps(dst, columns), tile[p]));
  }
}

// Elements [b, e) of a row set to +0.
inline void zero_span(float* row, int b, int e) {
  if (b < e) zero_row(row + b, e - b);
}

// in = P^T out on rows [row_begin, row_end) for a unit shift on both axes: every element written
// once, the pupil's values where the shifted pupil lands (+ 0, so -0 becomes +0 as in 0 + x),
// zeros elsewhere.
void set_shifted_block(const BilinearPlan& plan, const float* out, float* in, int row_begin,
                       int row_end) {
  const int n_in = plan.in_n, n_out = plan.out_n;
  const int kx = plan.x.k[0], ky = plan.y.k[0];
  const int full_end = n_out / 8 * 8;
  const __m256i tail = lane_range(0, n_out - full_end);
  const __m256 zero = _mm256_setzero_ps();
  for (int r = row_begin; r < row_end; ++r) {
    float* row = in + static_cast<std::size_t>(r) * n_in;
    const int i = r - ky;
    if (i < 0 || i >= n_out) {
      zero_row(row, n_in);
      continue;
    }
    const float* src = out + static_cast<std::size_t>(i) * n_out;
    zero_span(row, 0, kx);
    float* dst = row + kx;
    for (int j = 0; j < full_end; j += 8)
      _mm256_storeu_ps(dst + j, _mm256_add_ps(_mm256_loadu_ps(src + j), zero));
    if (full_end < n_out)
      _mm256_maskstore_ps(dst + full_end, tail,
                          _mm256_add_ps(_mm256_maskload_ps(src + full_end, tail), zero));
    zero_span(row, kx + n_out, n_in);
  }
}

// V[r][j] = sum over the taps t of row r of w_t out[sample_t][j], for j < n_out rounded up to
// whole blocks (lanes past n_out read as 0): the first tap multiplies, the others fma in tap
// order. The taps' weights and rows stay in registers over the row (kTaps of them; kTaps = 0:
// any number, looped), so each block costs one fma per tap and one store.
template <int kTaps>
void y_adjoint_row_taps(const int* sample, const float* weight, std::size_t stride, int taps,
                        const float* out, int n_out, __m256i out_tail, float* v_row) {
  const int n = kTaps > 0 ? kTaps : taps;
  __m256 w[kTaps > 0 ? kTaps : 1];
  const float* src[kTaps > 0 ? kTaps : 1];
  if (kTaps > 0)
    for (int t = 0; t < kTaps; ++t) {
      w[t] = _mm256_set1_ps(weight[t * stride]);
      src[t] = out + static_cast<std::size_t>(sample[t * stride]) * n_out;
    }
  const auto block = [&](int j, bool tail) {
    const auto load = [&](const float* row) {
      return tail ? _mm256_maskload_ps(row + j, out_tail) : _mm256_loadu_ps(row + j);
    };
    __m256 acc = _mm256_setzero_ps();
    if (kTaps > 0) {
      acc = _mm256_mul_ps(w[0], load(src[0]));
      for (int t = 1; t < kTaps; ++t) acc = _mm256_fmadd_ps(w[t], load(src[t]), acc);
    } else {
      for (int t = 0; t < n; ++t) {
        const __m256 wt = _mm256_set1_ps(weight[t * stride]);
        const __m256 o = load(out + static_cast<std::size_t>(sample[t * stride]) * n_out);
        acc = t == 0 ? _mm256_mul_ps(wt, o) : _mm256_fmadd_ps(wt, o, acc);
      }
    }
    _mm256_store_ps(v_row + j, acc);
  };
  const int full_end = n_out / 8 * 8;
  for (int j = 0; j < full_end; j += 8) block(j, false);
  if (full_end < n_out) block(full_end, true);
}

// The row's taps dispatched to a kernel that keeps them in registers (MAORY: up to 5).
inline void y_adjoint_row(const int* sample, const float* weight, std::size_t stride, int taps,
                          const float* out, int n_out, __m256i out_tail, float* v_row) {
  switch (taps) {
    case 1: return y_adjoint_row_taps<1>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
    case 2: return y_adjoint_row_taps<2>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
    case 3: return y_adjoint_row_taps<3>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
    case 4: return y_adjoint_row_taps<4>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
    case 5: return y_adjoint_row_taps<5>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
    case 6: return y_adjoint_row_taps<6>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
    default: return y_adjoint_row_taps<0>(sample, weight, stride, taps, out, n_out, out_tail, v_row);
  }
}

// V of two input rows a and a + 1 at once when row a's last kShared taps are row a + 1's first
// kShared (the output rows with ky = a, read by both): such a block is loaded once for the two
// rows' fmas (the loads of the pupil rows, most of them unaligned, are what the y pass spends
// its time on). Each row's sum keeps its own taps in its own order, the first multiplying, the
// others fma, the same as y_adjoint_row_taps.
template <int kTapsA, int kTapsB, int kShared>
void y_adjoint_row_pair_taps(const int* sample, const float* weight, std::size_t stride,
                             const float* out, int n_out, __m256i out_tail, float* v_a,
                             float* v_b) {
  static_assert(kShared >= 1 && kShared <= kTapsA && kShared <= kTapsB);
  constexpr int kOnlyA = kTapsA - kShared;
  __m256 wa[kTapsA], wb[kTapsB];
  const float* src[kTapsA + kTapsB - kShared];  // row a's taps, then row a + 1's own
  for (int t = 0; t < kTapsA; ++t) {
    wa[t] = _mm256_set1_ps(weight[t * stride]);
    src[t] = out + static_cast<std::size_t>(sample[t * stride]) * n_out;
  }
  for (int t = 0; t < kTapsB; ++t) wb[t] = _mm256_set1_ps(weight[t * stride + 1]);
  for (int t = kShared; t < kTapsB; ++t)
    src[kOnlyA + t] = out + static_cast<std::size_t>(sample[t * stride + 1]) * n_out;
  const auto block = [&](int j, bool tail) {
    const auto load = [&](const float* row) {
      return tail ? _mm256_maskload_ps(row + j, out_tail) : _mm256_loadu_ps(row + j);
    };
    const auto tap = [](__m256 w, __m256 o, __m256 acc, bool first) {
      return first ? _mm256_mul_ps(w, o) : _mm256_fmadd_ps(w, o, acc);
    };
    __m256 a = _mm256_setzero_ps(), b = _mm256_setzero_ps();
    for (int t = 0; t < kOnlyA; ++t) a = tap(wa[t], load(src[t]), a, t == 0);
    for (int t = 0; t < kShared; ++t) {
      const __m256 o = load(src[kOnlyA + t]);
      a = tap(wa[kOnlyA + t], o, a, kOnlyA + t == 0);
      b = tap(wb[t], o, b, t == 0);
    }
    for (int t = kShared; t < kTapsB; ++t) b = _mm256_fmadd_ps(wb[t], load(src[kOnlyA + t]), b);
    _mm256_store_ps(v_a + j, a);
    _mm256_store_ps(v_b + j, b);
  };
  const int full_end = n_out / 8 * 8;
  for (int j = 0; j < full_end; j += 8) block(j, false);
  if (full_end < n_out) block(full_end, true);
}

// Rows a (taps_a taps) and a + 1 (taps_b) by y_adjoint_row_pair_taps for the tap counts of
// MAORY's coarse layers; false, computing nothing, for others or rows that share fewer taps.
inline bool y_adjoint_row_pair(const int* sample, const float* weight, std::size_t stride,
                               int taps_a, int taps_b, const float* out, int n_out,
                               __m256i out_tail, float* v_a, float* v_b) {
  const auto shares = [&](int k) {  // row a's last k taps are row a + 1's first k
    for (int t = 0; t < k; ++t)
      if (sample[(taps_a - k + t) * stride] != sample[t * stride + 1]) return false;
    return true;
  };
  const auto pair = [&](auto f) {
    f(sample, weight, stride, out, n_out, out_tail, v_a, v_b);
    return true;
  };
  if (taps_a == 4 && taps_b == 4 && shares(2)) return pair(y_adjoint_row_pair_taps<4, 4, 2>);
  if (taps_a == 4 && taps_b == 5 && shares(2)) return pair(y_adjoint_row_pair_taps<4, 5, 2>);
  if (taps_a == 5 && taps_b == 4 && shares(2)) return pair(y_adjoint_row_pair_taps<5, 4, 2>);
  if (taps_a == 5 && taps_b == 5 && shares(3)) return pair(y_adjoint_row_pair_taps<5, 5, 3>);
  if (taps_a == 3 && taps_b == 3 && shares(1)) return pair(y_adjoint_row_pair_taps<3, 3, 1>);
  return false;
}

// U^T[c] = sum over the kTaps taps t of node c of w_t V^T[sample_t], fma from +0 in tap order;
// `weight` and `sample8` (8 sample_t, Interp1D::adj_sample8) point at node c's first tap, the
// others `stride` apart.
template <int kTaps>
inline __m256 x_adjoint_taps(const float* weight, const int* sample8, std::size_t stride,
                             const float* vt) {
  __m256 acc = _mm256_setzero_ps();
  for (int t = 0; t < kTaps; ++t)
    acc = _mm256_fmadd_ps(_mm256_set1_ps(weight[t * stride]),
                          _mm256_load_ps(vt + sample8[t * stride]), acc);
  return acc;
}

// The same for any number of taps, unrolled up to 6 (MAORY: up to 5).
inline __m256 x_adjoint(const float* weight, const int* sample8, std::size_t stride, int taps,
                        const float* vt) {
  switch (taps) {
    case 0: return _mm256_setzero_ps();
    case 1: return x_adjoint_taps<1>(weight, sample8, stride, vt);
    case 2: return x_adjoint_taps<2>(weight, sample8, stride, vt);
    case 3: return x_adjoint_taps<3>(weight, sample8, stride, vt);
    case 4: return x_adjoint_taps<4>(weight, sample8, stride, vt);
    case 5: return x_adjoint_taps<5>(weight, sample8, stride, vt);
    case 6: return x_adjoint_taps<6>(weight, sample8, stride, vt);
    default: {
      __m256 acc = _mm256_setzero_ps();
      for (int t = 0; t < taps; ++t)
        acc = _mm256_fmadd_ps(_mm256_set1_ps(weight[t * stride]),
                              _mm256_load_ps(vt + sample8[t * stride]), acc);
      return acc;
    }
  }
}

// in += P^T out (or in = P^T out, kOverwrite), input rows [row_begin, row_end)
template <bool kOverwrite>
void adjoint_rows(const BilinearPlan& plan, const float* out, float* in, int row_begin,
                  int row_end) {
  if (!plan_ready(plan) || plan.out_n > kMaxOut) {
    if (kOverwrite)
      kernels::bilinear_adjoint_rows<float>(plan, out, in, row_begin, row_end);
    else
      kernels::bilinear_adjoint_add_rows<float>(plan, out, in, row_begin, row_end);
    return;
  }
  const std::size_t n_in = static_cast<std::size_t>(plan.in_n);
  const int n_out = plan.out_n;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  const int* y_count = ay.adj_count.data();
  const int* y_sample = ay.adj_sample.data();
  const float* y_weight = ay.adj_weight.data();
  const std::size_t y_stride = static_cast<std::size_t>(ay.adj_stride);
  const int* x_sample8 = ax.adj_sample8.data();
  const float* x_weight = ax.adj_weight.data();
  const std::size_t x_stride = static_cast<std::size_t>(ax.adj_stride);
  const int* x_count = ax.adj_count.data();
  if (ax.unit_shift && ay.unit_shift) {  // output row i adds onto input row k[0] + i
    if (kOverwrite) {
      set_shifted_block(plan, out, in, row_begin, row_end);
      return;
    }
    const int i0 = row_begin - ay.k[0] > 0 ? row_begin - ay.k[0] : 0;
    const int i1 = row_end - ay.k[0] < n_out ? row_end - ay.k[0] : n_out;
    if (i0 < i1) add_block(n_out, i0, i1, out, n_out, in + ay.k[0] * n_in + ax.k[0], n_in);
    return;
  }
  const __m256i out_tail = lane_range(0, n_out % 8);

  alignas(32) float vt[kMaxOut * 8];            // V^T: vt[8 j + p] = V[r0 + p][j]
  alignas(32) float v[kMaxOut * 8];             // V: v[p v_stride + j] = V[r0 + p][j]
  const int n_blocks = (n_out + 7) / 8 * 8;     // V's row length, whole blocks
  const std::size_t v_stride = static_cast<std::size_t>(n_blocks);
  alignas(32) float ut[(kColumnChunk + 8) * 8];  // U^T: ut[8 (c - c0) + p] = U[r0 + p][c]

  // Rows are independent: blocks of 8 from the first row of the range give the same sums.
  const int first = row_begin > ay.adj_begin ? row_begin : ay.adj_begin;
  const int end = row_end < ay.adj_end ? row_end : ay.adj_end;
  if (kOverwrite) {  // rows no output row reads are 0; so are the columns no sample reads
    for (int r = row_begin; r < row_end; ++r)
      if (r < first || r >= end) zero_row(in + r * n_in, plan.in_n);
  }
  for (int r0 = first; r0 < end; r0 += 8) {
    const int rows = end - r0 < 8 ? end - r0 : 8;
    if (kOverwrite)
      for (int p = 0; p < rows; ++p) {
        zero_span(in + (r0 + p) * n_in, 0, ax.adj_begin);
        zero_span(in + (r0 + p) * n_in, ax.adj_end, plan.in_n);  // adj_end is 0 with no taps
      }
    // y pass transposed, one input row at a time over whole output rows, then V^T by 8 x 8
    // blocks
    for (int p = 0; p < 8; ++p) {
      float* v_row = v + p * v_stride;
      const int taps = p < rows ? y_count[r0 + p] : 0;
      if (taps == 0) {
        for (int j = 0; j < n_blocks; j += 8) _mm256_store_ps(v_row + j, _mm256_setzero_ps());
        continue;
      }
      // Rows in pairs that share output rows where the tap counts allow it
      if (p + 1 < rows &&
          y_adjoint_row_pair(y_sample + r0 + p, y_weight + r0 + p, y_stride, taps,
                             y_count[r0 + p + 1], out, n_out, out_tail, v_row, v_row + v_stride)) {
        ++p;
        continue;
      }
      y_adjoint_row(y_sample + r0 + p, y_weight + r0 + p, y_stride, taps, out, n_out, out_tail,
                    v_row);
    }
    for (int j = 0; j < n_out; j += 8) {
      __m256 block[8];
      for (int p = 0; p < 8; ++p) block[p] = _mm256_load_ps(v + p * v_stride + j);
      transpose8x8(block);
      for (int q = 0; q < 8; ++q) _mm256_store_ps(vt + 8 * (j + q), block[q]);
    }
    // x pass transposed, 8 rows per column, then back into `in` by 8 x 8 blocks
    for (int c0 = ax.adj_begin; c0 < ax.adj_end; c0 += kColumnChunk) {
      const int c1 = ax.adj_end - c0 < kColumnChunk ? ax.adj_end : c0 + kColumnChunk;
      for (int c = c0; c < c1; ++c) {
        // Only the used taps: an unused one (weight 0) would add +-0 to a sum that starts at
        // +0 and so is never -0, which changes nothing (finite data).
        _mm256_store_ps(ut + 8 * (c - c0),
                        x_adjoint(x_weight + c, x_sample8 + c, x_stride, x_count[c], vt));
      }
      for (int q = c1 - c0; q < (c1 - c0 + 7) / 8 * 8; ++q)
        _mm256_store_ps(ut + 8 * q, _mm256_setzero_ps());
      const int width = c1 - c0;
      const int full_end = width / 8 * 8;
      __m256 tile[8];
      for (int cb = 0; cb < full_end; cb += 8) {
        for (int q = 0; q < 8; ++q) tile[q] = _mm256_load_ps(ut + 8 * (cb + q));
        add_transposed_block<kOverwrite>(tile, in, n_in, r0, rows, c0 + cb, true, out_tail);
      }
      if (full_end == width) continue;
      if (width >= 8) {  // last block ends at c1, overlapping the previous: first lanes off
        // (added as 0), or, overwriting, stored again with the values they already hold
        const int cb = width - 8;
        const __m256 zero = _mm256_setzero_ps();
        for (int q = 0; q < 8; ++q)
          tile[q] = cb + q < full_end && !kOverwrite ? zero : _mm256_load_ps(ut + 8 * (cb + q));
        add_transposed_block<kOverwrite>(tile, in, n_in, r0, rows, c0 + cb, true, out_tail);
      } else {
        for (int q = 0; q < 8; ++q) tile[q] = _mm256_load_ps(ut + 8 * q);
        add_transposed_block<kOverwrite>(tile, in, n_in, r0, rows, c0, false,
                                         lane_range(0, width));
      }
    }
  }
}

void bilinear_adjoint_add_rows_avx2(const BilinearPlan& plan, const float* out, float* in,
                                    int row_begin, int row_end) {
  adjoint_rows<false>(plan, out, in, row_begin, row_end);
}

// The first WFS of a layer's gather: the U^T blocks stored, not added. Bitwise zero + add: the
// sums start at +0 and round to nearest, so they are never -0 and 0 + U = U exactly.
void bilinear_adjoint_rows_avx2(const BilinearPlan& plan, const float* out, float* in,
                                int row_begin, int row_end) {
  adjoint_rows<true>(plan, out, in, row_begin, row_end);
}

void bilinear_apply_add_avx2(const BilinearPlan& plan, const float* in, float* out) {
  bilinear_apply_add_rows_avx2(plan, in, out, 0, plan.out_n);
}

void bilinear_adjoint_add_avx2(const BilinearPlan& plan, const float* out, float* in) {
  bilinear_adjoint_add_rows_avx2(plan, out, in, 0, plan.in_n);
}

}  // namespace

void register_bilinear(KernelTable<float>& table) {
  table.bilinear_apply_add = &bilinear_apply_add_avx2;
  table.bilinear_adjoint_add = &bilinear_adjoint_add_avx2;
  table.bilinear_apply_add_rows = &bilinear_apply_add_rows_avx2;
  table.bilinear_adjoint_add_rows = &bilinear_adjoint_add_rows_avx2;
  table.bilinear_apply_rows = &bilinear_apply_rows_avx2;
  table.bilinear_adjoint_rows = &bilinear_adjoint_rows_avx2;
}

}  // namespace fewha::variant_avx2
