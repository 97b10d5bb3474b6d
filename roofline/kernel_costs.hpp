// FLOP and compulsory-byte counts of every kernel at a given size, from the kernels' own loop
// bounds: the one model that the micro-benchmarks' counters, the performance gate and the
// roofline report share. Conventions: a fused multiply-add counts as 2 FLOPs; compulsory bytes
// are each input element read once and each output element written once (read-for-ownership
// and accumulate-into-output reads counted where the kernel reads its output: out += ...).
#pragma once

#include <cstddef>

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
KernelCost bilinear_cost(const kernels::BilinearPlan& plan);   // P or P^T
KernelCost shack_hartmann_cost(const kernels::ShackHartmannPlan& plan);  // Gamma or Gamma^T
KernelCost ngs_bin_cost(const kernels::NgsBinningPlan& plan);  // binning or its adjoint
KernelCost noise_weight_cost(const kernels::NoiseWeightPlan& plan);
KernelCost dot_cost(std::size_t n);
KernelCost axpy_cost(std::size_t n);
KernelCost xpay_cost(std::size_t n);
KernelCost pointwise_mult_cost(std::size_t n);
KernelCost copy_cost(std::size_t n);

// Composite operators (sums of the kernels they call, as core/tomography.cpp calls them).
KernelCost apply_M_cost(const System& sys);
KernelCost rhs_cost(const System& sys);
// One frame of Algorithm 1 with `iterations` PCG iterations and `stored` directions.
KernelCost frame_cost(const System& sys, int iterations, int stored, bool closed_loop);

}  // namespace fewha
