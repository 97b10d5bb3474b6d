// PCG vector operations of the `avx2` variant (one thread, AVX2 + FMA). Same meaning as
// kernels/vector_ops.hpp. Compiled with -mavx2 -mfma and reached only through the registry after
// the CPU check (variants/README.md): raw pointers only, no standard-library calls that could
// leave out-of-line copies behind.
//
// Rounding against the reference: dot accumulates exact float products in double lanes (fixed
// order, so bitwise reproducible); axpy and xpay use one fused multiply-add (a single rounding
// where the reference rounds twice, so results may differ from it by an ulp of the terms);
// pointwise_mult and copy are bitwise identical to it; block_dots and axpys give the bits of dot
// and axpy.
#include <immintrin.h>

#include <cstddef>

#include "variants/avx2/avx2_double_lanes.hpp"
#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {
namespace {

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

// The dots of x against y[0..G) over [0, n) (y[g] read from `offset` on), each with exactly
// dot_avx2's accumulators and order (so bitwise its value), x widened once for all G: the
// conversions, not the FMAs, bound dot_avx2. G <= 3 keeps the 4 G accumulators in registers.
template <int G>
void shared_x_dots(std::size_t n, const float* x, const float* const* y, std::size_t offset,
                   double* out, std::size_t stride) {
  const float* yg[G];
  __m256d acc[G][4];
  for (int g = 0; g < G; ++g) {
    yg[g] = y[g] + offset;
    for (int c = 0; c < 4; ++c) acc[g][c] = _mm256_setzero_pd();
  }
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16)
    for (int c = 0; c < 4; ++c) {
      const __m256d xc = load4_as_double(x + i + 4 * c);
      for (int g = 0; g < G; ++g)
        acc[g][c] = _mm256_fmadd_pd(xc, load4_as_double(yg[g] + i + 4 * c), acc[g][c]);
    }
  for (; i + 4 <= n; i += 4) {
    const __m256d xc = load4_as_double(x + i);
    for (int g = 0; g < G; ++g)
      acc[g][0] = _mm256_fmadd_pd(xc, load4_as_double(yg[g] + i), acc[g][0]);
  }
  for (int g = 0; g < G; ++g) {
    double sum = horizontal_sum(_mm256_add_pd(_mm256_add_pd(acc[g][0], acc[g][1]),
                                              _mm256_add_pd(acc[g][2], acc[g][3])));
    for (std::size_t j = i; j < n; ++j)
      sum += static_cast<double>(x[j]) * static_cast<double>(yg[g][j]);
    out[g * stride] = sum;
  }
}

// x^T x with dot_avx2's accumulators and order (so bitwise its value), x widened once.
double self_dot(std::size_t n, const float* x) {
  __m256d acc0 = _mm256_setzero_pd(), acc1 = _mm256_setzero_pd();
  __m256d acc2 = _mm256_setzero_pd(), acc3 = _mm256_setzero_pd();
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m256d x0 = load4_as_double(x + i), x1 = load4_as_double(x + i + 4);
    const __m256d x2 = load4_as_double(x + i + 8), x3 = load4_as_double(x + i + 12);
    acc0 = _mm256_fmadd_pd(x0, x0, acc0);
    acc1 = _mm256_fmadd_pd(x1, x1, acc1);
    acc2 = _mm256_fmadd_pd(x2, x2, acc2);
    acc3 = _mm256_fmadd_pd(x3, x3, acc3);
  }
  for (; i + 4 <= n; i += 4) {
    const __m256d xi = load4_as_double(x + i);
    acc0 = _mm256_fmadd_pd(xi, xi, acc0);
  }
  double sum = horizontal_sum(_mm256_add_pd(_mm256_add_pd(acc0, acc1), _mm256_add_pd(acc2, acc3)));
  for (; i < n; ++i) sum += static_cast<double>(x[i]) * static_cast<double>(x[i]);
  return sum;
}

// Block-wise dots (kernels/kernel_table.hpp): per block, the y in groups of up to three; x^T x
// (the residual norms) widens x once instead of twice.
void block_dots_avx2(std::size_t begin, std::size_t end, std::size_t block, const float* x,
                     int count, const float* const* y, double* out, std::size_t stride) {
  for (std::size_t i = begin, b = 0; i < end; i += block, ++b) {
    const std::size_t len = end - i < block ? end - i : block;
    if (count == 1 && y[0] == x) {
      out[b] = self_dot(len, x + i);
      continue;
    }
    int d = 0;
    for (; d + 3 <= count; d += 3)
      shared_x_dots<3>(len, x + i, y + d, i, out + d * stride + b, stride);
    if (count - d == 2)
      shared_x_dots<2>(len, x + i, y + d, i, out + d * stride + b, stride);
    else if (count - d == 1)
      shared_x_dots<1>(len, x + i, y + d, i, out + d * stride + b, stride);
  }
}

// y += a x, one rounding per element (FMA).
void axpy_avx2(std::size_t n, float a, const float* x, float* y) {
  const __m256 va = _mm256_set1_ps(a);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(y + i, _mm256_fmadd_ps(va, _mm256_loadu_ps(x + i), _mm256_loadu_ps(y + i)));
  for (; i < n; ++i) y[i] = __builtin_fmaf(a, x[i], y[i]);
}

// y += a[g] x[g] for g < G in turn on [begin, end), y loaded and stored once: each element gets
// axpy_avx2's G fused multiply-adds in the same order (bitwise G axpy calls).
template <int G>
void axpy_group(std::size_t begin, std::size_t end, const float* a, const float* const* x,
                float* y) {
  __m256 va[G];
  const float* xg[G];
  float ag[G];
  for (int g = 0; g < G; ++g) {
    ag[g] = a[g];
    va[g] = _mm256_set1_ps(a[g]);
    xg[g] = x[g];
  }
  std::size_t i = begin;
  for (; i + 8 <= end; i += 8) {
    __m256 v = _mm256_loadu_ps(y + i);
    for (int g = 0; g < G; ++g) v = _mm256_fmadd_ps(va[g], _mm256_loadu_ps(xg[g] + i), v);
    _mm256_storeu_ps(y + i, v);
  }
  for (; i < end; ++i) {
    float v = y[i];
    for (int g = 0; g < G; ++g) v = __builtin_fmaf(ag[g], xg[g][i], v);
    y[i] = v;
  }
}

// count axpys in one pass per group of up to four (kernels/kernel_table.hpp).
void axpys_avx2(std::size_t begin, std::size_t end, int count, const float* a,
                const float* const* x, float* y) {
  int j = 0;
  for (; j + 4 <= count; j += 4) axpy_group<4>(begin, end, a + j, x + j, y);
  switch (count - j) {
    case 3: axpy_group<3>(begin, end, a + j, x + j, y); break;
    case 2: axpy_group<2>(begin, end, a + j, x + j, y); break;
    case 1: axpy_group<1>(begin, end, a + j, x + j, y); break;
    default: break;
  }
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

}  // namespace

void register_vector_ops(KernelTable<float>& table) {
  table.dot = dot_avx2;
  table.block_dots = block_dots_avx2;
  table.axpy = axpy_avx2;
  table.axpys = axpys_avx2;
  table.xpay = xpay_avx2;
  table.pointwise_mult = pointwise_mult_avx2;
  table.copy = copy_avx2;
}

}  // namespace fewha::variant_avx2
