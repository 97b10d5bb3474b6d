// PCG vector operations and noise weighting C^-1 of the `avx2` variant (one thread, AVX2 + FMA).
// Same meaning as kernels/vector_ops.hpp and kernels/noise_weight.hpp. Compiled with -mavx2 -mfma
// and reached only through the registry after the CPU check (variants/README.md): raw pointers
// only, no standard-library calls that could leave out-of-line copies behind.
//
// Rounding against the reference: dot accumulates exact float products in double lanes (fixed
// order, so bitwise reproducible); axpy and xpay use one fused multiply-add (a single rounding
// where the reference rounds twice, so results may differ from it by an ulp of the terms);
// pointwise_mult and copy are bitwise identical to it. noise_weight works in double lanes like
// the reference and rounds to float once per pass.
#include <immintrin.h>

#include <cstddef>

#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {
namespace {

// Sum of the four lanes, in a fixed order: (l0 + l2) + (l1 + l3).
inline double horizontal_sum(__m256d v) {
  const __m128d pair = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
  return _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)));
}

// Four floats widened to double.
inline __m256d load4_as_double(const float* p) { return _mm256_cvtps_pd(_mm_loadu_ps(p)); }

// x^T y. A float product is exact in double (24 + 24 significant bits < 53), so each FMA into a
// double lane rounds only the running sum, like the reference; four independent accumulators
// (16 elements per step) hide the FMA latency.
double dot_avx2(std::size_t n, const float* x, const float* y) {
  __m256d acc0 = _mm256_setzero_pd(), acc1 = _mm256_setzero_pd();
  __m256d acc2 = _mm256_setzero_pd(), acc3 = _mm256_setzero_pd();
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    acc0 = _mm256_fmadd_pd(load4_as_double(x + i), load4_as_double(y + i), acc0);
    acc1 = _mm256_fmadd_pd(load4_as_double(x + i + 4), load4_as_double(y + i + 4), acc1);
    acc2 = _mm256_fmadd_pd(load4_as_double(x + i + 8), load4_as_double(y + i + 8), acc2);
    acc3 = _mm256_fmadd_pd(load4_as_double(x + i + 12), load4_as_double(y + i + 12), acc3);
  }
  for (; i + 4 <= n; i += 4)
    acc0 = _mm256_fmadd_pd(load4_as_double(x + i), load4_as_double(y + i), acc0);
  double sum = horizontal_sum(_mm256_add_pd(_mm256_add_pd(acc0, acc1), _mm256_add_pd(acc2, acc3)));
  for (; i < n; ++i) sum += static_cast<double>(x[i]) * static_cast<double>(y[i]);
  return sum;
}

// y += a x, one rounding per element (FMA).
void axpy_avx2(std::size_t n, float a, const float* x, float* y) {
  const __m256 va = _mm256_set1_ps(a);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(y + i, _mm256_fmadd_ps(va, _mm256_loadu_ps(x + i), _mm256_loadu_ps(y + i)));
  for (; i < n; ++i) y[i] = __builtin_fmaf(a, x[i], y[i]);
}

// y = x + a y, one rounding per element (FMA).
void xpay_avx2(std::size_t n, const float* x, float a, float* y) {
  const __m256 va = _mm256_set1_ps(a);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(y + i, _mm256_fmadd_ps(va, _mm256_loadu_ps(y + i), _mm256_loadu_ps(x + i)));
  for (; i < n; ++i) y[i] = __builtin_fmaf(a, y[i], x[i]);
}

// y = d .* x (a float product is correctly rounded either way: identical to the reference).
void pointwise_mult_avx2(std::size_t n, const float* d, const float* x, float* y) {
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(y + i, _mm256_mul_ps(_mm256_loadu_ps(d + i), _mm256_loadu_ps(x + i)));
  for (; i < n; ++i) y[i] = d[i] * x[i];
}

// y = x. Four vectors per step; x and y must not overlap (as for the reference).
void copy_avx2(std::size_t n, const float* x, float* y) {
  std::size_t i = 0;
  for (; i + 32 <= n; i += 32) {
    const __m256 v0 = _mm256_loadu_ps(x + i), v1 = _mm256_loadu_ps(x + i + 8);
    const __m256 v2 = _mm256_loadu_ps(x + i + 16), v3 = _mm256_loadu_ps(x + i + 24);
    _mm256_storeu_ps(y + i, v0);
    _mm256_storeu_ps(y + i + 8, v1);
    _mm256_storeu_ps(y + i + 16, v2);
    _mm256_storeu_ps(y + i + 24, v3);
  }
  for (; i + 8 <= n; i += 8) _mm256_storeu_ps(y + i, _mm256_loadu_ps(x + i));
  for (; i < n; ++i) y[i] = x[i];
}

// Sum of v[0, n) in double (fixed order).
double block_sum(const float* v, int n) {
  __m256d acc0 = _mm256_setzero_pd(), acc1 = _mm256_setzero_pd();
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    acc0 = _mm256_add_pd(acc0, load4_as_double(v + i));
    acc1 = _mm256_add_pd(acc1, load4_as_double(v + i + 4));
  }
  for (; i + 4 <= n; i += 4) acc0 = _mm256_add_pd(acc0, load4_as_double(v + i));
  double sum = horizontal_sum(_mm256_add_pd(acc0, acc1));
  for (; i < n; ++i) sum += v[i];
  return sum;
}

// The kernel on raw arrays (wxx == nullptr: identity blocks, an NGS). Per subaperture i, in double:
//   x = in_i - mx, y = in_{n+i} - my, out_i = s (wxx x + wxy y), out_{n+i} = s (wxy x + wyy y),
// four subapertures per step. Entry i of both blocks is read before it is written: in == out works.
void weight_blocks(int n, double s, const double* wxx, const double* wxy, const double* wyy,
                   double mx, double my, const float* in, float* out) {
  const __m256d vs = _mm256_set1_pd(s), vmx = _mm256_set1_pd(mx), vmy = _mm256_set1_pd(my);
  int i = 0;
  if (wxx == nullptr) {
    for (; i + 4 <= n; i += 4) {
      const __m256d x = _mm256_sub_pd(load4_as_double(in + i), vmx);
      const __m256d y = _mm256_sub_pd(load4_as_double(in + n + i), vmy);
      _mm_storeu_ps(out + i, _mm256_cvtpd_ps(_mm256_mul_pd(vs, x)));
      _mm_storeu_ps(out + n + i, _mm256_cvtpd_ps(_mm256_mul_pd(vs, y)));
    }
    for (; i < n; ++i) {
      const double x = in[i] - mx, y = in[n + i] - my;
      out[i] = static_cast<float>(s * x);
      out[n + i] = static_cast<float>(s * y);
    }
    return;
  }
  for (; i + 4 <= n; i += 4) {
    const __m256d x = _mm256_sub_pd(load4_as_double(in + i), vmx);
    const __m256d y = _mm256_sub_pd(load4_as_double(in + n + i), vmy);
    const __m256d cxx = _mm256_loadu_pd(wxx + i), cxy = _mm256_loadu_pd(wxy + i);
    const __m256d cyy = _mm256_loadu_pd(wyy + i);
    const __m256d wx = _mm256_fmadd_pd(cxx, x, _mm256_mul_pd(cxy, y));
    const __m256d wy = _mm256_fmadd_pd(cxy, x, _mm256_mul_pd(cyy, y));
    _mm_storeu_ps(out + i, _mm256_cvtpd_ps(_mm256_mul_pd(vs, wx)));
    _mm_storeu_ps(out + n + i, _mm256_cvtpd_ps(_mm256_mul_pd(vs, wy)));
  }
  for (; i < n; ++i) {
    const double x = in[i] - mx, y = in[n + i] - my;
    out[i] = static_cast<float>(s * (wxx[i] * x + wxy[i] * y));
    out[n + i] = static_cast<float>(s * (wxy[i] * x + wyy[i] * y));
  }
}

// v_i -= m over one block, in double, rounded once.
void subtract_mean(int n, double m, float* v) {
  const __m256d vm = _mm256_set1_pd(m);
  int i = 0;
  for (; i + 4 <= n; i += 4)
    _mm_storeu_ps(v + i, _mm256_cvtpd_ps(_mm256_sub_pd(load4_as_double(v + i), vm)));
  for (; i < n; ++i) v[i] = static_cast<float>(v[i] - m);
}

// out = inv_sigma2 (I - T) W (I - T) in (kernels/noise_weight.cpp; paper eq. 6, section 3.2).
// The plan's containers are only read through data()/empty(), trivially inlined accessors.
void noise_weight_avx2(const kernels::NoiseWeightPlan& plan, const float* in, float* out) {
  const int n = plan.n_active;
  if (n <= 0) return;
  const bool identity = plan.wxx.empty();
  const double* wxx = identity ? nullptr : plan.wxx.data();
  const double* wxy = identity ? nullptr : plan.wxy.data();
  const double* wyy = identity ? nullptr : plan.wyy.data();
  double mx = 0.0, my = 0.0;
  if (plan.remove_tip_tilt) {
    mx = block_sum(in, n) / n;
    my = block_sum(in + n, n) / n;
  }
  weight_blocks(n, plan.inv_sigma2, wxx, wxy, wyy, mx, my, in, out);
  if (!plan.remove_tip_tilt) return;
  // The second (I - T): W does not preserve zero-mean blocks.
  subtract_mean(n, block_sum(out, n) / n, out);
  subtract_mean(n, block_sum(out + n, n) / n, out + n);
}

}  // namespace

void register_vector_ops(KernelTable<float>& table) {
  table.dot = dot_avx2;
  table.axpy = axpy_avx2;
  table.xpay = xpay_avx2;
  table.pointwise_mult = pointwise_mult_avx2;
  table.copy = copy_avx2;
  table.noise_weight = noise_weight_avx2;
}

}  // namespace fewha::variant_avx2
