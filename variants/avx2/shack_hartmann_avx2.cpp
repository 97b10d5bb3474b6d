// Shack-Hartmann Gamma, Gamma^T and the NGS binning of the `avx2` variant (docs/mathematics.md, "Shack-Hartmann Gamma").
//
// Gamma works on the runs of consecutive active subapertures of the plan (finalize_plan): a run
// of row i reads two adjacent phase rows contiguously and writes a contiguous piece of s^x and
// s^y, 8 subapertures per step, with the reference's operations in the reference's order (so
// the float results equal the scalar reference's). Gamma^T gathers instead of scattering: corner
// (i, j) receives from subapertures (i-1, j-1), (i-1, j), (i, j-1), (i, j), added in the
// reference's order, each corner row read straight from the slopes of the runs of the two
// subaperture rows it touches (0 where inactive) and written once. Plans without runs go to the
// reference. The NGS binning reads and writes the fine slopes a member run at a time
// (finalize_ngs_binning).
// Raw pointers only (variants/README.md).
#include <immintrin.h>

#include <cstddef>
#include <cstring>

#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {

namespace {

using kernels::ActiveRun;
using kernels::NgsBinningPlan;
using kernels::ShackHartmannPlan;

// Lanes [0, n) of an 8-lane block set.
inline __m256i first_lanes(int n) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

inline bool plan_ready(const ShackHartmannPlan& plan) {
  return plan.runs_for_n_active == plan.n_active() &&
         static_cast<int>(plan.row_runs.size()) == plan.n_sub + 1 &&
         static_cast<int>(plan.row_pieces.size()) == plan.n_sub + 2;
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

// s/2 and -s/2, kept as products: the compiler may not fuse them into the adds that follow
// (a multiply-add would round once where the reference rounds twice, for subnormal half-slopes).
inline __m256 times(__m256 factor, __m256 v) {
  __m256 product = _mm256_mul_ps(factor, v);
  asm("" : "+x"(product));
  return product;
}

// Corner values of a block from the raw slopes of the subaperture rows above (up_*) and below
// it, lanes `left` at column j - 1 + k and `here` at column j + k, in the reference's order:
// ((from (i-1, j-1) + from (i-1, j)) + from (i, j-1)) + from (i, j) with from_up_left = a + b,
// from_up = -a + b, from_left = a - b, from_here = -a - b for a = s^x / 2, b = s^y / 2 (-a as
// (-1/2) s^x, bitwise -(s^x / 2)).
inline __m256 corner_values(__m256 up_x_left, __m256 up_x_here, __m256 up_y_left, __m256 up_y_here,
                            __m256 x_left, __m256 x_here, __m256 y_left, __m256 y_here) {
  const __m256 half = _mm256_set1_ps(0.5f), minus_half = _mm256_set1_ps(-0.5f);
  const __m256 from_up_left = _mm256_add_ps(times(half, up_x_left), times(half, up_y_left));
  const __m256 from_up = _mm256_add_ps(times(minus_half, up_x_here), times(half, up_y_here));
  const __m256 from_left = _mm256_sub_ps(times(half, x_left), times(half, y_left));
  const __m256 from_here = _mm256_sub_ps(times(minus_half, x_here), times(half, y_here));
  return _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(from_up_left, from_up), from_left), from_here);
}

// The lane masks of a kEdge piece, from its four lane bitmaps read as one word (byte 0:
// up_left, 1: up_here, 2: down_left, 3: down_here): lane k of mask b has bit k of byte b.
struct EdgeLanes {
  __m256i up_left, up_here, down_left, down_here;
};
inline EdgeLanes edge_lanes(const kernels::AdjointPiece& piece) {
  static_assert(offsetof(kernels::AdjointPiece, down_here) == offsetof(kernels::AdjointPiece, up_left) + 3,
                "the four lane bitmaps are consecutive bytes");
  int bits;
  std::memcpy(&bits, &piece.up_left, sizeof bits);
  const __m256i all = _mm256_set1_epi32(bits);
  const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  const auto lanes = [&](int byte) {
    const __m256i b = _mm256_slli_epi32(bit, 8 * byte);
    return _mm256_cmpeq_epi32(_mm256_and_si256(all, b), b);
  };
  return {lanes(0), lanes(1), lanes(2), lanes(3)};
}

// Corners col .. col + length - 1 (length >= 8) of a kPlain piece, 8 at a time, the last block
// overlapping the one before (the same values again); a row the piece does not read is +0.
template <bool kUp, bool kDown>
inline void plain_piece(const kernels::AdjointPiece& piece, const float* sx, const float* sy,
                        float* out_row) {
  const __m256 zero = _mm256_setzero_ps();
  // Column c of row i - 1 is slope up + c, of row i down + c.
  const std::ptrdiff_t up = piece.up_at, down = piece.down_at;
  const auto store = [&](std::ptrdiff_t c) {
    _mm256_storeu_ps(out_row + c,
                     corner_values(kUp ? _mm256_loadu_ps(sx + (up + c - 1)) : zero, kUp ? _mm256_loadu_ps(sx + (up + c)) : zero,
                                   kUp ? _mm256_loadu_ps(sy + (up + c - 1)) : zero, kUp ? _mm256_loadu_ps(sy + (up + c)) : zero,
                                   kDown ? _mm256_loadu_ps(sx + (down + c - 1)) : zero, kDown ? _mm256_loadu_ps(sx + (down + c)) : zero,
                                   kDown ? _mm256_loadu_ps(sy + (down + c - 1)) : zero, kDown ? _mm256_loadu_ps(sy + (down + c)) : zero));
  };
  const int end = piece.col + piece.length;
  int c = piece.col;
  for (; c + 8 <= end; c += 8) store(c);
  if (c < end) store(end - 8);
}

// phase = Gamma^T slopes on corner rows [row_begin, row_end), streamed: each corner row is a
// sequence of pieces (finalize_plan) read straight from the slopes of the runs of subaperture
// rows i - 1 and i, and each corner written once (a kPlain piece's last block again, with the
// same values): kZero pieces as zeros, kPlain ones with plain loads, the kEdge pieces between
// them (the runs' ends, up to 8 corners) with masked loads and a masked store.
void shack_hartmann_adjoint_rows_avx2(const ShackHartmannPlan& plan, const float* slopes,
                                      float* phase, int row_begin, int row_end) {
  if (!plan_ready(plan)) {
    kernels::shack_hartmann_adjoint_rows<float>(plan, slopes, phase, row_begin, row_end);
    return;
  }
  using kernels::AdjointPiece;
  const std::size_t stride = static_cast<std::size_t>(plan.n_sub) + 1;
  const float* sx = slopes;
  const float* sy = slopes + plan.n_active();
  const AdjointPiece* pieces = plan.adjoint_pieces.data();
  __m256 zero = _mm256_setzero_ps();
  asm("" : "+x"(zero));  // a vector, not a constant: the short zero stretches stay stores, no memset calls
  const int* row_pieces = plan.row_pieces.data();
  for (int i = row_begin; i < row_end; ++i) {
    float* out_row = phase + i * stride;
    const AdjointPiece* const row_end_piece = pieces + row_pieces[i + 1];
    for (const AdjointPiece* next = pieces + row_pieces[i]; next != row_end_piece; ++next) {
      const AdjointPiece& piece = *next;
      if (piece.kind == AdjointPiece::kEdge) {
        // Lane k is corner col + k: columns col + k - 1 (left) and col + k (here).
        const std::ptrdiff_t up = piece.up_at + piece.col, down = piece.down_at + piece.col;
        const EdgeLanes on = edge_lanes(piece);
        _mm256_maskstore_ps(
            out_row + piece.col, first_lanes(piece.length),
            corner_values(_mm256_maskload_ps(sx + (up - 1), on.up_left), _mm256_maskload_ps(sx + up, on.up_here),
                          _mm256_maskload_ps(sy + (up - 1), on.up_left), _mm256_maskload_ps(sy + up, on.up_here),
                          _mm256_maskload_ps(sx + (down - 1), on.down_left), _mm256_maskload_ps(sx + down, on.down_here),
                          _mm256_maskload_ps(sy + (down - 1), on.down_left), _mm256_maskload_ps(sy + down, on.down_here)));
      } else if (piece.kind == AdjointPiece::kPlain) {
        if (piece.up_here && piece.down_here)
          plain_piece<true, true>(piece, sx, sy, out_row);
        else if (piece.up_here)
          plain_piece<true, false>(piece, sx, sy, out_row);
        else
          plain_piece<false, true>(piece, sx, sy, out_row);
      } else {  // kZero: +0, what the sum of four zero contributions gives
        const int end = piece.col + piece.length;
        int c = piece.col;
        for (; c + 8 <= end; c += 8) _mm256_storeu_ps(out_row + c, zero);
        if (c < end) _mm256_storeu_ps(out_row + end - 8, zero);
      }
    }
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
