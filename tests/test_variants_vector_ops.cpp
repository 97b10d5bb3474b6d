// Every available variant's PCG vector operations (dot, block_dots, axpy, axpys, xpay,
// pointwise_mult, copy) against the float64 reference of kernels/vector_ops.hpp, on fresh random
// inputs of sizes around the vector widths and the MAORY problem (24576 unknowns, ~46000 slopes),
// plus 300007, above the sizes from which the openmp variant starts threads (16384 for dot, 2^18
// for the others).
//
// Bounds (u = 2^-24, the float unit roundoff):
//   dot             |got - want| <= 1e-6 sum_i |x_i y_i|  (want: double dot of the same floats)
//   axpy, xpay      |got - want| <= 4u (|y_i| + |a x_i|)   per element: the float reference rounds
//                   twice (<= 2u of the terms), a fused multiply-add once (<= u)
//   pointwise_mult  bitwise equal to the correctly rounded float of the double product
//   copy            bitwise
// and no variant writes past n. Results must be bitwise reproducible run to run and identical for
// 1, 2 and 3 threads: the openmp sums use a partition fixed by n alone (no reordering with the
// thread count), and the elementwise operations have no inter-element rounding at all.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"
#include "kernels/vector_ops.hpp"
#include "tests/variant_test_support.hpp"

namespace {

namespace testing_support = fewha::testing;

constexpr double kUnitRoundoff = 5.9604644775390625e-08;  // 2^-24
constexpr std::size_t kGuard = 16;                         // sentinel floats past n

const std::vector<std::size_t> kSizes = {0, 1, 7, 8, 9, 31, 1000, 24576, 46010, 300007};

std::vector<double> widened(const std::vector<float>& v) { return {v.begin(), v.end()}; }

// n random floats followed by kGuard sentinels (a value no operation produces here).
std::vector<float> guarded_random(std::size_t n, unsigned seed) {
  std::vector<float> v = testing_support::random_values<float>(n, seed);
  v.resize(n + kGuard, 12345.0f);
  return v;
}

bool guard_intact(const std::vector<float>& v, std::size_t n) {
  for (std::size_t i = n; i < n + kGuard; ++i)
    if (v[i] != 12345.0f) return false;
  return true;
}

bool bitwise_equal(const float* a, const float* b, std::size_t n) {
  return n == 0 || std::memcmp(a, b, n * sizeof(float)) == 0;
}

class VariantVectorOps : public fewha::testing::VariantTest {};

TEST_P(VariantVectorOps, DotMatchesDoubleReference) {
  double worst = 0;
  for (std::size_t n : kSizes) {
    const std::vector<float> x = guarded_random(n, 100 + n), y = guarded_random(n, 200 + n);
    const std::vector<double> xd = widened(x), yd = widened(y);
    const double want = fewha::kernels::dot<double>(n, xd.data(), yd.data());
    const double want_xx = fewha::kernels::dot<double>(n, xd.data(), xd.data());
    double scale = 0;
    for (std::size_t i = 0; i < n; ++i) scale += std::abs(xd[i] * yd[i]);
    const double got = k.dot(n, x.data(), y.data());
    const double got_xx = k.dot(n, x.data(), x.data());
    if (n == 0) {
      EXPECT_EQ(got, 0.0) << "empty dot";
      continue;
    }
    const double err = std::abs(got - want) / scale;
    const double err_xx = std::abs(got_xx - want_xx) / want_xx;
    worst = std::max({worst, err, err_xx});
    EXPECT_LE(err, 1e-6) << "n = " << n << ": x^T y = " << got << ", double reference " << want;
    EXPECT_LE(err_xx, 1e-6) << "n = " << n << ": x^T x = " << got_xx << ", reference " << want_xx;
  }
  std::printf("[ %-7s ] dot: worst error %.3g (relative to sum |x_i y_i|, bound 1e-6)\n",
              GetParam().c_str(), worst);
}

// block_dots: every block's dot bitwise what the variant's own dot gives on that block, for one
// to five y (the kernels group them by twos and threes) and for x^T x, blocks shorter than a SIMD step, a
// team's 256 and a block longer than the range, ranges starting inside and at a block; written
// exactly at out[d * stride + b], nothing else of out touched.
TEST_P(VariantVectorOps, BlockDotsAreEachBlocksDot) {
  constexpr double kUntouched = -7.25;
  for (std::size_t n : {std::size_t{1}, std::size_t{7}, std::size_t{255}, std::size_t{257},
                        std::size_t{1000}, std::size_t{24576}, std::size_t{46010}}) {
    std::vector<std::vector<float>> ys;
    for (int d = 0; d < 5; ++d) ys.push_back(guarded_random(n, 1000 + 10 * d + n));
    const std::vector<float> x = guarded_random(n, 1100 + n);
    // y = 3 stands for x itself (x^T x)
    for (std::size_t block : {std::size_t{5}, std::size_t{16}, std::size_t{256}, n + 9})
      for (std::size_t begin : {std::size_t{0}, std::size_t{3}, n / 2 / block * block})
        for (int first : {0, 3})  // from 3: x^T x alone (a kernel may widen x once for it)
          for (int count = 1; first + count <= 5; ++count) {
            if (begin > n) continue;
            const std::size_t blocks = (n - begin + block - 1) / block, stride = blocks + 2;
            std::vector<const float*> y;
            for (int d = first; d < first + count; ++d)
              y.push_back(d == 3 ? x.data() : ys[d].data());
            std::vector<double> out(count * stride, kUntouched);
            k.block_dots(begin, n, block, x.data(), count, y.data(), out.data(), stride);
            std::size_t wrong = 0, overwritten = 0;
            for (int d = 0; d < count; ++d) {
              for (std::size_t b = 0; b < blocks; ++b) {
                const std::size_t i = begin + b * block, len = std::min(block, n - i);
                const double want = k.dot(len, x.data() + i, y[d] + i);
                if (std::memcmp(&out[d * stride + b], &want, sizeof want) != 0) ++wrong;
              }
              for (std::size_t b = blocks; b < stride; ++b)
                if (!(out[d * stride + b] == kUntouched)) ++overwritten;
            }
            const std::string what = "n = " + std::to_string(n) + ", block " +
                                     std::to_string(block) + ", begin " + std::to_string(begin) +
                                     ", y from " + std::to_string(first) + ", " +
                                     std::to_string(count) + " dots";
            EXPECT_EQ(wrong, 0u) << what << ": partials differ from dot's bits";
            EXPECT_EQ(overwritten, 0u) << what << ": wrote past the blocks";
          }
  }
}

// axpy and xpay share their bound: |got - want| <= 4u (|y| + |a x|) with want in double.
template <class Apply, class Want>
void check_two_term_update(const std::string& variant, const std::string& what, Apply apply,
                           Want want_and_scale) {
  double worst_ulps = 0;  // error in units of u (|y| + |a x|)
  for (std::size_t n : kSizes) {
    const std::vector<float> x = guarded_random(n, 300 + n), y0 = guarded_random(n, 400 + n);
    for (float a : {0.0f, 1.0f, -0.3721f, 2.5e3f}) {
      std::vector<float> y = y0;
      apply(n, a, x.data(), y.data());
      EXPECT_TRUE(guard_intact(y, n)) << what << " wrote past n = " << n;
      std::size_t bad = 0;
      for (std::size_t i = 0; i < n; ++i) {
        double scale = 0;
        const double want = want_and_scale(a, x[i], y0[i], scale);
        const double err = std::abs(y[i] - want) / (kUnitRoundoff * std::max(scale, 1e-300));
        if (!(err <= 4.0)) ++bad;
        worst_ulps = std::max(worst_ulps, std::isfinite(err) ? err : 1e300);
      }
      EXPECT_EQ(bad, 0u) << what << ", n = " << n << ", a = " << a << ": " << bad
                         << " elements beyond 4u (|y| + |a x|)";
    }
  }
  std::printf("[ %-7s ] %s: worst error %.3g u of (|y| + |a x|) (bound 4)\n",
              variant.c_str(), what.c_str(), worst_ulps);
}

// axpys: bitwise the variant's own axpy calls for j = 0, 1, .. in turn, for one to nine vectors
// (the kernels group them by fours), ranges starting and ending inside a SIMD vector; nothing
// outside [begin, end) touched.
TEST_P(VariantVectorOps, AxpysAreTheAxpysInTurn) {
  for (std::size_t n : {std::size_t{1}, std::size_t{9}, std::size_t{1000}, std::size_t{46010},
                        std::size_t{300007}}) {
    std::vector<std::vector<float>> xs;
    for (int j = 0; j < 9; ++j) xs.push_back(guarded_random(n, 1200 + 10 * j + n));
    const std::vector<float> a = {0.37f, -1.5f, 2.5e3f, 0.0f, -0.731f, 1.0f, 3e-4f, -8.0f, 0.5f};
    const std::vector<float> y0 = guarded_random(n, 1300 + n);
    for (std::size_t begin : {std::size_t{0}, std::size_t{3}})
      for (std::size_t end : {n, n - n / 3})
        for (int count = 1; count <= 9; ++count) {
          if (begin > end) continue;
          std::vector<const float*> x;
          for (int j = 0; j < count; ++j) x.push_back(xs[j].data());
          std::vector<float> want = y0, got = y0;
          for (int j = 0; j < count; ++j)
            k.axpy(end - begin, a[j], x[j] + begin, want.data() + begin);
          k.axpys(begin, end, count, a.data(), x.data(), got.data());
          EXPECT_TRUE(bitwise_equal(got.data(), want.data(), n + kGuard))
              << "n = " << n << ", [" << begin << ", " << end << "), " << count
              << " axpys: differ from the axpys in turn (or wrote outside the range)";
        }
  }
}

TEST_P(VariantVectorOps, AxpyWithinFourUnitRoundoffsOfTheTerms) {
  check_two_term_update(
      GetParam(), "axpy", k.axpy, [](float a, float x, float y, double& scale) {
        scale = std::abs(static_cast<double>(y)) + std::abs(static_cast<double>(a) * x);
        return static_cast<double>(y) + static_cast<double>(a) * x;
      });
}

TEST_P(VariantVectorOps, XpayWithinFourUnitRoundoffsOfTheTerms) {
  check_two_term_update(
      GetParam(), "xpay",
      [this](std::size_t n, float a, const float* x, float* y) { k.xpay(n, x, a, y); },
      [](float a, float x, float y, double& scale) {
        scale = std::abs(static_cast<double>(x)) + std::abs(static_cast<double>(a) * y);
        return static_cast<double>(x) + static_cast<double>(a) * y;
      });
}

TEST_P(VariantVectorOps, PointwiseMultIsTheCorrectlyRoundedProduct) {
  for (std::size_t n : kSizes) {
    const std::vector<float> d = guarded_random(n, 500 + n), x = guarded_random(n, 600 + n);
    std::vector<float> y = testing_support::poisoned(n + kGuard);
    for (std::size_t i = n; i < n + kGuard; ++i) y[i] = 12345.0f;
    k.pointwise_mult(n, d.data(), x.data(), y.data());
    EXPECT_TRUE(guard_intact(y, n)) << "pointwise_mult wrote past n = " << n;
    std::size_t bad = 0;
    for (std::size_t i = 0; i < n; ++i)
      if (!(y[i] == static_cast<float>(static_cast<double>(d[i]) * x[i]))) ++bad;
    EXPECT_EQ(bad, 0u) << "n = " << n << ": " << bad
                       << " elements differ from the rounded double product (NaN: not written)";
  }
}

TEST_P(VariantVectorOps, CopyIsBitwise) {
  for (std::size_t n : kSizes) {
    const std::vector<float> x = guarded_random(n, 700 + n);
    std::vector<float> y = testing_support::poisoned(n + kGuard);
    for (std::size_t i = n; i < n + kGuard; ++i) y[i] = 12345.0f;
    k.copy(n, x.data(), y.data());
    EXPECT_TRUE(bitwise_equal(x.data(), y.data(), n)) << "copy differs, n = " << n;
    EXPECT_TRUE(guard_intact(y, n)) << "copy wrote past n = " << n;
  }
}

// All five operations at the MAORY sizes and one above every openmp threading threshold, twice per
// thread count: bitwise equal to the single-thread run every time.
TEST_P(VariantVectorOps, BitwiseReproducibleAcrossRunsAndThreadCounts) {
  for (std::size_t n : {std::size_t{24576}, std::size_t{46010}, std::size_t{300007}}) {
    const std::vector<float> x = guarded_random(n, 800 + n), y0 = guarded_random(n, 900 + n);
    struct Outputs {
      double dot = 0;
      std::vector<float> axpy, xpay, mult, copy;
    };
    auto run = [&] {
      Outputs o;
      o.dot = k.dot(n, x.data(), y0.data());
      o.axpy = y0;
      k.axpy(n, -0.731f, x.data(), o.axpy.data());
      o.xpay = y0;
      k.xpay(n, x.data(), 0.417f, o.xpay.data());
      o.mult.assign(n, 0.0f);
      k.pointwise_mult(n, x.data(), y0.data(), o.mult.data());
      o.copy.assign(n, 0.0f);
      k.copy(n, x.data(), o.copy.data());
      return o;
    };
    fewha::set_threads(1);
    const Outputs first = run();
    for (int t : testing_support::determinism_thread_counts()) {
      fewha::set_threads(t);
      for (int rep = 0; rep < 2; ++rep) {
        const Outputs o = run();
        const std::string where = "n = " + std::to_string(n) + ", " + std::to_string(t) +
                                  " threads, run " + std::to_string(rep + 1);
        EXPECT_TRUE(std::memcmp(&o.dot, &first.dot, sizeof(double)) == 0)
            << where << ": dot " << o.dot << " vs " << first.dot << " with 1 thread (diff "
            << o.dot - first.dot << ")";
        EXPECT_TRUE(bitwise_equal(o.axpy.data(), first.axpy.data(), n)) << where << ": axpy";
        EXPECT_TRUE(bitwise_equal(o.xpay.data(), first.xpay.data(), n)) << where << ": xpay";
        EXPECT_TRUE(bitwise_equal(o.mult.data(), first.mult.data(), n)) << where << ": mult";
        EXPECT_TRUE(bitwise_equal(o.copy.data(), first.copy.data(), n)) << where << ": copy";
      }
    }
  }
}

// openmp and avx2 carry their own vector operations (hybrid avx2's), as their claims say.
TEST_P(VariantVectorOps, InstallsTheKernelsItClaims) {
  expect_claims_hold({fewha::KernelFamily::vector_ops});
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantVectorOps);

}  // namespace
