// PCG vector operations of the `openmp` variant: OpenMP threads over plain loops. Same meaning as
// kernels/vector_ops.hpp.
//
// Reproducibility: the dot product is a fixed-block sum (fixed_block_sums.hpp: blocks fixed by
// the length alone, partials added in block order), so it is bitwise the same for every thread
// count and every run; it differs from the serial reference only by the summation order. The elementwise
// operations do the reference's arithmetic and are bitwise identical to it.
//
// Small sizes run on the calling thread without entering OpenMP at all: on the 2-vCPU development
// node an empty parallel region costs ~3 us with 2 threads, and even `parallel if(false)` ~1.2 us,
// against ~2 us for a whole axpy of the 24576 MAORY unknowns. The thresholds are the break-even
// points measured there (under load from other jobs): dot with 2 threads wins from ~16k elements;
// the streaming operations (~1 ns per 8 floats from L2, memory bound) were no faster with 2 threads
// than with 1 up to 400k elements. So at MAORY sizes this variant's vector operations and noise
// weighting (noise_weight_openmp.cpp) run single-threaded on such a node, by measurement, not by
// omission.
#include <algorithm>
#include <cstddef>

#include "variants/openmp/fixed_block_sums.hpp"
#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {
namespace {

constexpr std::size_t kMinParallelStream = 1 << 18;  // axpy, xpay, pointwise_mult, copy

// body(i) for i in [0, n): statically partitioned over the threads from kMinParallelStream on.
template <class Body>
void for_each_element(std::size_t n, Body body) {
  const long len = static_cast<long>(n);
  if (n < kMinParallelStream || omp_in_parallel()) {  // inside a region: no nested team
    for (long i = 0; i < len; ++i) body(i);
    return;
  }
#pragma omp parallel for schedule(static)
  for (long i = 0; i < len; ++i) body(i);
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

// The same blocks and the same combination on either path, so the size threshold does not change
// a single bit either.
double dot_openmp(std::size_t n, const float* x, const float* y) {
  const Partition part(n);
  double partial[kMaxBlocks];
  const long blocks = static_cast<long>(part.blocks);
  if (n < kMinParallelSum || omp_in_parallel()) {
    for (long b = 0; b < blocks; ++b) partial[b] = dot_range(x, y, part.begin(b), part.end(b));
  } else {
#pragma omp parallel for schedule(static)
    for (long b = 0; b < blocks; ++b) partial[b] = dot_range(x, y, part.begin(b), part.end(b));
  }
  return ordered_sum(partial, part.blocks);
}

// The dots of x against y[0..G) over one length-n run (y[g] read from `offset` on), each with
// dot_openmp's blocks, accumulators and combination (so bitwise its value), x[i] widened once
// for all G. Always on the calling thread: the team's blocks are far below kMinParallelSum.
template <int G>
void shared_x_dots(std::size_t n, const float* x, const float* const* y, std::size_t offset,
                   double* out, std::size_t stride) {
  const Partition part(n);
  double partial[G][kMaxBlocks];
  const float* yg[G];
  for (int g = 0; g < G; ++g) yg[g] = y[g] + offset;
  for (std::size_t b = 0; b < part.blocks; ++b) {
    double s[G][4] = {};
    std::size_t i = part.begin(b);
    const std::size_t end = part.end(b);
    for (; i + 4 <= end; i += 4)
      for (int l = 0; l < 4; ++l) {
        const double xl = x[i + l];
        for (int g = 0; g < G; ++g) s[g][l] += xl * yg[g][i + l];
      }
    for (; i < end; ++i) {
      const double xi = x[i];
      for (int g = 0; g < G; ++g) s[g][0] += xi * yg[g][i];
    }
    for (int g = 0; g < G; ++g) partial[g][b] = (s[g][0] + s[g][1]) + (s[g][2] + s[g][3]);
  }
  for (int g = 0; g < G; ++g) out[g * stride] = ordered_sum(partial[g], part.blocks);
}

// Block-wise dots (kernels/kernel_table.hpp): per block, the y in pairs, an odd one alone.
void block_dots_openmp(std::size_t begin, std::size_t end, std::size_t block, const float* x,
                       int count, const float* const* y, double* out, std::size_t stride) {
  for (std::size_t i = begin, b = 0; i < end; i += block, ++b) {
    const std::size_t len = std::min(block, end - i);
    int d = 0;
    for (; d + 2 <= count; d += 2)
      shared_x_dots<2>(len, x + i, y + d, i, out + d * stride + b, stride);
    if (d < count) shared_x_dots<1>(len, x + i, y + d, i, out + d * stride + b, stride);
  }
}

void axpy_openmp(std::size_t n, float a, const float* x, float* y) {
  for_each_element(n, [=](long i) { y[i] += a * x[i]; });
}

// y += a[j] x[j] for j < count in turn: one axpy_openmp per vector, bitwise the same sums. One
// pass over y with the vectors in an inner loop did not vectorise in this baseline-ISA build and
// ran 5 % more instructions per MAORY frame (the perf gate's count) than these calls.
void axpys_openmp(std::size_t begin, std::size_t end, int count, const float* a,
                  const float* const* x, float* y) {
  for (int j = 0; j < count; ++j) axpy_openmp(end - begin, a[j], x[j] + begin, y + begin);
}

void xpay_openmp(std::size_t n, const float* x, float a, float* y) {
  for_each_element(n, [=](long i) { y[i] = x[i] + a * y[i]; });
}

void pointwise_mult_openmp(std::size_t n, const float* d, const float* x, float* y) {
  for_each_element(n, [=](long i) { y[i] = d[i] * x[i]; });
}

void copy_openmp(std::size_t n, const float* x, float* y) {
  for_each_element(n, [=](long i) { y[i] = x[i]; });
}

}  // namespace

void register_vector_ops(KernelTable<float>& table) {
  table.dot = dot_openmp;
  table.block_dots = block_dots_openmp;
  table.axpy = axpy_openmp;
  table.axpys = axpys_openmp;
  table.xpay = xpay_openmp;
  table.pointwise_mult = pointwise_mult_openmp;
  table.copy = copy_openmp;
}

}  // namespace fewha::variant_openmp
