// Bilinear interpolation P (the geometric propagation) and its adjoint P^T of the `openmp` variant (docs/mathematics.md, "Geometric propagation P"): OpenMP
// threads over plain loops, two 1-D passes through a row buffer on each thread's stack.
//   P splits the output rows between threads: per row, blend the two input rows along y over the
//   columns the row reads (a contiguous loop the compiler vectorises), then interpolate along x.
//   P^T would scatter into shared input rows if split the same way, so it splits the input rows
//   instead: row r first sums the output rows that read it (the transposed y plan,
//   Interp1D::adj_*) into a buffer, then scatters that one buffer along x into row r only.
// Every element is written by one thread in a fixed order: the results do not depend on the
// thread count. Rows wider than the buffer, or plans without the derived data of
// finalize_interp_1d, go to the reference.
#include <algorithm>
#include <cstddef>

#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {

namespace {

using kernels::BilinearPlan;
using kernels::Interp1D;

constexpr int kMaxRow = 4096;  // row buffer, floats (16 KB of each thread's stack)

bool plan_ready(const BilinearPlan& plan) {
  const auto ready = [&](const Interp1D& a) {
    return a.derived_for_size == plan.out_n && a.in_n == plan.in_n;
  };
  return ready(plan.x) && ready(plan.y) && plan.in_n <= kMaxRow && plan.out_n <= kMaxRow;
}

// out += P in (or out = P in, kOverwrite) on output rows [i0, i1), one row per iteration.
template <bool kOverwrite>
void apply_rows(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  if (!plan_ready(plan)) {
    if (kOverwrite)
      kernels::bilinear_apply_rows<float>(plan, in, out, i0, i1);
    else
      kernels::bilinear_apply_add_rows<float>(plan, in, out, i0, i1);
    return;
  }
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const int* kx = plan.x.k.data();
  const float* wx0 = plan.x.w0f.data();
  const float* wx1 = plan.x.w1f.data();
  const int* ky = plan.y.k.data();
  const float* wy0 = plan.y.w0f.data();
  const float* wy1 = plan.y.w1f.data();
  const int c_lo = plan.x.k_min;  // the x pass reads columns [c_lo, c_lo + width)
  const int width = plan.x.k_max + 2 - c_lo;
  for (int i = i0; i < i1; ++i) {
    const float a = wy0[i], b = wy1[i];
    if (a == 0.0f && b == 0.0f) {  // row outside the input grid
      if (kOverwrite) std::fill(out + static_cast<std::size_t>(i) * n_out,
                                out + static_cast<std::size_t>(i + 1) * n_out, 0.0f);
      continue;
    }
    const float* row0 = in + static_cast<std::size_t>(ky[i]) * n_in + c_lo;
    const float* row1 = row0 + n_in;
    float t[kMaxRow];  // t[c - c_lo] = a in[ky][c] + b in[ky + 1][c]
    for (int c = 0; c < width; ++c) t[c] = a * row0[c] + b * row1[c];
    float* out_row = out + static_cast<std::size_t>(i) * n_out;
    for (int j = 0; j < n_out; ++j) {
      const int k = kx[j] - c_lo;
      const float v = wx0[j] * t[k] + wx1[j] * t[k + 1];
      out_row[j] = kOverwrite ? v : out_row[j] + v;
    }
  }
}

void apply_add_rows(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  apply_rows<false>(plan, in, out, i0, i1);
}

void apply_set_rows(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  apply_rows<true>(plan, in, out, i0, i1);
}

// in += P^T out on input rows [r0, r1), one row per iteration.
void adjoint_add_rows(const BilinearPlan& plan, const float* out, float* in, int r0, int r1) {
  if (!plan_ready(plan)) {
    kernels::bilinear_adjoint_add_rows<float>(plan, out, in, r0, r1);
    return;
  }
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const int* kx = plan.x.k.data();
  const float* wx0 = plan.x.w0f.data();
  const float* wx1 = plan.x.w1f.data();
  const Interp1D& ay = plan.y;
  const int* y_count = ay.adj_count.data();
  const int* y_sample = ay.adj_sample.data();
  const float* y_weight = ay.adj_weight.data();
  const std::size_t y_stride = static_cast<std::size_t>(ay.adj_stride);
  const int first = r0 > ay.adj_begin ? r0 : ay.adj_begin;
  const int end = r1 < ay.adj_end ? r1 : ay.adj_end;
  for (int r = first; r < end; ++r) {
    if (y_count[r] == 0) continue;
    float v[kMaxRow];  // v[j] = sum over the taps t of row r of wy_t out[i_t][j]
    for (int j = 0; j < n_out; ++j) v[j] = 0.0f;
    for (int t = 0; t < y_count[r]; ++t) {
      const float wy = y_weight[t * y_stride + r];
      const float* out_row = out + static_cast<std::size_t>(y_sample[t * y_stride + r]) * n_out;
      for (int j = 0; j < n_out; ++j) v[j] += wy * out_row[j];
    }
    float* row = in + static_cast<std::size_t>(r) * n_in;
    for (int j = 0; j < n_out; ++j) {
      const int k = kx[j];  // read everything before the stores into `row`
      const float a = wx0[j] * v[j], b = wx1[j] * v[j];
      row[k] += a;
      row[k + 1] += b;
    }
  }
}

// in = P^T out on input rows [r0, r1), every element written once: row r sums its output rows
// into a buffer as above, then column c gathers its taps (the transposed x plan) in sample order,
// the order in which adjoint_add_rows's scatter adds them. Bitwise zero + adjoint_add_rows: the
// sums start at +0 (never -0 in round to nearest), and a zero weight, which the transposed plan
// leaves out, adds only +-0 to them (finite data).
void adjoint_set_rows(const BilinearPlan& plan, const float* out, float* in, int r0, int r1) {
  if (!plan_ready(plan)) {
    kernels::bilinear_adjoint_rows<float>(plan, out, in, r0, r1);
    return;
  }
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  const std::size_t y_stride = static_cast<std::size_t>(ay.adj_stride);
  const std::size_t x_stride = static_cast<std::size_t>(ax.adj_stride);
  for (int r = r0; r < r1; ++r) {
    float* row = in + static_cast<std::size_t>(r) * n_in;
    if (ay.adj_count[r] == 0) {  // no output row reads this one
      std::fill(row, row + n_in, 0.0f);
      continue;
    }
    float v[kMaxRow];
    for (int j = 0; j < n_out; ++j) v[j] = 0.0f;
    for (int t = 0; t < ay.adj_count[r]; ++t) {
      const float wy = ay.adj_weight[t * y_stride + r];
      const float* out_row = out + static_cast<std::size_t>(ay.adj_sample[t * y_stride + r]) * n_out;
      for (int j = 0; j < n_out; ++j) v[j] += wy * out_row[j];
    }
    for (int c = 0; c < n_in; ++c) {
      float s = 0.0f;
      for (int t = 0; t < ax.adj_count[c]; ++t)
        s += ax.adj_weight[t * x_stride + c] * v[ax.adj_sample[t * x_stride + c]];
      row[c] = s;
    }
  }
}

// The whole kernels: the rows shared among the threads of a region of their own.
void bilinear_apply_add_openmp(const BilinearPlan& plan, const float* in, float* out) {
  for_row_blocks(plan.out_n, [&](int i0, int i1) { apply_add_rows(plan, in, out, i0, i1); });
}

void bilinear_adjoint_add_openmp(const BilinearPlan& plan, const float* out, float* in) {
  for_row_blocks(plan.in_n, [&](int r0, int r1) { adjoint_add_rows(plan, out, in, r0, r1); });
}

}  // namespace

void register_bilinear(KernelTable<float>& table) {
  table.bilinear_apply_add = &bilinear_apply_add_openmp;
  table.bilinear_adjoint_add = &bilinear_adjoint_add_openmp;
  table.bilinear_apply_add_rows = &apply_add_rows;
  table.bilinear_adjoint_add_rows = &adjoint_add_rows;
  table.bilinear_apply_rows = &apply_set_rows;
  table.bilinear_adjoint_rows = &adjoint_set_rows;
}

}  // namespace fewha::variant_openmp
