// Shack-Hartmann Gamma, Gamma^T and the NGS binning of the `openmp` variant (docs/mathematics.md, "Shack-Hartmann Gamma"):
// OpenMP threads over plain loops. Gamma splits the active subapertures; Gamma^T, which scatters
// onto shared corners, splits the corner rows and gathers each row from the runs of
// subapertures above and below it (finalize_plan), in the reference's order. B splits the big
// subapertures, B^T the two slope components. Every element is written by one thread in a fixed
// order: the results do not depend on the thread count.
#include <cstddef>
#include <vector>

#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {

namespace {

using kernels::ActiveRun;
using kernels::NgsBinningPlan;
using kernels::ShackHartmannPlan;

// slopes = Gamma phase on subaperture rows [r0, r1), one active subaperture per iteration (the
// reference's arithmetic).
void shack_hartmann_rows_openmp(const ShackHartmannPlan& plan, const float* phase, float* slopes,
                                int r0, int r1) {
  if (plan.runs_for_n_active != plan.n_active() ||
      static_cast<int>(plan.row_runs.size()) != plan.n_sub + 1) {
    kernels::shack_hartmann_rows<float>(plan, phase, slopes, r0, r1);
    return;
  }
  const int n_sub = plan.n_sub;
  const std::size_t stride = static_cast<std::size_t>(n_sub) + 1;
  const int n_active = plan.n_active();
  const int* active = plan.active.data();
  float* sx = slopes;
  float* sy = slopes + n_active;
  const int first = plan.row_runs[r0] < static_cast<int>(plan.runs.size())
                        ? plan.runs[plan.row_runs[r0]].first : n_active;
  const int last = plan.row_runs[r1] < static_cast<int>(plan.runs.size())
                       ? plan.runs[plan.row_runs[r1]].first : n_active;
  for (int m = first; m < last; ++m) {
    const std::size_t i = static_cast<std::size_t>(active[m] / n_sub);
    const std::size_t j = static_cast<std::size_t>(active[m] % n_sub);
    const float* top = phase + i * stride + j;
    const float* bottom = top + stride;
    sx[m] = 0.5f * ((top[1] - top[0]) + (bottom[1] - bottom[0]));
    sy[m] = 0.5f * ((bottom[0] - top[0]) + (bottom[1] - top[1]));
  }
}

// phase = Gamma^T slopes on corner rows [r0, r1), one corner row i per iteration: subaperture
// row i - 1 adds to it with its bottom corners, row i with its top corners (ascending
// subapertures, as the reference).
void shack_hartmann_adjoint_rows_openmp(const ShackHartmannPlan& plan, const float* slopes,
                                        float* phase, int r0, int r1) {
  if (plan.runs_for_n_active != plan.n_active() ||
      static_cast<int>(plan.row_runs.size()) != plan.n_sub + 1) {
    kernels::shack_hartmann_adjoint_rows<float>(plan, slopes, phase, r0, r1);
    return;
  }
  const int n_sub = plan.n_sub;
  const std::size_t stride = static_cast<std::size_t>(n_sub) + 1;
  const float* sx = slopes;
  const float* sy = slopes + plan.n_active();
  const ActiveRun* runs = plan.runs.data();
  const int* row_runs = plan.row_runs.data();
  for (int i = r0; i < r1; ++i) {
    float* row = phase + static_cast<std::size_t>(i) * stride;
    for (std::size_t j = 0; j < stride; ++j) row[j] = 0.0f;
    if (i > 0) {
      for (int r = row_runs[i - 1]; r < row_runs[i]; ++r)
        for (int q = 0; q < runs[r].length; ++q) {
          const float a = 0.5f * sx[runs[r].first + q];
          const float b = 0.5f * sy[runs[r].first + q];
          row[runs[r].col + q] += -a + b;
          row[runs[r].col + q + 1] += a + b;
        }
    }
    if (i < n_sub) {
      for (int r = row_runs[i]; r < row_runs[i + 1]; ++r)
        for (int q = 0; q < runs[r].length; ++q) {
          const float a = 0.5f * sx[runs[r].first + q];
          const float b = 0.5f * sy[runs[r].first + q];
          row[runs[r].col + q] += -a - b;
          row[runs[r].col + q + 1] += a - b;
        }
    }
  }
}

// The whole kernels: the rows shared among the threads of a region of their own.
void shack_hartmann_openmp(const ShackHartmannPlan& plan, const float* phase, float* slopes) {
  for_row_blocks(plan.n_sub, [&](int r0, int r1) {
    shack_hartmann_rows_openmp(plan, phase, slopes, r0, r1);
  });
}

void shack_hartmann_adjoint_openmp(const ShackHartmannPlan& plan, const float* slopes,
                                   float* phase) {
  for_row_blocks(plan.n_sub + 1, [&](int r0, int r1) {
    shack_hartmann_adjoint_rows_openmp(plan, slopes, phase, r0, r1);
  });
}

// coarse = B fine, one big subaperture per iteration (its x and y sums side by side, as the
// reference: two independent chains of additions).
void ngs_bin_openmp(const NgsBinningPlan& plan, const float* fine, float* coarse) {
  const int n_big = plan.n_big_active();
  const float* fine_y = fine + plan.n_fine_active;
  const std::vector<int>* members = plan.members.data();
#pragma omp parallel for schedule(static)
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(members[b].size());
    const int* index = members[b].data();
    float sum_x = 0.0f, sum_y = 0.0f;
    for (int m = 0; m < n; ++m) {
      sum_x += fine[index[m]];
      sum_y += fine_y[index[m]];
    }
    const float inv = n == 0 ? 0.0f : 1.0f / static_cast<float>(n);
    coarse[b] = sum_x * inv;
    coarse[n_big + b] = sum_y * inv;
  }
}

// fine = B^T coarse, one slope component (x block, y block) per iteration: the two write
// disjoint halves whatever the members are. With the plan's derived data and disjoint big
// subapertures each fine slope is written once (value + 0: -0 becomes +0, bitwise the zero pass
// and add; unbinned ones 0); otherwise zero, then add.
void ngs_bin_adjoint_openmp(const NgsBinningPlan& plan, const float* coarse, float* fine) {
  const int n_big = plan.n_big_active();
  const int n_fine = plan.n_fine_active;
  const std::vector<int>* members = plan.members.data();
  const bool write_once = plan.derived_ready() && plan.disjoint;
  const int* unbinned = plan.unbinned.data();
  const int n_unbinned = static_cast<int>(plan.unbinned.size());
#pragma omp parallel for schedule(static)
  for (int component = 0; component < 2; ++component) {
    float* out = fine + static_cast<std::size_t>(component) * n_fine;
    if (write_once) {
      for (int b = 0; b < n_big; ++b) {
        const int n = static_cast<int>(members[b].size());
        if (n == 0) continue;
        const float value = coarse[component * n_big + b] * (1.0f / static_cast<float>(n)) + 0.0f;
        const int* index = members[b].data();
        for (int m = 0; m < n; ++m) out[index[m]] = value;
      }
      for (int u = 0; u < n_unbinned; ++u) out[unbinned[u]] = 0.0f;
      continue;
    }
    for (int m = 0; m < n_fine; ++m) out[m] = 0.0f;
    for (int b = 0; b < n_big; ++b) {
      const int n = static_cast<int>(members[b].size());
      if (n == 0) continue;
      const float value = coarse[component * n_big + b] * (1.0f / static_cast<float>(n));
      const int* index = members[b].data();
      for (int m = 0; m < n; ++m) out[index[m]] += value;
    }
  }
}

}  // namespace

void register_shack_hartmann(KernelTable<float>& table) {
  table.shack_hartmann = &shack_hartmann_openmp;
  table.shack_hartmann_adjoint = &shack_hartmann_adjoint_openmp;
  table.ngs_bin = &ngs_bin_openmp;
  table.ngs_bin_adjoint = &ngs_bin_adjoint_openmp;
  table.shack_hartmann_rows = &shack_hartmann_rows_openmp;
  table.shack_hartmann_adjoint_rows = &shack_hartmann_adjoint_rows_openmp;
}

}  // namespace fewha::variant_openmp
