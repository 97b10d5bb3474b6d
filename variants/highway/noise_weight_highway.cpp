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

// Sum of v[0, n) in double, two accumulators, fixed order.
double BlockSum(const float* v, std::size_t n) {
  const DD dd;
  const std::size_t N = hn::Lanes(dd);
  auto acc0 = hn::Zero(dd), acc1 = hn::Zero(dd);
  std::size_t i = 0;
  for (; i + 2 * N <= n; i += 2 * N) {
    acc0 = hn::Add(acc0, LoadWide(v + i, N));
    acc1 = hn::Add(acc1, LoadWide(v + i + N, N));
  }
  ForBlocks(n - i, N, [&](std::size_t j, std::size_t count) {
    acc0 = hn::Add(acc0, LoadWide(v + i + j, count));
  });
  return hn::GetLane(hn::SumOfLanes(dd, hn::Add(acc0, acc1)));
}

// Per subaperture i, in double: x = in_i - mx, y = in_{n+i} - my,
//   out_i = s (wxx x + wxy y), out_{n+i} = s (wxy x + wyy y)   (wxx == nullptr: the identity).
// Both entries of a block are read before they are written: in == out works.
void WeightBlocks(std::size_t n, double s, const double* wxx, const double* wxy,
                  const double* wyy, double mx, double my, const float* in, float* out) {
  const DD dd;
  const auto vs = hn::Set(dd, s), vmx = hn::Set(dd, mx), vmy = hn::Set(dd, my);
  ForBlocks(n, hn::Lanes(dd), [&](std::size_t i, std::size_t count) {
    const auto x = hn::Sub(LoadWide(in + i, count), vmx);
    const auto y = hn::Sub(LoadWide(in + n + i, count), vmy);
    if (wxx == nullptr) {
      StoreNarrow(hn::Mul(vs, x), out + i, count);
      StoreNarrow(hn::Mul(vs, y), out + n + i, count);
      return;
    }
    const auto cxx = LoadDouble(wxx + i, count), cxy = LoadDouble(wxy + i, count);
    const auto cyy = LoadDouble(wyy + i, count);
    StoreNarrow(hn::Mul(vs, hn::MulAdd(cxx, x, hn::Mul(cxy, y))), out + i, count);
    StoreNarrow(hn::Mul(vs, hn::MulAdd(cxy, x, hn::Mul(cyy, y))), out + n + i, count);
  });
}

// v_i -= m over one block, in double, rounded once.
void SubtractMean(std::size_t n, double m, float* v) {
  const DD dd;
  const auto vm = hn::Set(dd, m);
  ForBlocks(n, hn::Lanes(dd), [&](std::size_t i, std::size_t count) {
    StoreNarrow(hn::Sub(LoadWide(v + i, count), vm), v + i, count);
  });
}

// out = inv_sigma2 (I - T) W (I - T) in (kernels/noise_weight.cpp).
void NoiseWeight(const kernels::NoiseWeightPlan& plan, const float* in, float* out) {
  if (plan.n_active <= 0) return;
  const std::size_t n = static_cast<std::size_t>(plan.n_active);
  const bool identity = plan.wxx.empty();
  double mx = 0.0, my = 0.0;
  if (plan.remove_tip_tilt) {
    mx = BlockSum(in, n) / plan.n_active;
    my = BlockSum(in + n, n) / plan.n_active;
  }
  WeightBlocks(n, plan.inv_sigma2, identity ? nullptr : plan.wxx.data(),
               identity ? nullptr : plan.wxy.data(), identity ? nullptr : plan.wyy.data(), mx, my,
               in, out);
  if (!plan.remove_tip_tilt) return;
  // The second (I - T): W does not preserve zero-mean blocks.
  SubtractMean(n, BlockSum(out, n) / plan.n_active, out);
  SubtractMean(n, BlockSum(out + n, n) / plan.n_active, out + n);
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
