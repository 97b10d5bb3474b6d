// Noise weighting C^-1 of the `openmp` variant: OpenMP threads over plain loops, the meaning of
// kernels/noise_weight.hpp. The tip-tilt means are fixed-block sums (fixed_block_sums.hpp), so
// the result is bitwise the same for every thread count and every run; it differs from the
// serial reference only by the summation order of the means. Below kMinParallelSum slopes (every
// MAORY WFS) it runs on the calling thread: a parallel region costs more there than it saves
// (measured, variants/openmp/vector_ops_openmp.cpp).
#include <cstddef>

#include "kernels/noise_weight.hpp"
#include "variants/openmp/fixed_block_sums.hpp"
#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {
namespace {

// What the threads of one noise weighting share (the partial-sum arrays included).
struct NoiseWeightJob {
  int n;
  double s;
  const double *wxx, *wxy, *wyy;  // nullptr: identity blocks (an NGS)
  bool tip_tilt;
  Partition part;
  const float* in;
  float* out;
  double *in_sum_x, *in_sum_y;    // [part.blocks] partial sums of in (first I - T)
  double *out_sum_x, *out_sum_y;  // [part.blocks] partial sums of W (I - T) in
};

// Sum of v[begin, end) in double, four interleaved accumulators (fixed order, like dot_range).
double sum_range(const float* v, std::size_t begin, std::size_t end) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  std::size_t i = begin;
  for (; i + 4 <= end; i += 4) {
    s0 += v[i];
    s1 += v[i + 1];
    s2 += v[i + 2];
    s3 += v[i + 3];
  }
  for (; i < end; ++i) s0 += v[i];
  return (s0 + s1) + (s2 + s3);
}

// W (I - T) on subapertures [begin, end), in double per subaperture like the reference; plain
// loops without reductions, so the compiler vectorises them.
void weight_range(const NoiseWeightJob& job, double mx, double my, std::size_t begin,
                  std::size_t end) {
  const std::size_t n = static_cast<std::size_t>(job.n);
  const double s = job.s;
  const double *wxx = job.wxx, *wxy = job.wxy, *wyy = job.wyy;
  const float* in = job.in;
  float* out = job.out;
  if (wxx == nullptr) {
    for (std::size_t i = begin; i < end; ++i) {
      const double x = in[i] - mx, y = in[n + i] - my;
      out[i] = static_cast<float>(s * x);
      out[n + i] = static_cast<float>(s * y);
    }
    return;
  }
  for (std::size_t i = begin; i < end; ++i) {
    const double x = in[i] - mx, y = in[n + i] - my;
    out[i] = static_cast<float>(s * (wxx[i] * x + wxy[i] * y));
    out[n + i] = static_cast<float>(s * (wxy[i] * x + wyy[i] * y));
  }
}

// The passes of out = inv_sigma2 (I - T) W (I - T) in, each an `omp for` over the blocks of
// subapertures (orphaned: called inside a parallel region the threads share the blocks, called
// outside one it runs them all on the calling thread). Passes: the means of `in` (tip-tilt only);
// W applied, each block then summed while it is in cache; the means subtracted. Each pass touches
// entry i of both blocks only at index i, so in == out is safe. After each pass's barrier every
// thread adds the (at most kMaxBlocks) partials itself, in block order: no extra `single` barrier,
// the same value in every thread. The two passes use separate partial arrays, so a thread still
// reading the first set never races with one already writing the second.
// body(b) for every block: shared among the threads of the enclosing region (`omp for`, with its
// barrier), or all on the calling thread. A kernel called by one thread of a team (the weights
// phase of core/tomography.cpp hands whole WFSs to threads) must not meet an orphaned `omp for`,
// which would bind to that team.
template <class Body>
void for_each_block(bool shared, long blocks, Body body) {
  if (!shared) {
    for (long b = 0; b < blocks; ++b) body(b);
    return;
  }
#pragma omp for schedule(static)
  for (long b = 0; b < blocks; ++b) body(b);
}

void noise_weight_passes(NoiseWeightJob& job, bool shared) {
  const std::size_t n = static_cast<std::size_t>(job.n);
  const Partition& part = job.part;
  const long blocks = static_cast<long>(part.blocks);
  double mx = 0.0, my = 0.0;
  if (job.tip_tilt) {
    for_each_block(shared, blocks, [&](long b) {
      job.in_sum_x[b] = sum_range(job.in, part.begin(b), part.end(b));
      job.in_sum_y[b] = sum_range(job.in + n, part.begin(b), part.end(b));
    });
    mx = ordered_sum(job.in_sum_x, part.blocks) / job.n;
    my = ordered_sum(job.in_sum_y, part.blocks) / job.n;
  }
  for_each_block(shared, blocks, [&](long b) {
    weight_range(job, mx, my, part.begin(b), part.end(b));
    if (!job.tip_tilt) return;
    job.out_sum_x[b] = sum_range(job.out, part.begin(b), part.end(b));
    job.out_sum_y[b] = sum_range(job.out + n, part.begin(b), part.end(b));
  });
  if (!job.tip_tilt) return;
  // The second (I - T): W does not preserve zero-mean blocks.
  mx = ordered_sum(job.out_sum_x, part.blocks) / job.n;
  my = ordered_sum(job.out_sum_y, part.blocks) / job.n;
  float* out = job.out;
  for_each_block(shared, blocks, [&](long b) {
    for (std::size_t i = part.begin(b); i < part.end(b); ++i) {
      out[i] = static_cast<float>(out[i] - mx);
      out[n + i] = static_cast<float>(out[n + i] - my);
    }
  });
}

// kernels/noise_weight.cpp; paper eq. 6, section 3.2. Threads from kMinParallelSum slopes on.
void noise_weight_openmp(const kernels::NoiseWeightPlan& plan, const float* in, float* out) {
  const int n = plan.n_active;
  if (n <= 0) return;
  const bool identity = plan.wxx.empty();
  double in_sum_x[kMaxBlocks], in_sum_y[kMaxBlocks], out_sum_x[kMaxBlocks], out_sum_y[kMaxBlocks];
  NoiseWeightJob job{n,
                     plan.inv_sigma2,
                     identity ? nullptr : plan.wxx.data(),
                     identity ? nullptr : plan.wxy.data(),
                     identity ? nullptr : plan.wyy.data(),
                     plan.remove_tip_tilt,
                     Partition(static_cast<std::size_t>(n)),
                     in,
                     out,
                     in_sum_x,
                     in_sum_y,
                     out_sum_x,
                     out_sum_y};
  if (2 * static_cast<std::size_t>(n) < kMinParallelSum || omp_in_parallel()) {
    noise_weight_passes(job, false);
    return;
  }
#pragma omp parallel
  noise_weight_passes(job, true);
}
}  // namespace

void register_noise_weight(KernelTable<float>& table) { table.noise_weight = noise_weight_openmp; }

}  // namespace fewha::variant_openmp
