// The whole 2-D periodic db3 transform, level by level, from a variant's two passes of one level
// (kernels/kernel_table.hpp: dwt_analyse_rows / dwt_analyse_columns and their synthesis pair).
// The avx2 and Highway variants each instantiate it with their own passes; the reference
// (kernels/dwt.cpp) and the openmp variant, which shares each level among its threads, keep
// their own loops.
//
// Safe to include from files compiled with -mavx2 -mfma or inside a Highway target region
// (variants/README.md): the functions are `static`, so every instantiation has internal linkage
// and the linker never hands a copy compiled for one ISA to code built for another.
#pragma once

#include <cstddef>
#include <cstdint>

#include "kernels/dwt.hpp"
#include "kernels/dwt_filters.hpp"

namespace fewha::kernels {

// Where level m's m x m intermediate and extended line go in `work` (n*n + 2n floats): the line
// after the intermediate (m*m + m + 4 <= n*n + 2n holds for every level except m = n = 2, which
// uses the stack). The intermediate starts on a 64-byte boundary when the shift still leaves
// room for the line: its rows (m floats, whole cache lines for m >= 16) then never straddle two
// lines, whatever the caller's alignment of `work`; a 64-byte vector row access that straddles
// costs two cache accesses.
struct DwtLevelScratch {
  float* block;
  float* line;
};
static inline DwtLevelScratch dwt_level_scratch(int n, int m, float* work, float* small_line) {
  if (m < 4) return {work, small_line};
  const std::size_t block = static_cast<std::size_t>(m) * m;
  const std::size_t misaligned = (reinterpret_cast<std::uintptr_t>(work) % 64) / sizeof(float);
  const std::size_t shift = misaligned == 0 ? 0 : 16 - misaligned;
  if (block + shift + m + 4 > dwt2_work_size(n)) return {work, work + block};
  return {work + shift, work + shift + block};
}

// Forward W on an n x n grid (Mallat layout, as kernels::dwt2_forward): rows then columns of the
// m x m approximation, m = n, n/2, ..., 2. Invalid sizes go to the reference, which throws.
template <auto analyse_rows, auto analyse_columns>
static void dwt2_forward_by_levels(int n, int levels, const float* in, float* out, float* work) {
  if (!dwt_valid_size(n, levels)) {
    dwt2_forward<float>(n, levels, in, out, work);  // throws the reference's error
    return;
  }
  if (n == 1) {
    out[0] = in[0];
    return;
  }
  float small_line[6];
  const float* src = in;
  for (int m = n; m >= 2; m /= 2) {
    const DwtLevelScratch scratch = dwt_level_scratch(n, m, work, small_line);
    analyse_rows(m, src, n, scratch.block, 0, m, scratch.line);
    analyse_columns(m, scratch.block, out, n, 0, m / 2);
    src = out;
  }
}

// W^-1, coarsest level first: columns then rows, m = 2, 4, ..., n.
template <auto synthesise_columns, auto synthesise_rows>
static void dwt2_inverse_by_levels(int n, int levels, const float* in, float* out, float* work) {
  if (!dwt_valid_size(n, levels)) {
    dwt2_inverse<float>(n, levels, in, out, work);  // throws the reference's error
    return;
  }
  if (n == 1) {
    out[0] = in[0];
    return;
  }
  // Level m reads the approximation the level m/2 left in out (at m = 2: in's) and its details
  // straight from in: nothing is copied into out first.
  float small_line[6];
  for (int m = 2; m <= n; m *= 2) {
    const DwtLevelScratch scratch = dwt_level_scratch(n, m, work, small_line);
    synthesise_columns(m, m == 2 ? in : out, in, n, scratch.block, 0, m);
    synthesise_rows(m, scratch.block, out, n, 0, m, scratch.line);
  }
}

}  // namespace fewha::kernels
