// Shack-Hartmann Gamma, Gamma^T and the NGS binning of the Highway variants (kernels/
// shack_hartmann.hpp; docs/mathematics.md, "Shack-Hartmann Gamma"), written once for every
// Highway target.
//
// Gamma runs over the runs of consecutive active subapertures (finalize_plan): a run reads two
// adjacent phase rows contiguously and writes contiguous pieces of s^x and s^y, with the
// reference's operations in the reference's order (equal to the reference in float). Gamma^T
// gathers instead of scattering: corner (i, j) receives from subapertures (i-1, j-1), (i-1, j),
// (i, j-1) and (i, j), added in the reference's order from rows of half-slopes expanded onto the
// full n_sub grid (0 where inactive). Partial vectors run through the same formulas (tail-inl.h).
// Plans without runs, or wider than kMaxSub, go to the reference. The NGS binning reads and
// writes the fine slopes a member run at a time (finalize_ngs_binning).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "variants/highway/shack_hartmann_highway.cpp"
#include "hwy/foreach_target.h"  // IWYU pragma: keep

#include <cstdint>

#include "hwy/highway.h"
#include "variants/highway/tail-inl.h"
#include "kernels/kernel_table.hpp"

HWY_BEFORE_NAMESPACE();
namespace fewha::variant_highway::HWY_NAMESPACE {
namespace {

namespace hn = hwy::HWY_NAMESPACE;
using kernels::ActiveRun;
using kernels::NgsBinningPlan;
using kernels::ShackHartmannPlan;
using DF = hn::ScalableTag<float>;
using DI = hn::RebindToSigned<DF>;
using DD = hn::ScalableTag<double>;
using DFHalf = hn::Half<DF>;  // as many floats as DD has doubles

constexpr int kMaxSub = 2048;  // widest subaperture grid the stack rows of Gamma^T hold
constexpr int kMaxLanes = HWY_MAX_BYTES / sizeof(float);

bool PlanReady(const ShackHartmannPlan& plan) {
  return plan.runs_for_n_active == plan.n_active() &&
         static_cast<int>(plan.row_runs.size()) == plan.n_sub + 1 && plan.n_sub <= kMaxSub;
}

// count lanes of p (all when count == Lanes: a plain load).
HWY_INLINE hn::VFromD<DF> Load(const float* p, std::size_t count) {
  const DF d;
  return count == hn::Lanes(d) ? hn::LoadU(d, p) : LoadFirst(d, p, count);
}
HWY_INLINE void Store(hn::VFromD<DF> v, float* p, std::size_t count) {
  const DF d;
  if (count == hn::Lanes(d))
    hn::StoreU(v, d, p);
  else
    StoreFirst(v, d, p, count);
}

// Calls f(q, count) for the blocks of N lanes covering [0, n): count == N except the last.
template <class F>
HWY_INLINE void ForBlocks(int n, F f) {
  const int N = static_cast<int>(hn::Lanes(DF()));
  int q = 0;
  for (; q + N <= n; q += N) f(q, static_cast<std::size_t>(N));
  if (q < n) f(q, static_cast<std::size_t>(n - q));
}

// slopes = Gamma phase on subaperture rows [row_begin, row_end)
void ShackHartmannRows(const ShackHartmannPlan& plan, const float* phase, float* slopes,
                       int row_begin, int row_end) {
  if (!PlanReady(plan)) {
    kernels::shack_hartmann_rows<float>(plan, phase, slopes, row_begin, row_end);
    return;
  }
  const std::size_t stride = static_cast<std::size_t>(plan.n_sub) + 1;
  float* sx = slopes;
  float* sy = slopes + plan.n_active();
  const auto half = hn::Set(DF(), 0.5f);
  for (int r = plan.row_runs[row_begin]; r < plan.row_runs[row_end]; ++r) {
    const ActiveRun run = plan.runs[r];
    const float* top = phase + run.row * stride + run.col;  // phi_{i,j}, phi_{i,j+1}
    const float* bottom = top + stride;                     // phi_{i+1,j}, phi_{i+1,j+1}
    ForBlocks(run.length, [&](int q, std::size_t count) {
      const auto t0 = Load(top + q, count), t1 = Load(top + q + 1, count);
      const auto b0 = Load(bottom + q, count), b1 = Load(bottom + q + 1, count);
      Store(hn::Mul(half, hn::Add(hn::Sub(t1, t0), hn::Sub(b1, b0))), sx + run.first + q, count);
      Store(hn::Mul(half, hn::Add(hn::Sub(b0, t0), hn::Sub(b1, t1))), sy + run.first + q, count);
    });
  }
}

void ZeroRow(int padded, float* a) {
  const DF d;
  for (int j = 0; j < padded; j += static_cast<int>(hn::Lanes(d))) hn::Store(hn::Zero(d), d, a + j);
}

// a[0 .. n) = 0, exactly (no store past n); nothing for n <= 0.
void ZeroSpan(int n, float* a) {
  ForBlocks(n, [&](int j, std::size_t count) { Store(hn::Zero(DF()), a + j, count); });
}

// Half-slopes of subaperture row i onto a = [0, a_0 .. a_{n_sub-1}, 0 ...] (entry j + 1 is
// column j; 0 where inactive), likewise b; `padded` entries are written, each once: the gaps
// between the row's runs (ascending columns) zeroed, the runs stored.
void ExpandRow(const ShackHartmannPlan& plan, int i, const float* sx, const float* sy,
               int padded, float* a, float* b) {
  const auto half = hn::Set(DF(), 0.5f);
  int written = 0;  // entries [0, written) are done
  for (int r = plan.row_runs[i]; r < plan.row_runs[i + 1]; ++r) {
    const ActiveRun run = plan.runs[r];
    ZeroSpan(run.col + 1 - written, a + written);
    ZeroSpan(run.col + 1 - written, b + written);
    written = run.col + 1 + run.length;
    ForBlocks(run.length, [&](int q, std::size_t count) {
      Store(hn::Mul(half, Load(sx + run.first + q, count)), a + run.col + 1 + q, count);
      Store(hn::Mul(half, Load(sy + run.first + q, count)), b + run.col + 1 + q, count);
    });
  }
  ZeroSpan(padded - written, a + written);
  ZeroSpan(padded - written, b + written);
}

// phase = Gamma^T slopes on corner rows [row_begin, row_end)
void ShackHartmannAdjointRows(const ShackHartmannPlan& plan, const float* slopes, float* phase,
                              int row_begin, int row_end) {
  if (!PlanReady(plan)) {
    kernels::shack_hartmann_adjoint_rows<float>(plan, slopes, phase, row_begin, row_end);
    return;
  }
  const DF d;
  const int N = static_cast<int>(hn::Lanes(d));
  const int n_sub = plan.n_sub;
  const int n_corner = n_sub + 1;
  const std::size_t stride = static_cast<std::size_t>(n_corner);
  const float* sx = slopes;
  const float* sy = slopes + plan.n_active();
  // Corner blocks read expanded entries up to N * ceil(n_corner / N) (+1 unaligned); the rows are
  // zero beyond n_sub + 1.
  const int padded = (n_corner + N - 1) / N * N + N;
  HWY_ALIGN float rows[4][kMaxSub + 3 * kMaxLanes];
  float* prev_a = rows[0];  // subaperture row i - 1
  float* prev_b = rows[1];
  float* cur_a = rows[2];   // subaperture row i
  float* cur_b = rows[3];
  if (row_begin > 0) {  // corner row i also receives from subaperture row i - 1
    ExpandRow(plan, row_begin - 1, sx, sy, padded, prev_a, prev_b);
  } else {
    ZeroRow(padded, prev_a);
    ZeroRow(padded, prev_b);
  }
  for (int i = row_begin; i < row_end; ++i) {
    if (i < n_sub) {
      ExpandRow(plan, i, sx, sy, padded, cur_a, cur_b);
    } else {
      ZeroRow(padded, cur_a);
      ZeroRow(padded, cur_b);
    }
    float* out_row = phase + i * stride;
    ForBlocks(n_corner, [&](int j, std::size_t count) {
      // Entry j of an expanded row is subaperture column j - 1, entry j + 1 is column j.
      const auto pa0 = hn::Load(d, prev_a + j), pb0 = hn::Load(d, prev_b + j);
      const auto pa1 = hn::LoadU(d, prev_a + j + 1), pb1 = hn::LoadU(d, prev_b + j + 1);
      const auto ca0 = hn::Load(d, cur_a + j), cb0 = hn::Load(d, cur_b + j);
      const auto ca1 = hn::LoadU(d, cur_a + j + 1), cb1 = hn::LoadU(d, cur_b + j + 1);
      const auto from_up_left = hn::Add(pa0, pb0);         // a + b
      const auto from_up = hn::Add(hn::Neg(pa1), pb1);     // -a + b
      const auto from_left = hn::Sub(ca0, cb0);            // a - b
      const auto from_here = hn::Sub(hn::Neg(ca1), cb1);  // -a - b
      Store(hn::Add(hn::Add(hn::Add(from_up_left, from_up), from_left), from_here), out_row + j,
            count);
    });
    float* t = prev_a;
    prev_a = cur_a;
    cur_a = t;
    t = prev_b;
    prev_b = cur_b;
    cur_b = t;
  }
}

void ShackHartmann(const ShackHartmannPlan& plan, const float* phase, float* slopes) {
  ShackHartmannRows(plan, phase, slopes, 0, plan.n_sub);
}

void ShackHartmannAdjoint(const ShackHartmannPlan& plan, const float* slopes, float* phase) {
  ShackHartmannAdjointRows(plan, slopes, phase, 0, plan.n_sub + 1);
}

// Calls f(first, count) for the pieces of big subaperture b's member runs (finalize_ngs_binning):
// each run in blocks of N lanes from its start, the last one shorter. A piece is a contiguous
// load or store, so no index is read and no gather is needed.
template <class F>
HWY_INLINE void ForRunPieces(const NgsBinningPlan& plan, int b, F f) {
  for (int r = plan.big_runs[b]; r < plan.big_runs[b + 1]; ++r) {
    const kernels::MemberRun run = plan.member_runs[r];
    ForBlocks(run.length, [&](int q, std::size_t count) { f(run.first + q, count); });
  }
}

// sum += v[first, first + length) in double lanes (both halves of a float vector widened).
HWY_INLINE void AddPiece(const float* v, int first, std::size_t length, hn::VFromD<DD>& sum) {
  const auto f = Load(v + first, length);
#if HWY_TARGET == HWY_SCALAR  // one lane: nothing to halve
  sum = hn::Add(sum, hn::PromoteTo(DD(), f));
#else
  const DFHalf dh;
  sum = hn::Add(sum, hn::Add(hn::PromoteTo(DD(), hn::LowerHalf(dh, f)),
                             hn::PromoteTo(DD(), hn::UpperHalf(dh, f))));
#endif
}

// coarse = B fine: means of the members' fine slopes (0 for a big subaperture without members).
// A big subaperture has ~1000 members: the sums run in double lanes (a float sum would lose
// digits to their count), the lanes added in a fixed order at the end. Plans without their
// derived runs go to the reference.
void NgsBin(const NgsBinningPlan& plan, const float* fine, float* coarse) {
  if (!plan.derived_ready()) {
    kernels::ngs_bin<float>(plan, fine, coarse);
    return;
  }
  const DD dd;
  const int n_big = plan.n_big_active();
  const float* fine_y = fine + plan.n_fine_active;
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(plan.members[b].size());
    auto sum_x = hn::Zero(dd), sum_y = hn::Zero(dd);
    ForRunPieces(plan, b, [&](int first, std::size_t length) {
      AddPiece(fine, first, length, sum_x);
      AddPiece(fine_y, first, length, sum_y);
    });
    const float inv = n == 0 ? 0.0f : 1.0f / static_cast<float>(n);
    coarse[b] = static_cast<float>(hn::GetLane(hn::SumOfLanes(dd, sum_x))) * inv;
    coarse[n_big + b] = static_cast<float>(hn::GetLane(hn::SumOfLanes(dd, sum_y))) * inv;
  }
}

// fine = B^T coarse: each member gets its big subaperture's slope / member count. With disjoint
// big subapertures every fine slope is written once: members take the value + 0 (-0 becomes +0,
// bitwise the 0 + value of a zero pass), unbinned ones 0. Otherwise zero, then add (as the
// reference does; a run holds distinct indices). Plans without their derived runs go to the
// reference.
void NgsBinAdjoint(const NgsBinningPlan& plan, const float* coarse, float* fine) {
  if (!plan.derived_ready()) {
    kernels::ngs_bin_adjoint<float>(plan, coarse, fine);
    return;
  }
  const DF d;
  const int n_big = plan.n_big_active();
  const int n_fine = plan.n_fine_active;
  float* fine_y = fine + n_fine;
  if (plan.disjoint) {
    for (int b = 0; b < n_big; ++b) {
      const int n = static_cast<int>(plan.members[b].size());
      if (n == 0) continue;
      const float inv = 1.0f / static_cast<float>(n);
      const auto cx = hn::Add(hn::Set(d, coarse[b] * inv), hn::Zero(d));
      const auto cy = hn::Add(hn::Set(d, coarse[n_big + b] * inv), hn::Zero(d));
      ForRunPieces(plan, b, [&](int first, std::size_t length) {
        Store(cx, fine + first, length);
        Store(cy, fine_y + first, length);
      });
    }
    for (int m : plan.unbinned) fine[m] = fine_y[m] = 0.0f;
    return;
  }
  ForBlocks(2 * n_fine, [&](int q, std::size_t count) { Store(hn::Zero(d), fine + q, count); });
  for (int b = 0; b < n_big; ++b) {
    const int n = static_cast<int>(plan.members[b].size());
    if (n == 0) continue;
    const float inv = 1.0f / static_cast<float>(n);
    const auto cx = hn::Set(d, coarse[b] * inv), cy = hn::Set(d, coarse[n_big + b] * inv);
    ForRunPieces(plan, b, [&](int first, std::size_t length) {
      Store(hn::Add(Load(fine + first, length), cx), fine + first, length);
      Store(hn::Add(Load(fine_y + first, length), cy), fine_y + first, length);
    });
  }
}

}  // namespace

void RegisterShackHartmann(KernelTable<float>& t) {
  t.shack_hartmann = &ShackHartmann;
  t.shack_hartmann_adjoint = &ShackHartmannAdjoint;
  t.shack_hartmann_rows = &ShackHartmannRows;
  t.shack_hartmann_adjoint_rows = &ShackHartmannAdjointRows;
  t.ngs_bin = &NgsBin;
  t.ngs_bin_adjoint = &NgsBinAdjoint;
}

}  // namespace fewha::variant_highway::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "variants/highway/dispatch.hpp"

namespace fewha::variant_highway {

bool register_shack_hartmann(Target target, KernelTable<float>& table) {
  return FEWHA_HWY_REGISTER(target, RegisterShackHartmann, table);
}

}  // namespace fewha::variant_highway
#endif  // HWY_ONCE
