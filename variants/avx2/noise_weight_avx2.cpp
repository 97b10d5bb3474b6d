// Noise weighting C^-1 of the `avx2` variant (one thread, AVX2 + FMA): the meaning of
// kernels/noise_weight.hpp, in double lanes like the reference, rounded to float once per pass.
// Compiled with -mavx2 -mfma and reached only through the registry after the CPU check
// (variants/README.md): raw pointers only, no standard-library calls that could leave
// out-of-line copies behind.
//
// Three streaming passes over the slopes (five before): the tip-tilt means of `in`, x and y
// summed side by side; W applied, each rounded result summed while it is still in a register
// (the second means); the means subtracted from both blocks. Every sum keeps the order of one
// block sum over a single block (two accumulators over groups of eight, then the horizontal sum,
// then the scalar tail), so the bits are those of summing each block in a pass of its own.
// What bounds the time are the float <-> double conversions (six per slope), which on the
// reference VM (AMD Zen) share the two add pipes; the adds of the sums and of the final
// subtraction therefore run as multiply-adds on the two multiply pipes (add_on_fma), except
// W's x - mx, where the multiply pipes are the busier ones (measured).
#include <immintrin.h>

#include "kernels/noise_weight.hpp"
#include "variants/avx2/avx2_double_lanes.hpp"
#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {
namespace {

// a + b and a - b as fused multiply-adds a * 1 +- b: one rounding of the exact sum, so bitwise
// the add (signed zeros included), but issued to the multiply pipes.
inline __m256d add_on_fma(__m256d a, __m256d b) {
  return _mm256_fmadd_pd(a, _mm256_set1_pd(1.0), b);
}
inline __m256d sub_on_fma(__m256d a, __m256d b) {
  return _mm256_fmsub_pd(a, _mm256_set1_pd(1.0), b);
}

// Running sums of the x block and of the y block in the fixed order described above: lanes of
// subapertures [8k, 8k + 4) go to *0, [8k + 4, 8k + 8) to *1, a last group of four to *0.
struct BlockSums {
  __m256d x0 = _mm256_setzero_pd(), x1 = _mm256_setzero_pd();
  __m256d y0 = _mm256_setzero_pd(), y1 = _mm256_setzero_pd();
};

// Sums of in[0, n) and in[n, 2n), in double.
void block_sums(const float* in, int n, double& sum_x, double& sum_y) {
  BlockSums acc;
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    acc.x0 = add_on_fma(load4_as_double(in + i), acc.x0);
    acc.x1 = add_on_fma(load4_as_double(in + i + 4), acc.x1);
    acc.y0 = add_on_fma(load4_as_double(in + n + i), acc.y0);
    acc.y1 = add_on_fma(load4_as_double(in + n + i + 4), acc.y1);
  }
  if (i + 4 <= n) {
    acc.x0 = add_on_fma(load4_as_double(in + i), acc.x0);
    acc.y0 = add_on_fma(load4_as_double(in + n + i), acc.y0);
    i += 4;
  }
  sum_x = horizontal_sum(_mm256_add_pd(acc.x0, acc.x1));
  sum_y = horizontal_sum(_mm256_add_pd(acc.y0, acc.y1));
  for (; i < n; ++i) {
    sum_x += in[i];
    sum_y += in[n + i];
  }
}

// What W (I - T) needs per call (wxx == nullptr: identity blocks, an NGS).
struct Weighting {
  int n;
  double s, mx, my;
  const double *wxx, *wxy, *wyy;
  const float* in;
  float* out;
};

// Subapertures [i, i + 4), in double: x = in_i - mx, y = in_{n+i} - my,
// out_i = s (wxx x + wxy y), out_{n+i} = s (wxy x + wyy y); returns the stored floats widened.
// Both entries of a block are read before they are written: in == out works.
template <bool kIdentity>
inline void weigh4(const Weighting& w, int i, __m256d& stored_x, __m256d& stored_y) {
  const __m256d x = _mm256_sub_pd(load4_as_double(w.in + i), _mm256_set1_pd(w.mx));
  const __m256d y = _mm256_sub_pd(load4_as_double(w.in + w.n + i), _mm256_set1_pd(w.my));
  const __m256d vs = _mm256_set1_pd(w.s);
  __m128 fx, fy;
  if (kIdentity) {
    fx = _mm256_cvtpd_ps(_mm256_mul_pd(vs, x));
    fy = _mm256_cvtpd_ps(_mm256_mul_pd(vs, y));
  } else {
    const __m256d cxx = _mm256_loadu_pd(w.wxx + i), cxy = _mm256_loadu_pd(w.wxy + i);
    const __m256d cyy = _mm256_loadu_pd(w.wyy + i);
    fx = _mm256_cvtpd_ps(_mm256_mul_pd(vs, _mm256_fmadd_pd(cxx, x, _mm256_mul_pd(cxy, y))));
    fy = _mm256_cvtpd_ps(_mm256_mul_pd(vs, _mm256_fmadd_pd(cxy, x, _mm256_mul_pd(cyy, y))));
  }
  _mm_storeu_ps(w.out + i, fx);
  _mm_storeu_ps(w.out + w.n + i, fy);
  stored_x = _mm256_cvtps_pd(fx);
  stored_y = _mm256_cvtps_pd(fy);
}

// The scalar form of weigh4 for one subaperture (the tail).
template <bool kIdentity>
inline void weigh1(const Weighting& w, int i) {
  const double x = w.in[i] - w.mx, y = w.in[w.n + i] - w.my;
  if (kIdentity) {
    w.out[i] = static_cast<float>(w.s * x);
    w.out[w.n + i] = static_cast<float>(w.s * y);
  } else {
    w.out[i] = static_cast<float>(w.s * (w.wxx[i] * x + w.wxy[i] * y));
    w.out[w.n + i] = static_cast<float>(w.s * (w.wxy[i] * x + w.wyy[i] * y));
  }
}

// out = s W (I - T) in; with kSums also the sums of the rounded out blocks, in block_sums' order.
// w by value: the intrinsic stores may alias anything, so fields read through a reference would
// be reloaded after every store.
template <bool kIdentity, bool kSums>
void weigh(const Weighting w, double& sum_x, double& sum_y) {
  const int n = w.n;
  BlockSums acc;
  __m256d x, y;
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    weigh4<kIdentity>(w, i, x, y);
    if (kSums) acc.x0 = add_on_fma(x, acc.x0), acc.y0 = add_on_fma(y, acc.y0);
    weigh4<kIdentity>(w, i + 4, x, y);
    if (kSums) acc.x1 = add_on_fma(x, acc.x1), acc.y1 = add_on_fma(y, acc.y1);
  }
  if (i + 4 <= n) {
    weigh4<kIdentity>(w, i, x, y);
    if (kSums) acc.x0 = add_on_fma(x, acc.x0), acc.y0 = add_on_fma(y, acc.y0);
    i += 4;
  }
  if (kSums) {
    sum_x = horizontal_sum(_mm256_add_pd(acc.x0, acc.x1));
    sum_y = horizontal_sum(_mm256_add_pd(acc.y0, acc.y1));
  }
  for (; i < n; ++i) {
    weigh1<kIdentity>(w, i);
    if (kSums) sum_x += w.out[i], sum_y += w.out[n + i];
  }
}

// v_i -= mx on [0, n), v_{n+i} -= my, in double, rounded once.
void subtract_means(int n, double mx, double my, float* v) {
  const __m256d vmx = _mm256_set1_pd(mx), vmy = _mm256_set1_pd(my);
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    _mm_storeu_ps(v + i, _mm256_cvtpd_ps(sub_on_fma(load4_as_double(v + i), vmx)));
    _mm_storeu_ps(v + n + i, _mm256_cvtpd_ps(sub_on_fma(load4_as_double(v + n + i), vmy)));
  }
  for (; i < n; ++i) {
    v[i] = static_cast<float>(v[i] - mx);
    v[n + i] = static_cast<float>(v[n + i] - my);
  }
}

// out = inv_sigma2 (I - T) W (I - T) in (kernels/noise_weight.cpp; paper eq. 6, section 3.2).
// The plan's containers are only read through data()/empty(), trivially inlined accessors.
void noise_weight_avx2(const kernels::NoiseWeightPlan& plan, const float* in, float* out) {
  const int n = plan.n_active;
  if (n <= 0) return;
  const bool identity = plan.wxx.empty();
  Weighting w{n,
              plan.inv_sigma2,
              0.0,
              0.0,
              identity ? nullptr : plan.wxx.data(),
              identity ? nullptr : plan.wxy.data(),
              identity ? nullptr : plan.wyy.data(),
              in,
              out};
  double sum_x = 0.0, sum_y = 0.0;
  if (!plan.remove_tip_tilt) {
    (identity ? weigh<true, false> : weigh<false, false>)(w, sum_x, sum_y);
    return;
  }
  block_sums(in, n, sum_x, sum_y);
  w.mx = sum_x / n;
  w.my = sum_y / n;
  (identity ? weigh<true, true> : weigh<false, true>)(w, sum_x, sum_y);
  // The second (I - T): W does not preserve zero-mean blocks.
  subtract_means(n, sum_x / n, sum_y / n, out);
}
}  // namespace

void register_noise_weight(KernelTable<float>& table) { table.noise_weight = noise_weight_avx2; }

}  // namespace fewha::variant_avx2
