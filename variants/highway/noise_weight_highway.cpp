// Noise weighting C^-1 of one WFS for the Highway variants (kernels/noise_weight.hpp; paper eqs.
// 5, 6 and section 3.2), written once for every Highway target. Like the reference it works in
// double lanes and rounds to float once per pass; partial vectors go through the same formulas
// (tail-inl.h). Block sums run in a fixed order per target (bitwise reproducible).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "variants/highway/noise_weight_highway.cpp"
#include "hwy/foreach_target.h"  // IWYU pragma: keep

#include "hwy/highway.h"
#include "variants/highway/tail-inl.h"
#include "kernels/kernel_table.hpp"

HWY_BEFORE_NAMESPACE();
namespace fewha::variant_highway::HWY_NAMESPACE {
namespace {

namespace hn = hwy::HWY_NAMESPACE;
using DD = hn::ScalableTag<double>;
using DFHalf = hn::Rebind<float, DD>;  // as many floats as DD has doubles

// Calls f(i, count) for the blocks of N lanes covering [0, n): count == N except the last.
template <class F>
HWY_INLINE void ForBlocks(std::size_t n, std::size_t N, F f) {
  std::size_t i = 0;
  for (; i + N <= n; i += N) f(i, N);
  if (i < n) f(i, n - i);
}

// Floats p[0, count) widened to double (zero lanes beyond count).
HWY_INLINE hn::VFromD<DD> LoadWide(const float* p, std::size_t count) {
  const DFHalf df;
  return hn::PromoteTo(DD(), count == hn::Lanes(df) ? hn::LoadU(df, p) : LoadFirst(df, p, count));
}

HWY_INLINE hn::VFromD<DD> LoadDouble(const double* p, std::size_t count) {
  const DD dd;
  return count == hn::Lanes(dd) ? hn::LoadU(dd, p) : LoadFirst(dd, p, count);
}

// Rounds to float and stores p[0, count).
HWY_INLINE void StoreNarrow(hn::VFromD<DD> v, float* p, std::size_t count) {
  const DFHalf df;
  const auto f = hn::DemoteTo(df, v);
  if (count == hn::Lanes(df))
    hn::StoreU(f, df, p);
  else
    StoreFirst(f, df, p, count);
}

// a + b and a - b as fused multiply-adds a * 1 +- b: one rounding of the exact sum, so bitwise
// the add (signed zeros included), but issued to the multiply pipes. On the reference VM (AMD
// Zen) the float <-> double conversions, six per slope and the bound of every pass here, share
// the add pipes; the sums and the final subtraction move off them, W's x - mx stays (its
// multiply pipes are the busier ones; measured at both AVX2 and AVX3).
HWY_INLINE hn::VFromD<DD> AddOnFma(hn::VFromD<DD> a, hn::VFromD<DD> b) {
  return hn::MulAdd(a, hn::Set(DD(), 1.0), b);
}
HWY_INLINE hn::VFromD<DD> SubOnFma(hn::VFromD<DD> a, hn::VFromD<DD> b) {
  return hn::MulSub(a, hn::Set(DD(), 1.0), b);
}

// Running sums of the x block and of the y block, each in the order of one block sum on its own
// (fixed per target, bitwise reproducible): lanes of the blocks [2kN, 2kN + N) go to *0, of
// [2kN + N, 2kN + 2N) to *1, the remaining blocks (the last one partial, zero beyond its end) to
// *0, then the sum of the lanes of *0 + *1.
// (No member initialisers: the implicit constructor would miss the per-target attributes.)
struct BlockSums {
  hn::VFromD<DD> x0, x1, y0, y1;
};

HWY_INLINE BlockSums ZeroSums() {
  const auto zero = hn::Zero(DD());
  return {zero, zero, zero, zero};
}

HWY_INLINE double SumOf(hn::VFromD<DD> acc0, hn::VFromD<DD> acc1) {
  return hn::GetLane(hn::SumOfLanes(DD(), hn::Add(acc0, acc1)));
}

// Sums of in[0, n) and in[n, 2n), in double.
BlockSums SumBlocks(const float* in, std::size_t n) {
  const std::size_t N = hn::Lanes(DD());
  BlockSums acc = ZeroSums();
  std::size_t i = 0;
  for (; i + 2 * N <= n; i += 2 * N) {
    acc.x0 = AddOnFma(LoadWide(in + i, N), acc.x0);
    acc.x1 = AddOnFma(LoadWide(in + i + N, N), acc.x1);
    acc.y0 = AddOnFma(LoadWide(in + n + i, N), acc.y0);
    acc.y1 = AddOnFma(LoadWide(in + n + i + N, N), acc.y1);
  }
  ForBlocks(n - i, N, [&](std::size_t j, std::size_t count) {
    acc.x0 = AddOnFma(LoadWide(in + i + j, count), acc.x0);
    acc.y0 = AddOnFma(LoadWide(in + n + i + j, count), acc.y0);
  });
  return acc;
}

// What W (I - T) needs per call (wxx == nullptr: the identity).
struct Weighting {
  std::size_t n;
  double s, mx, my;
  const double *wxx, *wxy, *wyy;
  const float* in;
  float* out;
};

// Subapertures [i, i + count), in double: x = in_i - mx, y = in_{n+i} - my,
//   out_i = s (wxx x + wxy y), out_{n+i} = s (wxy x + wyy y);
// returns the stored floats widened (zero beyond count). Both entries of a block are read before
// they are written: in == out works.
template <bool kIdentity>
HWY_INLINE void WeighBlock(const Weighting& w, std::size_t i, std::size_t count,
                           hn::VFromD<DD>& stored_x, hn::VFromD<DD>& stored_y) {
  const DD dd;
  const DFHalf df;
  const auto vs = hn::Set(dd, w.s);
  const auto x = hn::Sub(LoadWide(w.in + i, count), hn::Set(dd, w.mx));
  const auto y = hn::Sub(LoadWide(w.in + w.n + i, count), hn::Set(dd, w.my));
  hn::VFromD<DD> wx = x, wy = y;
  if (!kIdentity) {
    const auto cxx = LoadDouble(w.wxx + i, count), cxy = LoadDouble(w.wxy + i, count);
    const auto cyy = LoadDouble(w.wyy + i, count);
    wx = hn::MulAdd(cxx, x, hn::Mul(cxy, y));
    wy = hn::MulAdd(cxy, x, hn::Mul(cyy, y));
  }
  const auto fx = hn::DemoteTo(df, hn::Mul(vs, wx)), fy = hn::DemoteTo(df, hn::Mul(vs, wy));
  if (count == hn::Lanes(df)) {
    hn::StoreU(fx, df, w.out + i);
    hn::StoreU(fy, df, w.out + w.n + i);
    stored_x = hn::PromoteTo(dd, fx);
    stored_y = hn::PromoteTo(dd, fy);
    return;
  }
  StoreFirst(fx, df, w.out + i, count);
  StoreFirst(fy, df, w.out + w.n + i, count);
  const auto first = hn::FirstN(dd, count);
  stored_x = hn::IfThenElseZero(first, hn::PromoteTo(dd, fx));
  stored_y = hn::IfThenElseZero(first, hn::PromoteTo(dd, fy));
}

// out = s W (I - T) in; with kSums the sums of the stored out blocks in SumBlocks' order.
// w by value: stores may alias anything, so fields read through a reference would be reloaded
// after every store.
template <bool kIdentity, bool kSums>
BlockSums Weigh(const Weighting w) {
  const std::size_t n = w.n, N = hn::Lanes(DD());
  BlockSums acc = ZeroSums();
  hn::VFromD<DD> x, y;
  std::size_t i = 0;
  for (; i + 2 * N <= n; i += 2 * N) {
    WeighBlock<kIdentity>(w, i, N, x, y);
    if (kSums) acc.x0 = AddOnFma(x, acc.x0), acc.y0 = AddOnFma(y, acc.y0);
    WeighBlock<kIdentity>(w, i + N, N, x, y);
    if (kSums) acc.x1 = AddOnFma(x, acc.x1), acc.y1 = AddOnFma(y, acc.y1);
  }
  ForBlocks(n - i, N, [&](std::size_t j, std::size_t count) {
    WeighBlock<kIdentity>(w, i + j, count, x, y);
    if (kSums) acc.x0 = AddOnFma(x, acc.x0), acc.y0 = AddOnFma(y, acc.y0);
  });
  return acc;
}

// v_i -= mx on [0, n), v_{n+i} -= my, in double, rounded once.
void SubtractMeans(std::size_t n, double mx, double my, float* v) {
  const DD dd;
  const auto vmx = hn::Set(dd, mx), vmy = hn::Set(dd, my);
  ForBlocks(n, hn::Lanes(dd), [&](std::size_t i, std::size_t count) {
    StoreNarrow(SubOnFma(LoadWide(v + i, count), vmx), v + i, count);
    StoreNarrow(SubOnFma(LoadWide(v + n + i, count), vmy), v + n + i, count);
  });
}

// out = inv_sigma2 (I - T) W (I - T) in (kernels/noise_weight.cpp), in three streaming passes:
// the tip-tilt means of in; W applied, the stored results summed on the way (the second means);
// the means subtracted.
void NoiseWeight(const kernels::NoiseWeightPlan& plan, const float* in, float* out) {
  if (plan.n_active <= 0) return;
  const std::size_t n = static_cast<std::size_t>(plan.n_active);
  const bool identity = plan.wxx.empty();
  Weighting w{n,
              plan.inv_sigma2,
              0.0,
              0.0,
              identity ? nullptr : plan.wxx.data(),
              identity ? nullptr : plan.wxy.data(),
              identity ? nullptr : plan.wyy.data(),
              in,
              out};
  if (!plan.remove_tip_tilt) {
    (identity ? Weigh<true, false> : Weigh<false, false>)(w);
    return;
  }
  const BlockSums in_sums = SumBlocks(in, n);
  w.mx = SumOf(in_sums.x0, in_sums.x1) / plan.n_active;
  w.my = SumOf(in_sums.y0, in_sums.y1) / plan.n_active;
  const BlockSums out_sums = (identity ? Weigh<true, true> : Weigh<false, true>)(w);
  // The second (I - T): W does not preserve zero-mean blocks.
  SubtractMeans(n, SumOf(out_sums.x0, out_sums.x1) / plan.n_active,
                SumOf(out_sums.y0, out_sums.y1) / plan.n_active, out);
}

}  // namespace

void RegisterNoiseWeight(KernelTable<float>& t) { t.noise_weight = &NoiseWeight; }

}  // namespace fewha::variant_highway::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "variants/highway/dispatch.hpp"

namespace fewha::variant_highway {

bool register_noise_weight(Target target, KernelTable<float>& table) {
  return FEWHA_HWY_REGISTER(target, RegisterNoiseWeight, table);
}

}  // namespace fewha::variant_highway
#endif  // HWY_ONCE
