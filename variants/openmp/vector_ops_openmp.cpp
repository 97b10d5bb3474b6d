// PCG vector operations and noise weighting C^-1 of the `openmp` variant: OpenMP threads over
// plain loops. Same meaning as kernels/vector_ops.hpp and kernels/noise_weight.hpp.
//
// Reproducibility: every sum (dot, the tip-tilt means) is split into blocks fixed by the length
// alone, never by the thread count; the threads fill one partial sum per block and the partials
// are added in block order. The result is therefore bitwise the same for every thread count and
// every run; it differs from the serial reference only by the summation order. The elementwise
// operations do the reference's arithmetic and are bitwise identical to it.
// Below kMinParallel elements the loops run on the calling thread (fork/join would cost more).
#include <algorithm>
#include <cstddef>

#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {
namespace {

constexpr std::size_t kMinParallel = 4096;  // elements; below this no threads are started
constexpr std::size_t kSumBlock = 1024;     // elements per partial sum (ideally)
constexpr std::size_t kMaxBlocks = 256;     // partial sums live on the stack

// [begin, end) of each block of a length-n sum; depends on n only.
struct Partition {
  std::size_t n, blocks, length;
  explicit Partition(std::size_t n_) : n(n_) {
    blocks = std::min(kMaxBlocks, std::max<std::size_t>(1, (n + kSumBlock - 1) / kSumBlock));
    length = (n + blocks - 1) / blocks;
  }
  std::size_t begin(std::size_t b) const { return std::min(n, b * length); }
  std::size_t end(std::size_t b) const { return std::min(n, (b + 1) * length); }
};

// Partial sums added in block order (the fixed combination that makes the result reproducible).
double ordered_sum(const double* partial, std::size_t blocks) {
  double sum = 0.0;
  for (std::size_t b = 0; b < blocks; ++b) sum += partial[b];
  return sum;
}

// x^T y over [begin, end) in double, four interleaved accumulators (lets the compiler use both
// lanes of an SSE2 register and breaks the add latency chain; still a fixed order).
double dot_range(const float* x, const float* y, std::size_t begin, std::size_t end) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  std::size_t i = begin;
  for (; i + 4 <= end; i += 4) {
    s0 += static_cast<double>(x[i]) * y[i];
    s1 += static_cast<double>(x[i + 1]) * y[i + 1];
    s2 += static_cast<double>(x[i + 2]) * y[i + 2];
    s3 += static_cast<double>(x[i + 3]) * y[i + 3];
  }
  for (; i < end; ++i) s0 += static_cast<double>(x[i]) * y[i];
  return (s0 + s1) + (s2 + s3);
}

double dot_openmp(std::size_t n, const float* x, const float* y) {
  const Partition part(n);
  double partial[kMaxBlocks];
  const long blocks = static_cast<long>(part.blocks);
#pragma omp parallel for schedule(static) if (n >= kMinParallel)
  for (long b = 0; b < blocks; ++b) partial[b] = dot_range(x, y, part.begin(b), part.end(b));
  return ordered_sum(partial, part.blocks);
}

void axpy_openmp(std::size_t n, float a, const float* x, float* y) {
  const long len = static_cast<long>(n);
#pragma omp parallel for schedule(static) if (n >= kMinParallel)
  for (long i = 0; i < len; ++i) y[i] += a * x[i];
}

void xpay_openmp(std::size_t n, const float* x, float a, float* y) {
  const long len = static_cast<long>(n);
#pragma omp parallel for schedule(static) if (n >= kMinParallel)
  for (long i = 0; i < len; ++i) y[i] = x[i] + a * y[i];
}

void pointwise_mult_openmp(std::size_t n, const float* d, const float* x, float* y) {
  const long len = static_cast<long>(n);
#pragma omp parallel for schedule(static) if (n >= kMinParallel)
  for (long i = 0; i < len; ++i) y[i] = d[i] * x[i];
}

void copy_openmp(std::size_t n, const float* x, float* y) {
  const long len = static_cast<long>(n);
#pragma omp parallel for schedule(static) if (n >= kMinParallel)
  for (long i = 0; i < len; ++i) y[i] = x[i];
}

// out = inv_sigma2 (I - T) W (I - T) in (kernels/noise_weight.cpp; paper eq. 6, section 3.2),
// in double per subaperture like the reference, in one parallel region over blocks of
// subapertures. Passes: the means of `in` (tip-tilt only); W applied with the sums of the rounded
// output accumulated on the way; the means subtracted. Each pass touches entry i of both blocks
// only at index i, so in == out is safe. After each pass's barrier every thread adds the (at most
// kMaxBlocks) partial sums itself, in block order: no extra `single` barrier, same value in every
// thread. The two passes use separate partial arrays, so a thread still reading the first set
// never races with one already writing the second.
void noise_weight_openmp(const kernels::NoiseWeightPlan& plan, const float* in, float* out) {
  const int n = plan.n_active;
  if (n <= 0) return;
  const double s = plan.inv_sigma2;
  const bool identity = plan.wxx.empty();
  const double* wxx = plan.wxx.data();
  const double* wxy = plan.wxy.data();
  const double* wyy = plan.wyy.data();
  const bool tip_tilt = plan.remove_tip_tilt;
  const Partition part(static_cast<std::size_t>(n));
  const long blocks = static_cast<long>(part.blocks);
  double in_sum_x[kMaxBlocks], in_sum_y[kMaxBlocks];    // partial sums of in (first I - T)
  double out_sum_x[kMaxBlocks], out_sum_y[kMaxBlocks];  // partial sums of W (I - T) in

#pragma omp parallel if (2 * static_cast<std::size_t>(n) >= kMinParallel)
  {
    double mx = 0.0, my = 0.0;
    if (tip_tilt) {
#pragma omp for schedule(static)
      for (long b = 0; b < blocks; ++b) {
        double sx = 0.0, sy = 0.0;
        for (std::size_t i = part.begin(b); i < part.end(b); ++i) {
          sx += in[i];
          sy += in[n + i];
        }
        in_sum_x[b] = sx;
        in_sum_y[b] = sy;
      }
      mx = ordered_sum(in_sum_x, part.blocks) / n;
      my = ordered_sum(in_sum_y, part.blocks) / n;
    }
#pragma omp for schedule(static)
    for (long b = 0; b < blocks; ++b) {
      double sx = 0.0, sy = 0.0;
      for (std::size_t i = part.begin(b); i < part.end(b); ++i) {
        const double x = in[i] - mx, y = in[n + i] - my;
        const float ox = static_cast<float>(identity ? s * x : s * (wxx[i] * x + wxy[i] * y));
        const float oy = static_cast<float>(identity ? s * y : s * (wxy[i] * x + wyy[i] * y));
        out[i] = ox;
        out[n + i] = oy;
        sx += ox;
        sy += oy;
      }
      out_sum_x[b] = sx;
      out_sum_y[b] = sy;
    }
    if (tip_tilt) {
      // The second (I - T): W does not preserve zero-mean blocks.
      mx = ordered_sum(out_sum_x, part.blocks) / n;
      my = ordered_sum(out_sum_y, part.blocks) / n;
#pragma omp for schedule(static) nowait
      for (long b = 0; b < blocks; ++b)
        for (std::size_t i = part.begin(b); i < part.end(b); ++i) {
          out[i] = static_cast<float>(out[i] - mx);
          out[n + i] = static_cast<float>(out[n + i] - my);
        }
    }
  }
}

}  // namespace

void register_vector_ops(KernelTable<float>& table) {
  table.dot = dot_openmp;
  table.axpy = axpy_openmp;
  table.xpay = xpay_openmp;
  table.pointwise_mult = pointwise_mult_openmp;
  table.copy = copy_openmp;
  table.noise_weight = noise_weight_openmp;
}

}  // namespace fewha::variant_openmp
