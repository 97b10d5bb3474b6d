// Shack-Hartmann Gamma, Gamma^T and the NGS binning of the `avx2` variant (docs/mathematics.md, "Shack-Hartmann Gamma").
//
// Gamma works on the runs of consecutive active subapertures of the plan (finalize_plan): a run
// of row i reads two adjacent phase rows contiguously and writes a contiguous piece of s^x and
// s^y, 8 subapertures per step, with the reference's operations in the reference's order (so
// the float results equal the scalar reference's). Gamma^T gathers instead of scattering: corner
// (i, j) receives from subapertures (i-1, j-1), (i-1, j), (i, j-1), (i, j), added in the
// reference's order from rows of half-slopes expanded onto the full n_sub grid (0 where
// inactive). Plans without runs, or wider than kMaxSub, go to the reference. The NGS binning
// reads and writes the fine slopes a member run at a time (finalize_ngs_binning).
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

// Entries [from, to) of a and b set to 0, 8 at a time: the last stores may run up to 7 entries
// past `to` (the caller stores those later, or has room for them).
inline void zero_from(float* a, float* b, int from, int to) {
  const __m256 zero = _mm256_setzero_ps();
  for (int j = from; j < to; j += 8) {
    _mm256_storeu_ps(a + j, zero);
    _mm256_storeu_ps(b + j, zero);
  }
}

// Half-slopes of subaperture row i onto a = [0, a_0 .. a_{n_sub-1}, 0 ...] (entry j + 1 is
// column j; 0 where inactive), likewise b, entries [0, padded) (and up to 7 more) written,
// left to right with whole-vector stores only (fewer instructions than exact masked tails):
// each gap is zeroed from the end of the run before it, each run stored over that,
// its last partial block from a masked load whose off lanes give half * 0 = +0 for the gap
// after it.
void expand_row(const ShackHartmannPlan& plan, int i, const float* sx, const float* sy, int padded,
                float* a, float* b) {
  const __m256 half = _mm256_set1_ps(0.5f);
  const ActiveRun* runs = plan.runs.data();
  int written = 0;  // entries [0, written) are done
  for (int r = plan.row_runs[i]; r < plan.row_runs[i + 1]; ++r) {
    const ActiveRun run = runs[r];
    zero_from(a, b, written, run.col + 1);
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
      _mm256_storeu_ps(run_a + q, _mm256_mul_ps(half, _mm256_maskload_ps(run_sx + q, tail)));
      _mm256_storeu_ps(run_b + q, _mm256_mul_ps(half, _mm256_maskload_ps(run_sy + q, tail)));
    }
  }
  zero_from(a, b, written, padded);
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
  const int padded = (n_corner + 7) / 8 * 8 + 1;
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
    // Entry j of an expanded row is subaperture column j - 1, entry j + 1 is column j.
    const auto corners = [&](int j) {
      const __m256 pa0 = _mm256_loadu_ps(prev_a + j), pb0 = _mm256_loadu_ps(prev_b + j);
      const __m256 pa1 = _mm256_loadu_ps(prev_a + j + 1), pb1 = _mm256_loadu_ps(prev_b + j + 1);
      const __m256 ca0 = _mm256_loadu_ps(cur_a + j), cb0 = _mm256_loadu_ps(cur_b + j);
      const __m256 ca1 = _mm256_loadu_ps(cur_a + j + 1), cb1 = _mm256_loadu_ps(cur_b + j + 1);
      const __m256 from_up_left = _mm256_add_ps(pa0, pb0);                           // a + b
      const __m256 from_up = _mm256_add_ps(_mm256_xor_ps(pa1, sign), pb1);           // -a + b
      const __m256 from_left = _mm256_sub_ps(ca0, cb0);                              // a - b
      const __m256 from_here = _mm256_sub_ps(_mm256_xor_ps(ca1, sign), cb1);         // -a - b
      return _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(from_up_left, from_up), from_left),
                           from_here);
    };
    int j = 0;
    for (; j + 8 <= n_corner; j += 8) _mm256_storeu_ps(out_row + j, corners(j));
    // The last partial block: whole, overlapping the one before (the same values again).
    if (j < n_corner && n_corner >= 8)
      _mm256_storeu_ps(out_row + n_corner - 8, corners(n_corner - 8));
    else if (j < n_corner)
      _mm256_maskstore_ps(out_row + j, first_lanes(n_corner - j), corners(j));
    float* t = prev_a;
    prev_a = cur_a;
    cur_a = t;
    t = prev_b;
    prev_b = cur_b;
    cur_b = t;
  }
}

// Sum of v over big subaperture b's n members, as blocks of 8 members in member order into 8
// partial sums (member q into lane q % 8), then the last n % 8 members one by one; read through
// the member runs (finalize_ngs_binning), so no index is loaded and nothing gathered. A run
// starting at member s is loaded 8 at a time and its lanes rotated by s % 8 onto the lanes of
// its members: each partial sum still adds its members one at a time in member order (a lane
// a piece does not cover adds +0, which leaves a partial sum as it is: starting from +0, none is
// ever -0), so the sums are bitwise those of blocks of 8 consecutive members.
inline float run_sum(const NgsBinningPlan& plan, int b, const float* v, int n) {
  const kernels::MemberRun* runs = plan.member_runs.data();
  const int r_end = plan.big_runs[b + 1];
  const int blocked = n / 8 * 8;  // members [0, blocked) go to the partial sums
  const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  __m256 acc = _mm256_setzero_ps();
  int r = plan.big_runs[b];
  int s = 0;  // member index of the start of run r
  for (; r < r_end && s < blocked; s += runs[r].length, ++r) {
    const float* run = v + runs[r].first;
    const int length = runs[r].length < blocked - s ? runs[r].length : blocked - s;
    const __m256i rotate = _mm256_and_si256(_mm256_sub_epi32(iota, _mm256_set1_epi32(s)),
                                            _mm256_set1_epi32(7));
    int t = 0;
    for (; t + 8 <= length; t += 8)
      acc = _mm256_add_ps(acc, _mm256_permutevar8x32_ps(_mm256_loadu_ps(run + t), rotate));
    if (t < length)
      acc = _mm256_add_ps(acc, _mm256_permutevar8x32_ps(
                                   _mm256_maskload_ps(run + t, first_lanes(length - t)), rotate));
  }
  const __m128 half_sum = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));
  const __m128 pair_sum = _mm_add_ps(half_sum, _mm_movehl_ps(half_sum, half_sum));
  float sum = _mm_cvtss_f32(_mm_add_ss(pair_sum, _mm_shuffle_ps(pair_sum, pair_sum, 1)));
  // The members from `blocked` on: the rest of the run the loop stopped in, then whole runs.
  if (s > blocked) {
    --r;
    s -= runs[r].length;
  }
  for (; r < r_end; s += runs[r].length, ++r)
    for (int t = blocked > s ? blocked - s : 0; t < runs[r].length; ++t) sum += v[runs[r].first + t];
  return sum;
}

// coarse = B fine: means of the members' fine slopes (0 for a big subaperture without members).
// Plans without their derived runs go to the reference.
void ngs_bin_avx2(const NgsBinningPlan& plan, const float* fine, float* coarse) {
  if (!plan.derived_ready()) {
    kernels::ngs_bin<float>(plan, fine, coarse);
    return;
  }
  const int n_big = plan.n_big_active();
  const float* fine_y = fine + plan.n_fine_active;
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(plan.members[b].size());
    const float inv = n == 0 ? 0.0f : 1.0f / static_cast<float>(n);
    coarse[b] = run_sum(plan, b, fine, n) * inv;
    coarse[n_big + b] = run_sum(plan, b, fine_y, n) * inv;
  }
}

// v[0 .. length) = value: 8 at a time, a last partial block stored overlapping the one before
// (the same value again) or, in a run shorter than 8, one by one.
inline void run_set(float* v, int length, float value) {
  const __m256 value8 = _mm256_set1_ps(value);
  int q = 0;
  for (; q + 8 <= length; q += 8) _mm256_storeu_ps(v + q, value8);
  if (q == length) return;
  if (length >= 8) {
    _mm256_storeu_ps(v + length - 8, value8);
  } else {
    for (; q < length; ++q) v[q] = value;
  }
}

// v[0 .. length) += value (distinct entries).
inline void run_add(float* v, int length, float value) {
  const __m256 value8 = _mm256_set1_ps(value);
  int q = 0;
  for (; q + 8 <= length; q += 8) _mm256_storeu_ps(v + q, _mm256_add_ps(_mm256_loadu_ps(v + q), value8));
  for (; q < length; ++q) v[q] += value;
}

// fine = B^T coarse: each member gets its big subaperture's slope / member count, a member run
// at a time. With disjoint big subapertures every fine slope is written once: members take the
// value + 0 (so -0 becomes +0, bitwise the 0 + value of a zero pass), unbinned ones 0;
// otherwise zero, then add. Plans without their derived runs go to the reference.
void ngs_bin_adjoint_avx2(const NgsBinningPlan& plan, const float* coarse, float* fine) {
  if (!plan.derived_ready()) {
    kernels::ngs_bin_adjoint<float>(plan, coarse, fine);
    return;
  }
  const int n_big = plan.n_big_active();
  const int n_fine = plan.n_fine_active;
  const bool write_once = plan.disjoint;
  if (!write_once) {
    const __m256 zero = _mm256_setzero_ps();
    int q = 0;
    for (; q + 8 <= 2 * n_fine; q += 8) _mm256_storeu_ps(fine + q, zero);
    for (; q < 2 * n_fine; ++q) fine[q] = 0.0f;
  }
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(plan.members[b].size());
    if (n == 0) continue;
    const float inv = 1.0f / static_cast<float>(n);
    const float cx = coarse[b] * inv, cy = coarse[n_big + b] * inv;
    for (int r = plan.big_runs[b]; r < plan.big_runs[b + 1]; ++r) {
      const kernels::MemberRun run = plan.member_runs[r];
      if (write_once) {
        run_set(fine + run.first, run.length, cx + 0.0f);
        run_set(fine + n_fine + run.first, run.length, cy + 0.0f);
      } else {
        run_add(fine + run.first, run.length, cx);
        run_add(fine + n_fine + run.first, run.length, cy);
      }
    }
  }
  if (write_once)
    for (int m : plan.unbinned) fine[m] = fine[n_fine + m] = 0.0f;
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
