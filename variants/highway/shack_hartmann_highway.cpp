// Shack-Hartmann Gamma, Gamma^T and the NGS binning of the Highway variants (kernels/
// shack_hartmann.hpp; docs/mathematics.md, "Shack-Hartmann Gamma"), written once for every
// Highway target.
//
// Gamma runs over the runs of consecutive active subapertures (finalize_plan): a run reads two
// adjacent phase rows contiguously and writes contiguous pieces of s^x and s^y, with the
// reference's operations in the reference's order (equal to the reference in float). Gamma^T
// gathers instead of scattering: corner (i, j) receives from subapertures (i-1, j-1), (i-1, j),
// (i, j-1) and (i, j), added in the reference's order, each corner row read straight from the
// slopes of the runs of the two subaperture rows it touches (0 where inactive) and written once,
// piece by piece (finalize_plan). Partial vectors run through the same formulas (tail-inl.h).
// Plans without runs go to the reference. The NGS binning reads and writes the fine slopes a
// member run at a time (finalize_ngs_binning).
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


bool PlanReady(const ShackHartmannPlan& plan) {
  return plan.runs_for_n_active == plan.n_active() &&
         static_cast<int>(plan.row_runs.size()) == plan.n_sub + 1;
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

#undef FEWHA_HWY_STREAMED_ADJOINT
#if HWY_TARGET == HWY_AVX2 || HWY_TARGET <= HWY_AVX3
#define FEWHA_HWY_STREAMED_ADJOINT 1
// s/2 or -s/2, kept a product: the compiler may not fuse it into the add that follows (a
// multiply-add would round once where the reference rounds twice, for subnormal half-slopes).
template <class V>
HWY_INLINE V Times(V factor, V v) {
  V product = hn::Mul(factor, v);
  asm("" : "+v"(product.raw));
  return product;
}

// Corner values from the raw slopes of the subaperture rows above (up_*) and below a block,
// lanes *_left at columns c - 1, *_here at c, in the reference's order: ((from (i-1, j-1) +
// from (i-1, j)) + from (i, j-1)) + from (i, j), with from_up_left = a + b, from_up = -a + b,
// from_left = a - b, from_here = -a - b for a = s^x / 2, b = s^y / 2 (-a as (-1/2) s^x, bitwise
// -(s^x / 2)).
template <class D, class V = hn::VFromD<D>>
HWY_INLINE V CornerValues(D d, V up_x_left, V up_x_here, V up_y_left, V up_y_here, V x_left,
                          V x_here, V y_left, V y_here) {
  const V half = hn::Set(d, 0.5f), minus_half = hn::Set(d, -0.5f);
  const V from_up_left = hn::Add(Times(half, up_x_left), Times(half, up_y_left));
  const V from_up = hn::Add(Times(minus_half, up_x_here), Times(half, up_y_here));
  const V from_left = hn::Sub(Times(half, x_left), Times(half, y_left));
  const V from_here = hn::Sub(Times(minus_half, x_here), Times(half, y_here));
  return hn::Add(hn::Add(hn::Add(from_up_left, from_up), from_left), from_here);
}

// Corners col .. col + length - 1 (length >= 8) of a kPlain piece in blocks of d's lanes, the
// last overlapping the one before (the same values again); a row the piece does not read is +0.
// False when the piece is shorter than one block of d.
template <bool kUp, bool kDown, class D>
HWY_INLINE bool PlainPiece(D d, const kernels::AdjointPiece& piece, const float* sx,
                           const float* sy, float* out_row) {
  const int n = static_cast<int>(hn::Lanes(d));
  if (piece.length < n) return false;
  const auto zero = hn::Zero(d);
  // Column c of row i - 1 is slope up + c, of row i down + c.
  const std::ptrdiff_t up = piece.up_at, down = piece.down_at;
  const auto store = [&](std::ptrdiff_t c) {
    hn::StoreU(CornerValues(d, kUp ? hn::LoadU(d, sx + (up + c - 1)) : zero,
                            kUp ? hn::LoadU(d, sx + (up + c)) : zero,
                            kUp ? hn::LoadU(d, sy + (up + c - 1)) : zero,
                            kUp ? hn::LoadU(d, sy + (up + c)) : zero,
                            kDown ? hn::LoadU(d, sx + (down + c - 1)) : zero,
                            kDown ? hn::LoadU(d, sx + (down + c)) : zero,
                            kDown ? hn::LoadU(d, sy + (down + c - 1)) : zero,
                            kDown ? hn::LoadU(d, sy + (down + c)) : zero),
               d, out_row + c);
  };
  const int end = piece.col + piece.length;
  int c = piece.col;
  for (; c + n <= end; c += n) store(c);
  if (c < end) store(end - n);
  return true;
}

template <bool kUp, bool kDown>
HWY_INLINE void Plain(const kernels::AdjointPiece& piece, const float* sx, const float* sy,
                      float* out_row) {
  // Full vectors, or (AVX3, a piece of 8 to 15 corners) 8 lanes.
  if (!PlainPiece<kUp, kDown>(DF(), piece, sx, sy, out_row))
    PlainPiece<kUp, kDown>(hn::CappedTag<float, 8>(), piece, sx, sy, out_row);
}
#else
#define FEWHA_HWY_STREAMED_ADJOINT 0
#endif

// phase = Gamma^T slopes on corner rows [row_begin, row_end), streamed: each corner row is a
// sequence of pieces (finalize_plan) read straight from the slopes of the runs of subaperture
// rows i - 1 and i, each corner written once (a kPlain piece's last block again, with the same
// values): kZero pieces as zeros, kPlain ones with plain loads, the kEdge pieces between them
// (the runs' ends, up to 8 corners) with masked loads and a masked store of 8 lanes. The other
// targets (without fault-free masked loads; only AVX2 and AVX3 are registered,
// variants/highway/dispatch.hpp) take the reference.
void ShackHartmannAdjointRows(const ShackHartmannPlan& plan, const float* slopes, float* phase,
                              int row_begin, int row_end) {
#if FEWHA_HWY_STREAMED_ADJOINT
  if (!PlanReady(plan) || static_cast<int>(plan.row_pieces.size()) != plan.n_sub + 2) {
#else
  {
#endif
    kernels::shack_hartmann_adjoint_rows<float>(plan, slopes, phase, row_begin, row_end);
    return;
  }
#if FEWHA_HWY_STREAMED_ADJOINT
  using kernels::AdjointPiece;
  const hn::CappedTag<float, 8> d8;  // the lanes of an edge piece
  const DF d;
  const int N = static_cast<int>(hn::Lanes(d));
  const std::size_t stride = static_cast<std::size_t>(plan.n_sub) + 1;
  const float* sx = slopes;
  const float* sy = slopes + plan.n_active();
  const AdjointPiece* pieces = plan.adjoint_pieces.data();
  const int* row_pieces = plan.row_pieces.data();
  for (int i = row_begin; i < row_end; ++i) {
    float* out_row = phase + i * stride;
    const AdjointPiece* const row_end_piece = pieces + row_pieces[i + 1];
    for (const AdjointPiece* next = pieces + row_pieces[i]; next != row_end_piece; ++next) {
      const AdjointPiece& piece = *next;
      if (piece.kind == AdjointPiece::kEdge) {
        // Lane k is corner col + k: columns col + k - 1 (left) and col + k (here).
        const std::ptrdiff_t up = piece.up_at + piece.col, down = piece.down_at + piece.col;
        const auto up_left = hn::LoadMaskBits(d8, &piece.up_left);
        const auto up_here = hn::LoadMaskBits(d8, &piece.up_here);
        const auto down_left = hn::LoadMaskBits(d8, &piece.down_left);
        const auto down_here = hn::LoadMaskBits(d8, &piece.down_here);
        hn::BlendedStore(
            CornerValues(d8, hn::MaskedLoad(up_left, d8, sx + (up - 1)), hn::MaskedLoad(up_here, d8, sx + up),
                         hn::MaskedLoad(up_left, d8, sy + (up - 1)), hn::MaskedLoad(up_here, d8, sy + up),
                         hn::MaskedLoad(down_left, d8, sx + (down - 1)), hn::MaskedLoad(down_here, d8, sx + down),
                         hn::MaskedLoad(down_left, d8, sy + (down - 1)), hn::MaskedLoad(down_here, d8, sy + down)),
            hn::FirstN(d8, static_cast<std::size_t>(piece.length)), d8, out_row + piece.col);
      } else if (piece.kind == AdjointPiece::kPlain) {
        if (piece.up_here && piece.down_here)
          Plain<true, true>(piece, sx, sy, out_row);
        else if (piece.up_here)
          Plain<true, false>(piece, sx, sy, out_row);
        else
          Plain<false, true>(piece, sx, sy, out_row);
      } else {  // kZero (length >= 8): +0, what the sum of four zero contributions gives
        const int end = piece.col + piece.length;
        if (piece.length < N) {
          const auto zero8 = hn::Zero(d8);
          hn::StoreU(zero8, d8, out_row + piece.col);
          hn::StoreU(zero8, d8, out_row + end - 8);
          continue;
        }
        const auto zero = hn::Zero(d);
        int c = piece.col;
        for (; c + N <= end; c += N) hn::StoreU(zero, d, out_row + c);
        if (c < end) hn::StoreU(zero, d, out_row + end - N);
      }
    }
  }
#endif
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
