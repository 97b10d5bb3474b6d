// Bilinear propagation P and its adjoint P^T of the `avx2` variant (DESIGN.md 2.2), float only.
//
// The map is separable, so both run as two 1-D passes with 8-wide AVX2 + FMA arithmetic:
//   P:   per output row i, y pass  row[c] = wy0[i] in[ky[i]][c] + wy1[i] in[ky[i]+1][c]
//        (contiguous over the input columns the row needs), then x pass
//        out[i][j] += wx0[j] row[kx[j]] + wx1[j] row[kx[j]+1]; kx moves by at most one node per
//        sample (Interp1D::window8), so 8 samples read 9 consecutive nodes: one unaligned load and
//        a lane permutation instead of a gather.
//   P^T: the transpose uses the transposed plans of Interp1D (adj_*): per input row r,
//        v[j] = sum over the output rows i reading r of wy * out[i][j] (contiguous), then
//        in[r][c] += sum over the samples j reading column c of wx * v[j] (8 columns at a time,
//        one gather per tap). Every input element is written by one row, no scatter.
// Scratch is one row on the stack; a plan without the derived data of finalize_interp_1d, or
// rows wider than kMaxRow, goes to the reference kernel. Raw pointers only (variants/README.md).
#include <immintrin.h>

#include <cstddef>

#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {

namespace {

using kernels::BilinearPlan;
using kernels::Interp1D;

// Widest row held in the stack scratch: layers have at most 2^14 nodes across (core/system.cpp).
constexpr int kMaxRow = 16384;

// Lanes [lo, hi) of an 8-lane block set, for masked loads and stores.
inline __m256i lane_range(int lo, int hi) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i from_lo = _mm256_cmpgt_epi32(lane, _mm256_set1_epi32(lo - 1));
  const __m256i below_hi = _mm256_cmpgt_epi32(_mm256_set1_epi32(hi), lane);
  return _mm256_and_si256(from_lo, below_hi);
}

inline bool axis_ready(const Interp1D& axis, int out_n, int in_n) {
  return axis.derived_for_size == out_n && axis.in_n == in_n;
}

inline bool plan_ready(const BilinearPlan& plan) {
  return axis_ready(plan.x, plan.out_n, plan.in_n) && axis_ready(plan.y, plan.out_n, plan.in_n) &&
         plan.in_n <= kMaxRow && plan.out_n <= kMaxRow;
}

// out += P in
void bilinear_apply_add_avx2(const BilinearPlan& plan, const float* in, float* out) {
  if (!plan_ready(plan)) {
    kernels::bilinear_apply_add<float>(plan, in, out);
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
  const bool window8 = ax.window8;

  // The x pass reads input columns [c_lo, c_lo + width); row[c - c_lo] holds column c.
  const int c_lo = ax.k_min;
  const int width = ax.k_max + 2 - c_lo;
  const int width_padded = (width + 7) / 8 * 8;
  alignas(32) float row[kMaxRow + 16];
  // A window load may reach 6 lanes past the last column (lanes it never selects): keep them 0.
  _mm256_store_ps(row + width_padded, _mm256_setzero_ps());
  const __m256i width_tail = lane_range(0, width - (width_padded - 8));

  for (int i = 0; i < n_out; ++i) {
    if (wy0[i] == 0.0f && wy1[i] == 0.0f) continue;  // a row off the input grid adds nothing
    const __m256 a = _mm256_set1_ps(wy0[i]);
    const __m256 b = _mm256_set1_ps(wy1[i]);
    const float* row0 = in + static_cast<std::size_t>(ky[i]) * n_in + c_lo;
    const float* row1 = row0 + n_in;
    // y pass
    int c = 0;
    for (; c + 8 <= width; c += 8)
      _mm256_store_ps(row + c, _mm256_fmadd_ps(b, _mm256_loadu_ps(row1 + c),
                                               _mm256_mul_ps(a, _mm256_loadu_ps(row0 + c))));
    if (c < width)  // masked-off lanes load as 0
      _mm256_store_ps(row + c,
                      _mm256_fmadd_ps(b, _mm256_maskload_ps(row1 + c, width_tail),
                                      _mm256_mul_ps(a, _mm256_maskload_ps(row0 + c, width_tail))));
    // x pass
    float* out_row = out + static_cast<std::size_t>(i) * n_out;
    for (int j = 0; j < n_out; j += 8) {
      const __m256i k = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kx + j));
      __m256 v0, v1;  // row[kx[j]], row[kx[j] + 1]
      if (window8) {
        const int base = kx[j] - c_lo;
        const __m256i lane = _mm256_sub_epi32(k, _mm256_set1_epi32(kx[j]));
        v0 = _mm256_permutevar8x32_ps(_mm256_loadu_ps(row + base), lane);
        v1 = _mm256_permutevar8x32_ps(_mm256_loadu_ps(row + base + 1), lane);
      } else {
        const __m256i index = _mm256_sub_epi32(k, _mm256_set1_epi32(c_lo));
        v0 = _mm256_i32gather_ps(row, index, 4);
        v1 = _mm256_i32gather_ps(row + 1, index, 4);
      }
      const __m256 sum = _mm256_fmadd_ps(_mm256_loadu_ps(wx1 + j), v1,
                                         _mm256_mul_ps(_mm256_loadu_ps(wx0 + j), v0));
      if (j + 8 <= n_out) {
        _mm256_storeu_ps(out_row + j, _mm256_add_ps(_mm256_loadu_ps(out_row + j), sum));
      } else {
        const __m256i tail = lane_range(0, n_out - j);
        _mm256_maskstore_ps(out_row + j, tail,
                            _mm256_add_ps(_mm256_maskload_ps(out_row + j, tail), sum));
      }
    }
  }
}

// in += P^T out
void bilinear_adjoint_add_avx2(const BilinearPlan& plan, const float* out, float* in) {
  if (!plan_ready(plan)) {
    kernels::bilinear_adjoint_add<float>(plan, out, in);
    return;
  }
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  const int* y_count = ay.adj_count.data();
  const int* y_sample = ay.adj_sample.data();
  const float* y_weight = ay.adj_weight.data();
  const std::size_t y_stride = static_cast<std::size_t>(ay.adj_stride);
  const int* x_sample = ax.adj_sample.data();
  const float* x_weight = ax.adj_weight.data();
  const std::size_t x_stride = static_cast<std::size_t>(ax.adj_stride);
  const int x_taps = ax.adj_taps;
  // Columns with taps are [x_begin, x_end); blocks start 8-aligned so they stay inside a tap row.
  const int x_begin = ax.adj_begin;
  const int x_end = ax.adj_end;
  const int x_first_block = x_begin / 8 * 8;
  alignas(32) float v[kMaxRow + 8];
  const __m256i out_tail = lane_range(0, n_out % 8);

  for (int r = ay.adj_begin; r < ay.adj_end; ++r) {
    const int y_taps = y_count[r];
    if (y_taps == 0) continue;
    // y pass transposed: v = sum_t w_t out[i_t]
    int j = 0;
    for (; j + 8 <= n_out; j += 8) {
      __m256 acc = _mm256_setzero_ps();
      for (int t = 0; t < y_taps; ++t) {
        const std::size_t at = t * y_stride + r;
        const float* src = out + static_cast<std::size_t>(y_sample[at]) * n_out + j;
        acc = _mm256_fmadd_ps(_mm256_set1_ps(y_weight[at]), _mm256_loadu_ps(src), acc);
      }
      _mm256_store_ps(v + j, acc);
    }
    if (j < n_out) {
      __m256 acc = _mm256_setzero_ps();
      for (int t = 0; t < y_taps; ++t) {
        const std::size_t at = t * y_stride + r;
        const float* src = out + static_cast<std::size_t>(y_sample[at]) * n_out + j;
        acc = _mm256_fmadd_ps(_mm256_set1_ps(y_weight[at]), _mm256_maskload_ps(src, out_tail), acc);
      }
      _mm256_store_ps(v + j, acc);
    }
    // x pass transposed: in[r][c] += sum_t wx_t[c] v[sample_t[c]]; only columns with taps are
    // stored (other lanes of a block are masked off).
    float* dst = in + static_cast<std::size_t>(r) * n_in;
    for (int c = x_first_block; c < x_end; c += 8) {
      __m256 acc = _mm256_setzero_ps();
      for (int t = 0; t < x_taps; ++t) {
        const std::size_t at = t * x_stride + c;
        const __m256i sample = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x_sample + at));
        acc = _mm256_fmadd_ps(_mm256_loadu_ps(x_weight + at), _mm256_i32gather_ps(v, sample, 4), acc);
      }
      if (c >= x_begin && c + 8 <= x_end) {
        _mm256_storeu_ps(dst + c, _mm256_add_ps(_mm256_loadu_ps(dst + c), acc));
      } else {
        const __m256i lanes = lane_range(x_begin - c, x_end - c);
        _mm256_maskstore_ps(dst + c, lanes, _mm256_add_ps(_mm256_maskload_ps(dst + c, lanes), acc));
      }
    }
  }
}

}  // namespace

void register_propagation(KernelTable<float>& table) {
  table.bilinear_apply_add = &bilinear_apply_add_avx2;
  table.bilinear_adjoint_add = &bilinear_adjoint_add_avx2;
}

}  // namespace fewha::variant_avx2
