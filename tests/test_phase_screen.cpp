// Von Karman phase screens and frozen flow (core/phase_screen.hpp): reproducibility, statistics
// against the exact von Karman structure function, subharmonics, sampling, speed.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <thread>
#include <vector>

#include "core/phase_screen.hpp"
#include "core/prior.hpp"

namespace {

using fewha::FrozenFlowLayer;
using fewha::PhaseScreen;

constexpr double kPi = 3.141592653589793238462643;
constexpr double kR0 = 0.157;  // MAORY r0 at 500 nm, m
constexpr double kL0 = 25.0;   // MAORY outer scale, m

// Exact von Karman phase structure function for Phi = A (kappa^2 + kappa0^2)^(-11/6), kappa in
// cycles/m: D(r) = 2 (B(0) - B(r)), B(r) = int 2 pi kappa Phi J0(2 pi kappa r) dkappa
//   = 2 pi A kappa0^(-5/6) (2 pi r)^(5/6) K_{5/6}(2 pi r kappa0) / (2^(5/6) Gamma(11/6))
// (Gradshteyn & Ryzhik 6.565.4); B(0) = pi A kappa0^(-5/3) Gamma(5/6) / Gamma(11/6).
double von_karman_structure_function(double r, double r0, double L0) {
  const double a = 0.023 * std::pow(r0, -5.0 / 3.0), k0 = 1.0 / L0;
  const double b0 =
      kPi * a * std::pow(k0, -5.0 / 3.0) * std::tgamma(5.0 / 6.0) / std::tgamma(11.0 / 6.0);
  if (r == 0) return 0;
  const double br = 2 * kPi * a * std::pow(k0, -5.0 / 6.0) * std::pow(2 * kPi * r, 5.0 / 6.0) *
                    std::cyl_bessel_k(5.0 / 6.0, 2 * kPi * r * k0) /
                    (std::pow(2.0, 5.0 / 6.0) * std::tgamma(11.0 / 6.0));
  return 2 * (b0 - br);
}

// The same by numeric integration, D(r) = 2 int_0^inf 2 pi kappa Phi (1 - J0(2 pi kappa r)),
// Simpson in u = ln kappa up to kappa r = 200, plus the tail (J0 averages out there) in closed
// form for the power law.
double von_karman_structure_function_numeric(double r, double r0, double L0) {
  const double kmin = 1e-6 / r, kmax = 200.0 / r;
  const int steps = 40000;  // even; resolves J0's period 1 / (kappa r) in u up to kmax
  const double a = std::log(kmin), h = (std::log(kmax) - a) / steps;
  double sum = 0;
  for (int i = 0; i <= steps; ++i) {
    const double k = std::exp(a + i * h);
    const double g = 4 * kPi * k * k * fewha::von_karman_spectrum(k, r0, L0, 1.0) *
                     (1 - std::cyl_bessel_j(0.0, 2 * kPi * k * r));
    sum += g * (i == 0 || i == steps ? 1 : (i % 2 ? 4 : 2));
  }
  const double tail = 4 * kPi * 0.023 * std::pow(r0, -5.0 / 3.0) * 0.6 * std::pow(kmax, -5.0 / 3.0);
  return sum * h / 3 + tail;
}

// <(phi(x + m dx) - phi(x))^2> over both axes, without wrapping (subharmonic screens are not
// periodic).
double sample_structure_function(const PhaseScreen& s, int m) {
  const int n = s.n;
  const auto& f = s.phase;
  double sum = 0;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x + m < n; ++x) {
      const double dx = f[y * n + x + m] - f[y * n + x];
      sum += dx * dx;
    }
  for (int y = 0; y + m < n; ++y)
    for (int x = 0; x < n; ++x) {
      const double dy = f[(y + m) * n + x] - f[y * n + x];
      sum += dy * dy;
    }
  return sum / (2.0 * n * (n - m));
}

// Ensemble structure function at lags `lags` (in nodes) over `pairs` screen pairs.
std::vector<double> ensemble_structure_function(int n, double spacing, double L0, int pairs,
                                                bool subharmonics, const std::vector<int>& lags) {
  std::vector<double> d(lags.size(), 0.0);
  for (int p = 0; p < pairs; ++p) {
    const auto screens =
        fewha::make_von_karman_screen_pair(n, spacing, kR0, L0, 9000 + p, subharmonics);
    for (const PhaseScreen* s : {&screens.first, &screens.second})
      for (std::size_t q = 0; q < lags.size(); ++q) d[q] += sample_structure_function(*s, lags[q]);
  }
  for (double& v : d) v /= 2.0 * pairs;
  return d;
}

TEST(PhaseScreen, SeedReproducesTheScreenBitForBit) {
  const PhaseScreen a = fewha::make_von_karman_screen(64, 0.5, kR0, kL0, 42);
  const PhaseScreen b = fewha::make_von_karman_screen(64, 0.5, kR0, kL0, 42);
  const PhaseScreen c = fewha::make_von_karman_screen(64, 0.5, kR0, kL0, 43);
  ASSERT_EQ(a.phase.size(), 64u * 64u);
  EXPECT_EQ(a.phase, b.phase) << "same seed must give the identical screen";
  EXPECT_NE(a.phase, c.phase) << "different seeds gave the same screen";
  const auto p = fewha::make_von_karman_screen_pair(64, 0.5, kR0, kL0, 42);
  const auto q = fewha::make_von_karman_screen_pair(64, 0.5, kR0, kL0, 42);
  EXPECT_EQ(p.first.phase, q.first.phase);
  EXPECT_EQ(p.second.phase, q.second.phase);
  EXPECT_NE(p.first.phase, p.second.phase);
  EXPECT_THROW(fewha::make_von_karman_screen(63, 0.5, kR0, kL0, 1), std::invalid_argument);
  EXPECT_THROW(fewha::make_von_karman_screen(64, 0.0, kR0, kL0, 1), std::invalid_argument);
}

TEST(PhaseScreen, ConcurrentGenerationMatchesSerial) {
  // FFTW planning is guarded by a mutex; screens made on two threads at once equal serial ones.
  std::vector<PhaseScreen> parallel(4);
  {
    std::thread a([&] {
      for (int s = 0; s < 4; s += 2)
        parallel[s] = fewha::make_von_karman_screen(128, 0.5, kR0, kL0, s);
    });
    std::thread b([&] {
      for (int s = 1; s < 4; s += 2)
        parallel[s] = fewha::make_von_karman_screen(128, 0.5, kR0, kL0, s);
    });
    a.join();
    b.join();
  }
  for (int s = 0; s < 4; ++s)
    EXPECT_EQ(parallel[s].phase, fewha::make_von_karman_screen(128, 0.5, kR0, kL0, s).phase)
        << "seed " << s;
}

TEST(PhaseScreen, ZeroMean) {
  // Each screen has zero spatial mean by construction (no k = 0 mode; the subharmonics' piston is
  // removed); over the ensemble the value at a node is zero-mean.
  const int n = 64, screens = 100;
  double node_sum = 0, node_sum2 = 0;
  for (int s = 0; s < screens; ++s) {
    const PhaseScreen ps = fewha::make_von_karman_screen(n, 0.5, kR0, kL0, 100 + s);
    double mean = 0, sq = 0;
    for (double v : ps.phase) {
      mean += v;
      sq += v * v;
    }
    mean /= ps.phase.size();
    const double rms = std::sqrt(sq / ps.phase.size());
    ASSERT_LT(std::fabs(mean), 1e-10 * rms) << "screen " << s << " mean " << mean;
    const double v = ps.phase[(n / 2) * n + n / 3];
    node_sum += v;
    node_sum2 += v * v;
  }
  const double mean = node_sum / screens;
  const double sigma = std::sqrt(node_sum2 / screens - mean * mean);
  EXPECT_LT(std::fabs(mean), 4 * sigma / std::sqrt(screens))
      << "ensemble mean " << mean << " rad, ensemble std " << sigma << " rad";
}

TEST(PhaseScreen, TheoryStructureFunctionClosedFormEqualsIntegral) {
  for (double r : {0.05, 0.3, 2.0, 10.0, 60.0}) {
    const double closed = von_karman_structure_function(r, kR0, kL0);
    const double numeric = von_karman_structure_function_numeric(r, kR0, kL0);
    EXPECT_NEAR(numeric / closed, 1.0, 1e-4)
        << "r = " << r << ": closed form " << closed << ", integral " << numeric;
  }
  // Well inside L0 it tends to Kolmogorov's 6.88 (r/r0)^(5/3) (slowly: the first correction is
  // -1.485 (r/L0)^(1/3)).
  const double r = 1e-4;
  EXPECT_NEAR(von_karman_structure_function(r, kR0, kL0) / (6.88 * std::pow(r / kR0, 5.0 / 3.0)),
              1 - 1.485 * std::cbrt(r / kL0), 0.01);
}

TEST(PhaseScreen, StructureFunctionMatchesVonKarman) {
  // MAORY r0, L0; screen 12.8 m (n dx), lags 2 dx .. n dx / 8. Measured (30 pairs): ratios
  // 0.982, 1.001, 1.012, 1.024, 1.038 (2 dx .. 32 dx); other seed sets gave 0.96 - 0.98. The
  // FFT grid has no power beyond its Nyquist frequency, which lowers D at the smallest lags.
  const int n = 256, pairs = 30;
  const double dx = 0.05;
  const std::vector<int> lags = {2, 4, 8, 16, 32};
  const auto d = ensemble_structure_function(n, dx, kL0, pairs, true, lags);
  const double tolerance = 0.10;
  for (std::size_t q = 0; q < lags.size(); ++q) {
    const double r = lags[q] * dx, theory = von_karman_structure_function(r, kR0, kL0);
    std::printf("  r = %5.2f m: D = %8.3f rad^2, von Karman %8.3f, ratio %.3f\n", r, d[q], theory,
                d[q] / theory);
    EXPECT_NEAR(d[q] / theory, 1.0, tolerance)
        << "r = " << r << " m: D " << d[q] << " rad^2, theory " << theory << " (tolerance 10 %)";
  }
}

TEST(PhaseScreen, SubharmonicsRestoreLargeScalePower) {
  // A screen much smaller than L0 (12.8 m vs 100 m) misses most of its low-order power without
  // subharmonics. Measured (30 pairs): D / theory at r = 0.2 m 0.883 without, 0.965 with; at
  // r = n dx / 8 = 1.6 m 0.758 without, 0.970 with.
  const int n = 128, pairs = 30;
  const double dx = 0.1, L0 = 100.0;
  const std::vector<int> lags = {2, 16};
  const auto without = ensemble_structure_function(n, dx, L0, pairs, false, lags);
  const auto with = ensemble_structure_function(n, dx, L0, pairs, true, lags);
  for (std::size_t q = 0; q < lags.size(); ++q) {
    const double r = lags[q] * dx, theory = von_karman_structure_function(r, kR0, L0);
    const double ratio_without = without[q] / theory, ratio_with = with[q] / theory;
    std::printf("  r = %4.2f m: D/theory %.3f without subharmonics, %.3f with\n", r, ratio_without,
                ratio_with);
    EXPECT_NEAR(ratio_with, 1.0, 0.10) << "r = " << r << " m with subharmonics";
    EXPECT_LT(std::fabs(ratio_with - 1), 0.5 * std::fabs(ratio_without - 1))
        << "r = " << r << " m: subharmonics should at least halve the error (" << ratio_without
        << " -> " << ratio_with << ")";
  }
  EXPECT_LT(without[1] / von_karman_structure_function(16 * dx, kR0, L0), 0.85)
      << "without subharmonics the 1.6 m structure function should be clearly low";
}

TEST(PhaseScreen, PeriodicBilinearInterpolation) {
  const PhaseScreen s = fewha::make_von_karman_screen(32, 0.5, kR0, kL0, 7, false);
  const int n = s.n;
  auto node = [&](int iy, int ix) { return s.phase[((iy % n + n) % n) * n + (ix % n + n) % n]; };
  EXPECT_DOUBLE_EQ(s.at(3 * 0.5, 5 * 0.5), node(5, 3));
  EXPECT_NEAR(s.at(3.25 * 0.5, 5 * 0.5), 0.75 * node(5, 3) + 0.25 * node(5, 4), 1e-12);
  EXPECT_NEAR(s.at(3 * 0.5, 5.5 * 0.5), 0.5 * node(5, 3) + 0.5 * node(6, 3), 1e-12);
  EXPECT_NEAR(s.at(31.5 * 0.5, 0), 0.5 * node(0, 31) + 0.5 * node(0, 0), 1e-12) << "wrap in x";
  EXPECT_NEAR(s.at(-0.5 * 0.5, -1 * 0.5), 0.5 * node(-1, -1) + 0.5 * node(-1, 0), 1e-12);
  EXPECT_NEAR(s.at(1.3 + s.side(), 2.9 - 2 * s.side()), s.at(1.3, 2.9), 1e-12) << "period n dx";
}

TEST(FrozenFlow, SampleAtZeroTimeOnTheScreenGridReproducesTheScreen) {
  PhaseScreen s = fewha::make_von_karman_screen(64, 0.37, kR0, kL0, 11);
  const std::vector<double> original = s.phase;
  FrozenFlowLayer layer(std::move(s), 8.0, -3.0);
  std::vector<double> out(64 * 64);
  layer.sample(0.0, 64, 0.0, 0.37, out.data());
  double max_err = 0;
  for (std::size_t i = 0; i < out.size(); ++i)
    max_err = std::max(max_err, std::fabs(out[i] - original[i]));
  EXPECT_LT(max_err, 1e-12) << "t = 0 on the screen grid";
}

TEST(FrozenFlow, IntegerShiftIsAnIndexShift) {
  const int n = 64;
  const double dx = 0.5;
  PhaseScreen s = fewha::make_von_karman_screen(n, dx, kR0, kL0, 12);
  const std::vector<double> f = s.phase;
  // v t = (3 dx, -2 dx): out[i][j] = f(x_j - 3 dx, y_i + 2 dx) = f[i + 2][j - 3] (periodic).
  const double t = 0.004, vx = 3 * dx / t, vy = -2 * dx / t;
  FrozenFlowLayer layer(std::move(s), vx, vy);
  const int m = 20;
  const double origin = 5 * dx;  // a 20 x 20 grid starting at node (5, 5)
  std::vector<double> out(m * m);
  layer.sample(t, m, origin, dx, out.data());
  double max_err = 0;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      const int iy = (5 + i + 2) % n, ix = (5 + j - 3 + n) % n;
      max_err = std::max(max_err, std::fabs(out[i * m + j] - f[iy * n + ix]));
    }
  EXPECT_LT(max_err, 1e-10) << "integer shift (3, -2) nodes";
  // Wrap-around: the whole screen shifted by 10 nodes in x.
  std::vector<double> full(n * n);
  layer.sample(10 * dx / vx, n, 0.0, dx, full.data());
  max_err = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      // t' = 10 dx / vx shifts x by 10 dx and y by vy t' = -20/3 dx: not an index shift in y,
      // so compare with at() directly.
      max_err = std::max(
          max_err, std::fabs(full[i * n + j] -
                             layer.screen().at(j * dx - 10 * dx, i * dx - vy * (10 * dx / vx))));
    }
  EXPECT_LT(max_err, 1e-12) << "sample() agrees with PhaseScreen::at";
}

TEST(PhaseScreen, PerformanceOf1024Screen) {
  // Wall time suffers when the 2 shared cores are busy; the process CPU time does not (FFTW runs
  // single-threaded here), so the bound is on CPU time. About 0.25 s on an idle core.
  const std::clock_t c0 = std::clock();
  const auto t0 = std::chrono::steady_clock::now();
  const PhaseScreen s = fewha::make_von_karman_screen(1024, 0.5, kR0, kL0, 5);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
  std::printf("  1024 x 1024 screen with subharmonics: %.3f s wall, %.3f s CPU\n", wall, cpu);
  ASSERT_EQ(s.phase.size(), 1024u * 1024u);
  EXPECT_LT(cpu, 1.0) << "1024^2 screen took " << cpu << " s of CPU time";
}

}  // namespace
