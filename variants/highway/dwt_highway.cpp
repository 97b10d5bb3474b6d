// 2-D periodic db3 DWT of the Highway variants (kernels/dwt.hpp; docs/mathematics.md, "Wavelets
// W and the prior D"), written once for every Highway target. Same mathematics and Mallat layout
// as the reference; only the order of the float additions differs. The algorithm is the avx2
// variant's (variants/avx2/dwt_avx2.cpp), in width-agnostic form:
// - Column passes combine whole rows (6 for analysis, 3 + 3 for synthesis), vectorised over x.
// - Analysis row pass: in terms of the periodic extension e[j] = x[(j - 2) mod m] split into its
//   even and odd samples,
//     a[i] = h5 even[i] + h4 odd[i] + h3 even[i+1] + h2 odd[i+1] + h1 even[i+2] + h0 odd[i+2].
//   Rows with m/2 >= N compute a and d together in registers (N/2 pairs per vector, each sample
//   duplicated into its lane pair, alternating taps; ConcatEven/ConcatOdd separate a and d);
//   shorter rows are split into `line` (LoadInterleaved2) and filtered from there.
// - Synthesis row pass (the exact adjoint, gather form): sample 2p + s gets taps 1 - s, 3 - s,
//   5 - s of the coefficients p - 1, p, p + 1 (mod m/2), the extension A[q] = a[(q - 1) mod m/2]
//   (and D) read in place (a lane rotation at the row ends) when m/2 fills a vector, else copied
//   to `line`; even and odd samples are interleaved on the store (StoreInterleaved2).
// - Synthesis column pass: output rows 2p and 2p + 1 together (the same 6 coefficient rows), the
//   level's approximation and its details read from two arrays (W^-1 copies nothing).
// Every output element is written exactly once. Rows shorter than a vector and the last partial
// vector of a row go through the same formulas (tail-inl.h; the interleaving steps of a partial
// vector pass through a stack copy). Scratch: the m x m intermediate in `work`, the extended
// line in the caller's `line` (dwt_line_size(m)); nothing is allocated. Invalid sizes are handed
// to the reference, which throws.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "variants/highway/dwt_highway.cpp"
#include "hwy/foreach_target.h"  // IWYU pragma: keep

#include <cstring>

#include "hwy/highway.h"
#include "variants/highway/tail-inl.h"
#include "kernels/dwt.hpp"
#include "kernels/dwt_levels.hpp"
#include "kernels/kernel_table.hpp"

HWY_BEFORE_NAMESPACE();
namespace fewha::variant_highway::HWY_NAMESPACE {
namespace {

namespace hn = hwy::HWY_NAMESPACE;
using DF = hn::ScalableTag<float>;
using VF = hn::VFromD<DF>;
using IndicesF = decltype(hn::SetTableIndices(DF(), static_cast<const int32_t*>(nullptr)));
using MaskF = decltype(hn::FirstN(DF(), 1));
constexpr int kMaxLanes = HWY_MAX_BYTES / sizeof(float);

// db3 filters in float (kernels/dwt_filters.hpp): lo = dec_lo, hi[k] = (-1)^(k+1) lo[5 - k].
constexpr const float* kLo = kernels::kDb3Lo<float>;
constexpr const float* kHi = kernels::kDb3Hi<float>;
using kernels::dwt_wrap;  // for idx >= -m, outside inner loops

HWY_INLINE VF Load(const float* p, std::size_t count) {
  const DF d;
  return count == hn::Lanes(d) ? hn::LoadU(d, p) : LoadFirst(d, p, count);
}
HWY_INLINE void Store(VF v, float* p, std::size_t count) {
  const DF d;
  if (count == hn::Lanes(d))
    hn::StoreU(v, d, p);
  else
    StoreFirst(v, d, p, count);
}

// Calls f(i, count) for the blocks of N lanes covering [0, n): count == N except the last.
template <class F>
HWY_INLINE void ForBlocks(int n, F f) {
  const int N = static_cast<int>(hn::Lanes(DF()));
  int i = 0;
  for (; i + N <= n; i += N) f(i, static_cast<std::size_t>(N));
  if (i < n) f(i, static_cast<std::size_t>(n - i));
}

// ---- analysis --------------------------------------------------------------------------------

// even[p] = x[(2p - 2) mod m], odd[p] = x[(2p - 1) mod m] for p in [0, m/2 + 2).
void SplitPeriodicExtension(int m, const float* x, float* even, float* odd) {
  const DF d;
  const int half = m / 2;
  even[0] = x[m - 2];
  odd[0] = x[m - 1];
  ForBlocks(half, [&](int p, std::size_t count) {
    VF ev, od;
    if (count == hn::Lanes(d)) {
      hn::LoadInterleaved2(d, x + 2 * p, ev, od);
    } else {  // the 2 count samples left, through a stack copy
      HWY_ALIGN float pairs[2 * kMaxLanes] = {};
      std::memcpy(pairs, x + 2 * p, 2 * count * sizeof(float));
      hn::LoadInterleaved2(d, pairs, ev, od);
    }
    Store(ev, even + 1 + p, count);
    Store(od, odd + 1 + p, count);
  });
  even[half + 1] = x[0];
  odd[half + 1] = x[1];
}

// Row pass through the split extension in `line` (m + 4 floats): rows [r0, r1) of src (stride
// src_stride) -> the same rows of dst (stride m), low-pass half first.
void AnalyseRowsSplit(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                 float* line) {
  const DF d;
  const int half = m / 2;
  float* even = line;
  float* odd = line + half + 2;
  VF lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  for (int y = r0; y < r1; ++y) {
    SplitPeriodicExtension(m, src + static_cast<std::size_t>(y) * src_stride, even, odd);
    float* a = dst + static_cast<std::size_t>(y) * m;
    float* dd = a + half;
    ForBlocks(half, [&](int i, std::size_t count) {
      const VF e0 = Load(even + i, count), o0 = Load(odd + i, count);
      const VF e1 = Load(even + i + 1, count), o1 = Load(odd + i + 1, count);
      const VF e2 = Load(even + i + 2, count), o2 = Load(odd + i + 2, count);
      VF va = hn::Mul(lo[5], e0), vd = hn::Mul(hi[5], e0);
      va = hn::MulAdd(lo[4], o0, va);
      vd = hn::MulAdd(hi[4], o0, vd);
      va = hn::MulAdd(lo[3], e1, va);
      vd = hn::MulAdd(hi[3], e1, vd);
      va = hn::MulAdd(lo[2], o1, va);
      vd = hn::MulAdd(hi[2], o1, vd);
      va = hn::MulAdd(lo[1], e2, va);
      vd = hn::MulAdd(hi[1], e2, vd);
      va = hn::MulAdd(lo[0], o2, va);
      vd = hn::MulAdd(hi[0], o2, vd);
      Store(va, a + i, count);
      Store(vd, dd + i, count);
    });
  }
}

#if HWY_TARGET != HWY_SCALAR
// a[i + q] and d[i + q], q in [0, N/2), interleaved {a, d, a, d, ...}, from v_t = x[2i - 2 + t ..]
// (t = 0, 2, 4): step s = 0..5 of both sums takes sample x[2(i + q) - 2 + s] (even[] and odd[]
// of the split extension in turn), duplicated into the lane pair (a, d) by DupEven / DupOdd,
// times {lo[5 - s], hi[5 - s], ...}: the same products in the same order as AnalyseRowsSplit.
HWY_INLINE VF AnalysePairs(VF v0, VF v2, VF v4, const VF coef[6]) {
  VF acc = hn::Mul(coef[0], hn::DupEven(v0));
  acc = hn::MulAdd(coef[1], hn::DupOdd(v0), acc);
  acc = hn::MulAdd(coef[2], hn::DupEven(v2), acc);
  acc = hn::MulAdd(coef[3], hn::DupOdd(v2), acc);
  acc = hn::MulAdd(coef[4], hn::DupEven(v4), acc);
  return hn::MulAdd(coef[5], hn::DupOdd(v4), acc);
}

// Row pass: rows [r0, r1) of src (stride src_stride) -> the same rows of dst (stride m), low-pass
// half first. Rows with m/2 >= N are filtered in registers (AnalysePairs: no split copy, whose
// stores the filter's straddling loads would wait for); the two loads that wrap around the row,
// x[-2 ..] and x[m - N + 2 ..], are blends of two loads rotated by 2 lanes. Shorter rows go
// through AnalyseRowsSplit.
void AnalyseRows(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                 float* line) {
  const DF d;
  const int n = static_cast<int>(hn::Lanes(d));
  const int half = m / 2;
  if (half < n) {
    AnalyseRowsSplit(m, src, src_stride, dst, r0, r1, line);
    return;
  }
  VF coef[6];
  HWY_ALIGN float taps[kMaxLanes];
  for (int s = 0; s < 6; ++s) {
    for (int q = 0; q < n; ++q) taps[q] = q % 2 == 0 ? kLo[5 - s] : kHi[5 - s];
    coef[s] = hn::Load(d, taps);
  }
  HWY_ALIGN int32_t right[kMaxLanes], left[kMaxLanes];
  for (int q = 0; q < n; ++q) {
    right[q] = (q + n - 2) % n;
    left[q] = (q + 2) % n;
  }
  const IndicesF rotate_right = hn::SetTableIndices(d, right);
  const IndicesF rotate_left = hn::SetTableIndices(d, left);
  const MaskF head_lanes = hn::FirstN(d, static_cast<std::size_t>(n - 2));
  const MaskF tail_lanes = hn::FirstN(d, 2);
  const int last = half - n;
  for (int y = r0; y < r1; ++y) {
    const float* x = src + static_cast<std::size_t>(y) * src_stride;
    float* a = dst + static_cast<std::size_t>(y) * m;
    float* dd = a + half;
    const VF row_start = hn::LoadU(d, x), row_end = hn::LoadU(d, x + m - n);
    // {x[m-2], x[m-1], x[0 .. N-2)} and {x[m-N+2 .. m), x[0], x[1]}
    const VF head = hn::TableLookupLanes(hn::IfThenElse(head_lanes, row_start, row_end),
                                         rotate_right);
    const VF tail = hn::TableLookupLanes(hn::IfThenElse(tail_lanes, row_start, row_end),
                                         rotate_left);
    for (int i = 0; i < half; i += n) {  // half >= N, both powers of two: whole vectors
      const float* e = x + 2 * i - 2;
      const VF first = AnalysePairs(i == 0 ? head : hn::LoadU(d, e), hn::LoadU(d, e + 2),
                                    hn::LoadU(d, e + 4), coef);
      const VF second = AnalysePairs(hn::LoadU(d, e + n), hn::LoadU(d, e + n + 2),
                                     i == last ? tail : hn::LoadU(d, e + n + 4), coef);
      hn::StoreU(hn::ConcatEven(d, second, first), d, a + i);
      hn::StoreU(hn::ConcatOdd(d, second, first), d, dd + i);
    }
  }
}
#else
void AnalyseRows(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                 float* line) {
  AnalyseRowsSplit(m, src, src_stride, dst, r0, r1, line);
}
#endif

// Column pass: output row i = sum_k h[k] src row (2i + 3 - k) mod m (src stride m), written to
// dst rows i (low-pass) and m/2 + i (high-pass), stride dst_stride; i in [i0, i1).
void AnalyseColumns(int m, const float* src, float* dst, int dst_stride, int i0, int i1) {
  const DF d;
  const int half = m / 2;
  VF lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  for (int i = i0; i < i1; ++i) {
    const float* r[6];
    for (int k = 0; k < 6; ++k)
      r[k] = src + static_cast<std::size_t>(dwt_wrap(2 * i + 3 - k, m)) * m;
    float* a = dst + static_cast<std::size_t>(i) * dst_stride;
    float* dd = dst + static_cast<std::size_t>(half + i) * dst_stride;
    ForBlocks(m, [&](int x, std::size_t count) {
      VF v = Load(r[0] + x, count);
      VF va = hn::Mul(lo[0], v), vd = hn::Mul(hi[0], v);
      for (int k = 1; k < 6; ++k) {
        v = Load(r[k] + x, count);
        va = hn::MulAdd(lo[k], v, va);
        vd = hn::MulAdd(hi[k], v, vd);
      }
      Store(va, a + x, count);
      Store(vd, dd + x, count);
    });
  }
}

// ---- synthesis (the adjoint, gather form) ----------------------------------------------------

// The three coefficient rows of output rows 2p and 2p + 1, shared by the even and the odd row:
// a rows i_j = (p - 1 + j) mod m/2, whose approximation half [0, m/2) comes from `approx` and
// detail half from `details`, and the d rows m/2 + i_j (all from `details`, stride src_stride).
struct SynthesisRows {
  const float* ar[3];  // a rows in approx: samples [0, m/2)
  const float* ad[3];  // a rows in details: samples [m/2, m)
  const float* dr[3];
};

SynthesisRows SynthesisRowsOf(int m, const float* approx, const float* details, int src_stride,
                              int p) {
  const int half = m / 2;
  SynthesisRows r;
  for (int j = 0; j < 3; ++j) {
    const int i = dwt_wrap(p - 1 + j, half);
    r.ar[j] = approx + static_cast<std::size_t>(i) * src_stride;
    r.ad[j] = details + static_cast<std::size_t>(i) * src_stride;
    r.dr[j] = details + static_cast<std::size_t>(half + i) * src_stride;
  }
  return r;
}

// Samples [x0, x0 + n) of output row 2p + s alone: sum over j of lo[1 - s + 2j] a_j +
// hi[1 - s + 2j] d_j, the a rows a_j taken from ar.
void SynthesiseColumnRowPart(const float* const ar[3], const float* const dr[3], int s, int x0,
                             int n, float* out) {
  const DF d;
  VF cl[3], ch[3];
  for (int j = 0; j < 3; ++j) {
    cl[j] = hn::Set(d, kLo[1 - s + 2 * j]);
    ch[j] = hn::Set(d, kHi[1 - s + 2 * j]);
  }
  ForBlocks(n, [&](int i, std::size_t count) {
    const int x = x0 + i;
    VF v = hn::Mul(cl[0], Load(ar[0] + x, count));
    v = hn::MulAdd(ch[0], Load(dr[0] + x, count), v);
    v = hn::MulAdd(cl[1], Load(ar[1] + x, count), v);
    v = hn::MulAdd(ch[1], Load(dr[1] + x, count), v);
    v = hn::MulAdd(cl[2], Load(ar[2] + x, count), v);
    v = hn::MulAdd(ch[2], Load(dr[2] + x, count), v);
    Store(v, out + x, count);
  });
}

// Samples [x0, x0 + n) of output rows 2p (taps 1, 3, 5) and 2p + 1 (taps 0, 2, 4) together: each
// coefficient vector is loaded once for 2 multiply-adds. Each row's sum keeps
// SynthesiseColumnRowPart's order (the same bits).
void SynthesiseColumnPairPart(const float* const ar[3], const float* const dr[3], int x0, int n,
                              float* even, float* odd) {
  const DF d;
  const VF le0 = hn::Set(d, kLo[1]), le1 = hn::Set(d, kLo[3]), le2 = hn::Set(d, kLo[5]);
  const VF he0 = hn::Set(d, kHi[1]), he1 = hn::Set(d, kHi[3]), he2 = hn::Set(d, kHi[5]);
  const VF lo0 = hn::Set(d, kLo[0]), lo1 = hn::Set(d, kLo[2]), lo2 = hn::Set(d, kLo[4]);
  const VF ho0 = hn::Set(d, kHi[0]), ho1 = hn::Set(d, kHi[2]), ho2 = hn::Set(d, kHi[4]);
  ForBlocks(n, [&](int i, std::size_t count) {
    const int x = x0 + i;
    const VF a0 = Load(ar[0] + x, count), d0 = Load(dr[0] + x, count);
    const VF a1 = Load(ar[1] + x, count), d1 = Load(dr[1] + x, count);
    const VF a2 = Load(ar[2] + x, count), d2 = Load(dr[2] + x, count);
    VF ve = hn::Mul(le0, a0), vo = hn::Mul(lo0, a0);
    ve = hn::MulAdd(he0, d0, ve);
    vo = hn::MulAdd(ho0, d0, vo);
    ve = hn::MulAdd(le1, a1, ve);
    vo = hn::MulAdd(lo1, a1, vo);
    ve = hn::MulAdd(he1, d1, ve);
    vo = hn::MulAdd(ho1, d1, vo);
    ve = hn::MulAdd(le2, a2, ve);
    vo = hn::MulAdd(lo2, a2, vo);
    ve = hn::MulAdd(he2, d2, ve);
    vo = hn::MulAdd(ho2, d2, vo);
    Store(ve, even + x, count);
    Store(vo, odd + x, count);
  });
}

// Column synthesis: row y = 2p + s of dst (stride m), y in [y0, y1), = sum over j = 0, 1, 2 of
// lo[1 - s + 2j] a_row(i_j) + hi[1 - s + 2j] d_row(i_j), i_j = (p - 1 + j) mod m/2; the a rows
// are rows [0, m/2), the d rows rows [m/2, m) of the block (stride src_stride), the approximation
// from approx and the rest from details. Rows 2p and 2p + 1 inside the range go in pairs; a tile
// may start or end between them.
void SynthesiseColumns(int m, const float* approx, const float* details, int src_stride,
                       float* dst, int y0, int y1) {
  const int half = m / 2;
  int y = y0;
  while (y < y1) {
    const SynthesisRows r = SynthesisRowsOf(m, approx, details, src_stride, y / 2);
    float* out = dst + static_cast<std::size_t>(y) * m;
    if (y % 2 == 0 && y + 1 < y1) {
      SynthesiseColumnPairPart(r.ar, r.dr, 0, half, out, out + m);
      SynthesiseColumnPairPart(r.ad, r.dr, half, half, out, out + m);
      y += 2;
    } else {
      SynthesiseColumnRowPart(r.ar, r.dr, y % 2, 0, half, out);
      SynthesiseColumnRowPart(r.ad, r.dr, y % 2, half, half, out);
      ++y;
    }
  }
}

// A[q] = c[(q - 1) mod half] for q in [p, p + N), the row extension of the gather form, read from
// the row c itself (half >= N): unaligned loads inside the row, a lane rotation + the wrapped
// sample at its two ends.
struct ExtendedBlock {
  VF v0, v1, v2;  // A[p + j ..], j = 0, 1, 2
};

struct RowEnds {  // the rotations and lanes of ExtendedBlockOf's two ends, set once per call
  IndicesF right, left;
  MaskF first, last;
};

RowEnds RowEndsOf() {
  const DF d;
  const int n = static_cast<int>(hn::Lanes(d));
  HWY_ALIGN int32_t right[kMaxLanes], left[kMaxLanes];
  for (int i = 0; i < n; ++i) {
    right[i] = (i + n - 1) % n;
    left[i] = (i + 1) % n;
  }
  const hn::RebindToSigned<DF> di;
  const auto lane = hn::Iota(di, 0);
  return {hn::SetTableIndices(d, right), hn::SetTableIndices(d, left), hn::FirstN(d, 1),
          hn::RebindMask(d, hn::Eq(lane, hn::Set(di, n - 1)))};
}

HWY_INLINE ExtendedBlock ExtendedBlockOf(const RowEnds& ends, const float* c, int half, int p) {
  const DF d;
  const int n = static_cast<int>(hn::Lanes(d));
  ExtendedBlock b;
  b.v1 = hn::LoadU(d, c + p);
  b.v0 = p >= 1 ? hn::LoadU(d, c + p - 1)  // else {c[half - 1], c[0 .. N - 1)}
                : hn::IfThenElse(ends.first, hn::Set(d, c[half - 1]),
                                 hn::TableLookupLanes(b.v1, ends.right));
  b.v2 = p + n + 1 <= half ? hn::LoadU(d, c + p + 1)  // else {c[p + 1 .. half), c[0]}
                           : hn::IfThenElse(ends.last, hn::Set(d, c[0]),
                                            hn::TableLookupLanes(b.v1, ends.left));
  return b;
}

// Row synthesis: rows [y0, y1) of src (stride m: a in [0, m/2), d in [m/2, m)) -> the same rows
// of dst (stride dst_stride). Rows with m/2 >= N read their coefficients in place
// (ExtendedBlockOf); shorter ones go through extensions A and D in `line` (m + 4 floats).
void SynthesiseRows(int m, const float* src, float* dst, int dst_stride, int y0, int y1,
                    float* line) {
  const DF d;
  const int half = m / 2;
  const bool in_place = half >= static_cast<int>(hn::Lanes(d));
  float* ext_a = line;             // ext_a[q] = a[(q - 1) mod half], q in [0, half + 2)
  float* ext_d = line + half + 2;  // likewise for d
  VF lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  const RowEnds ends = RowEndsOf();
  for (int y = y0; y < y1; ++y) {
    const float* a = src + static_cast<std::size_t>(y) * m;
    const float* dc = a + half;
    if (!in_place) {
      for (int q = 0; q < half + 2; ++q) {
        const int i = dwt_wrap(q - 1, half);
        ext_a[q] = a[i];
        ext_d[q] = dc[i];
      }
    }
    float* out = dst + static_cast<std::size_t>(y) * dst_stride;
    ForBlocks(half, [&](int p, std::size_t count) {
      VF a0, a1, a2, d0, d1, d2;
      if (in_place) {  // whole vectors: half >= N, both powers of two
        const ExtendedBlock ea = ExtendedBlockOf(ends, a, half, p);
        const ExtendedBlock ed = ExtendedBlockOf(ends, dc, half, p);
        a0 = ea.v0, a1 = ea.v1, a2 = ea.v2;
        d0 = ed.v0, d1 = ed.v1, d2 = ed.v2;
      } else {
        a0 = Load(ext_a + p, count), d0 = Load(ext_d + p, count);
        a1 = Load(ext_a + p + 1, count), d1 = Load(ext_d + p + 1, count);
        a2 = Load(ext_a + p + 2, count), d2 = Load(ext_d + p + 2, count);
      }
      // even samples 2p: taps 1, 3, 5; odd samples 2p + 1: taps 0, 2, 4.
      VF ev = hn::Mul(lo[1], a0), od = hn::Mul(lo[0], a0);
      ev = hn::MulAdd(hi[1], d0, ev);
      od = hn::MulAdd(hi[0], d0, od);
      ev = hn::MulAdd(lo[3], a1, ev);
      od = hn::MulAdd(lo[2], a1, od);
      ev = hn::MulAdd(hi[3], d1, ev);
      od = hn::MulAdd(hi[2], d1, od);
      ev = hn::MulAdd(lo[5], a2, ev);
      od = hn::MulAdd(lo[4], a2, od);
      ev = hn::MulAdd(hi[5], d2, ev);
      od = hn::MulAdd(hi[4], d2, od);
      if (count == hn::Lanes(d)) {
        hn::StoreInterleaved2(ev, od, d, out + 2 * p);
      } else {  // the 2 count samples, through a stack copy
        HWY_ALIGN float pairs[2 * kMaxLanes];
        hn::StoreInterleaved2(ev, od, d, pairs);
        std::memcpy(out + 2 * p, pairs, 2 * count * sizeof(float));
      }
    });
  }
}

}  // namespace

void RegisterDwt(KernelTable<float>& t) {
  t.dwt2_forward = &kernels::dwt2_forward_by_levels<AnalyseRows, AnalyseColumns>;
  t.dwt2_inverse = &kernels::dwt2_inverse_by_levels<SynthesiseColumns, SynthesiseRows>;
  t.dwt_analyse_rows = &AnalyseRows;
  t.dwt_analyse_columns = &AnalyseColumns;
  t.dwt_synthesise_columns = &SynthesiseColumns;
  t.dwt_synthesise_rows = &SynthesiseRows;
}

}  // namespace fewha::variant_highway::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "variants/highway/dispatch.hpp"

namespace fewha::variant_highway {

bool register_dwt(Target target, KernelTable<float>& table) {
  return FEWHA_HWY_REGISTER(target, RegisterDwt, table);
}

}  // namespace fewha::variant_highway
#endif  // HWY_ONCE
