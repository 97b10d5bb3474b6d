// Bilinear interpolation P and its adjoint P^T of the Highway variants (kernels/bilinear.hpp;
// docs/mathematics.md, "Geometric propagation P"), written once for every Highway target.
//
// The map is separable, P = Wy (x) Wx, and both kernels run it as two 1-D passes, the x pass
// first, vectorised over the samples of a row:
// - x pass of P: X[r][j] = wx0[j] in[r][kx[j]] + wx1[j] in[r][kx[j] + 1]. On a window8 axis
//   (kx ascending, at most one node per sample: every MAORY plan) the samples of one vector read
//   a window of at most one vector of consecutive nodes: two unaligned loads and a lane
//   permutation (TableLookupLanes) instead of gathers; otherwise gathers.
//   P: out[i] += wy0[i] X[ky[i]] + wy1[i] X[ky[i] + 1], swept in column strips of 3 (AVX2) or 4
//   (AVX-512) vectors: down a strip the windows, lane tables and x weights stay in registers,
//   and so do the X blocks of the two input rows the current output row reads (consecutive
//   output rows mostly read the same ones), so an input row is interpolated once per strip and
//   an output block costs a multiply, an fma, an add and a store; the row's last, partial vector
//   is a whole one ending at the row end that stores its first lanes back unchanged. Plans
//   where that does not apply keep the last two X rows (rows up to kMaxOut samples; wider rows
//   compute X block by block, with the same operations).
// - P^T (the transpose of both passes): groups of input rows, the y pass over the samples of a
//   row (its taps in registers; two rows at a time where they share output rows), then the x pass with the group's rows in the lanes of one
//   vector (contiguous loads and broadcast weights; 8 x 8 register transposes between the two):
//   16 rows with 512-bit vectors (a last group of at most 8 rows as an 8-row one), else 8.
//   Targets without 8-lane vectors go to the reference.
// A plan that only shifts (the ground layer on its own grid) is a block copy-add. Every element
// is written by the same vector formula, partial vectors included (tail-inl.h). Plans without
// the derived data of finalize_interp_1d, and P^T beyond the stack scratch, go to the reference.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "variants/highway/bilinear_highway.cpp"
#include "hwy/foreach_target.h"  // IWYU pragma: keep

#include <cstdint>

#include "hwy/highway.h"
#include "variants/highway/tail-inl.h"
#include "kernels/kernel_table.hpp"

HWY_BEFORE_NAMESPACE();
namespace fewha::variant_highway::HWY_NAMESPACE {
namespace {

namespace hn = hwy::HWY_NAMESPACE;
using kernels::BilinearPlan;
using kernels::Interp1D;
using DF = hn::ScalableTag<float>;
using DI = hn::RebindToSigned<DF>;
using VF = hn::VFromD<DF>;

constexpr int kMaxLanes = HWY_MAX_BYTES / sizeof(float);
constexpr int kMaxOut = 1024;    // P: widest output row whose X rows are cached; P^T: widest
constexpr int kMaxIn = 1024;     // P^T: widest input row (layer nodes across)

bool AxisReady(const Interp1D& axis, int out_n, int in_n) {
  return axis.derived_for_size == out_n && axis.in_n == in_n;
}
bool PlanReady(const BilinearPlan& plan) {
  return AxisReady(plan.x, plan.out_n, plan.in_n) && AxisReady(plan.y, plan.out_n, plan.in_n);
}

HWY_INLINE VF Load(const float* p, std::size_t count) {
  const DF d;
  return count == hn::Lanes(d) ? hn::LoadU(d, p) : LoadFirst(d, p, count);
}
HWY_INLINE hn::VFromD<DI> LoadInt(const int32_t* p, std::size_t count) {
  const DI di;
  return count == hn::Lanes(di) ? hn::LoadU(di, p) : LoadFirst(di, p, count);
}
HWY_INLINE void Store(VF v, float* p, std::size_t count) {
  const DF d;
  if (count == hn::Lanes(d))
    hn::StoreU(v, d, p);
  else
    StoreFirst(v, d, p, count);
}

// Calls f(j, count) for the blocks of N lanes covering [0, n): count == N except the last.
template <class F>
HWY_INLINE void ForBlocks(int n, F f) {
  const int N = static_cast<int>(hn::Lanes(DF()));
  int j = 0;
  for (; j + N <= n; j += N) f(j, static_cast<std::size_t>(N));
  if (j < n) f(j, static_cast<std::size_t>(n - j));
}

// Lanes [0, N) of row[base ..], only elements below n read (0 beyond).
HWY_INLINE VF LoadWindow(const float* row, int base, int n) {
  const DF d;
  const int N = static_cast<int>(hn::Lanes(d));
  return base + N <= n ? hn::LoadU(d, row + base) : LoadFirst(d, row + base, n - base);
}

// dst[j] += f(j, count)[lane] over [0, n), f giving the values of the block of `count` lanes at
// j: the blocks of ForBlocks, the partial one first, so that the next row's first loads (rows
// that follow each other in memory: P of the ground layer) do not wait for its masked store.
// (Measured slower in BlendRow on AVX-512, so P's general path keeps ForBlocks.)
template <class F>
HWY_INLINE void AddToRow(int n, float* dst, F f) {
  const int N = static_cast<int>(hn::Lanes(DF()));
  const int full_end = n / N * N;
  if (full_end < n) {
    const std::size_t count = static_cast<std::size_t>(n - full_end);
    Store(hn::Add(Load(dst + full_end, count), f(full_end, count)), dst + full_end, count);
  }
  for (int j = 0; j < full_end; j += N) {
    const std::size_t count = static_cast<std::size_t>(N);
    Store(hn::Add(Load(dst + j, count), f(j, count)), dst + j, count);
  }
}

// dst[i][j] += src[i][j] for rows [i0, i1) of an n-column block: P and P^T of a plan that is a
// unit shift on both axes (w0 = 1, w1 = 0), exactly what the general path gives.
void AddBlock(int n, int i0, int i1, const float* src, std::size_t src_stride, float* dst,
              std::size_t dst_stride) {
  for (int i = i0; i < i1; ++i) {
    const float* s = src + i * src_stride;
    AddToRow(n, dst + i * dst_stride, [&](int j, std::size_t count) { return Load(s + j, count); });
  }
}

// Elements [b, e) of a row set to +0.
HWY_INLINE void ZeroSpan(float* row, int b, int e) {
  if (b < e)
    ForBlocks(e - b, [&](int j, std::size_t count) { Store(hn::Zero(DF()), row + b + j, count); });
}

// ---- P ---------------------------------------------------------------------------------------

// Samples [j, j + count) of one input row interpolated along x (the x pass of P).
HWY_INLINE VF XBlock(const float* row, int n_in, const Interp1D& ax, int j, std::size_t count) {
  const DF d;
  const DI di;
  const int N = static_cast<int>(hn::Lanes(d));
  const int* kx = ax.k_padded.data();
  const auto k = LoadInt(kx + j, count);  // 0 beyond count: a valid node, read with weight 0
  VF t0, t1;
  const int base = kx[j];
  if (ax.window8 && kx[j + count - 1] - base < N) {
    const auto idx = hn::IndicesFromVec(d, hn::Max(hn::Sub(k, hn::Set(di, base)), hn::Zero(di)));
    t0 = hn::TableLookupLanes(LoadWindow(row, base, n_in), idx);
    t1 = hn::TableLookupLanes(LoadWindow(row, base + 1, n_in), idx);
  } else {  // samples further apart than the nodes
    t0 = hn::GatherIndex(d, row, k);
    t1 = hn::GatherIndex(d, row + 1, k);
  }
  return hn::MulAdd(Load(ax.w1f.data() + j, count), t1,
                    hn::Mul(Load(ax.w0f.data() + j, count), t0));
}

// One output row: out += wy0 X0 + wy1 X1, X0 / X1 giving the x-interpolated blocks of its two
// input rows (a null-weight row is not read: 0 * x adds exactly nothing).
template <class X0, class X1>
HWY_INLINE void BlendRow(float wy0, float wy1, int n_out, float* out_row, X0 x0, X1 x1) {
  const DF d;
  const auto a = hn::Set(d, wy0), b = hn::Set(d, wy1);
  ForBlocks(n_out, [&](int j, std::size_t count) {
    VF v = wy0 != 0.0f ? hn::Mul(a, x0(j, count)) : hn::Zero(d);
    if (wy1 != 0.0f) v = hn::MulAdd(b, x1(j, count), v);
    Store(hn::Add(Load(out_row + j, count), v), out_row + j, count);
  });
}

// The last two input rows interpolated along x.
struct XRowCache {
  HWY_ALIGN float rows[2][kMaxOut + kMaxLanes];
  int tag[2] = {-1, -1};
  // Row r interpolated, computed unless cached; never evicts row `keep`.
  const float* Get(int r, int keep, const BilinearPlan& plan, const float* in) {
    if (tag[0] == r) return rows[0];
    if (tag[1] == r) return rows[1];
    const int slot = tag[0] == keep ? 1 : 0;
    const float* row = in + static_cast<std::size_t>(r) * plan.in_n;
    float* xr = rows[slot];
    ForBlocks(plan.out_n, [&](int j, std::size_t count) {
      hn::Store(XBlock(row, plan.in_n, plan.x, j, count), DF(), xr + j);
    });
    tag[slot] = r;
    return xr;
  }
};

// How output row i blends its two x-interpolated input rows (BlendRow's cases: a zero
// weight's row is not read).
enum RowKind : uint8_t { kRowSkip, kRowBoth, kRowOnly1, kRowOnly0 };

using Idx = decltype(hn::IndicesFromVec(DF(), hn::Zero(DI())));
using MF = decltype(hn::FirstN(DF(), 0));

// Output columns [j0, j0 + kB N) of rows [i0, i1) of P on a window8 x axis whose blocks all pass
// XBlock's window test, down the strip: the windows and
// weights of its blocks stay in registers, and so do the X blocks of the two input rows the
// current output row reads (consecutive output rows mostly read the same ones), so an input row
// is interpolated once per strip and each output block costs a multiply, an fma, its add and
// store. XBlock's and BlendRow's operations per output element. kMasked: windows may pass the
// row end (LoadWindow). kFresh (kB = 1): the block ending at the row end, overlapping the
// previous one: the lanes not in `fresh`, done already, are stored back as they are (a whole
// vector store instead of a partial one, which AVX2 does slowly on AMD).
template <int kB, bool kMasked, bool kFresh>
void ApplyStrip(const BilinearPlan& plan, const float* in, float* out, const RowKind* kind, int i0,
                int i1, int j0, MF fresh) {
  const DF d;
  const DI di;
  const int N = static_cast<int>(hn::Lanes(d));
  const int n_in = plan.in_n, n_out = plan.out_n;
  const int* kx = plan.x.k_padded.data();
  const int* ky = plan.y.k.data();
  const float* wy0 = plan.y.w0f.data();
  const float* wy1 = plan.y.w1f.data();
  int base[kB];
  Idx idx[kB];
  VF w0[kB], w1[kB], x0[kB], x1[kB];  // x0, x1: X of input rows r and r + 1 (none yet)
  for (int b = 0; b < kB; ++b) {
    const int j = j0 + N * b;
    base[b] = kx[j];
    idx[b] = hn::IndicesFromVec(d, hn::Sub(hn::LoadU(di, kx + j), hn::Set(di, base[b])));
    w0[b] = hn::LoadU(d, plan.x.w0f.data() + j);
    w1[b] = hn::LoadU(d, plan.x.w1f.data() + j);
    x0[b] = x1[b] = hn::Zero(d);
  }
  const auto x_row = [&](int row_index, VF* x) {
    const float* row = in + static_cast<std::size_t>(row_index) * n_in;
    for (int b = 0; b < kB; ++b) {
      const VF a0 = kMasked ? LoadWindow(row, base[b], n_in) : hn::LoadU(d, row + base[b]);
      const VF a1 = kMasked ? LoadWindow(row, base[b] + 1, n_in) : hn::LoadU(d, row + base[b] + 1);
      x[b] = hn::MulAdd(w1[b], hn::TableLookupLanes(a1, idx[b]),
                        hn::Mul(w0[b], hn::TableLookupLanes(a0, idx[b])));
    }
  };
  int r = -2;
  float* out_strip = out + j0;
  for (int i = i0; i < i1; ++i) {
    const RowKind kd = kind[i];
    if (kd == kRowSkip) continue;
    const int k = ky[i];
    if (k != r) {
      if (k == r + 1) {
        for (int b = 0; b < kB; ++b) x0[b] = x1[b];
      } else {
        x_row(k, x0);
      }
      x_row(k + 1, x1);
      r = k;
    }
    float* dst = out_strip + static_cast<std::size_t>(i) * n_out;
    const VF a = hn::Set(d, wy0[i]), c = hn::Set(d, wy1[i]);
    for (int b = 0; b < kB; ++b) {
      const VF v = kd == kRowBoth    ? hn::MulAdd(c, x1[b], hn::Mul(a, x0[b]))
                   : kd == kRowOnly1 ? hn::MulAdd(c, x1[b], hn::Zero(d))
                                     : hn::Mul(a, x0[b]);
      float* p = dst + N * b;
      const VF old = hn::LoadU(d, p);
      hn::StoreU(kFresh ? hn::IfThenElse(fresh, hn::Add(old, v), old) : hn::Add(old, v), d, p);
    }
  }
}

// A strip of kB blocks at j0, with LoadWindow if its last window may pass the row end.
template <int kB, bool kFresh = false>
void ApplyStripAt(const BilinearPlan& plan, const float* in, float* out, const RowKind* kind,
                  int i0, int i1, int j0, MF fresh = hn::FirstN(DF(), 0)) {
  const int N = static_cast<int>(hn::Lanes(DF()));
  if (plan.x.k_padded[j0 + N * (kB - 1)] + 1 + N > plan.in_n)
    ApplyStrip<kB, true, kFresh>(plan, in, out, kind, i0, i1, j0, fresh);
  else
    ApplyStrip<kB, false, kFresh>(plan, in, out, kind, i0, i1, j0, fresh);
}

// Blocks per strip: what the registers hold (16 vector registers on AVX2, 32 on AVX-512).
constexpr int kStripBlocks = HWY_MAX_BYTES >= 64 ? 4 : 3;

// out += P in on rows [i0, i1) by strips of kStripBlocks blocks, the rest in one shorter strip,
// then the block ending at the row end; false (nothing done) unless the rows hold a vector and
// every block, that last one included, passes XBlock's window test.
bool ApplyAddStrips(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  const int N = static_cast<int>(hn::Lanes(DF()));
  const int n_out = plan.out_n;
  const int* kx = plan.x.k_padded.data();
  if (!plan.x.window8 || n_out > kMaxOut || n_out < N) return false;
  for (int j = 0; j + N <= n_out; j += N)
    if (kx[j + N - 1] - kx[j] >= N) return false;
  if (kx[n_out - 1] - kx[n_out - N] >= N) return false;
  const float* wy0 = plan.y.w0f.data();
  const float* wy1 = plan.y.w1f.data();
  RowKind kind[kMaxOut];
  for (int i = i0; i < i1; ++i) {
    const bool use0 = wy0[i] != 0.0f, use1 = wy1[i] != 0.0f;
    kind[i] = use0 ? (use1 ? kRowBoth : kRowOnly0) : (use1 ? kRowOnly1 : kRowSkip);
  }
  const int full_end = n_out / N * N;
  int j = 0;
  for (; j + kStripBlocks * N <= full_end; j += kStripBlocks * N)
    ApplyStripAt<kStripBlocks>(plan, in, out, kind, i0, i1, j);
  switch ((full_end - j) / N) {
    case 1: ApplyStripAt<1>(plan, in, out, kind, i0, i1, j); break;
    case 2: ApplyStripAt<2>(plan, in, out, kind, i0, i1, j); break;
    case 3: ApplyStripAt<3>(plan, in, out, kind, i0, i1, j); break;
    default: break;
  }
  if (full_end < n_out) {
    const DI di;
    const int last_block = n_out - N;
    const auto fresh = hn::RebindMask(
        DF(), hn::Gt(hn::Iota(di, 0), hn::Set(di, static_cast<int32_t>(full_end - last_block - 1))));
    ApplyStripAt<1, true>(plan, in, out, kind, i0, i1, last_block, fresh);
  }
  return true;
}

// out += P in, output rows [i0, i1)
void ApplyAddRows(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  if (!PlanReady(plan)) {
    kernels::bilinear_apply_add_rows<float>(plan, in, out, i0, i1);
    return;
  }
  const DF d;
  const int n_in = plan.in_n, n_out = plan.out_n;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  const int* ky = ay.k.data();
  const float* wy0 = ay.w0f.data();
  const float* wy1 = ay.w1f.data();
  if (ax.unit_shift && ay.unit_shift) {
    AddBlock(n_out, i0, i1, in + static_cast<std::size_t>(ky[0]) * n_in + ax.k[0], n_in, out,
             n_out);
    return;
  }
  if (ApplyAddStrips(plan, in, out, i0, i1)) return;
  if (n_out <= kMaxOut) {
    XRowCache cache;
    for (int i = i0; i < i1; ++i) {
      if (wy0[i] == 0.0f && wy1[i] == 0.0f) continue;  // a row off the input grid adds nothing
      const float* x0 = wy0[i] != 0.0f ? cache.Get(ky[i], ky[i] + 1, plan, in) : nullptr;
      const float* x1 = wy1[i] != 0.0f ? cache.Get(ky[i] + 1, ky[i], plan, in) : nullptr;
      BlendRow(wy0[i], wy1[i], n_out, out + static_cast<std::size_t>(i) * n_out,
               [&](int j, std::size_t) { return hn::LoadU(d, x0 + j); },
               [&](int j, std::size_t) { return hn::LoadU(d, x1 + j); });
    }
    return;
  }
  for (int i = i0; i < i1; ++i) {  // rows too wide for the cache: the same blocks, on the fly
    if (wy0[i] == 0.0f && wy1[i] == 0.0f) continue;
    const float* row0 = in + static_cast<std::size_t>(ky[i]) * n_in;
    const float* row1 = row0 + n_in;
    BlendRow(wy0[i], wy1[i], n_out, out + static_cast<std::size_t>(i) * n_out,
             [&](int j, std::size_t count) { return XBlock(row0, n_in, ax, j, count); },
             [&](int j, std::size_t count) { return XBlock(row1, n_in, ax, j, count); });
  }
}

// out = P in, output rows [i0, i1): the rows zeroed with vector stores, then P added. The same
// result as the reference's zero + add (0 + x is exact); rows off the input grid stay 0.
void ApplyRows(const BilinearPlan& plan, const float* in, float* out, int i0, int i1) {
  const DF d;
  for (int i = i0; i < i1; ++i) {
    float* row = out + static_cast<std::size_t>(i) * plan.out_n;
    ForBlocks(plan.out_n, [&](int j, std::size_t count) { Store(hn::Zero(d), row + j, count); });
  }
  ApplyAddRows(plan, in, out, i0, i1);
}

// ---- P^T -------------------------------------------------------------------------------------

// V[r][j] = sum over the taps t of row r of w_t out[sample_t][j] for the blocks covering
// [0, n_out) (lanes past n_out are 0), an fma per tap from 0 in tap order. The taps' weights
// and rows stay in registers over the row (kTaps of them; kTaps = 0: any number, looped), so a
// block costs one fma per tap and one store. No taps: V = 0.
template <int kTaps>
void YAdjointRowTaps(const int* sample, const float* weight, std::size_t stride, int taps,
                     const float* out, int n_out, float* v_row) {
  const DF d;
  VF w[kTaps > 0 ? kTaps : 1];
  const float* src[kTaps > 0 ? kTaps : 1];
  for (int t = 0; t < kTaps; ++t) {
    w[t] = hn::Set(d, weight[t * stride]);
    src[t] = out + static_cast<std::size_t>(sample[t * stride]) * n_out;
  }
  ForBlocks(n_out, [&](int j, std::size_t count) {
    VF v = hn::Zero(d);
    if (kTaps > 0) {
      for (int t = 0; t < kTaps; ++t) v = hn::MulAdd(w[t], Load(src[t] + j, count), v);
    } else {
      for (int t = 0; t < taps; ++t) {
        const float* row = out + static_cast<std::size_t>(sample[t * stride]) * n_out;
        v = hn::MulAdd(hn::Set(d, weight[t * stride]), Load(row + j, count), v);
      }
    }
    hn::Store(v, d, v_row + j);
  });
}

// The row's taps dispatched to a kernel that keeps them in registers (MAORY: up to 5).
void YAdjointRow(const int* sample, const float* weight, std::size_t stride, int taps,
                 const float* out, int n_out, float* v_row) {
  switch (taps) {
    case 1: return YAdjointRowTaps<1>(sample, weight, stride, taps, out, n_out, v_row);
    case 2: return YAdjointRowTaps<2>(sample, weight, stride, taps, out, n_out, v_row);
    case 3: return YAdjointRowTaps<3>(sample, weight, stride, taps, out, n_out, v_row);
    case 4: return YAdjointRowTaps<4>(sample, weight, stride, taps, out, n_out, v_row);
    case 5: return YAdjointRowTaps<5>(sample, weight, stride, taps, out, n_out, v_row);
    case 6: return YAdjointRowTaps<6>(sample, weight, stride, taps, out, n_out, v_row);
    default: return YAdjointRowTaps<0>(sample, weight, stride, taps, out, n_out, v_row);
  }
}

// V of two input rows a and a + 1 at once when row a's last kShared taps are row a + 1's first
// kShared (the output rows with ky = a, read by both): such a block is loaded once for the two
// rows' fmas (the loads of the pupil rows, most of them unaligned, are what the y pass spends
// its time on). Each row's sum keeps its own taps in its own order, an fma from 0 per tap, the
// same as YAdjointRowTaps.
template <int kTapsA, int kTapsB, int kShared>
void YAdjointRowPairTaps(const int* sample, const float* weight, std::size_t stride,
                         const float* out, int n_out, float* v_a, float* v_b) {
  constexpr int kOnlyA = kTapsA - kShared;
  const DF d;
  VF wa[kTapsA], wb[kTapsB];
  const float* src[kTapsA + kTapsB - kShared];  // row a's taps, then row a + 1's own
  for (int t = 0; t < kTapsA; ++t) {
    wa[t] = hn::Set(d, weight[t * stride]);
    src[t] = out + static_cast<std::size_t>(sample[t * stride]) * n_out;
  }
  for (int t = 0; t < kTapsB; ++t) wb[t] = hn::Set(d, weight[t * stride + 1]);
  for (int t = kShared; t < kTapsB; ++t)
    src[kOnlyA + t] = out + static_cast<std::size_t>(sample[t * stride + 1]) * n_out;
  ForBlocks(n_out, [&](int j, std::size_t count) {
    VF a = hn::Zero(d), b = hn::Zero(d);
    for (int t = 0; t < kOnlyA; ++t) a = hn::MulAdd(wa[t], Load(src[t] + j, count), a);
    for (int t = 0; t < kShared; ++t) {
      const VF o = Load(src[kOnlyA + t] + j, count);
      a = hn::MulAdd(wa[kOnlyA + t], o, a);
      b = hn::MulAdd(wb[t], o, b);
    }
    for (int t = kShared; t < kTapsB; ++t)
      b = hn::MulAdd(wb[t], Load(src[kOnlyA + t] + j, count), b);
    hn::Store(a, d, v_a + j);
    hn::Store(b, d, v_b + j);
  });
}

// Rows a (taps_a taps) and a + 1 (taps_b) by YAdjointRowPairTaps for the tap counts of MAORY's
// coarse layers; false, computing nothing, for others or rows that share fewer taps.
bool YAdjointRowPair(const int* sample, const float* weight, std::size_t stride, int taps_a,
                     int taps_b, const float* out, int n_out, float* v_a, float* v_b) {
  const auto shares = [&](int k) {  // row a's last k taps are row a + 1's first k
    for (int t = 0; t < k; ++t)
      if (sample[(taps_a - k + t) * stride] != sample[t * stride + 1]) return false;
    return true;
  };
  const auto pair = [&](auto f) {
    f(sample, weight, stride, out, n_out, v_a, v_b);
    return true;
  };
  if (taps_a == 4 && taps_b == 4 && shares(2)) return pair(YAdjointRowPairTaps<4, 4, 2>);
  if (taps_a == 4 && taps_b == 5 && shares(2)) return pair(YAdjointRowPairTaps<4, 5, 2>);
  if (taps_a == 5 && taps_b == 4 && shares(2)) return pair(YAdjointRowPairTaps<5, 4, 2>);
  if (taps_a == 5 && taps_b == 5 && shares(3)) return pair(YAdjointRowPairTaps<5, 5, 3>);
  if (taps_a == 3 && taps_b == 3 && shares(1)) return pair(YAdjointRowPairTaps<3, 3, 1>);
  return false;
}

// Eight rows in the lanes of an 8-lane vector (256 bits on AVX2 and AVX-512).
using D8 = hn::CappedTag<float, 8>;
using V8 = hn::VFromD<D8>;

// r[q] lane p  <-  r[p] lane q, for 8 lanes: pairs within 128-bit blocks, then 64-bit pairs,
// then the 128-bit halves.
HWY_INLINE void Transpose8x8(V8 r[8]) {
#if HWY_TARGET == HWY_SCALAR  // one lane: never called (P^T goes to the reference)
  (void)r;
#else
  const D8 d;
  const hn::Repartition<uint64_t, D8> du;
  V8 t[8], s[8];
  for (int i = 0; i < 4; ++i) {
    t[2 * i] = hn::InterleaveLower(d, r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = hn::InterleaveUpper(d, r[2 * i], r[2 * i + 1]);
  }
  for (int h = 0; h < 2; ++h)      // rows 0-3, 4-7
    for (int i = 0; i < 2; ++i) {  // t lo / hi pairs
      const auto a = hn::BitCast(du, t[4 * h + i]), b = hn::BitCast(du, t[4 * h + 2 + i]);
      s[4 * h + 2 * i] = hn::BitCast(d, hn::InterleaveLower(du, a, b));
      s[4 * h + 2 * i + 1] = hn::BitCast(d, hn::InterleaveUpper(du, a, b));
    }
  for (int q = 0; q < 4; ++q) {
    r[q] = hn::ConcatLowerLower(d, s[4 + q], s[q]);
    r[q + 4] = hn::ConcatUpperUpper(d, s[4 + q], s[q]);
  }
#endif
}

// U^T[c] = sum over the kTaps taps t of node c of w_t V^T[sample_t] (the G = Lanes(dg) rows of
// a group in the lanes), an fma from +0 in tap order; `weight` and `sample8` (8 sample_t,
// Interp1D::adj_sample8) point at node c's first tap, the others `stride` apart. V^T[s] starts
// at vt + G s = vt + (G / 8) sample8: for G = 16 a scale of the address, not an instruction.
template <int kTaps, class DG>
HWY_INLINE hn::VFromD<DG> XAdjointTaps(DG dg, const float* weight, const int* sample8,
                                       std::size_t stride, int taps, const float* vt) {
  constexpr int kScale = static_cast<int>(hn::MaxLanes(DG())) / 8;
  hn::VFromD<DG> acc = hn::Zero(dg);
  const int n = kTaps > 0 ? kTaps : taps;
  for (int t = 0; t < n; ++t)
    acc = hn::MulAdd(hn::Set(dg, weight[t * stride]),
                     hn::Load(dg, vt + kScale * static_cast<std::ptrdiff_t>(sample8[t * stride])),
                     acc);
  return acc;
}

// The same for any number of taps, unrolled up to 6 (MAORY: up to 5).
template <class DG>
HWY_INLINE hn::VFromD<DG> XAdjoint(DG dg, const float* weight, const int* sample8,
                                   std::size_t stride, int taps, const float* vt) {
  switch (taps) {
    case 1: return XAdjointTaps<1>(dg, weight, sample8, stride, taps, vt);
    case 2: return XAdjointTaps<2>(dg, weight, sample8, stride, taps, vt);
    case 3: return XAdjointTaps<3>(dg, weight, sample8, stride, taps, vt);
    case 4: return XAdjointTaps<4>(dg, weight, sample8, stride, taps, vt);
    case 5: return XAdjointTaps<5>(dg, weight, sample8, stride, taps, vt);
    case 6: return XAdjointTaps<6>(dg, weight, sample8, stride, taps, vt);
    default: return XAdjointTaps<0>(dg, weight, sample8, stride, taps, vt);
  }
}

// Scratch of the P^T groups (on the stack): V's rows, 8 at a time (whole vectors of any target),
// V^T and U^T of groups of up to kMaxGroup rows.
constexpr int kMaxGroup = HWY_MAX_BYTES >= 64 ? 16 : 8;
constexpr std::size_t kRow = kMaxOut + kMaxLanes;
struct AdjointScratch {
  HWY_ALIGN float v_rows[8 * kRow];              // V[r0 + 8 h + p][j] at p kRow + j
  HWY_ALIGN float vt[kMaxGroup * kRow];          // vt[G j + p] = V[r0 + p][j]
  HWY_ALIGN float ut[kMaxGroup * (kMaxIn + 8)];  // ut[G (c - xb) + p] = U[r0 + p][c]
};

// U^T's columns [width, width + 8) for groups of G rows set to 0: the last column block reads
// up to 7 columns past the width, zeros, never stored.
template <int G>
HWY_INLINE void ZeroUtTail(int width, AdjointScratch& s) {
  const D8 d8;
  for (int q = G * width; q < G * (width + 8); q += 8) hn::Store(hn::Zero(d8), d8, s.ut + q);
}

// Input rows r0 .. r0 + rows - 1 (rows <= G) of P^T, G = Lanes(dg) rows in the lanes of the x
// pass; V^T and U^T are moved by 8 x 8 transposes, G / 8 of them side by side (lanes 8 h ..
// 8 h + 7 from rows 8 h ..), so a row's lane gets the same operations whatever G is.
template <bool kOverwrite, class DG>
void AdjointGroup(DG dg, const BilinearPlan& plan, const float* out, float* in, int r0, int rows,
                  AdjointScratch& s) {
  constexpr int G = static_cast<int>(hn::MaxLanes(DG()));
  const D8 d8;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  const std::size_t n_in = static_cast<std::size_t>(plan.in_n);
  const int n_out = plan.out_n;
  const int xb = ax.adj_begin, width = ax.adj_end - ax.adj_begin;
  const std::size_t y_stride = static_cast<std::size_t>(ay.adj_stride);
  const std::size_t x_stride = static_cast<std::size_t>(ax.adj_stride);
  for (int h = 0; h < G / 8; ++h) {  // rows 8 h .. 8 h + 7: the y pass, then into V^T
    for (int p = 0; p < 8; p += 2) {  // rows in pairs that share output rows
      const int row = 8 * h + p;
      const int* sample = ay.adj_sample.data() + r0 + row;
      const float* weight = ay.adj_weight.data() + r0 + row;
      const int taps = row < rows ? ay.adj_count[r0 + row] : 0;
      const int taps_next = row + 1 < rows ? ay.adj_count[r0 + row + 1] : 0;
      float* v_row = s.v_rows + p * kRow;
      if (YAdjointRowPair(sample, weight, y_stride, taps, taps_next, out, n_out, v_row,
                          v_row + kRow))
        continue;
      YAdjointRow(sample, weight, y_stride, taps, out, n_out, v_row);
      YAdjointRow(sample + 1, weight + 1, y_stride, taps_next, out, n_out, v_row + kRow);
    }
    for (int j = 0; j < n_out; j += 8) {
      V8 block[8];
      for (int p = 0; p < 8; ++p) block[p] = hn::Load(d8, s.v_rows + p * kRow + j);
      Transpose8x8(block);
      for (int q = 0; q < 8; ++q) hn::Store(block[q], d8, s.vt + G * (j + q) + 8 * h);
    }
  }
  for (int c = xb; c < xb + width; ++c) {
    // Only the used taps: an unused one (weight 0) would add +-0 to a sum that starts at +0
    // and so is never -0, which changes nothing (finite data).
    hn::Store(XAdjoint(dg, ax.adj_weight.data() + c, ax.adj_sample8.data() + c, x_stride,
                       ax.adj_count[c], s.vt),
              dg, s.ut + G * (c - xb));
  }
  for (int c = 0; c < width; c += 8) {
    const std::size_t count = width - c < 8 ? static_cast<std::size_t>(width - c) : 8;
    for (int h = 0; h < G / 8 && 8 * h < rows; ++h) {
      V8 u[8];
      for (int q = 0; q < 8; ++q) u[q] = hn::Load(d8, s.ut + G * (c + q) + 8 * h);
      Transpose8x8(u);  // u[p] lane q: row r0 + 8 h + p, column xb + c + q
      const int rows_h = rows - 8 * h < 8 ? rows - 8 * h : 8;
      for (int p = 0; p < rows_h; ++p) {
        float* dst = in + (r0 + 8 * h + p) * n_in + xb + c;
        if (count == 8) {
          hn::StoreU(kOverwrite ? u[p] : hn::Add(hn::LoadU(d8, dst), u[p]), d8, dst);
        } else {
          const V8 sum = kOverwrite ? u[p] : hn::Add(LoadFirst(d8, dst, count), u[p]);
          StoreFirst(sum, d8, dst, count);
        }
      }
    }
  }
}

// in += P^T out, input rows [row_begin, row_end). G input rows r0 .. r0 + G - 1 at a time
// (AdjointGroup; G = 16 on 512-bit targets, 8 otherwise and for a last group of <= 8 rows):
// - y pass, vectorised over the samples j: V[p][j] = sum over the taps t of row r0 + p of
//   wy_t out[sample_t][j] (YAdjointRow), then V^T[j][p] by 8 x 8 register transposes;
// - x pass with the G rows in the lanes of one vector, contiguous loads and broadcast weights
//   only: U^T[c][p] = sum over the taps t of column c of wx_t V^T[sample_t][p], so a column
//   costs the same instructions for 16 rows as for 8;
// - back to rows by 8 x 8 transposes, vectorised over the columns: in[r0 + p][c] += U[p][c].
// Every input element gets one vector formula; no gathers, no scatter. A row's lane does the same
// operations in every group, so the result does not depend on the row range.
// With kOverwrite, in = P^T out instead: every element of the rows written once, U stored
// rather than added (bitwise zero + add: the sums start at +0 and are never -0), zeros where no
// output row or sample reaches, and the unit shift's values + 0 (-0 becomes +0, as in 0 + x).
template <bool kOverwrite>
void AdjointRowsImpl(const BilinearPlan& plan, const float* out, float* in, int row_begin,
                     int row_end) {
  const DF d;
  const D8 d8;
  const Interp1D& ax = plan.x;
  const Interp1D& ay = plan.y;
  if (!PlanReady(plan) || plan.in_n > kMaxIn || plan.out_n > kMaxOut || hn::Lanes(d8) != 8) {
    if (kOverwrite)
      kernels::bilinear_adjoint_rows<float>(plan, out, in, row_begin, row_end);
    else
      kernels::bilinear_adjoint_add_rows<float>(plan, out, in, row_begin, row_end);
    return;
  }
  const std::size_t n_in = static_cast<std::size_t>(plan.in_n);
  const int n_out = plan.out_n;
  if (kOverwrite && ax.unit_shift && ay.unit_shift) {
    for (int r = row_begin; r < row_end; ++r) {
      float* row = in + r * n_in;
      const int i = r - ay.k[0];
      if (i < 0 || i >= n_out) {
        ZeroSpan(row, 0, plan.in_n);
        continue;
      }
      const float* src = out + static_cast<std::size_t>(i) * n_out;
      float* dst = row + ax.k[0];
      ZeroSpan(row, 0, ax.k[0]);
      ForBlocks(n_out, [&](int j, std::size_t count) {
        Store(hn::Add(Load(src + j, count), hn::Zero(d)), dst + j, count);
      });
      ZeroSpan(row, ax.k[0] + n_out, plan.in_n);
    }
    return;
  }
  if (ax.unit_shift && ay.unit_shift) {  // output row i adds onto input row k[0] + i
    const int i0 = row_begin - ay.k[0] > 0 ? row_begin - ay.k[0] : 0;
    const int i1 = row_end - ay.k[0] < n_out ? row_end - ay.k[0] : n_out;
    if (i0 < i1) AddBlock(n_out, i0, i1, out, n_out, in + ay.k[0] * n_in + ax.k[0], n_in);
    return;
  }
  const int first = row_begin > ay.adj_begin ? row_begin : ay.adj_begin;
  const int end = row_end < ay.adj_end ? row_end : ay.adj_end;
  const int xb = ax.adj_begin, width = ax.adj_end - ax.adj_begin;
  if (kOverwrite) {  // rows no output row reads, and columns no sample reads, are 0
    for (int r = row_begin; r < row_end; ++r) {
      float* row = in + r * n_in;
      if (r < first || r >= end || width <= 0) {
        ZeroSpan(row, 0, plan.in_n);
      } else {
        ZeroSpan(row, 0, xb);
        ZeroSpan(row, xb + width, plan.in_n);
      }
    }
  }
  if (first >= end || width <= 0) return;
  AdjointScratch scratch;
  // Groups of 16 rows where the vectors have 16 lanes (the x pass and its stores then do 16
  // rows per instruction), a last group of at most 8 rows as an 8-row one.
  int r0 = first;
  if constexpr (kMaxGroup == 16) {
    const hn::CappedTag<float, 16> d16;
    if (end - r0 > 8) ZeroUtTail<16>(width, scratch);
    for (; end - r0 > 8; r0 += 16)
      AdjointGroup<kOverwrite>(d16, plan, out, in, r0, end - r0 < 16 ? end - r0 : 16, scratch);
  }
  if (r0 < end) ZeroUtTail<8>(width, scratch);
  for (; r0 < end; r0 += 8)
    AdjointGroup<kOverwrite>(d8, plan, out, in, r0, end - r0 < 8 ? end - r0 : 8, scratch);
}

void AdjointAddRows(const BilinearPlan& plan, const float* out, float* in, int row_begin,
                    int row_end) {
  AdjointRowsImpl<false>(plan, out, in, row_begin, row_end);
}

void AdjointRows(const BilinearPlan& plan, const float* out, float* in, int row_begin,
                 int row_end) {
  AdjointRowsImpl<true>(plan, out, in, row_begin, row_end);
}

void ApplyAdd(const BilinearPlan& plan, const float* in, float* out) {
  ApplyAddRows(plan, in, out, 0, plan.out_n);
}

void AdjointAdd(const BilinearPlan& plan, const float* out, float* in) {
  AdjointAddRows(plan, out, in, 0, plan.in_n);
}

}  // namespace

void RegisterBilinear(KernelTable<float>& t) {
  t.bilinear_apply_add = &ApplyAdd;
  t.bilinear_adjoint_add = &AdjointAdd;
  t.bilinear_apply_add_rows = &ApplyAddRows;
  t.bilinear_apply_rows = &ApplyRows;
  t.bilinear_adjoint_add_rows = &AdjointAddRows;
  t.bilinear_adjoint_rows = &AdjointRows;
}

}  // namespace fewha::variant_highway::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "variants/highway/dispatch.hpp"

namespace fewha::variant_highway {

bool register_bilinear(Target target, KernelTable<float>& table) {
  return FEWHA_HWY_REGISTER(target, RegisterBilinear, table);
}

}  // namespace fewha::variant_highway
#endif  // HWY_ONCE
