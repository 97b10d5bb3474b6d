// first_non_finite (core/finite_scan.cpp), the bad-data scan of the frame path: NaN (quiet,
// signalling, either sign) and +-Inf are found at every position of a chunk, in the tail and at
// the last element; denormals, -0 and the largest finite floats are finite; the first of several
// bad values is the one reported; empty input gives 0. Checked against a plain std::isfinite scan.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "core/reconstructor.hpp"

namespace {

using fewha::first_non_finite;
using Limits = std::numeric_limits<float>;

std::size_t plain_scan(const std::vector<float>& x) {
  for (std::size_t i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i])) return i;
  return x.size();
}

float from_bits(std::uint32_t bits) {
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

const std::vector<float>& bad_values() {
  static const std::vector<float> v = {Limits::quiet_NaN(), -Limits::quiet_NaN(),
                                       Limits::signaling_NaN(), Limits::infinity(),
                                       -Limits::infinity(), from_bits(0x7f800001u),
                                       from_bits(0xffffffffu)};
  return v;
}

const std::vector<float>& finite_edge_values() {
  static const std::vector<float> v = {0.0f, -0.0f, Limits::denorm_min(), -Limits::denorm_min(),
                                       from_bits(0x007fffffu), Limits::min(), Limits::max(),
                                       -Limits::max(), from_bits(0x7f7fffffu), 1.0f};
  return v;
}

TEST(FirstNonFinite, EmptyInputIsAllFinite) {
  EXPECT_EQ(first_non_finite(nullptr, 0), 0u);
  const float one = 1.0f;
  EXPECT_EQ(first_non_finite(&one, 0), 0u);
}

TEST(FirstNonFinite, FiniteEdgeValuesAreFinite) {
  for (std::size_t n : {1u, 7u, 63u, 64u, 65u, 200u}) {
    std::vector<float> x(n);
    for (std::size_t i = 0; i < n; ++i) x[i] = finite_edge_values()[i % finite_edge_values().size()];
    EXPECT_EQ(first_non_finite(x.data(), n), n) << n << " values";
  }
}

// Every bad kind at every position of arrays around the chunk length, the last element included.
TEST(FirstNonFinite, FindsEachBadValueAtEveryPosition) {
  for (std::size_t n : {1u, 2u, 63u, 64u, 65u, 127u, 128u, 129u, 300u}) {
    std::vector<float> x(n);
    for (std::size_t i = 0; i < n; ++i) x[i] = finite_edge_values()[(3 * i) % finite_edge_values().size()];
    for (float bad : bad_values())
      for (std::size_t at = 0; at < n; ++at) {
        std::vector<float> y = x;
        y[at] = bad;
        ASSERT_EQ(first_non_finite(y.data(), n), at) << "n " << n << ", bad value at " << at;
      }
  }
}

// With several bad values, the first is reported, also when a later chunk has one too.
TEST(FirstNonFinite, ReportsTheFirstOfSeveral) {
  std::vector<float> x(1000, 0.5f);
  x[999] = Limits::infinity();
  EXPECT_EQ(first_non_finite(x.data(), x.size()), 999u) << "the last element";
  x[700] = Limits::quiet_NaN();
  x[701] = -Limits::infinity();
  x[130] = -Limits::infinity();
  x[131] = Limits::quiet_NaN();
  EXPECT_EQ(first_non_finite(x.data(), x.size()), 130u);
  EXPECT_EQ(first_non_finite(x.data() + 131, 869), 0u) << "an unaligned start";
  EXPECT_EQ(first_non_finite(x.data() + 132, 500), 500u) << "a range without bad values";
}

TEST(FirstNonFinite, AgreesWithAPlainScanOnRandomBits) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::uint32_t> bits;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<float> x(1 + trial * 7);
    // Mostly finite (exponent field forced below all ones), a few arbitrary bit patterns.
    for (float& v : x) {
      const std::uint32_t b = bits(rng);
      v = from_bits(b % 50 == 0 ? b : (b & 0xbfffffffu));
    }
    ASSERT_EQ(first_non_finite(x.data(), x.size()), plain_scan(x)) << "trial " << trial;
  }
}

}  // namespace
