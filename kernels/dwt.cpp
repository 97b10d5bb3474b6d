// Scalar reference of the 2-D periodic db3 DWT (kernels/dwt.hpp, docs/mathematics.md, "Wavelets W and the prior D").
//
// PyWavelets' convention (found by experiment with pywt 1.1.1, mode='periodization'; it holds
// for every even length N, including N = 2 and 4 where the 6 taps wrap around more than once):
//   one level of 1-D analysis of x[0..N)  ->  a[0..N/2), d[0..N/2)
//     a[i] = sum_k h[k] x[(2i + 3 - k) mod N],   d[i] = sum_k g[k] x[(2i + 3 - k) mod N]
//   with h = dec_lo and g[k] = (-1)^(k+1) h[5 - k] (= pywt's dec_hi).
// 2-D (pywt.dwt2 / wavedec2 on f[y][x]): cH = detail along y and approximation along x,
// cV = approximation along y and detail along x, cD = detail along both. coeffs_to_array puts,
// for an m x m block with h = m/2: cA at [0,h)x[0,h), cV at rows [0,h) cols [h,m) (to the right),
// cH at rows [h,m) cols [0,h) (below), cD at [h,m)x[h,m). The level recursion then transforms
// the cA block again, down to 1 x 1. The two 1-D passes commute, so doing x first is exact
// (pywt does y first; the results differ only by rounding).
#include "kernels/dwt.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace fewha::kernels {
namespace {

constexpr int kTaps = kDb3Taps;
constexpr int kOffset = kDb3Offset;  // pywt periodization: output i is centred on input 2i + 3

void check_size(int n, int levels, const char* who) {
  if (!dwt_valid_size(n, levels)) {
    throw std::invalid_argument(std::string(who) + ": need n = 2^levels, got n = " +
                                std::to_string(n) + ", levels = " + std::to_string(levels));
  }
}

// Row pass of one analysis level: rows [r0, r1) of src (stride src_stride, length m) are each
// split into low-pass [0, m/2) and high-pass [m/2, m) halves of the same row of dst (stride m).
template <class T>
void analyse_rows(int m, const T* src, int src_stride, T* dst, int r0, int r1) {
  const T* lo = kDb3Lo<T>;  // kernels/dwt_filters.hpp
  const T* hi = kDb3Hi<T>;
  const int half = m / 2;
  for (int y = r0; y < r1; ++y) {
    const T* x = src + static_cast<std::size_t>(y) * src_stride;
    T* out = dst + static_cast<std::size_t>(y) * m;
    for (int i = 0; i < half; ++i) {
      T a = 0, d = 0;
      for (int k = 0; k < kTaps; ++k) {
        const T v = x[dwt_wrap(2 * i + kOffset - k, m)];
        a += lo[k] * v;
        d += hi[k] * v;
      }
      out[i] = a;
      out[half + i] = d;
    }
  }
}

// Column pass of one analysis level, written as combinations of whole rows (contiguous inner
// loop): output row i = sum_k h[k] src row (2i + 3 - k) mod m, output row m/2 + i likewise with g,
// for i in [i0, i1). src has stride m.
template <class T>
void analyse_columns(int m, const T* src, T* dst, int dst_stride, int i0, int i1) {
  const T* lo = kDb3Lo<T>;  // kernels/dwt_filters.hpp
  const T* hi = kDb3Hi<T>;
  const int half = m / 2;
  for (int i = i0; i < i1; ++i) {
    T* a = dst + static_cast<std::size_t>(i) * dst_stride;
    T* d = dst + static_cast<std::size_t>(half + i) * dst_stride;
    std::fill(a, a + m, T(0));
    std::fill(d, d + m, T(0));
    for (int k = 0; k < kTaps; ++k) {
      const T* row = src + static_cast<std::size_t>(dwt_wrap(2 * i + kOffset - k, m)) * m;
      for (int x = 0; x < m; ++x) {
        a[x] += lo[k] * row[x];
        d[x] += hi[k] * row[x];
      }
    }
  }
}

// Adjoint (= inverse) of analyse_columns in gather form, output rows y in [y0, y1) (dst stride
// m): sample row y = 2p + s received tap k = 2j + 1 - s of coefficient rows i = p - 1 + j
// (mod m/2), j = 0, 1, 2 (solve 2i + 3 - k = y for the taps that reach y).
template <class T>
void synthesise_columns(int m, const T* approx, const T* details, int src_stride, T* dst, int y0,
                        int y1) {
  const T* lo = kDb3Lo<T>;  // kernels/dwt_filters.hpp
  const T* hi = kDb3Hi<T>;
  const int half = m / 2;
  for (int y = y0; y < y1; ++y) {
    const int p = y / 2, s = y % 2;
    T* row = dst + static_cast<std::size_t>(y) * m;
    std::fill(row, row + m, T(0));
    for (int j = 0; j < 3; ++j) {
      const int i = dwt_wrap(p - 1 + j, half);
      const int k = 2 * j + 1 - s;
      const std::size_t a_row = static_cast<std::size_t>(i) * src_stride;
      const T* a = approx + a_row;           // the approximation half of an a row ...
      const T* a_details = details + a_row;  // ... and its detail half
      const T* d = details + static_cast<std::size_t>(half + i) * src_stride;
      for (int x = 0; x < half; ++x) row[x] += lo[k] * a[x] + hi[k] * d[x];
      for (int x = half; x < m; ++x) row[x] += lo[k] * a_details[x] + hi[k] * d[x];
    }
  }
}

// Adjoint (= inverse) of analyse_rows, rows [y0, y1) of src (stride m).
template <class T>
void synthesise_rows(int m, const T* src, T* dst, int dst_stride, int y0, int y1) {
  const T* lo = kDb3Lo<T>;  // kernels/dwt_filters.hpp
  const T* hi = kDb3Hi<T>;
  const int half = m / 2;
  for (int y = y0; y < y1; ++y) {
    const T* c = src + static_cast<std::size_t>(y) * m;
    T* x = dst + static_cast<std::size_t>(y) * dst_stride;
    std::fill(x, x + m, T(0));
    for (int i = 0; i < half; ++i) {
      const T a = c[i], d = c[half + i];
      for (int k = 0; k < kTaps; ++k) x[dwt_wrap(2 * i + kOffset - k, m)] += lo[k] * a + hi[k] * d;
    }
  }
}

}  // namespace

template <class T>
void dwt_analyse_rows(int m, const T* src, int src_stride, T* dst, int r0, int r1, T*) {
  analyse_rows(m, src, src_stride, dst, r0, r1);
}
template <class T>
void dwt_analyse_columns(int m, const T* src, T* dst, int dst_stride, int i0, int i1) {
  analyse_columns(m, src, dst, dst_stride, i0, i1);
}
template <class T>
void dwt_synthesise_columns(int m, const T* approx, const T* details, int src_stride, T* dst,
                            int y0, int y1) {
  synthesise_columns(m, approx, details, src_stride, dst, y0, y1);
}
template <class T>
void dwt_synthesise_rows(int m, const T* src, T* dst, int dst_stride, int y0, int y1, T*) {
  synthesise_rows(m, src, dst, dst_stride, y0, y1);
}

// Level m = n, n/2, ..., 2: rows of the current m x m approximation block -> work (stride m),
// then columns of work -> the same block of out. The first level reads `in` instead of out.
// Cost: sum over levels of 4 * 6 * m^2 flops, i.e. O(n^2).
template <class T>
void dwt2_forward(int n, int levels, const T* in, T* out, T* work) {
  check_size(n, levels, "dwt2_forward");
  if (n == 1) {
    out[0] = in[0];
    return;
  }
  const T* src = in;
  for (int m = n; m >= 2; m /= 2) {
    dwt_analyse_rows<T>(m, src, n, work, 0, m, nullptr);
    dwt_analyse_columns(m, work, out, n, 0, m / 2);
    src = out;
  }
}

// Reverse order: level m = 2, 4, ..., n: columns of the m x m block of out -> work, then rows of
// work -> the block of out. out starts as a copy of in (the details of the finer levels wait
// there untouched until their level is synthesised).
template <class T>
void dwt2_inverse(int n, int levels, const T* in, T* out, T* work) {
  check_size(n, levels, "dwt2_inverse");
  std::copy(in, in + static_cast<std::size_t>(n) * n, out);
  for (int m = 2; m <= n; m *= 2) {
    dwt_synthesise_columns(m, out, out, n, work, 0, m);
    dwt_synthesise_rows<T>(m, work, out, n, 0, m, nullptr);
  }
}

int dwt2_scale_of(int row, int col) {
  int m = std::max(row, col);
  int scale = 0;
  while (m >= 2) {
    m /= 2;
    ++scale;
  }
  return scale;
}

#define FEWHA_DWT_PASSES(T)                                                                 \
  template void dwt_analyse_rows<T>(int, const T*, int, T*, int, int, T*);                     \
  template void dwt_analyse_columns<T>(int, const T*, T*, int, int, int);                      \
  template void dwt_synthesise_columns<T>(int, const T*, const T*, int, T*, int, int);         \
  template void dwt_synthesise_rows<T>(int, const T*, T*, int, int, int, T*);
FEWHA_DWT_PASSES(float)
FEWHA_DWT_PASSES(double)
#undef FEWHA_DWT_PASSES
template void dwt2_forward<float>(int, int, const float*, float*, float*);
template void dwt2_forward<double>(int, int, const double*, double*, double*);
template void dwt2_inverse<float>(int, int, const float*, float*, float*);
template void dwt2_inverse<double>(int, int, const double*, double*, double*);

}  // namespace fewha::kernels
