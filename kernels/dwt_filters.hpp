// The periodic db3 filter pair of the DWT W (paper eq. 9) and its index helpers, written once for
// the reference (kernels/dwt.cpp) and every variant (variants/*/dwt_*.cpp).
//
// Safe to include from the files compiled with -mavx2 -mfma (variants/README.md): it holds only
// constexpr data (constant-initialised arrays: no code, the same bytes in every object file, so
// it does not matter which copy the linker keeps) and `static constexpr` functions on ints
// (internal linkage: each object file keeps its own copy, the linker never hands an AVX2-encoded
// copy to code that runs on a CPU without AVX2). No standard-library header, nothing else.
#pragma once

namespace fewha::kernels {

inline constexpr int kDb3Taps = 6;
inline constexpr int kDb3Offset = 3;  // pywt periodization: output i is centred on input 2i + 3

// db3 decomposition low-pass filter (PyWavelets' dec_lo), full double precision
// (docs/mathematics.md, "Wavelets W and the prior D"). Closed form of the 3-vanishing-moment
// Daubechies filter, in dec_lo order, with q = sqrt(10) and r = sqrt(5 + 2 sqrt(10)):
//   dec_lo = {1 + q - r, 5 + q - 3r, 10 - 2q - 2r, 10 - 2q + 2r, 5 + q + 3r, 1 + q + r} / (16 sqrt 2).
// Values: that closed form evaluated in 40-digit arithmetic (mpmath) and rounded to double; they
// are bit-identical to pywt 1.1.1 Wavelet('db3').dec_lo.
inline constexpr double kDb3DecLo[kDb3Taps] = {
    0.03522629188570953, -0.08544127388202666, -0.13501102001025458,
    0.45987750211849154, 0.8068915093110925,   0.33267055295008263};

// The filters in the working precision T: lo = dec_lo rounded to T, and the quadrature-mirror
// high-pass hi[k] = (-1)^(k+1) lo[5 - k] (= pywt's dec_hi; negating commutes with rounding).
template <class T>
inline constexpr T kDb3Lo[kDb3Taps] = {
    static_cast<T>(kDb3DecLo[0]), static_cast<T>(kDb3DecLo[1]), static_cast<T>(kDb3DecLo[2]),
    static_cast<T>(kDb3DecLo[3]), static_cast<T>(kDb3DecLo[4]), static_cast<T>(kDb3DecLo[5])};
template <class T>
inline constexpr T kDb3Hi[kDb3Taps] = {-kDb3Lo<T>[5], kDb3Lo<T>[4], -kDb3Lo<T>[3],
                                       kDb3Lo<T>[2],  -kDb3Lo<T>[1], kDb3Lo<T>[0]};

// idx mod m for idx in [-m, +inf), m >= 1. The filter indices 2i + kDb3Offset - k lie in
// [-2, m + 1], so adding m once makes them non-negative, also for m = 2.
static constexpr int dwt_wrap(int idx, int m) { return (idx + m) % m; }

// The sizes the 2-D transforms accept: n = 2^levels (levels in [0, 30]).
static constexpr bool dwt_valid_size(int n, int levels) {
  return levels >= 0 && levels <= 30 && n == (1 << levels);
}

}  // namespace fewha::kernels
