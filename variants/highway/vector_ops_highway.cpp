// PCG vector operations of the Highway variants (kernels/vector_ops.hpp), written once for every
// Highway target. Each loop runs whole vectors, then one partial vector through the same formula
// (tail-inl.h), so there is no scalar copy of any formula.
//
// Rounding against the reference: dot widens to double and accumulates there (a float product is
// exact in double, so each fused multiply-add rounds only the running sum, like the reference),
// in a fixed order per target, so it is bitwise reproducible; axpy and xpay use one fused
// multiply-add (one rounding where the reference has two); pointwise_mult and copy are exact.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "variants/highway/vector_ops_highway.cpp"
#include "hwy/foreach_target.h"  // IWYU pragma: keep

#include "hwy/highway.h"
#include "variants/highway/tail-inl.h"
#include "kernels/kernel_table.hpp"

HWY_BEFORE_NAMESPACE();
namespace fewha::variant_highway::HWY_NAMESPACE {
namespace {

namespace hn = hwy::HWY_NAMESPACE;
using DF = hn::ScalableTag<float>;
using DD = hn::ScalableTag<double>;
using DFHalf = hn::Rebind<float, DD>;  // as many floats as DD has doubles

// A sum of double-lane terms: four accumulators (latency) over whole vectors of 4 N, one over
// the remaining whole vectors, the partial tail last (zero lanes add exactly nothing), summed in
// a fixed order at the end. term(i, acc) adds lanes [i, i + N), tail(i, acc) lanes [i, n).
template <class Term, class Tail>
double AccumulatedSum(std::size_t n, const Term& term, const Tail& tail) {
  const DD dd;
  const std::size_t N = hn::Lanes(dd);
  auto acc0 = hn::Zero(dd), acc1 = hn::Zero(dd), acc2 = hn::Zero(dd), acc3 = hn::Zero(dd);
  std::size_t i = 0;
  for (; i + 4 * N <= n; i += 4 * N) {
    acc0 = term(i, acc0);
    acc1 = term(i + N, acc1);
    acc2 = term(i + 2 * N, acc2);
    acc3 = term(i + 3 * N, acc3);
  }
  for (; i + N <= n; i += N) acc0 = term(i, acc0);
  if (i < n) acc0 = tail(i, acc0);
  const auto sum = hn::Add(hn::Add(acc0, acc1), hn::Add(acc2, acc3));
  return hn::GetLane(hn::SumOfLanes(dd, sum));
}

// x^T y in double lanes.
double Dot(std::size_t n, const float* x, const float* y) {
  const DD dd;
  const DFHalf df;
  return AccumulatedSum(
      n,
      [&](std::size_t i, auto acc) {
        return hn::MulAdd(hn::PromoteTo(dd, hn::LoadU(df, x + i)),
                          hn::PromoteTo(dd, hn::LoadU(df, y + i)), acc);
      },
      [&](std::size_t i, auto acc) {
        return hn::MulAdd(hn::PromoteTo(dd, LoadFirst(df, x + i, n - i)),
                          hn::PromoteTo(dd, LoadFirst(df, y + i, n - i)), acc);
      });
}

// x^T y0 and x^T y1, each with Dot's accumulators and order (so bitwise Dot's value), x widened
// once for both: the conversions, not the multiply-adds, bound Dot.
void Dot2(std::size_t n, const float* x, const float* y0, const float* y1, double* out0,
          double* out1) {
  const DD dd;
  const DFHalf df;
  const std::size_t N = hn::Lanes(dd);
  const auto widened = [&](const float* p) { return hn::PromoteTo(dd, hn::LoadU(df, p)); };
  auto a0 = hn::Zero(dd), a1 = hn::Zero(dd), a2 = hn::Zero(dd), a3 = hn::Zero(dd);
  auto b0 = hn::Zero(dd), b1 = hn::Zero(dd), b2 = hn::Zero(dd), b3 = hn::Zero(dd);
  std::size_t i = 0;
  for (; i + 4 * N <= n; i += 4 * N) {
    const auto x0 = widened(x + i), x1 = widened(x + i + N);
    const auto x2 = widened(x + i + 2 * N), x3 = widened(x + i + 3 * N);
    a0 = hn::MulAdd(x0, widened(y0 + i), a0);
    b0 = hn::MulAdd(x0, widened(y1 + i), b0);
    a1 = hn::MulAdd(x1, widened(y0 + i + N), a1);
    b1 = hn::MulAdd(x1, widened(y1 + i + N), b1);
    a2 = hn::MulAdd(x2, widened(y0 + i + 2 * N), a2);
    b2 = hn::MulAdd(x2, widened(y1 + i + 2 * N), b2);
    a3 = hn::MulAdd(x3, widened(y0 + i + 3 * N), a3);
    b3 = hn::MulAdd(x3, widened(y1 + i + 3 * N), b3);
  }
  for (; i + N <= n; i += N) {
    const auto xi = widened(x + i);
    a0 = hn::MulAdd(xi, widened(y0 + i), a0);
    b0 = hn::MulAdd(xi, widened(y1 + i), b0);
  }
  if (i < n) {  // zero lanes add exactly nothing
    const auto xi = hn::PromoteTo(dd, LoadFirst(df, x + i, n - i));
    a0 = hn::MulAdd(xi, hn::PromoteTo(dd, LoadFirst(df, y0 + i, n - i)), a0);
    b0 = hn::MulAdd(xi, hn::PromoteTo(dd, LoadFirst(df, y1 + i, n - i)), b0);
  }
  *out0 = hn::GetLane(hn::SumOfLanes(dd, hn::Add(hn::Add(a0, a1), hn::Add(a2, a3))));
  *out1 = hn::GetLane(hn::SumOfLanes(dd, hn::Add(hn::Add(b0, b1), hn::Add(b2, b3))));
}

// x^T x with Dot's accumulators and order (so bitwise Dot's value), x widened once.
double SelfDot(std::size_t n, const float* x) {
  const DD dd;
  const DFHalf df;
  return AccumulatedSum(
      n,
      [&](std::size_t i, auto acc) {
        const auto xi = hn::PromoteTo(dd, hn::LoadU(df, x + i));
        return hn::MulAdd(xi, xi, acc);
      },
      [&](std::size_t i, auto acc) {
        const auto xi = hn::PromoteTo(dd, LoadFirst(df, x + i, n - i));
        return hn::MulAdd(xi, xi, acc);
      });
}

// Block-wise dots (kernels/kernel_table.hpp): per block, the y in pairs (Dot2), an odd one by Dot,
// x^T x (the residual norms) by SelfDot.
void BlockDots(std::size_t begin, std::size_t end, std::size_t block, const float* x, int count,
               const float* const* y, double* out, std::size_t stride) {
  for (std::size_t i = begin, b = 0; i < end; i += block, ++b) {
    const std::size_t len = end - i < block ? end - i : block;
    if (count == 1 && y[0] == x) {
      out[b] = SelfDot(len, x + i);
      continue;
    }
    int d = 0;
    for (; d + 2 <= count; d += 2)
      Dot2(len, x + i, y[d] + i, y[d + 1] + i, out + d * stride + b, out + (d + 1) * stride + b);
    if (d < count) out[d * stride + b] = Dot(len, x + i, y[d] + i);
  }
}

// out[i] = f(a[i], b[i]) over whole vectors, then the partial one.
template <class F>
HWY_INLINE void Map2(std::size_t n, const float* a, const float* b, float* out, F f) {
  const DF d;
  const std::size_t N = hn::Lanes(d);
  std::size_t i = 0;
  for (; i + N <= n; i += N) hn::StoreU(f(hn::LoadU(d, a + i), hn::LoadU(d, b + i)), d, out + i);
  if (i < n)
    StoreFirst(f(LoadFirst(d, a + i, n - i), LoadFirst(d, b + i, n - i)), d, out + i, n - i);
}

void Axpy(std::size_t n, float a, const float* x, float* y) {  // y += a x
  const auto va = hn::Set(DF(), a);
  Map2(n, x, y, y, [va](auto vx, auto vy) { return hn::MulAdd(va, vx, vy); });
}

// y += a[g] x[g] for g < G in turn on [begin, end), y loaded and stored once: each element gets
// Axpy's G multiply-adds in the same order (bitwise G Axpy calls).
template <int G>
void AxpyGroup(std::size_t begin, std::size_t end, const float* a, const float* const* x,
               float* y) {
  const DF d;
  const std::size_t N = hn::Lanes(d);
  float ag[G];
  const float* xg[G];
  for (int g = 0; g < G; ++g) {
    ag[g] = a[g];
    xg[g] = x[g];
  }
  std::size_t i = begin;
  for (; i + N <= end; i += N) {
    auto v = hn::LoadU(d, y + i);
    for (int g = 0; g < G; ++g) v = hn::MulAdd(hn::Set(d, ag[g]), hn::LoadU(d, xg[g] + i), v);
    hn::StoreU(v, d, y + i);
  }
  if (i < end) {
    const std::size_t rest = end - i;
    auto v = LoadFirst(d, y + i, rest);
    for (int g = 0; g < G; ++g)
      v = hn::MulAdd(hn::Set(d, ag[g]), LoadFirst(d, xg[g] + i, rest), v);
    StoreFirst(v, d, y + i, rest);
  }
}

// count axpys in one pass per group of up to four (kernels/kernel_table.hpp).
void Axpys(std::size_t begin, std::size_t end, int count, const float* a, const float* const* x,
           float* y) {
  int j = 0;
  for (; j + 4 <= count; j += 4) AxpyGroup<4>(begin, end, a + j, x + j, y);
  switch (count - j) {
    case 3: AxpyGroup<3>(begin, end, a + j, x + j, y); break;
    case 2: AxpyGroup<2>(begin, end, a + j, x + j, y); break;
    case 1: AxpyGroup<1>(begin, end, a + j, x + j, y); break;
    default: break;
  }
}

void Xpay(std::size_t n, const float* x, float a, float* y) {  // y = x + a y
  const auto va = hn::Set(DF(), a);
  Map2(n, x, y, y, [va](auto vx, auto vy) { return hn::MulAdd(va, vy, vx); });
}

void PointwiseMult(std::size_t n, const float* d, const float* x, float* y) {  // y = d .* x
  Map2(n, d, x, y, [](auto vd, auto vx) { return hn::Mul(vd, vx); });
}

// y = x, four vectors per step (x and y must not overlap, as for the reference).
void Copy(std::size_t n, const float* x, float* y) {
  const DF d;
  const std::size_t N = hn::Lanes(d);
  std::size_t i = 0;
  for (; i + 4 * N <= n; i += 4 * N) {
    const auto v0 = hn::LoadU(d, x + i), v1 = hn::LoadU(d, x + i + N);
    const auto v2 = hn::LoadU(d, x + i + 2 * N), v3 = hn::LoadU(d, x + i + 3 * N);
    hn::StoreU(v0, d, y + i);
    hn::StoreU(v1, d, y + i + N);
    hn::StoreU(v2, d, y + i + 2 * N);
    hn::StoreU(v3, d, y + i + 3 * N);
  }
  for (; i + N <= n; i += N) hn::StoreU(hn::LoadU(d, x + i), d, y + i);
  if (i < n) StoreFirst(LoadFirst(d, x + i, n - i), d, y + i, n - i);
}

}  // namespace

void RegisterVectorOps(KernelTable<float>& t) {
  t.dot = &Dot;
  t.block_dots = &BlockDots;
  t.axpy = &Axpy;
  t.axpys = &Axpys;
  t.xpay = &Xpay;
  t.pointwise_mult = &PointwiseMult;
  t.copy = &Copy;
}

}  // namespace fewha::variant_highway::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include "variants/highway/dispatch.hpp"

namespace fewha::variant_highway {

bool register_vector_ops(Target target, KernelTable<float>& table) {
  return FEWHA_HWY_REGISTER(target, RegisterVectorOps, table);
}

}  // namespace fewha::variant_highway
#endif  // HWY_ONCE
