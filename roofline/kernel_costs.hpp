// FLOP and compulsory-byte counts of every kernel at a given size, from the kernels' own loop
// bounds: the one model that the micro-benchmarks' counters, the performance gate and the
// roofline report share. Conventions: a fused multiply-add counts as 2 FLOPs; compulsory bytes
// are each input element read once and each output element written once (read-for-ownership
// and accumulate-into-output reads counted where the kernel reads its output: out += ...).
//
// Refinements (roofline/kernel_costs.cpp implements exactly these):
// - FLOPs are the arithmetic operations that the scalar reference (kernels/*.cpp) executes for
//   the given plan, as its source writes them: +, -, *, /, sqrt count 1 each, a negation folded
//   into an add or subtract counts 0, casts and comparisons count 0, loop-invariant products
//   (1 - g) are hoisted. Rows or samples that the reference skips (zero weights) are not
//   counted; the ones it computes with a zero weight are.
// - "Each input element once" means each distinct element the kernel touches for this plan
//   (a guide star's footprint reads part of a layer, the Shack-Hartmann operator reads the
//   corners of active subapertures only). Outputs the contract overwrites are written once; an
//   output the kernel accumulates into (P: out +=, P^T: in +=) is read and written.
// - Plan data that is O(side) or replaceable by a run table (1-D interpolation indices and
//   weights, active-subaperture lists, NGS member lists) is not counted; per-element
//   coefficients that are (the 2 x 2 LGS noise weights, the prior D) count 4 bytes each.
//   Scratch (the DWT's work array) is not compulsory traffic.
// - Forward and adjoint differ in bytes (P reads a footprint and accumulates into the pupil,
//   P^T the reverse), so each has its own function.
// - The composites count the serial path of core/tomography.cpp (what scalar, openmp and avx2
//   run); the hybrid variant adds per-thread accumulator fills and their reduction on top.
#pragma once

#include <cstddef>
#include <vector>

#include "core/system.hpp"
#include "kernels/bilinear.hpp"
#include "kernels/noise_weight.hpp"
#include "kernels/shack_hartmann.hpp"

namespace fewha {

struct KernelCost {
  double flops = 0;
  double bytes = 0;
  double intensity() const { return bytes > 0 ? flops / bytes : 0; }  // FLOP per byte
  KernelCost& operator+=(const KernelCost& o) {
    flops += o.flops;
    bytes += o.bytes;
    return *this;
  }
};
inline KernelCost operator+(KernelCost a, const KernelCost& b) { return a += b; }
inline KernelCost operator*(double k, KernelCost a) { return {k * a.flops, k * a.bytes}; }

// float32 element sizes are assumed throughout (the real-time path).
KernelCost dwt2_cost(int n, int levels);                       // forward or inverse
KernelCost bilinear_cost(const kernels::BilinearPlan& plan);   // P (out += P in)
KernelCost bilinear_adjoint_cost(const kernels::BilinearPlan& plan);  // P^T (in += P^T out)
KernelCost shack_hartmann_cost(const kernels::ShackHartmannPlan& plan);  // Gamma
KernelCost shack_hartmann_adjoint_cost(const kernels::ShackHartmannPlan& plan);  // Gamma^T
KernelCost ngs_bin_cost(const kernels::NgsBinningPlan& plan);  // binning B
KernelCost ngs_bin_adjoint_cost(const kernels::NgsBinningPlan& plan);  // B^T
KernelCost noise_weight_cost(const kernels::NoiseWeightPlan& plan);
KernelCost dot_cost(std::size_t n);  // x^T y of two vectors
// A multi-dot (KernelTable::block_dots) on n elements: `dots` dots of one x against y[d], x read
// once for all of them and each y[d] that is not x once (so x^T x reads one vector):
// 2 n dots FLOPs, 4 n (1 + other_vectors) bytes.
KernelCost multi_dot_cost(std::size_t n, int dots, int other_vectors);
KernelCost self_dot_cost(std::size_t n);  // x^T x: multi_dot_cost(n, 1, 0)
KernelCost axpy_cost(std::size_t n);
KernelCost xpay_cost(std::size_t n);
KernelCost pointwise_mult_cost(std::size_t n);
KernelCost copy_cost(std::size_t n);
KernelCost fill_cost(std::size_t n);  // y = value (the operators zero their buffers this way)

// The same FLOPs per row, for the static partitions of core/schedule.hpp (each sums to the
// kernel's flops above): P per output row, P^T per input row (each computed output row gives
// half of its FLOPs to each of the two input rows it reads), Gamma per subaperture row, Gamma^T
// per corner row (half of a subaperture's FLOPs to each of its two corner rows).
// A plan that is a unit shift on both axes (Interp1D::unit_shift: the ground layer seen from the
// pupil) counts 1 FLOP per sample there, the block add that the SIMD and threaded variants run
// instead of the reference's interpolation with weights 1 and 0: the partitions are balanced on
// the work the threads do.
std::vector<double> bilinear_row_flops(const kernels::BilinearPlan& plan);
std::vector<double> bilinear_adjoint_row_flops(const kernels::BilinearPlan& plan);
std::vector<double> shack_hartmann_row_flops(const kernels::ShackHartmannPlan& plan);
std::vector<double> shack_hartmann_adjoint_row_flops(const kernels::ShackHartmannPlan& plan);
// One row of a DWT level pass at level m (a row pair for the analysis column pass): 12 m FLOPs
// per row of every pass (24 m per analysis row pair), 24 m^2 per level.
double dwt_pass_row_flops(int m, bool analysis_columns);

// Composite operators (sums of the kernels they call, as core/tomography.cpp calls them).
KernelCost apply_M_cost(const System& sys);
KernelCost rhs_cost(const System& sys);
KernelCost dm_slopes_cost(const System& sys);  // Gamma sum_m P_{g,m} a_m, all WFSs
KernelCost fit_dms_cost(const System& sys);    // F f, all DMs
// One frame of Algorithm 1 with `iterations` PCG iterations and `stored` directions.
KernelCost frame_cost(const System& sys, int iterations, int stored, bool closed_loop);

}  // namespace fewha
