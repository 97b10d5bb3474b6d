// Shack-Hartmann Gamma, Gamma^T and the NGS binning of the `avx2` variant (docs/mathematics.md, "Shack-Hartmann Gamma").
//
// Gamma works on the runs of consecutive active subapertures of the plan (finalize_plan): a run
// of row i reads two adjacent phase rows contiguously and writes a contiguous piece of s^x and
// s^y, 8 subapertures per step, with the reference's operations in the reference's order (so
// the float results equal the scalar reference's). Gamma^T gathers instead of scattering: corner
// (i, j) receives from subapertures (i-1, j-1), (i-1, j), (i, j-1), (i, j), added in the
// reference's order from rows of half-slopes expanded onto the full n_sub grid (0 where
// inactive). Plans without runs, or wider than kMaxSub, go to the reference.
// Raw pointers only (variants/README.md).
#include <immintrin.h>

#include <cstddef>

#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {

namespace {

using kernels::ActiveRun;
using kernels::NgsBinningPlan;
using kernels::ShackHartmannPlan;

// Widest subaperture grid the stack rows of Gamma^T hold.
constexpr int kMaxSub = 2048;

// Lanes [0, n) of an 8-lane block set.
inline __m256i first_lanes(int n) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

inline bool plan_ready(const ShackHartmannPlan& plan) {
  return plan.runs_for_n_active == plan.n_active() &&
         static_cast<int>(plan.row_runs.size()) == plan.n_sub + 1 && plan.n_sub <= kMaxSub;
}

// slopes = Gamma phase on subaperture rows [row_begin, row_end)
void shack_hartmann_rows_avx2(const ShackHartmannPlan& plan, const float* phase, float* slopes,
                              int row_begin, int row_end) {
  if (!plan_ready(plan)) {
    kernels::shack_hartmann_rows<float>(plan, phase, slopes, row_begin, row_end);
    return;
  }
  const std::size_t stride = static_cast<std::size_t>(plan.n_sub) + 1;
  const ActiveRun* runs = plan.runs.data();
  float* sx = slopes;
  float* sy = slopes + plan.n_active();
  const __m256 half = _mm256_set1_ps(0.5f);
  for (int r = plan.row_runs[row_begin]; r < plan.row_runs[row_end]; ++r) {
    const ActiveRun run = runs[r];
    const float* top = phase + run.row * stride + run.col;  // phi_{i,j}, phi_{i,j+1}
    const float* bottom = top + stride;                     // phi_{i+1,j}, phi_{i+1,j+1}
    float* run_sx = sx + run.first;
    float* run_sy = sy + run.first;
    int q = 0;
    for (; q + 8 <= run.length; q += 8) {
      const __m256 t0 = _mm256_loadu_ps(top + q), t1 = _mm256_loadu_ps(top + q + 1);
      const __m256 b0 = _mm256_loadu_ps(bottom + q), b1 = _mm256_loadu_ps(bottom + q + 1);
      _mm256_storeu_ps(run_sx + q, _mm256_mul_ps(half, _mm256_add_ps(_mm256_sub_ps(t1, t0),
                                                                     _mm256_sub_ps(b1, b0))));
      _mm256_storeu_ps(run_sy + q, _mm256_mul_ps(half, _mm256_add_ps(_mm256_sub_ps(b0, t0),
                                                                     _mm256_sub_ps(b1, t1))));
    }
    if (q < run.length) {
      const __m256i tail = first_lanes(run.length - q);
      const __m256 t0 = _mm256_maskload_ps(top + q, tail), t1 = _mm256_maskload_ps(top + q + 1, tail);
      const __m256 b0 = _mm256_maskload_ps(bottom + q, tail);
      const __m256 b1 = _mm256_maskload_ps(bottom + q + 1, tail);
      _mm256_maskstore_ps(run_sx + q, tail,
                          _mm256_mul_ps(half, _mm256_add_ps(_mm256_sub_ps(t1, t0), _mm256_sub_ps(b1, b0))));
      _mm256_maskstore_ps(run_sy + q, tail,
                          _mm256_mul_ps(half, _mm256_add_ps(_mm256_sub_ps(b0, t0), _mm256_sub_ps(b1, t1))));
    }
  }
}

// Entries [e0, e1) of a and b set to 0: exact, no store past e1.
inline void zero_entries(float* a, float* b, int e0, int e1) {
  const __m256 zero = _mm256_setzero_ps();
  int j = e0;
  for (; j + 8 <= e1; j += 8) {
    _mm256_storeu_ps(a + j, zero);
    _mm256_storeu_ps(b + j, zero);
  }
  if (j < e1) {
    const __m256i lanes = first_lanes(e1 - j);
    _mm256_maskstore_ps(a + j, lanes, zero);
    _mm256_maskstore_ps(b + j, lanes, zero);
  }
}

// Half-slopes of subaperture row i onto a = [0, a_0 .. a_{n_sub-1}, 0 ...] (entry j + 1 is
// column j; 0 where inactive), likewise b; `padded` entries are written, each once: the gaps
// between the row's runs (ascending columns) are zeroed, the runs stored.
void expand_row(const ShackHartmannPlan& plan, int i, const float* sx, const float* sy, int padded,
                float* a, float* b) {
  const __m256 half = _mm256_set1_ps(0.5f);
  const ActiveRun* runs = plan.runs.data();
  int written = 0;  // entries [0, written) are done
  for (int r = plan.row_runs[i]; r < plan.row_runs[i + 1]; ++r) {
    const ActiveRun run = runs[r];
    zero_entries(a, b, written, run.col + 1);
    written = run.col + 1 + run.length;
    const float* run_sx = sx + run.first;
    const float* run_sy = sy + run.first;
    float* run_a = a + run.col + 1;
    float* run_b = b + run.col + 1;
    int q = 0;
    for (; q + 8 <= run.length; q += 8) {
      _mm256_storeu_ps(run_a + q, _mm256_mul_ps(half, _mm256_loadu_ps(run_sx + q)));
      _mm256_storeu_ps(run_b + q, _mm256_mul_ps(half, _mm256_loadu_ps(run_sy + q)));
    }
    if (q < run.length) {
      const __m256i tail = first_lanes(run.length - q);
      _mm256_maskstore_ps(run_a + q, tail, _mm256_mul_ps(half, _mm256_maskload_ps(run_sx + q, tail)));
      _mm256_maskstore_ps(run_b + q, tail, _mm256_mul_ps(half, _mm256_maskload_ps(run_sy + q, tail)));
    }
  }
  zero_entries(a, b, written, padded);
}

// phase = Gamma^T slopes on corner rows [row_begin, row_end)
void shack_hartmann_adjoint_rows_avx2(const ShackHartmannPlan& plan, const float* slopes,
                                      float* phase, int row_begin, int row_end) {
  if (!plan_ready(plan)) {
    kernels::shack_hartmann_adjoint_rows<float>(plan, slopes, phase, row_begin, row_end);
    return;
  }
  const int n_sub = plan.n_sub;
  const int n_corner = n_sub + 1;
  const std::size_t stride = static_cast<std::size_t>(n_corner);
  const float* sx = slopes;
  const float* sy = slopes + plan.n_active();
  // Corner blocks read expanded entries up to index 8 * ceil(n_corner / 8); rows are zero beyond
  // n_sub + 1.
  const int padded = (n_corner + 7) / 8 * 8 + 8;
  alignas(32) float rows[4][kMaxSub + 16];
  float* prev_a = rows[0];  // subaperture row i - 1
  float* prev_b = rows[1];
  float* cur_a = rows[2];   // subaperture row i
  float* cur_b = rows[3];
  const __m256 zero = _mm256_setzero_ps();
  if (row_begin > 0) {  // corner row i also receives from subaperture row i - 1
    expand_row(plan, row_begin - 1, sx, sy, padded, prev_a, prev_b);
  } else {
    for (int j = 0; j < padded; j += 8) {
      _mm256_store_ps(prev_a + j, zero);
      _mm256_store_ps(prev_b + j, zero);
    }
  }
  const __m256 sign = _mm256_set1_ps(-0.0f);
  for (int i = row_begin; i < row_end; ++i) {
    if (i < n_sub) {
      expand_row(plan, i, sx, sy, padded, cur_a, cur_b);
    } else {
      for (int j = 0; j < padded; j += 8) {
        _mm256_store_ps(cur_a + j, zero);
        _mm256_store_ps(cur_b + j, zero);
      }
    }
    float* out_row = phase + i * stride;
    for (int j = 0; j < n_corner; j += 8) {
      // Entry j of an expanded row is subaperture column j - 1, entry j + 1 is column j.
      const __m256 pa0 = _mm256_load_ps(prev_a + j), pb0 = _mm256_load_ps(prev_b + j);
      const __m256 pa1 = _mm256_loadu_ps(prev_a + j + 1), pb1 = _mm256_loadu_ps(prev_b + j + 1);
      const __m256 ca0 = _mm256_load_ps(cur_a + j), cb0 = _mm256_load_ps(cur_b + j);
      const __m256 ca1 = _mm256_loadu_ps(cur_a + j + 1), cb1 = _mm256_loadu_ps(cur_b + j + 1);
      const __m256 from_up_left = _mm256_add_ps(pa0, pb0);                           // a + b
      const __m256 from_up = _mm256_add_ps(_mm256_xor_ps(pa1, sign), pb1);           // -a + b
      const __m256 from_left = _mm256_sub_ps(ca0, cb0);                              // a - b
      const __m256 from_here = _mm256_sub_ps(_mm256_xor_ps(ca1, sign), cb1);         // -a - b
      const __m256 sum =
          _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(from_up_left, from_up), from_left), from_here);
      if (j + 8 <= n_corner)
        _mm256_storeu_ps(out_row + j, sum);
      else
        _mm256_maskstore_ps(out_row + j, first_lanes(n_corner - j), sum);
    }
    float* t = prev_a;
    prev_a = cur_a;
    cur_a = t;
    t = prev_b;
    prev_b = cur_b;
    cur_b = t;
  }
}

// True when index[0 .. 8) = first, first + 1, ..., first + 7: members of one fine row (the
// common case in a big subaperture) are consecutive active indices, so plain loads replace
// gathers (slow on this project's machines).
inline bool consecutive8(const int* index) {
  const __m256i want = _mm256_add_epi32(_mm256_set1_epi32(index[0]),
                                        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  const __m256i got = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(index));
  return _mm256_movemask_epi8(_mm256_cmpeq_epi32(got, want)) == -1;
}

// Sum of v[index[0 .. n)]: 8 partial sums, then the rest.
inline float member_sum(const float* v, const int* index, int n) {
  __m256 acc = _mm256_setzero_ps();
  int q = 0;
  for (; q + 8 <= n; q += 8) {
    const int* at = index + q;
    const __m256 block = consecutive8(at) ? _mm256_loadu_ps(v + at[0])
                                          : _mm256_setr_ps(v[at[0]], v[at[1]], v[at[2]], v[at[3]],
                                                           v[at[4]], v[at[5]], v[at[6]], v[at[7]]);
    acc = _mm256_add_ps(acc, block);
  }
  const __m128 half_sum = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));
  const __m128 pair_sum = _mm_add_ps(half_sum, _mm_movehl_ps(half_sum, half_sum));
  float sum = _mm_cvtss_f32(_mm_add_ss(pair_sum, _mm_shuffle_ps(pair_sum, pair_sum, 1)));
  for (; q < n; ++q) sum += v[index[q]];
  return sum;
}

// coarse = B fine: means of the members' fine slopes (0 for a big subaperture without members).
void ngs_bin_avx2(const NgsBinningPlan& plan, const float* fine, float* coarse) {
  const int n_big = plan.n_big_active();
  const float* fine_y = fine + plan.n_fine_active;
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(plan.members[b].size());
    const int* members = plan.members[b].data();
    const float inv = n == 0 ? 0.0f : 1.0f / static_cast<float>(n);
    coarse[b] = member_sum(fine, members, n) * inv;
    coarse[n_big + b] = member_sum(fine_y, members, n) * inv;
  }
}

// v[index[0 .. n)] += value (an index may in principle repeat: add, do not store).
inline void member_add(float* v, const int* index, int n, float value) {
  const __m256 value8 = _mm256_set1_ps(value);
  int q = 0;
  for (; q + 8 <= n; q += 8) {
    const int* at = index + q;
    if (consecutive8(at)) {
      _mm256_storeu_ps(v + at[0], _mm256_add_ps(_mm256_loadu_ps(v + at[0]), value8));
    } else {
      for (int p = 0; p < 8; ++p) v[at[p]] += value;
    }
  }
  for (; q < n; ++q) v[index[q]] += value;
}

// v[index[0 .. n)] = value (distinct indices).
inline void member_set(float* v, const int* index, int n, float value) {
  const __m256 value8 = _mm256_set1_ps(value);
  int q = 0;
  for (; q + 8 <= n; q += 8) {
    const int* at = index + q;
    if (consecutive8(at)) {
      _mm256_storeu_ps(v + at[0], value8);
    } else {
      for (int p = 0; p < 8; ++p) v[at[p]] = value;
    }
  }
  for (; q < n; ++q) v[index[q]] = value;
}

// fine = B^T coarse: each member gets its big subaperture's slope / member count. With the
// plan's derived data and disjoint big subapertures every fine slope is written once: members
// take the value + 0 (so -0 becomes +0, bitwise the 0 + value of a zero pass), unbinned ones 0;
// otherwise zero, then add.
void ngs_bin_adjoint_avx2(const NgsBinningPlan& plan, const float* coarse, float* fine) {
  const int n_big = plan.n_big_active();
  const int n_fine = plan.n_fine_active;
  if (plan.derived_ready() && plan.disjoint) {
    for (int b = 0; b < n_big; ++b) {
      const int n = static_cast<int>(plan.members[b].size());
      if (n == 0) continue;
      const int* members = plan.members[b].data();
      const float inv = 1.0f / static_cast<float>(n);
      member_set(fine, members, n, coarse[b] * inv + 0.0f);
      member_set(fine + n_fine, members, n, coarse[n_big + b] * inv + 0.0f);
    }
    for (int m : plan.unbinned) fine[m] = fine[n_fine + m] = 0.0f;
    return;
  }
  const __m256 zero = _mm256_setzero_ps();
  int q = 0;
  for (; q + 8 <= 2 * n_fine; q += 8) _mm256_storeu_ps(fine + q, zero);
  for (; q < 2 * n_fine; ++q) fine[q] = 0.0f;
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(plan.members[b].size());
    if (n == 0) continue;
    const int* members = plan.members[b].data();
    const float inv = 1.0f / static_cast<float>(n);
    member_add(fine, members, n, coarse[b] * inv);
    member_add(fine + n_fine, members, n, coarse[n_big + b] * inv);
  }
}

void shack_hartmann_avx2(const ShackHartmannPlan& plan, const float* phase, float* slopes) {
  shack_hartmann_rows_avx2(plan, phase, slopes, 0, plan.n_sub);
}

void shack_hartmann_adjoint_avx2(const ShackHartmannPlan& plan, const float* slopes, float* phase) {
  shack_hartmann_adjoint_rows_avx2(plan, slopes, phase, 0, plan.n_sub + 1);
}

}  // namespace

void register_shack_hartmann(KernelTable<float>& table) {
  table.shack_hartmann = &shack_hartmann_avx2;
  table.shack_hartmann_adjoint = &shack_hartmann_adjoint_avx2;
  table.shack_hartmann_rows = &shack_hartmann_rows_avx2;
  table.shack_hartmann_adjoint_rows = &shack_hartmann_adjoint_rows_avx2;
  table.ngs_bin = &ngs_bin_avx2;
  table.ngs_bin_adjoint = &ngs_bin_adjoint_avx2;
}

}  // namespace fewha::variant_avx2
