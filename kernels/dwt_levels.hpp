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

#include "kernels/dwt.hpp"
#include "kernels/dwt_filters.hpp"

namespace fewha::kernels {

// Where a level's extended line goes: after the m x m intermediate in `work`
// (m*m + m + 4 <= n*n + 2n holds for every level except m = n = 2, which uses the stack).
static inline float* dwt_line_scratch(int m, float* work, float* small_line) {
  return m >= 4 ? work + static_cast<std::size_t>(m) * m : small_line;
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
    analyse_rows(m, src, n, work, 0, m, dwt_line_scratch(m, work, small_line));
    analyse_columns(m, work, out, n, 0, m / 2);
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
    synthesise_columns(m, m == 2 ? in : out, in, n, work, 0, m);
    synthesise_rows(m, work, out, n, 0, m, dwt_line_scratch(m, work, small_line));
  }
}

}  // namespace fewha::kernels
