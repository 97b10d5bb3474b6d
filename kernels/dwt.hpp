// 2-D periodic Daubechies db3 wavelet transform (the W of the paper, eq. 9).
//
// Full decomposition of an n x n array (n = 2^levels, row-major, indexed [y][x]) down to 1 x 1.
// The coefficient layout and values equal PyWavelets'
//   pywt.coeffs_to_array(pywt.wavedec2(f, 'db3', mode='periodization', level=levels))[0]
// (Mallat layout, approximation at [0][0]); tests/data/ holds vectors generated that way.
// W is orthonormal, so the inverse transform is also the adjoint: dwt2_inverse = W^T = W^-1.
#pragma once

#include <array>
#include <cstddef>

namespace fewha::kernels {

// db3 decomposition low-pass filter (PyWavelets' dec_lo), full double precision.
inline constexpr std::array<double, 6> kDb3DecLo = {
    0.035226291882100656, -0.08544127388224149, -0.13501102001039084,
    0.4598775021193313,   0.8068915093133388,   0.3326705529509569};

// Scratch that dwt2_forward / dwt2_inverse need for an n x n array.
inline std::size_t dwt2_work_size(int n) { return static_cast<std::size_t>(n) * n + 2 * n; }

// out = W in. `in` and `out` may not alias; `work` has dwt2_work_size(n) elements.
template <class T>
void dwt2_forward(int n, int levels, const T* in, T* out, T* work);

// out = W^T in (the inverse). `in` and `out` may not alias.
template <class T>
void dwt2_inverse(int n, int levels, const T* in, T* out, T* work);

// Scale index j of coefficient (row, col) in the Mallat layout: 0 for the approximation and the
// coarsest details, k for details with max(row, col) in [2^k, 2^(k+1)) (DESIGN.md 2.5).
int dwt2_scale_of(int row, int col);

}  // namespace fewha::kernels
