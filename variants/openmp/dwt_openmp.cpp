// 2-D periodic db3 DWT of the `openmp` variant: OpenMP threads over plain C++ loops, float.
// Same mathematics and Mallat layout as the reference (kernels/dwt.cpp, docs/mathematics.md, "Wavelets W and the prior D").
//
// Parallelism, per level m (an m x m block): one parallel region for the whole transform; in the
// row pass the threads share the m rows, in the column pass the m/2 output row pairs (an output
// row is a combination of 6 whole input rows, so each thread streams whole contiguous rows; the
// brief suggested column blocks, rows of output give the same independence with longer inner
// loops). Levels with m < kParallelFrom run on one thread (a fork costs more than the level).
//
// Thread-count independence: every output element is computed by exactly one thread, by the
// same expression in the same order whatever the partition (no reductions), so the result is
// bitwise identical for any number of threads.
//
// The inverse uses the gather form of the adjoint (each output element written once, no zero
// fill or scatter, hence no races): sample 2p + s gets the taps k = 1 - s, 3 - s, 5 - s of the
// coefficients p - 1, p, p + 1 (mod m/2). Modulo arithmetic is kept out of the inner loops: the
// interior of a row uses direct indices, only the two samples at each end wrap.
#include <cstddef>

#include "kernels/dwt.hpp"
#include "kernels/dwt_filters.hpp"
#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {
namespace {

// The db3 filters in float and the index helpers (kernels/dwt_filters.hpp): lo = dec_lo,
// hi[k] = (-1)^(k+1) lo[5 - k] (pywt's dec_hi).
constexpr const float (&kLo)[6] = kernels::kDb3Lo<float>;
constexpr const float (&kHi)[6] = kernels::kDb3Hi<float>;
using kernels::dwt_valid_size;
using kernels::dwt_wrap;

// Smallest level split over threads. At m = 32 a pass is ~25k flops, a few microseconds.
constexpr int kParallelFrom = 32;

// ---- analysis: a[i] = sum_k h[k] x[(2i + 3 - k) mod m], d likewise with g -------------------

void analyse_row(int m, const float* x, float* a, float* d) {
  const int half = m / 2;
  // Coefficient i reads samples 2i - 2 .. 2i + 3: no wrap for 1 <= i <= half - 2.
  for (int i = 1; i <= half - 2; ++i) {
    const float* s = x + 2 * i - 2;
    a[i] = kLo[5] * s[0] + kLo[4] * s[1] + kLo[3] * s[2] + kLo[2] * s[3] + kLo[1] * s[4] +
           kLo[0] * s[5];
    d[i] = kHi[5] * s[0] + kHi[4] * s[1] + kHi[3] * s[2] + kHi[2] * s[3] + kHi[1] * s[4] +
           kHi[0] * s[5];
  }
  const int ends[2] = {0, half - 1};
  for (int e = 0; e < (half > 1 ? 2 : 1); ++e) {
    const int i = ends[e];
    float sa = 0, sd = 0;
    for (int k = 5; k >= 0; --k) {
      const float v = x[dwt_wrap(2 * i + 3 - k, m)];
      sa += kLo[k] * v;
      sd += kHi[k] * v;
    }
    a[i] = sa;
    d[i] = sd;
  }
}

// Output rows i (low-pass) and m/2 + i (high-pass) of the column pass; src has stride m.
void analyse_column_pair(int m, int i, const float* src, float* dst, int dst_stride) {
  const int half = m / 2;
  const float* r[6];
  for (int k = 0; k < 6; ++k) r[k] = src + static_cast<std::size_t>(dwt_wrap(2 * i + 3 - k, m)) * m;
  float* a = dst + static_cast<std::size_t>(i) * dst_stride;
  float* d = dst + static_cast<std::size_t>(half + i) * dst_stride;
  for (int x = 0; x < m; ++x) {
    a[x] = kLo[0] * r[0][x] + kLo[1] * r[1][x] + kLo[2] * r[2][x] + kLo[3] * r[3][x] +
           kLo[4] * r[4][x] + kLo[5] * r[5][x];
    d[x] = kHi[0] * r[0][x] + kHi[1] * r[1][x] + kHi[2] * r[2][x] + kHi[3] * r[3][x] +
           kHi[4] * r[4][x] + kHi[5] * r[5][x];
  }
}

// ---- synthesis (adjoint, gather form) -------------------------------------------------------

// One row: coefficients c (a in [0, m/2), d in [m/2, m)) -> samples x[0..m).
void synthesise_row(int m, const float* c, float* x) {
  const int half = m / 2;
  const float* a = c;
  const float* d = c + half;
  for (int p = 1; p <= half - 2; ++p) {
    x[2 * p] = kLo[1] * a[p - 1] + kHi[1] * d[p - 1] + kLo[3] * a[p] + kHi[3] * d[p] +
               kLo[5] * a[p + 1] + kHi[5] * d[p + 1];
    x[2 * p + 1] = kLo[0] * a[p - 1] + kHi[0] * d[p - 1] + kLo[2] * a[p] + kHi[2] * d[p] +
                   kLo[4] * a[p + 1] + kHi[4] * d[p + 1];
  }
  const int ends[2] = {0, half - 1};
  for (int e = 0; e < (half > 1 ? 2 : 1); ++e) {
    const int p = ends[e];
    const int i0 = dwt_wrap(p - 1, half), i1 = p, i2 = dwt_wrap(p + 1, half);
    x[2 * p] = kLo[1] * a[i0] + kHi[1] * d[i0] + kLo[3] * a[i1] + kHi[3] * d[i1] +
               kLo[5] * a[i2] + kHi[5] * d[i2];
    x[2 * p + 1] = kLo[0] * a[i0] + kHi[0] * d[i0] + kLo[2] * a[i1] + kHi[2] * d[i1] +
                   kLo[4] * a[i2] + kHi[4] * d[i2];
  }
}

// Sample row y of the column synthesis (dst stride m) from coefficient rows of src.
void synthesise_column_row(int m, int y, const float* approx, const float* details,
                           int src_stride, float* dst) {
  const int half = m / 2;
  const int p = y / 2, s = y % 2;
  const float* ar[3];  // the a rows' approximation halves
  const float* ad[3];  // and their detail halves
  const float* dr[3];
  float cl[3], ch[3];
  for (int j = 0; j < 3; ++j) {
    const int i = dwt_wrap(p - 1 + j, half);
    ar[j] = approx + static_cast<std::size_t>(i) * src_stride;
    ad[j] = details + static_cast<std::size_t>(i) * src_stride;
    dr[j] = details + static_cast<std::size_t>(half + i) * src_stride;
    cl[j] = kLo[1 - s + 2 * j];
    ch[j] = kHi[1 - s + 2 * j];
  }
  float* out = dst + static_cast<std::size_t>(y) * m;
  for (int x = 0; x < half; ++x) {
    out[x] = cl[0] * ar[0][x] + ch[0] * dr[0][x] + cl[1] * ar[1][x] + ch[1] * dr[1][x] +
             cl[2] * ar[2][x] + ch[2] * dr[2][x];
  }
  for (int x = half; x < m; ++x) {
    out[x] = cl[0] * ad[0][x] + ch[0] * dr[0][x] + cl[1] * ad[1][x] + ch[1] * dr[1][x] +
             cl[2] * ad[2][x] + ch[2] * dr[2][x];
  }
}

// ---- levels, inside one parallel region --------------------------------------------------------
// Every thread of the team calls these; `omp for` shares the rows (implicit barrier at its end),
// small levels run in `omp single` (also ending in a barrier), so the passes stay ordered.

void forward_level(int n, int m, const float* src, float* out, float* work) {
  const int half = m / 2;
  if (m >= kParallelFrom) {
#pragma omp for schedule(static)
    for (int y = 0; y < m; ++y) {
      float* row = work + static_cast<std::size_t>(y) * m;
      analyse_row(m, src + static_cast<std::size_t>(y) * n, row, row + half);
    }
#pragma omp for schedule(static)
    for (int i = 0; i < half; ++i) analyse_column_pair(m, i, work, out, n);
  } else {
#pragma omp single
    {
      for (int y = 0; y < m; ++y) {
        float* row = work + static_cast<std::size_t>(y) * m;
        analyse_row(m, src + static_cast<std::size_t>(y) * n, row, row + half);
      }
      for (int i = 0; i < half; ++i) analyse_column_pair(m, i, work, out, n);
    }
  }
}

void inverse_level(int n, int m, float* out, float* work) {
  if (m >= kParallelFrom) {
#pragma omp for schedule(static)
    for (int y = 0; y < m; ++y) synthesise_column_row(m, y, out, out, n, work);
#pragma omp for schedule(static)
    for (int y = 0; y < m; ++y)
      synthesise_row(m, work + static_cast<std::size_t>(y) * m, out + static_cast<std::size_t>(y) * n);
  } else {
#pragma omp single
    {
      for (int y = 0; y < m; ++y) synthesise_column_row(m, y, out, out, n, work);
      for (int y = 0; y < m; ++y)
        synthesise_row(m, work + static_cast<std::size_t>(y) * m,
                       out + static_cast<std::size_t>(y) * n);
    }
  }
}

void dwt2_forward_openmp(int n, int levels, const float* in, float* out, float* work) {
  if (!dwt_valid_size(n, levels)) {
    kernels::dwt2_forward<float>(n, levels, in, out, work);  // throws the reference's error
    return;
  }
  if (n == 1) {
    out[0] = in[0];
    return;
  }
#pragma omp parallel if (n >= kParallelFrom && !omp_in_parallel())
  {
    const float* src = in;
    for (int m = n; m >= 2; m /= 2) {
      forward_level(n, m, src, out, work);
      src = out;
    }
  }
}

void dwt2_inverse_openmp(int n, int levels, const float* in, float* out, float* work) {
  if (!dwt_valid_size(n, levels)) {
    kernels::dwt2_inverse<float>(n, levels, in, out, work);  // throws the reference's error
    return;
  }
  const std::size_t count = static_cast<std::size_t>(n) * n;
#pragma omp parallel if (n >= kParallelFrom && !omp_in_parallel())
  {
    // The finer levels' details wait in out until their level is synthesised.
#pragma omp for schedule(static)
    for (std::size_t k = 0; k < count; ++k) out[k] = in[k];
    for (int m = 2; m <= n; m *= 2) inverse_level(n, m, out, work);
  }
}

// ---- tiles: the same rows, one thread, for the schedules of core/ -----------------------------

void analyse_rows_tile(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                       float*) {
  for (int y = r0; y < r1; ++y) {
    float* row = dst + static_cast<std::size_t>(y) * m;
    analyse_row(m, src + static_cast<std::size_t>(y) * src_stride, row, row + m / 2);
  }
}

void analyse_columns_tile(int m, const float* src, float* dst, int dst_stride, int i0, int i1) {
  for (int i = i0; i < i1; ++i) analyse_column_pair(m, i, src, dst, dst_stride);
}

void synthesise_columns_tile(int m, const float* approx, const float* details, int src_stride,
                             float* dst, int y0, int y1) {
  for (int y = y0; y < y1; ++y) synthesise_column_row(m, y, approx, details, src_stride, dst);
}

void synthesise_rows_tile(int m, const float* src, float* dst, int dst_stride, int y0, int y1,
                          float*) {
  for (int y = y0; y < y1; ++y)
    synthesise_row(m, src + static_cast<std::size_t>(y) * m,
                   dst + static_cast<std::size_t>(y) * dst_stride);
}

}  // namespace

void register_dwt(KernelTable<float>& table) {
  table.dwt2_forward = &dwt2_forward_openmp;
  table.dwt2_inverse = &dwt2_inverse_openmp;
  table.dwt_analyse_rows = &analyse_rows_tile;
  table.dwt_analyse_columns = &analyse_columns_tile;
  table.dwt_synthesise_columns = &synthesise_columns_tile;
  table.dwt_synthesise_rows = &synthesise_rows_tile;
}

}  // namespace fewha::variant_openmp
