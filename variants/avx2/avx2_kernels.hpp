// The `avx2` variant: one thread, explicit AVX2 + FMA intrinsics (immintrin.h).
// Only files in this folder are compiled with -mavx2 -mfma; call nothing here unless the CPU has
// both (variants/registry.cpp checks). Each family fills its entries of a table that starts as a
// copy of the reference.
#pragma once

#include "kernels/kernel_table.hpp"

namespace fewha::variant_avx2 {

void register_dwt(KernelTable<float>& table);
void register_bilinear(KernelTable<float>& table);         // P, P^T (layer -> pupil, mirror fitting)
void register_shack_hartmann(KernelTable<float>& table);   // Gamma, Gamma^T, NGS binning
void register_noise_weight(KernelTable<float>& table);     // C^-1 (LGS and NGS blocks)
void register_vector_ops(KernelTable<float>& table);  // dot, block_dots, axpy, xpay, pointwise,
                                                      // copy

}  // namespace fewha::variant_avx2
