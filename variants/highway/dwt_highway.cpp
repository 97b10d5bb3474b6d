// 2-D periodic db3 DWT of the Highway variants (kernels/dwt.hpp; docs/mathematics.md, "Wavelets
// W and the prior D"), written once for every Highway target. Same mathematics and Mallat layout
// as the reference; only the order of the float additions differs. The algorithm is the avx2
// variant's (variants/avx2/dwt_avx2.cpp), in width-agnostic form:
// - Every pass of level m runs on the widest whole vectors that fit its rows (m for the analysis
//   columns, m/2 for the rest): with 16 lanes the levels m <= 16 take 8-, 4-, 2- or 1-lane
//   vectors (WithWidestTag), not masked partial ones. Each lane does the same arithmetic at any
//   width, so the result does not depend on it.
// - Column passes combine whole rows (6 for analysis, 3 + 3 for synthesis), vectorised over x;
//   two output rows (analysis) or two row pairs (synthesis) share their loads.
// - Analysis row pass: in terms of the periodic extension e[j] = x[(j - 2) mod m] split into its
//   even and odd samples,
//     a[i] = h5 even[i] + h4 odd[i] + h3 even[i+1] + h2 odd[i+1] + h1 even[i+2] + h0 odd[i+2],
//   computed in registers: the even and odd samples at i, i + 1, i + 2 are ConcatEven/ConcatOdd
//   of loads straight from the row (m = 2: the pair {a, d} is the row itself).
// - Synthesis row pass (the exact adjoint, gather form): sample 2p + s gets taps 1 - s, 3 - s,
//   5 - s of the coefficients p - 1, p, p + 1 (mod m/2), the extension A[q] = a[(q - 1) mod m/2]
//   (and D) read in place (a lane rotation at the row ends); even and odd samples are interleaved
//   on the store.
// - Synthesis column pass: output rows 2p and 2p + 1 together (the same 6 coefficient rows), the
//   level's approximation and its details read from two arrays (W^-1 copies nothing); a row of
//   m <= N samples is one vector, its approximation half a masked load.
// Every output element is written exactly once. Scratch: the m x m intermediate in `work`
// (kernels/dwt_levels.hpp); the `line` argument is not needed; nothing is allocated. Invalid sizes
// are handed to the reference, which throws.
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
template <class D>
using V = hn::VFromD<D>;
template <class D>
using IndicesOf = decltype(hn::SetTableIndices(D(), static_cast<const int32_t*>(nullptr)));
constexpr int kMaxLanes = HWY_MAX_BYTES / sizeof(float);

// db3 filters in float (kernels/dwt_filters.hpp): lo = dec_lo, hi[k] = (-1)^(k+1) lo[5 - k].
constexpr const float* kLo = kernels::kDb3Lo<float>;
constexpr const float* kHi = kernels::kDb3Hi<float>;

// idx mod m for idx >= -m and m a power of two (every level's size): a mask, not the division of
// kernels::dwt_wrap, which the column passes would pay 3-6 times per output row.
HWY_INLINE int WrapPow2(int idx, int m) { return (idx + m) & (m - 1); }

template <class D>
HWY_INLINE int LanesOf(D d) {
  return static_cast<int>(hn::Lanes(d));
}

// Calls f(d) with the widest of the full vector and vectors capped at 8, 4, 2 (and 1 if
// kMinLanes is 1) lanes that has at most `lanes` lanes (lanes >= kMinLanes). The levels whose
// rows are shorter than a full vector (with 16 lanes: m <= 16) thus run on whole narrower
// vectors instead of masked partial ones. Every lane computes the same products and sums in the
// same order whatever the width, so the width never changes a bit of the result.
template <int kMinLanes, class F>
HWY_INLINE void WithWidestTag(int lanes, F&& f) {
  static_assert(kMinLanes == 1 || kMinLanes == 2, "");
  if (lanes >= LanesOf(DF())) return f(DF());
  if (lanes >= 8) return f(hn::CappedTag<float, 8>());
  if (lanes >= 4) return f(hn::CappedTag<float, 4>());
  if constexpr (kMinLanes == 1) {
    if (lanes < 2) return f(hn::CappedTag<float, 1>());
  }
  return f(hn::CappedTag<float, 2>());
}

template <class D>
HWY_INLINE V<D> Load(D d, const float* p, std::size_t count) {
  return count == hn::Lanes(d) ? hn::LoadU(d, p) : LoadFirst(d, p, count);
}
template <class D>
HWY_INLINE void Store(D d, V<D> v, float* p, std::size_t count) {
  if (count == hn::Lanes(d))
    hn::StoreU(v, d, p);
  else
    StoreFirst(v, d, p, count);
}

// Calls f(i, count) for the blocks of Lanes(d) lanes covering [0, n): count == Lanes(d) except
// the last.
template <class D, class F>
HWY_INLINE void ForBlocks(D d, int n, F f) {
  const int N = LanesOf(d);
  int i = 0;
  for (; i + N <= n; i += N) f(i, static_cast<std::size_t>(N));
  if (i < n) f(i, static_cast<std::size_t>(n - i));
}

// ---- analysis --------------------------------------------------------------------------------

// One vector of approximation and detail coefficients from the even (e_k) and odd (o_k)
// samples of the extension at i + k: the six analysis taps, in the same order in every row path.
template <class D>
HWY_INLINE void StoreAnalysisPair(D d, const V<D>* lo, const V<D>* hi, V<D> e0, V<D> o0,
                                  V<D> e1, V<D> o1, V<D> e2, V<D> o2, float* a, float* dd) {
  V<D> va = hn::Mul(lo[5], e0), vd = hn::Mul(hi[5], e0);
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
  hn::StoreU(va, d, a);
  hn::StoreU(vd, d, dd);
}

#if HWY_TARGET == HWY_SCALAR
// even[p] = x[(2p - 2) mod m], odd[p] = x[(2p - 1) mod m] for p in [0, m/2 + 2).
void SplitPeriodicExtension(int m, const float* x, float* even, float* odd) {
  const int half = m / 2;
  even[0] = x[m - 2];
  odd[0] = x[m - 1];
  for (int p = 0; p < half; ++p) {
    even[1 + p] = x[2 * p];
    odd[1 + p] = x[2 * p + 1];
  }
  even[half + 1] = x[0];
  odd[half + 1] = x[1];
}

// Row pass through the split extension in `line` (m + 4 floats): rows [r0, r1) of src (stride
// src_stride) -> the same rows of dst (stride m), low-pass half first.
void AnalyseRows(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                 float* line) {
  const DF d;
  const int half = m / 2;
  float* even = line;
  float* odd = line + half + 2;
  V<DF> lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  for (int y = r0; y < r1; ++y) {
    SplitPeriodicExtension(m, src + static_cast<std::size_t>(y) * src_stride, even, odd);
    float* a = dst + static_cast<std::size_t>(y) * m;
    float* dd = a + half;
    for (int i = 0; i < half; ++i) {
      const V<DF> e0 = hn::LoadU(d, even + i), o0 = hn::LoadU(d, odd + i);
      const V<DF> e1 = hn::LoadU(d, even + i + 1), o1 = hn::LoadU(d, odd + i + 1);
      const V<DF> e2 = hn::LoadU(d, even + i + 2), o2 = hn::LoadU(d, odd + i + 2);
      StoreAnalysisPair(d, lo, hi, e0, o0, e1, o1, e2, o2, a + i, dd + i);
    }
  }
}
#else
// a[i + q] and d[i + q], q in [0, N/2), interleaved {a, d, a, d, ...}, from v_t = x[2i - 2 + t ..]
// (t = 0, 2, 4): step s = 0..5 of both sums takes sample x[2(i + q) - 2 + s] = e[2(i + q) + s]
// (the even and odd samples of the extension in turn), duplicated into the lane pair (a, d) by
// DupEven / DupOdd, times {lo[5 - s], hi[5 - s], ...}:
//   a[i] = h5 even[i] + h4 odd[i] + h3 even[i+1] + h2 odd[i+1] + h1 even[i+2] + h0 odd[i+2].
template <class D>
HWY_INLINE V<D> AnalysePairs(V<D> v0, V<D> v2, V<D> v4, const V<D> coef[6]) {
  V<D> acc = hn::Mul(coef[0], hn::DupEven(v0));
  acc = hn::MulAdd(coef[1], hn::DupOdd(v0), acc);
  acc = hn::MulAdd(coef[2], hn::DupEven(v2), acc);
  acc = hn::MulAdd(coef[3], hn::DupOdd(v2), acc);
  acc = hn::MulAdd(coef[4], hn::DupEven(v4), acc);
  return hn::MulAdd(coef[5], hn::DupOdd(v4), acc);
}

// {lo[5 - s], hi[5 - s], lo[5 - s], ...}: the taps of step s of AnalysePairs.
template <class D>
HWY_INLINE void AlternatingTaps(D d, V<D> coef[6]) {
  HWY_ALIGN float taps[kMaxLanes];
  for (int s = 0; s < 6; ++s) {
    for (int q = 0; q < LanesOf(d); ++q) taps[q] = q % 2 == 0 ? kLo[5 - s] : kHi[5 - s];
    coef[s] = hn::Load(d, taps);
  }
}

// Rows of m/2 >= N = Lanes(d) >= 2 (both powers of two), filtered in registers: no split copy
// of the row, whose stores the filter's straddling loads would wait for. The even and odd
// samples of the extension at i, i + 1, i + 2 are the even and odd lanes of the pairs of loads
// at 2i - 2, 2i, 2i + 2 (ConcatEven / ConcatOdd: one two-source shuffle each); the two loads that
// wrap around the row, x[-2 ..] and x[m - N + 2 ..], are blends of two loads rotated by 2 lanes.
template <class D>
void AnalyseRowsIn(D d, int m, const float* src, int src_stride, float* dst, int r0, int r1) {
  using VD = V<D>;
  const int n = LanesOf(d);
  const int half = m / 2;
  VD lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  HWY_ALIGN int32_t right[kMaxLanes], left[kMaxLanes];
  for (int q = 0; q < n; ++q) {
    right[q] = (q + n - 2) % n;
    left[q] = (q + 2) % n;
  }
  const auto rotate_right = hn::SetTableIndices(d, right);
  const auto rotate_left = hn::SetTableIndices(d, left);
  const auto head_lanes = hn::FirstN(d, static_cast<std::size_t>(n - 2));
  const auto tail_lanes = hn::FirstN(d, 2);
  const int last = half - n;
  for (int y = r0; y < r1; ++y) {
    const float* x = src + static_cast<std::size_t>(y) * src_stride;
    float* a = dst + static_cast<std::size_t>(y) * m;
    float* dd = a + half;
    const VD row_start = hn::LoadU(d, x), row_end = hn::LoadU(d, x + m - n);
    // {x[m-2], x[m-1], x[0 .. N-2)} and {x[m-N+2 .. m), x[0], x[1]}
    const VD head = hn::TableLookupLanes(hn::IfThenElse(head_lanes, row_start, row_end),
                                         rotate_right);
    const VD tail = hn::TableLookupLanes(hn::IfThenElse(tail_lanes, row_start, row_end),
                                         rotate_left);
    for (int i = 0; i < half; i += n) {  // whole vectors
      const float* e = x + 2 * i - 2;    // e[j] = x[(2i - 2 + j) mod m]
      const VD l0 = i == 0 ? head : hn::LoadU(d, e), l1 = hn::LoadU(d, e + n);
      const VD l2 = hn::LoadU(d, e + 2), l3 = hn::LoadU(d, e + n + 2);
      const VD l4 = hn::LoadU(d, e + 4), l5 = i == last ? tail : hn::LoadU(d, e + n + 4);
      const VD e0 = hn::ConcatEven(d, l1, l0), o0 = hn::ConcatOdd(d, l1, l0);  // even[i ..]
      const VD e1 = hn::ConcatEven(d, l3, l2), o1 = hn::ConcatOdd(d, l3, l2);  // even[i + 1 ..]
      const VD e2 = hn::ConcatEven(d, l5, l4), o2 = hn::ConcatOdd(d, l5, l4);  // even[i + 2 ..]
      StoreAnalysisPair(d, lo, hi, e0, o0, e1, o1, e2, o2, a + i, dd + i);
    }
  }
}

// m = 2: every sample of the extension is x[0] or x[1], so the three loads are the row itself,
// and the pair {a[0], d[0]} is already the output row.
void AnalyseRowsOfTwo(const float* src, int src_stride, float* dst, int r0, int r1) {
  const hn::CappedTag<float, 2> d;
  V<decltype(d)> coef[6];
  AlternatingTaps(d, coef);
  for (int y = r0; y < r1; ++y) {
    const auto x = hn::LoadU(d, src + static_cast<std::size_t>(y) * src_stride);
    hn::StoreU(AnalysePairs<decltype(d)>(x, x, x, coef), d, dst + 2 * y);
  }
}

// Row pass: rows [r0, r1) of src (stride src_stride) -> the same rows of dst (stride m),
// low-pass half first, on the widest vectors that fit in m/2.
void AnalyseRows(int m, const float* src, int src_stride, float* dst, int r0, int r1,
                 float* /*line*/) {
  if (m == 2) {
    AnalyseRowsOfTwo(src, src_stride, dst, r0, r1);
    return;
  }
  WithWidestTag<2>(m / 2, [&](auto d) { AnalyseRowsIn(d, m, src, src_stride, dst, r0, r1); });
}
#endif

// Column pass: output row i = sum_k h[k] src row (2i + 3 - k) mod m (src stride m), written to
// dst rows i (low-pass) and m/2 + i (high-pass), stride dst_stride; i in [i0, i1). Rows i and
// i + 1 go together where the range has both: they share 4 of their 6 source rows, so 8 loads
// feed 24 multiply-adds (12 for one row). Each output keeps the order k = 0..5 (the same bits).
template <class D>
void AnalyseColumnsIn(D d, int m, const float* src, float* dst, int dst_stride, int i0, int i1) {
  using VD = V<D>;
  const int half = m / 2;
  VD lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  int i = i0;
  for (; i + 1 < i1; i += 2) {
    const float* r[8];  // r[t] = src row (2i + 5 - t) mod m: rows k of output i + 1, k + 2 of i
    for (int t = 0; t < 8; ++t)
      r[t] = src + static_cast<std::size_t>(WrapPow2(2 * i + 5 - t, m)) * m;
    float* a = dst + static_cast<std::size_t>(i) * dst_stride;
    float* dd = dst + static_cast<std::size_t>(half + i) * dst_stride;
    ForBlocks(d, m, [&](int x, std::size_t count) {
      VD v[8];
      for (int t = 0; t < 8; ++t) v[t] = Load(d, r[t] + x, count);
      VD va = hn::Mul(lo[0], v[2]), vd = hn::Mul(hi[0], v[2]);
      VD wa = hn::Mul(lo[0], v[0]), wd = hn::Mul(hi[0], v[0]);
      for (int k = 1; k < 6; ++k) {
        va = hn::MulAdd(lo[k], v[k + 2], va);
        vd = hn::MulAdd(hi[k], v[k + 2], vd);
        wa = hn::MulAdd(lo[k], v[k], wa);
        wd = hn::MulAdd(hi[k], v[k], wd);
      }
      Store(d, va, a + x, count);
      Store(d, vd, dd + x, count);
      Store(d, wa, a + dst_stride + x, count);
      Store(d, wd, dd + dst_stride + x, count);
    });
  }
  for (; i < i1; ++i) {
    const float* r[6];
    for (int k = 0; k < 6; ++k)
      r[k] = src + static_cast<std::size_t>(WrapPow2(2 * i + 3 - k, m)) * m;
    float* a = dst + static_cast<std::size_t>(i) * dst_stride;
    float* dd = dst + static_cast<std::size_t>(half + i) * dst_stride;
    ForBlocks(d, m, [&](int x, std::size_t count) {
      VD v = Load(d, r[0] + x, count);
      VD va = hn::Mul(lo[0], v), vd = hn::Mul(hi[0], v);
      for (int k = 1; k < 6; ++k) {
        v = Load(d, r[k] + x, count);
        va = hn::MulAdd(lo[k], v, va);
        vd = hn::MulAdd(hi[k], v, vd);
      }
      Store(d, va, a + x, count);
      Store(d, vd, dd + x, count);
    });
  }
}

void AnalyseColumns(int m, const float* src, float* dst, int dst_stride, int i0, int i1) {
  WithWidestTag<2>(m, [&](auto d) { AnalyseColumnsIn(d, m, src, dst, dst_stride, i0, i1); });
}

// ---- synthesis (the adjoint, gather form) ----------------------------------------------------

// The coefficient rows of output rows 2p and 2p + 1 (j = 0, 1, 2), and of 2p + 2 and 2p + 3
// (j = 1, 2, 3): a rows i_j = (p - 1 + j) mod m/2, whose approximation half [0, m/2) comes from
// `approx` and detail half from `details`, and the d rows m/2 + i_j (all from `details`, stride
// src_stride).
struct SynthesisRows {
  const float* ar[4];  // a rows in approx: samples [0, m/2)
  const float* ad[4];  // a rows in details: samples [m/2, m)
  const float* dr[4];
};

SynthesisRows SynthesisRowsOf(int m, const float* approx, const float* details, int src_stride,
                              int p) {
  const int half = m / 2;
  SynthesisRows r;
  for (int j = 0; j < 4; ++j) {
    const int i = WrapPow2(p - 1 + j, half);
    r.ar[j] = approx + static_cast<std::size_t>(i) * src_stride;
    r.ad[j] = details + static_cast<std::size_t>(i) * src_stride;
    r.dr[j] = details + static_cast<std::size_t>(half + i) * src_stride;
  }
  return r;
}

// Samples [x0, x0 + n) of output row 2p + s alone: sum over j of lo[1 - s + 2j] a_j +
// hi[1 - s + 2j] d_j, the a rows a_j taken from ar.
template <class D, class LoadA>
void SynthesiseColumnRowPart(D d, LoadA load_a, const float* const dr[3], int s, int x0, int n,
                             float* out) {
  using VD = V<D>;
  VD cl[3], ch[3];
  for (int j = 0; j < 3; ++j) {
    cl[j] = hn::Set(d, kLo[1 - s + 2 * j]);
    ch[j] = hn::Set(d, kHi[1 - s + 2 * j]);
  }
  ForBlocks(d, n, [&](int i, std::size_t count) {
    const int x = x0 + i;
    VD v = hn::Mul(cl[0], load_a(0, x, count));
    v = hn::MulAdd(ch[0], Load(d, dr[0] + x, count), v);
    v = hn::MulAdd(cl[1], load_a(1, x, count), v);
    v = hn::MulAdd(ch[1], Load(d, dr[1] + x, count), v);
    v = hn::MulAdd(cl[2], load_a(2, x, count), v);
    v = hn::MulAdd(ch[2], Load(d, dr[2] + x, count), v);
    Store(d, v, out + x, count);
  });
}

// Samples [x0, x0 + n) of output rows 2p (taps 1, 3, 5) and 2p + 1 (taps 0, 2, 4) together: each
// coefficient vector is loaded once for 2 multiply-adds. Each row's sum keeps
// SynthesiseColumnRowPart's order (the same bits).
template <class D, class LoadA>
void SynthesiseColumnPairPart(D d, LoadA load_a, const float* const dr[3], int x0, int n,
                              float* even, float* odd) {
  using VD = V<D>;
  const VD le0 = hn::Set(d, kLo[1]), le1 = hn::Set(d, kLo[3]), le2 = hn::Set(d, kLo[5]);
  const VD he0 = hn::Set(d, kHi[1]), he1 = hn::Set(d, kHi[3]), he2 = hn::Set(d, kHi[5]);
  const VD lo0 = hn::Set(d, kLo[0]), lo1 = hn::Set(d, kLo[2]), lo2 = hn::Set(d, kLo[4]);
  const VD ho0 = hn::Set(d, kHi[0]), ho1 = hn::Set(d, kHi[2]), ho2 = hn::Set(d, kHi[4]);
  ForBlocks(d, n, [&](int i, std::size_t count) {
    const int x = x0 + i;
    const VD a0 = load_a(0, x, count), d0 = Load(d, dr[0] + x, count);
    const VD a1 = load_a(1, x, count), d1 = Load(d, dr[1] + x, count);
    const VD a2 = load_a(2, x, count), d2 = Load(d, dr[2] + x, count);
    VD ve = hn::Mul(le0, a0), vo = hn::Mul(lo0, a0);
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
    Store(d, ve, even + x, count);
    Store(d, vo, odd + x, count);
  });
}

// Samples [x0, x0 + n) of output rows 2p .. 2p + 3 together (out[k] = row 2p + k): the two
// pairs share the coefficient rows p and p + 1, so 8 loads feed 24 multiply-adds (12 for one
// pair). Each row's sum keeps SynthesiseColumnRowPart's order (the same bits).
template <class D, class LoadA>
void SynthesiseColumnQuadPart(D d, LoadA load_a, const float* const dr[4], int x0, int n,
                              float* const out[4]) {
  using VD = V<D>;
  const VD le0 = hn::Set(d, kLo[1]), le1 = hn::Set(d, kLo[3]), le2 = hn::Set(d, kLo[5]);
  const VD he0 = hn::Set(d, kHi[1]), he1 = hn::Set(d, kHi[3]), he2 = hn::Set(d, kHi[5]);
  const VD lo0 = hn::Set(d, kLo[0]), lo1 = hn::Set(d, kLo[2]), lo2 = hn::Set(d, kLo[4]);
  const VD ho0 = hn::Set(d, kHi[0]), ho1 = hn::Set(d, kHi[2]), ho2 = hn::Set(d, kHi[4]);
  ForBlocks(d, n, [&](int i, std::size_t count) {
    const int x = x0 + i;
    const VD a0 = load_a(0, x, count), d0 = Load(d, dr[0] + x, count);
    const VD a1 = load_a(1, x, count), d1 = Load(d, dr[1] + x, count);
    const VD a2 = load_a(2, x, count), d2 = Load(d, dr[2] + x, count);
    const VD a3 = load_a(3, x, count), d3 = Load(d, dr[3] + x, count);
    VD ve = hn::Mul(le0, a0), vo = hn::Mul(lo0, a0);
    VD we = hn::Mul(le0, a1), wo = hn::Mul(lo0, a1);
    ve = hn::MulAdd(he0, d0, ve);
    vo = hn::MulAdd(ho0, d0, vo);
    we = hn::MulAdd(he0, d1, we);
    wo = hn::MulAdd(ho0, d1, wo);
    ve = hn::MulAdd(le1, a1, ve);
    vo = hn::MulAdd(lo1, a1, vo);
    we = hn::MulAdd(le1, a2, we);
    wo = hn::MulAdd(lo1, a2, wo);
    ve = hn::MulAdd(he1, d1, ve);
    vo = hn::MulAdd(ho1, d1, vo);
    we = hn::MulAdd(he1, d2, we);
    wo = hn::MulAdd(ho1, d2, wo);
    ve = hn::MulAdd(le2, a2, ve);
    vo = hn::MulAdd(lo2, a2, vo);
    we = hn::MulAdd(le2, a3, we);
    wo = hn::MulAdd(lo2, a3, wo);
    ve = hn::MulAdd(he2, d2, ve);
    vo = hn::MulAdd(ho2, d2, vo);
    we = hn::MulAdd(he2, d3, we);
    wo = hn::MulAdd(ho2, d3, wo);
    Store(d, ve, out[0] + x, count);
    Store(d, vo, out[1] + x, count);
    Store(d, we, out[2] + x, count);
    Store(d, wo, out[3] + x, count);
  });
}

// Column synthesis: row y = 2p + s of dst (stride m), y in [y0, y1), = sum over j = 0, 1, 2 of
// lo[1 - s + 2j] a_row(i_j) + hi[1 - s + 2j] d_row(i_j), i_j = (p - 1 + j) mod m/2; the a rows
// are rows [0, m/2), the d rows rows [m/2, m) of the block (stride src_stride), the approximation
// from approx and the rest from details. Rows inside the range go four (two pairs 2p, 2p + 1) or
// two at a time; a tile may start or end between them.
template <class D>
void SynthesiseColumnsIn(D d, int m, const float* approx, const float* details, int src_stride,
                         float* dst, int y0, int y1) {
  const int half = m / 2;
  int y = y0;
  while (y < y1) {
    const SynthesisRows r = SynthesisRowsOf(m, approx, details, src_stride, y / 2);
    const auto from_approx = [&](int j, int x, std::size_t count) {
      return Load(d, r.ar[j] + x, count);
    };
    const auto from_details = [&](int j, int x, std::size_t count) {
      return Load(d, r.ad[j] + x, count);
    };
    float* out = dst + static_cast<std::size_t>(y) * m;
    if (y % 2 == 0 && y + 3 < y1) {
      float* const rows[4] = {out, out + m, out + 2 * m, out + 3 * m};
      SynthesiseColumnQuadPart(d, from_approx, r.dr, 0, half, rows);
      SynthesiseColumnQuadPart(d, from_details, r.dr, half, half, rows);
      y += 4;
    } else if (y % 2 == 0 && y + 1 < y1) {
      SynthesiseColumnPairPart(d, from_approx, r.dr, 0, half, out, out + m);
      SynthesiseColumnPairPart(d, from_details, r.dr, half, half, out, out + m);
      y += 2;
    } else {
      SynthesiseColumnRowPart(d, from_approx, r.dr, y % 2, 0, half, out);
      SynthesiseColumnRowPart(d, from_details, r.dr, y % 2, half, half, out);
      ++y;
    }
  }
}

// The same for m = Lanes(d): each a row is one vector, its first half from approx (a masked load
// that reads only those lanes) and its second half from details, so a row takes one block
// instead of two half-width ones.
template <class D>
void SynthesiseColumnsWholeRows(D d, int m, const float* approx, const float* details,
                                int src_stride, float* dst, int y0, int y1) {
  const int half = m / 2;
  const auto approx_lanes = hn::FirstN(d, static_cast<std::size_t>(half));
  int y = y0;
  while (y < y1) {
    const SynthesisRows r = SynthesisRowsOf(m, approx, details, src_stride, y / 2);
    const auto whole_row = [&](int j, int /*x*/, std::size_t /*count*/) {
      return hn::IfThenElse(approx_lanes, hn::MaskedLoad(approx_lanes, d, r.ar[j]),
                            hn::LoadU(d, r.ad[j]));
    };
    float* out = dst + static_cast<std::size_t>(y) * m;
    if (y % 2 == 0 && y + 3 < y1) {
      float* const rows[4] = {out, out + m, out + 2 * m, out + 3 * m};
      SynthesiseColumnQuadPart(d, whole_row, r.dr, 0, m, rows);
      y += 4;
    } else if (y % 2 == 0 && y + 1 < y1) {
      SynthesiseColumnPairPart(d, whole_row, r.dr, 0, m, out, out + m);
      y += 2;
    } else {
      SynthesiseColumnRowPart(d, whole_row, r.dr, y % 2, 0, m, out);
      ++y;
    }
  }
}

// Rows that fit in a vector as whole vectors of m lanes, longer ones as half rows on the widest
// vectors that fit in m/2.
void SynthesiseColumns(int m, const float* approx, const float* details, int src_stride,
                       float* dst, int y0, int y1) {
#if HWY_TARGET != HWY_SCALAR
  if (m <= LanesOf(DF())) {
    WithWidestTag<2>(m, [&](auto d) {
      SynthesiseColumnsWholeRows(d, m, approx, details, src_stride, dst, y0, y1);
    });
    return;
  }
#endif
  WithWidestTag<1>(m / 2, [&](auto d) {
    SynthesiseColumnsIn(d, m, approx, details, src_stride, dst, y0, y1);
  });
}

// A[q] = c[(q - 1) mod half] for q in [p, p + N), the row extension of the gather form, read from
// the row c itself (half >= N): unaligned loads inside the row, a lane rotation + the wrapped
// sample at its two ends.
template <class D>
struct ExtendedBlock {
  V<D> v0, v1, v2;  // A[p + j ..], j = 0, 1, 2
};

template <class D>
struct RowEnds {  // the rotations and lanes of ExtendedBlockOf's two ends, set once per call
  IndicesOf<D> right, left;
  hn::Mask<D> first, last;
};

template <class D>
RowEnds<D> RowEndsOf(D d) {
  const int n = LanesOf(d);
  HWY_ALIGN int32_t right[kMaxLanes], left[kMaxLanes];
  for (int i = 0; i < n; ++i) {
    right[i] = (i + n - 1) % n;
    left[i] = (i + 1) % n;
  }
  const hn::RebindToSigned<D> di;
  const auto lane = hn::Iota(di, 0);
  return {hn::SetTableIndices(d, right), hn::SetTableIndices(d, left), hn::FirstN(d, 1),
          hn::RebindMask(d, hn::Eq(lane, hn::Set(di, n - 1)))};
}

template <class D>
HWY_INLINE ExtendedBlock<D> ExtendedBlockOf(D d, const RowEnds<D>& ends, const float* c,
                                            int half, int p) {
  const int n = LanesOf(d);
  ExtendedBlock<D> b;
  b.v1 = hn::LoadU(d, c + p);
  b.v0 = p >= 1 ? hn::LoadU(d, c + p - 1)  // else {c[half - 1], c[0 .. N - 1)}
                : hn::IfThenElse(ends.first, hn::Set(d, c[half - 1]),
                                 hn::TableLookupLanes(b.v1, ends.right));
  b.v2 = p + n + 1 <= half ? hn::LoadU(d, c + p + 1)  // else {c[p + 1 .. half), c[0]}
                           : hn::IfThenElse(ends.last, hn::Set(d, c[0]),
                                            hn::TableLookupLanes(b.v1, ends.left));
  return b;
}

// {ev[0], od[0], ev[1], od[1], ...}: 2N floats at out. With 512-bit vectors two two-source
// permutes (vpermt2ps) do what StoreInterleaved2 does there with six shuffles (an unpack pair
// and four 128-bit block shuffles); the same floats land in the same places.
template <class D>
HWY_INLINE void StoreEvenOdd(D d, V<D> ev, V<D> od, float* out) {
#if HWY_TARGET <= HWY_AVX3
  if constexpr (sizeof(V<D>) == 64) {
    const __m512i first = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7,
                                            23);
    const __m512i second = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14,
                                             30, 15, 31);
    hn::StoreU(V<D>{_mm512_permutex2var_ps(ev.raw, first, od.raw)}, d, out);
    hn::StoreU(V<D>{_mm512_permutex2var_ps(ev.raw, second, od.raw)}, d, out + 16);
    return;
  }
#endif
  hn::StoreInterleaved2(ev, od, d, out);
}

// Row synthesis: rows [y0, y1) of src (stride m: a in [0, m/2), d in [m/2, m)) -> the same rows
// of dst (stride dst_stride), N = Lanes(d) <= m/2 (both powers of two): the coefficients are
// read in place (ExtendedBlockOf), even and odd samples interleaved on the store.
template <class D>
void SynthesiseRowsIn(D d, int m, const float* src, float* dst, int dst_stride, int y0, int y1) {
  using VD = V<D>;
  const int half = m / 2;
  VD lo[6], hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = hn::Set(d, kLo[k]);
    hi[k] = hn::Set(d, kHi[k]);
  }
  const RowEnds<D> ends = RowEndsOf(d);
  for (int y = y0; y < y1; ++y) {
    const float* a = src + static_cast<std::size_t>(y) * m;
    const float* dc = a + half;
    float* out = dst + static_cast<std::size_t>(y) * dst_stride;
    for (int p = 0; p < half; p += LanesOf(d)) {
      const ExtendedBlock<D> ea = ExtendedBlockOf(d, ends, a, half, p);
      const ExtendedBlock<D> ed = ExtendedBlockOf(d, ends, dc, half, p);
      // even samples 2p: taps 1, 3, 5; odd samples 2p + 1: taps 0, 2, 4.
      VD ev = hn::Mul(lo[1], ea.v0), od = hn::Mul(lo[0], ea.v0);
      ev = hn::MulAdd(hi[1], ed.v0, ev);
      od = hn::MulAdd(hi[0], ed.v0, od);
      ev = hn::MulAdd(lo[3], ea.v1, ev);
      od = hn::MulAdd(lo[2], ea.v1, od);
      ev = hn::MulAdd(hi[3], ed.v1, ev);
      od = hn::MulAdd(hi[2], ed.v1, od);
      ev = hn::MulAdd(lo[5], ea.v2, ev);
      od = hn::MulAdd(lo[4], ea.v2, od);
      ev = hn::MulAdd(hi[5], ed.v2, ev);
      od = hn::MulAdd(hi[4], ed.v2, od);
      StoreEvenOdd(d, ev, od, out + 2 * p);
    }
  }
}

// On the widest vectors that fit in m/2: no extended copy of the row is needed.
void SynthesiseRows(int m, const float* src, float* dst, int dst_stride, int y0, int y1,
                    float* /*line*/) {
  WithWidestTag<1>(m / 2, [&](auto d) { SynthesiseRowsIn(d, m, src, dst, dst_stride, y0, y1); });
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
