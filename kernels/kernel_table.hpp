// One table of function pointers per implementation variant (scalar, openmp, avx2, hybrid).
// Every entry has the meaning of the reference declared in the kernel headers beside this file;
// tests/ run every available variant against the reference. The operator M and the solver
// (core/) call kernels only through a table, so a variant changes speed, never the mathematics.
//
// A variant is two choices: the kernels (the instruction set: plain C++ or AVX2 intrinsics) and
// the parallel strategy with which core/schedule.hpp hands their row ranges to threads.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "kernels/bilinear.hpp"
#include "kernels/dwt.hpp"
#include "kernels/noise_weight.hpp"
#include "kernels/shack_hartmann.hpp"
#include "kernels/vector_ops.hpp"

namespace fewha {

// How the operators and the solver spread their work over the OpenMP threads (core/schedule.hpp).
// All three run the same phases in one parallel region per solve with static partitions.
enum class ParallelStrategy {
  serial,  // one thread, whatever the thread count (scalar, avx2)
  local,   // every kernel call's rows split over all threads (openmp)
  global,  // the paper's decomposition: threads take whole WFSs and layers, split only to
           // balance the load (hybrid)
};
const char* to_string(ParallelStrategy s);

template <class T>
struct KernelTable {
  const char* name = "";
  ParallelStrategy strategy = ParallelStrategy::serial;
  void (*dwt2_forward)(int n, int levels, const T* in, T* out, T* work) = nullptr;
  void (*dwt2_inverse)(int n, int levels, const T* in, T* out, T* work) = nullptr;
  void (*bilinear_apply_add)(const kernels::BilinearPlan&, const T* in, T* out) = nullptr;
  void (*bilinear_adjoint_add)(const kernels::BilinearPlan&, const T* out, T* in) = nullptr;
  void (*shack_hartmann)(const kernels::ShackHartmannPlan&, const T* phase, T* slopes) = nullptr;
  void (*shack_hartmann_adjoint)(const kernels::ShackHartmannPlan&, const T* slopes,
                                 T* phase) = nullptr;
  void (*ngs_bin)(const kernels::NgsBinningPlan&, const T* fine, T* coarse) = nullptr;
  void (*ngs_bin_adjoint)(const kernels::NgsBinningPlan&, const T* coarse, T* fine) = nullptr;
  void (*noise_weight)(const kernels::NoiseWeightPlan&, const T* in, T* out) = nullptr;
  double (*dot)(std::size_t n, const T* x, const T* y) = nullptr;
  void (*axpy)(std::size_t n, T a, const T* x, T* y) = nullptr;
  void (*xpay)(std::size_t n, const T* x, T a, T* y) = nullptr;
  void (*pointwise_mult)(std::size_t n, const T* d, const T* x, T* y) = nullptr;
  void (*copy)(std::size_t n, const T* x, T* y) = nullptr;
  // Block-wise dots of one vector against several (the team's dot partials, core/execution.hpp):
  // for each block [i, i + len) of `block` elements of [begin, end) (the last may be shorter),
  // b-th from begin, and d < count, out[d * stride + b] = dot(len, x + i, y[d] + i), bitwise.
  // One call for many blocks and dots, so a kernel can widen x once for all y.
  void (*block_dots)(std::size_t begin, std::size_t end, std::size_t block, const T* x,
                     int count, const T* const* y, double* out, std::size_t stride) = nullptr;
  // y += a[j] x[j] for j = 0, 1, .., count - 1 in turn, on [begin, end) of whole vectors: the
  // count axpy calls on those elements, bitwise, in one pass over y.
  void (*axpys)(std::size_t begin, std::size_t end, int count, const T* a, const T* const* x,
                T* y) = nullptr;

  // Row ranges ("tiles") of the kernels above: the pieces that core/schedule.hpp hands to the
  // threads. A tile writes only the rows it names, so tiles of one call may run concurrently,
  // and each output element is computed as in the whole kernel (the result does not depend on
  // the split). The whole kernels above are their tiles over all rows.
  // One DWT level pass on an m x m block (kernels/dwt.hpp); `line` holds dwt_line_size(m).
  void (*dwt_analyse_rows)(int m, const T* src, int src_stride, T* dst, int r0, int r1,
                           T* line) = nullptr;  // rows [r0, r1) of src -> dst (stride m)
  void (*dwt_analyse_columns)(int m, const T* src, T* dst, int dst_stride, int i0,
                              int i1) = nullptr;  // output row pairs (i, m/2 + i), i in [i0, i1)
  // The level's coefficients: its approximation (rows and columns [0, m/2)) from `approx`, the
  // details from `details` (both the block's origin, stride src_stride; they may be the same).
  void (*dwt_synthesise_columns)(int m, const T* approx, const T* details, int src_stride, T* dst,
                                 int y0, int y1) = nullptr;  // output rows [y0, y1) of dst (stride m)
  void (*dwt_synthesise_rows)(int m, const T* src, T* dst, int dst_stride, int y0, int y1,
                              T* line) = nullptr;  // rows [y0, y1) of src (stride m) -> dst
  // P on output rows [i0, i1); P^T on input rows [r0, r1).
  void (*bilinear_apply_add_rows)(const kernels::BilinearPlan&, const T* in, T* out, int i0,
                                  int i1) = nullptr;
  void (*bilinear_adjoint_add_rows)(const kernels::BilinearPlan&, const T* out, T* in, int r0,
                                    int r1) = nullptr;
  // out = P in on output rows [i0, i1), overwritten: the first term of a sum over layers or
  // DMs, so the rows need no zero pass before it.
  void (*bilinear_apply_rows)(const kernels::BilinearPlan&, const T* in, T* out, int i0,
                              int i1) = nullptr;
  // in = P^T out on input rows [r0, r1), overwritten (rows and columns the plan does not reach
  // set to 0): the first WFS of the gather onto a layer, so the rows need no zero pass.
  void (*bilinear_adjoint_rows)(const kernels::BilinearPlan&, const T* out, T* in, int r0,
                                int r1) = nullptr;
  // Gamma on subaperture rows [r0, r1); Gamma^T on corner rows [r0, r1) (of n_sub + 1).
  void (*shack_hartmann_rows)(const kernels::ShackHartmannPlan&, const T* phase, T* slopes,
                              int r0, int r1) = nullptr;
  void (*shack_hartmann_adjoint_rows)(const kernels::ShackHartmannPlan&, const T* slopes,
                                      T* phase, int r0, int r1) = nullptr;
};

// The scalar reference (one thread, plain C++), in float and double.
template <class T>
const KernelTable<T>& reference_kernels();

}  // namespace fewha
