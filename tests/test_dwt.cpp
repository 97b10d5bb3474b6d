// Tests of the scalar 2-D periodic db3 DWT (kernels/dwt.hpp, docs/mathematics.md, Wavelets W and
// the prior D): agreement with PyWavelets' reference vectors (tests/data, see its README.md) and
// the mathematics of W (orthonormality, adjointness, perfect reconstruction, linearity, constants,
// scale index).
#include "kernels/dwt.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>
#include <xtensor/xarray.hpp>
#include <xtensor/xnpy.hpp>

namespace fewha::kernels {
namespace {

int log2_of(int n) {
  int levels = 0;
  while ((1 << levels) < n) ++levels;
  return levels;
}

template <class T>
std::vector<T> forward(int n, const std::vector<T>& in) {
  std::vector<T> out(in.size()), work(dwt2_work_size(n));
  dwt2_forward(n, log2_of(n), in.data(), out.data(), work.data());
  return out;
}

template <class T>
std::vector<T> inverse(int n, const std::vector<T>& in) {
  std::vector<T> out(in.size()), work(dwt2_work_size(n));
  dwt2_inverse(n, log2_of(n), in.data(), out.data(), work.data());
  return out;
}

std::vector<double> random_field(int n, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> normal;
  std::vector<double> v(static_cast<std::size_t>(n) * n);
  for (auto& x : v) x = normal(gen);
  return v;
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

double norm(const std::vector<double>& a) { return std::sqrt(dot(a, a)); }

double max_abs_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

std::vector<double> load(const std::string& name, int n) {
  const std::string path = std::string(FEWHA_TEST_DATA) + "/" + name;
  const xt::xarray<double> a = xt::load_npy<double>(path);
  EXPECT_EQ(a.dimension(), 2u) << path;
  EXPECT_EQ(a.size(), static_cast<std::size_t>(n) * n) << path;
  return std::vector<double>(a.begin(), a.end());  // C order on disk, row-major here
}

const int kReferenceSizes[] = {2, 4, 8, 16, 64, 128};
const int kAllSizes[] = {1, 2, 4, 8, 16, 32, 64, 128};

TEST(Dwt, FilterIsOrthonormalDb3) {
  double sum = 0, energy = 0, shift2 = 0, shift4 = 0;
  for (int k = 0; k < 6; ++k) {
    sum += kDb3DecLo[k];
    energy += kDb3DecLo[k] * kDb3DecLo[k];
    if (k + 2 < 6) shift2 += kDb3DecLo[k] * kDb3DecLo[k + 2];
    if (k + 4 < 6) shift4 += kDb3DecLo[k] * kDb3DecLo[k + 4];
  }
  EXPECT_NEAR(sum, std::sqrt(2.0), 1e-15);
  EXPECT_NEAR(energy, 1.0, 1e-15);
  EXPECT_NEAR(shift2, 0.0, 1e-15);
  EXPECT_NEAR(shift4, 0.0, 1e-15);
  // Closed form (see dwt.hpp); the 1e-11-off values of older tables would fail this.
  const double q = std::sqrt(10.0), r = std::sqrt(5.0 + 2.0 * q), d = 16.0 * std::sqrt(2.0);
  const double closed[6] = {(1 + q - r) / d,         (5 + q - 3 * r) / d, (10 - 2 * q - 2 * r) / d,
                            (10 - 2 * q + 2 * r) / d, (5 + q + 3 * r) / d, (1 + q + r) / d};
  for (int k = 0; k < 6; ++k) EXPECT_NEAR(kDb3DecLo[k], closed[k], 4e-16) << "tap " << k;
}

TEST(Dwt, ForwardMatchesPyWavelets) {
  for (int n : kReferenceSizes) {
    const std::string suffix = "_n" + std::to_string(n) + ".npy";
    const auto f = load("dwt_input" + suffix, n);
    const auto expected = load("dwt_coeffs" + suffix, n);
    const double err = max_abs_diff(forward(n, f), expected);
    EXPECT_LT(err, 1e-12) << "n = " << n << ": max |W f - pywt| = " << err;
    // The inverse maps pywt's coefficients back onto the input.
    const double back = max_abs_diff(inverse(n, expected), f);
    EXPECT_LT(back, 1e-12) << "n = " << n << ": max |W^T c_pywt - f| = " << back;
  }
}

TEST(Dwt, FloatMatchesDouble) {
  for (int n : kReferenceSizes) {
    const auto f = load("dwt_input_n" + std::to_string(n) + ".npy", n);
    const auto c = forward(n, f);
    const auto cf = forward(n, std::vector<float>(f.begin(), f.end()));
    double diff2 = 0;
    for (std::size_t i = 0; i < c.size(); ++i) diff2 += (cf[i] - c[i]) * (cf[i] - c[i]);
    const double rel = std::sqrt(diff2) / norm(c);
    EXPECT_LT(rel, 1e-5) << "n = " << n << ": |W_float f - W f| / |W f| = " << rel;
  }
}

TEST(Dwt, PreservesEnergy) {
  for (int n : kAllSizes) {
    const auto f = random_field(n, 100 + n);
    const double rel = std::abs(norm(forward(n, f)) - norm(f)) / norm(f);
    EXPECT_LT(rel, 1e-13) << "n = " << n << ": | |W f| - |f| | / |f| = " << rel;
  }
}

TEST(Dwt, InverseIsAdjoint) {
  for (int n : kAllSizes) {
    const auto x = random_field(n, 200 + n), y = random_field(n, 300 + n);
    const double lhs = dot(forward(n, x), y), rhs = dot(x, inverse(n, y));
    const double rel = std::abs(lhs - rhs) / (norm(x) * norm(y));
    EXPECT_LT(rel, 1e-13) << "n = " << n << ": <Wx,y> = " << lhs << ", <x,W^T y> = " << rhs;
  }
}

TEST(Dwt, PerfectReconstruction) {
  for (int n : kAllSizes) {
    const auto f = random_field(n, 400 + n);
    const double rel = max_abs_diff(inverse(n, forward(n, f)), f) / norm(f);
    EXPECT_LT(rel, 1e-13) << "n = " << n << ": max |W^T W f - f| / |f| = " << rel;
    const double rel2 = max_abs_diff(forward(n, inverse(n, f)), f) / norm(f);
    EXPECT_LT(rel2, 1e-13) << "n = " << n << ": max |W W^T c - c| / |c| = " << rel2;
  }
}

TEST(Dwt, FloatPerfectReconstruction) {
  for (int n : kAllSizes) {
    const auto f = random_field(n, 500 + n);
    const std::vector<float> ff(f.begin(), f.end());
    const auto back = inverse(n, forward(n, ff));
    double err2 = 0;
    for (std::size_t i = 0; i < f.size(); ++i) {
      const double e = double(back[i]) - double(ff[i]);
      err2 += e * e;
    }
    const double rel = std::sqrt(err2) / norm(f);  // measured about 1.6e-7 for n = 4..128
    EXPECT_LT(rel, 1e-6) << "n = " << n << ": float |W^T W f - f| / |f| = " << rel;
  }
}

TEST(Dwt, IsLinear) {
  const int n = 32;
  const auto x = random_field(n, 600), y = random_field(n, 601);
  const double a = 1.7, b = -0.3;
  std::vector<double> z(x.size());
  for (std::size_t i = 0; i < z.size(); ++i) z[i] = a * x[i] + b * y[i];
  const auto wx = forward(n, x), wy = forward(n, y), wz = forward(n, z);
  std::vector<double> combo(z.size());
  for (std::size_t i = 0; i < z.size(); ++i) combo[i] = a * wx[i] + b * wy[i];
  const double rel = max_abs_diff(wz, combo) / norm(z);
  EXPECT_LT(rel, 1e-14) << "max |W(ax+by) - (aWx+bWy)| / |ax+by| = " << rel;
}

// A constant c has no detail at any level; with an orthonormal W the whole energy n^2 c^2 sits
// in the one approximation coefficient, which is therefore n c (each level multiplies by 2).
TEST(Dwt, ConstantFieldIsOneApproximationCoefficient) {
  const double c = 0.75;
  for (int n : kAllSizes) {
    const auto w = forward(n, std::vector<double>(static_cast<std::size_t>(n) * n, c));
    EXPECT_NEAR(w[0], n * c, 1e-13 * n) << "n = " << n;
    double rest = 0;
    for (std::size_t i = 1; i < w.size(); ++i) rest = std::max(rest, std::abs(w[i]));
    EXPECT_LT(rest, 1e-13 * n) << "n = " << n << ": largest detail coefficient " << rest;
  }
}

// Layout check independent of the reference files: a field varying only along y (rows) has
// its finest detail in cH, the block below the approximation (rows [n/2, n), cols [0, n/2)),
// and one varying only along x in cV (rows [0, n/2), cols [n/2, n)).
TEST(Dwt, DirectionalDetailsLandInMallatBlocks) {
  const int n = 16, h = n / 2;
  std::vector<double> along_y(n * n), along_x(n * n);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      along_y[y * n + x] = (y % 2 == 0) ? 1.0 : -1.0;
      along_x[y * n + x] = (x % 2 == 0) ? 1.0 : -1.0;
    }
  const auto wy = forward(n, along_y), wx = forward(n, along_x);
  // Highest-frequency alternation: all energy n^2 in the finest detail block.
  double e_ch = 0, e_cv = 0;
  for (int y = h; y < n; ++y)
    for (int x = 0; x < h; ++x) e_ch += wy[y * n + x] * wy[y * n + x];
  for (int y = 0; y < h; ++y)
    for (int x = h; x < n; ++x) e_cv += wx[y * n + x] * wx[y * n + x];
  EXPECT_NEAR(e_ch, n * n, 1e-12) << "y-alternating field: energy in cH (bottom-left) " << e_ch;
  EXPECT_NEAR(e_cv, n * n, 1e-12) << "x-alternating field: energy in cV (top-right) " << e_cv;
}

TEST(Dwt, ScaleOfTable) {
  EXPECT_EQ(dwt2_scale_of(0, 0), 0);
  EXPECT_EQ(dwt2_scale_of(0, 1), 0);
  EXPECT_EQ(dwt2_scale_of(1, 0), 0);
  EXPECT_EQ(dwt2_scale_of(1, 1), 0);
  EXPECT_EQ(dwt2_scale_of(2, 0), 1);
  EXPECT_EQ(dwt2_scale_of(0, 3), 1);
  EXPECT_EQ(dwt2_scale_of(3, 3), 1);
  EXPECT_EQ(dwt2_scale_of(1, 4), 2);
  EXPECT_EQ(dwt2_scale_of(7, 2), 2);
  EXPECT_EQ(dwt2_scale_of(8, 8), 3);
  EXPECT_EQ(dwt2_scale_of(0, 63), 5);
  EXPECT_EQ(dwt2_scale_of(64, 0), 6);
  EXPECT_EQ(dwt2_scale_of(127, 127), 6);
  // Exhaustive against the definition for a 128 x 128 layout.
  for (int r = 0; r < 128; ++r)
    for (int c = 0; c < 128; ++c) {
      const int m = std::max(r, c);
      const int expected = m < 2 ? 0 : static_cast<int>(std::floor(std::log2(m)));
      ASSERT_EQ(dwt2_scale_of(r, c), expected) << "(" << r << ", " << c << ")";
    }
}

TEST(Dwt, RejectsSizeThatIsNotTwoToTheLevels) {
  std::vector<double> a(64), b(64), work(dwt2_work_size(8));
  EXPECT_THROW(dwt2_forward(8, 2, a.data(), b.data(), work.data()), std::invalid_argument);
  EXPECT_THROW(dwt2_inverse(8, 4, a.data(), b.data(), work.data()), std::invalid_argument);
}

}  // namespace
}  // namespace fewha::kernels
