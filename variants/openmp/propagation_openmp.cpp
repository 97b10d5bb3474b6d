// Bilinear propagation P and its adjoint P^T of the `openmp` variant (DESIGN.md 2.2): OpenMP
// threads over plain loops. P splits the output rows between threads. P^T would scatter into
// shared input rows if split the same way, so it splits the input rows instead and gathers each
// from the output rows that read it (the transposed plan Interp1D::adj_*). Every element is
// written by one thread in a fixed order: the results do not depend on the thread count.
#include <cstddef>

#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {

namespace {

using kernels::BilinearPlan;
using kernels::Interp1D;

bool plan_ready(const BilinearPlan& plan) {
  const auto ready = [&](const Interp1D& a) {
    return a.derived_for_size == plan.out_n && a.in_n == plan.in_n;
  };
  return ready(plan.x) && ready(plan.y);
}

// out += P in, one output row per iteration (the reference's arithmetic, float weights).
void bilinear_apply_add_openmp(const BilinearPlan& plan, const float* in, float* out) {
  if (!plan_ready(plan)) {
    kernels::bilinear_apply_add<float>(plan, in, out);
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
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n_out; ++i) {
    const float a = wy0[i], b = wy1[i];  // locals: `out` could alias the weights for the compiler
    if (a == 0.0f && b == 0.0f) continue;  // row outside the input grid
    const float* row0 = in + static_cast<std::size_t>(ky[i]) * n_in;
    const float* row1 = row0 + n_in;
    float* __restrict out_row = out + static_cast<std::size_t>(i) * n_out;
    for (int j = 0; j < n_out; ++j) {
      const int k = kx[j];
      const float v0 = wx0[j] * row0[k] + wx1[j] * row0[k + 1];
      const float v1 = wx0[j] * row1[k] + wx1[j] * row1[k + 1];
      out_row[j] += a * v0 + b * v1;
    }
  }
}

// in += P^T out, one input row r per iteration: the output rows i reading r (taps of the
// transposed y plan, weight wy) scatter along x into row r only.
void bilinear_adjoint_add_openmp(const BilinearPlan& plan, const float* out, float* in) {
  if (!plan_ready(plan)) {
    kernels::bilinear_adjoint_add<float>(plan, out, in);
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
#pragma omp parallel for schedule(static)
  for (int r = ay.adj_begin; r < ay.adj_end; ++r) {
    float* row = in + static_cast<std::size_t>(r) * n_in;
    for (int t = 0; t < y_count[r]; ++t) {
      const float wy = y_weight[t * y_stride + r];
      const float* out_row = out + static_cast<std::size_t>(y_sample[t * y_stride + r]) * n_out;
      for (int j = 0; j < n_out; ++j) {
        const int k = kx[j];  // read everything before the stores into `row`
        const float v = wy * out_row[j];
        const float a = wx0[j] * v, b = wx1[j] * v;
        row[k] += a;
        row[k + 1] += b;
      }
    }
  }
}

}  // namespace

void register_propagation(KernelTable<float>& table) {
  table.bilinear_apply_add = &bilinear_apply_add_openmp;
  table.bilinear_adjoint_add = &bilinear_adjoint_add_openmp;
}

}  // namespace fewha::variant_openmp
