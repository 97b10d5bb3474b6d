// Reference vector operations against hand loops, in float and double; dot accumulates in double.
#include "kernels/vector_ops.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace {

namespace k = fewha::kernels;

// A few ulps of the operands: a build with FMA contraction may round a*x+y once instead of twice.
template <class T>
T ulps(T a, T b) {
  return T(4) * std::numeric_limits<T>::epsilon() * (std::abs(a) + std::abs(b));
}

template <class T>
class VectorOps : public ::testing::Test {
 protected:
  static constexpr std::size_t n = 1001;  // odd, so no vector-width assumption hides a tail
  std::vector<T> random(unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-2.0, 2.0);
    std::vector<T> v(n);
    for (T& x : v) x = static_cast<T>(u(rng));
    return v;
  }
};
using Types = ::testing::Types<float, double>;
TYPED_TEST_SUITE(VectorOps, Types);

TYPED_TEST(VectorOps, Dot) {
  using T = TypeParam;
  const auto x = this->random(1), y = this->random(2);
  double ref = 0;
  for (std::size_t i = 0; i < this->n; ++i) ref += double(x[i]) * double(y[i]);
  const double got = k::dot(this->n, x.data(), y.data());
  EXPECT_NEAR(got, ref, 1e-12 * std::abs(ref)) << "dot " << got << " vs " << ref;
  EXPECT_EQ(k::dot<T>(0, nullptr, nullptr), 0.0);
}

TYPED_TEST(VectorOps, Axpy) {
  using T = TypeParam;
  const auto x = this->random(3);
  auto y = this->random(4);
  const auto y0 = y;
  const T a = T(-0.75);
  k::axpy(this->n, a, x.data(), y.data());
  for (std::size_t i = 0; i < this->n; ++i)
    EXPECT_NEAR(y[i], T(y0[i] + a * x[i]), ulps(y0[i], T(a * x[i]))) << "index " << i;
}

TYPED_TEST(VectorOps, Xpay) {
  using T = TypeParam;
  const auto x = this->random(5);
  auto y = this->random(6);
  const auto y0 = y;
  const T a = T(1.25);
  k::xpay(this->n, x.data(), a, y.data());
  for (std::size_t i = 0; i < this->n; ++i)
    EXPECT_NEAR(y[i], T(x[i] + a * y0[i]), ulps(x[i], T(a * y0[i]))) << "index " << i;
}

TYPED_TEST(VectorOps, PointwiseMult) {
  using T = TypeParam;
  const auto d = this->random(7), x = this->random(8);
  std::vector<T> y(this->n, T(42));
  k::pointwise_mult(this->n, d.data(), x.data(), y.data());
  for (std::size_t i = 0; i < this->n; ++i) EXPECT_EQ(y[i], T(d[i] * x[i])) << "index " << i;
  // In place (y aliases x), as a Jacobi step z = J^-1 r may be written.
  auto z = x;
  k::pointwise_mult(this->n, d.data(), z.data(), z.data());
  for (std::size_t i = 0; i < this->n; ++i) EXPECT_EQ(z[i], T(d[i] * x[i])) << "index " << i;
}

TYPED_TEST(VectorOps, CopyAndFill) {
  using T = TypeParam;
  const auto x = this->random(9);
  std::vector<T> y(this->n, T(0));
  k::copy(this->n, x.data(), y.data());
  EXPECT_EQ(y, x);
  k::fill(this->n, T(-3.5), y.data());
  for (std::size_t i = 0; i < this->n; ++i) EXPECT_EQ(y[i], T(-3.5)) << "index " << i;
}

TEST(VectorOpsDot, FloatInputAccumulatesInDouble) {
  // 1e6 values of float(1e-3): a float accumulator drifts by about 1e-2 relative (0.9 % here);
  // a double accumulator stays below 1e-10.
  const std::size_t n = 1000000;
  const std::vector<float> x(n, 1e-3f), ones(n, 1.0f);
  const double expected = double(n) * double(1e-3f);
  const double got = k::dot(n, x.data(), ones.data());
  const double rel = std::abs(got - expected) / expected;
  EXPECT_LT(rel, 1e-9) << "dot = " << got << ", expected " << expected << ", relative " << rel;

  float float_sum = 0;  // the failure this test guards against, for the record
  for (std::size_t i = 0; i < n; ++i) float_sum += x[i] * ones[i];
  const double float_rel = std::abs(double(float_sum) - expected) / expected;
  EXPECT_GT(float_rel, 1e-6) << "a float accumulator should be visibly worse: " << float_rel;
}

}  // namespace
