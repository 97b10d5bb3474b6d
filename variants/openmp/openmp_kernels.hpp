// The `openmp` variant: OpenMP threads over plain loops inside each kernel (local parallelism).
// Each family fills its entries of a table that starts as a copy of the reference.
#pragma once

#include "kernels/kernel_table.hpp"

namespace fewha::variant_openmp {

void register_dwt(KernelTable<float>& table);
void register_propagation(KernelTable<float>& table);      // bilinear P, P^T
void register_shack_hartmann(KernelTable<float>& table);   // Gamma, Gamma^T, NGS binning
void register_vector_ops(KernelTable<float>& table);       // dot, axpy, xpay, ..., noise weight

}  // namespace fewha::variant_openmp
