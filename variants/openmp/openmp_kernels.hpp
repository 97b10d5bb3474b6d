// The `openmp` variant: OpenMP threads over plain loops inside each kernel (local parallelism).
// Each family fills its entries of a table that starts as a copy of the reference.
#pragma once

#include <omp.h>

#include "kernels/kernel_table.hpp"

namespace fewha::variant_openmp {

// body(begin, end) on equal contiguous blocks of [0, n), one per thread of a parallel region of
// its own (the whole kernels, as the kernel benchmarks call them); on one block, in the calling
// thread, when already inside a region (no nested teams).
template <class Body>
void for_row_blocks(int n, Body body) {
  if (omp_in_parallel() || omp_get_max_threads() == 1) {
    body(0, n);
    return;
  }
#pragma omp parallel
  {
    const int t = omp_get_thread_num(), team = omp_get_num_threads();
    body(static_cast<int>(static_cast<long>(n) * t / team),
         static_cast<int>(static_cast<long>(n) * (t + 1) / team));
  }
}

void register_dwt(KernelTable<float>& table);
void register_bilinear(KernelTable<float>& table);         // P, P^T (layer -> pupil, mirror fitting)
void register_shack_hartmann(KernelTable<float>& table);   // Gamma, Gamma^T, NGS binning
void register_noise_weight(KernelTable<float>& table);     // C^-1 (LGS and NGS blocks)
void register_vector_ops(KernelTable<float>& table);       // dot, axpy, xpay, pointwise, copy

}  // namespace fewha::variant_openmp
