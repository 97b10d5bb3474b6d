// The Highway kernels (variants `highway-avx2`, `avx512`, `hybrid-avx512`): every kernel family
// written once with Google Highway (hwy/highway.h) and compiled, through hwy/foreach_target.h,
// once per instruction set Highway builds, each copy in its own namespace (N_AVX2, N_AVX3, ...)
// with target attributes instead of per-file -m flags (variants/README.md).
//
// register_* fill a table with the kernels of one target, or return false when this build has no
// code for that target. Call them only after the CPU check (variants/registry.cpp).
#pragma once

#include "kernels/kernel_table.hpp"

namespace fewha::variant_highway {

// The Highway targets the registry exposes as variants.
enum class Target { avx2, avx512 };

bool register_dwt(Target target, KernelTable<float>& table);
bool register_bilinear(Target target, KernelTable<float>& table);        // P, P^T
bool register_shack_hartmann(Target target, KernelTable<float>& table);  // Gamma, Gamma^T, NGS
bool register_noise_weight(Target target, KernelTable<float>& table);
bool register_vector_ops(Target target, KernelTable<float>& table);      // dot, axpy, ...

// Whether this CPU runs Highway's code for `target` (Highway's own run-time detection: AVX2 also
// needs FMA, BMI2 and F16C; AVX-512 needs F, VL, DQ and BW), and whether this build compiled it.
bool target_supported(Target target);
bool target_compiled(Target target);
const char* target_features(Target target);  // what the CPU needs, for error messages

}  // namespace fewha::variant_highway
