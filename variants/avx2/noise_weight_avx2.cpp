// Noise weighting C^-1 of the `avx2` variant (one thread, AVX2 + FMA): the meaning of
// kernels/noise_weight.hpp, in double lanes like the reference, rounded to float once per pass.
// Compiled with -mavx2 -mfma and reached only through the registry after the CPU check
// (variants/README.md): raw pointers only, no standard-library calls that could leave
// out-of-line copies behind.
#include <immintrin.h>

#include "kernels/noise_weight.hpp"
#include "variants/avx2/avx2_double_lanes.hpp"
#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {
namespace {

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

void register_noise_weight(KernelTable<float>& table) { table.noise_weight = noise_weight_avx2; }

}  // namespace fewha::variant_avx2
