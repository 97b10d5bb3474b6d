// 2-D periodic Daubechies db3 wavelet transform (the W of the paper, eq. 9).
//
// Full decomposition of an n x n array (n = 2^levels, row-major, indexed [y][x]) down to 1 x 1.
// The coefficient layout and values equal PyWavelets'
//   pywt.coeffs_to_array(pywt.wavedec2(f, 'db3', mode='periodization', level=levels))[0]
// (Mallat layout, approximation at [0][0]); tests/data/ holds vectors generated that way.
// W is orthonormal, so the inverse transform is also the adjoint: dwt2_inverse = W^T = W^-1.
#pragma once

#include <cstddef>

#include "kernels/dwt_filters.hpp"

namespace fewha::kernels {

// The db3 filter itself (kDb3DecLo, kDb3Lo, kDb3Hi) and the index helpers: kernels/dwt_filters.hpp.

// Scratch that dwt2_forward / dwt2_inverse need for an n x n array.
inline std::size_t dwt2_work_size(int n) { return static_cast<std::size_t>(n) * n + 2 * n; }

// Scratch line of one row pass at level m (the SIMD variants extend a row periodically there).
inline std::size_t dwt_line_size(int m) { return static_cast<std::size_t>(m) + 4; }

// The four passes of one level m (an m x m block), on row ranges, for the threaded schedules
// (kernels/kernel_table.hpp). dwt2_forward is, for m = n, n/2, ..., 2: analyse_rows (block of
// the source -> work), analyse_columns (work -> the block of out); dwt2_inverse, for
// m = 2, 4, ..., n: synthesise_columns (block of out -> work), synthesise_rows (work -> out).
// `work` blocks have stride m, the others the stride given. synthesise_columns reads the level's
// approximation (rows and columns [0, m/2) of the block) from `approx` and the details from
// `details` (same stride; they may be the same array): the details need not be copied to where
// the coarser level left the approximation.
template <class T>
void dwt_analyse_rows(int m, const T* src, int src_stride, T* dst, int r0, int r1, T* line);
template <class T>
void dwt_analyse_columns(int m, const T* src, T* dst, int dst_stride, int i0, int i1);
template <class T>
void dwt_synthesise_columns(int m, const T* approx, const T* details, int src_stride, T* dst,
                            int y0, int y1);
template <class T>
void dwt_synthesise_rows(int m, const T* src, T* dst, int dst_stride, int y0, int y1, T* line);

// out = W in. `in` and `out` may not alias; `work` has dwt2_work_size(n) elements.
template <class T>
void dwt2_forward(int n, int levels, const T* in, T* out, T* work);

// out = W^T in (the inverse). `in` and `out` may not alias.
template <class T>
void dwt2_inverse(int n, int levels, const T* in, T* out, T* work);

// Scale index j of coefficient (row, col) in the Mallat layout: 0 for the approximation and the
// coarsest details, k for details with max(row, col) in [2^k, 2^(k+1)) (docs/mathematics.md, "Wavelets W and the prior D").
int dwt2_scale_of(int row, int col);

}  // namespace fewha::kernels
