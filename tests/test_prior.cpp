// The prior D (core/prior.hpp, docs/mathematics.md, Wavelets W and the prior D): values by hand,
// monotony, size, and its calibration against the wavelet-coefficient variance of simulated von
// Karman layers (docs/prior-calibration.md is this test's printed table).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/phase_screen.hpp"
#include "core/prior.hpp"
#include "core/system.hpp"
#include "kernels/dwt.hpp"

namespace {

using fewha::Config;
using fewha::LayerGrid;
using fewha::System;

// The layer part of a System, laid out as build_system does (docs/mathematics.md, Grids), without
// the optics:
// make_prior needs nothing else, and these tests should not depend on the WFS geometry.
System layers_only_system(const Config& cfg) {
  System sys;
  sys.config = cfg;
  std::size_t offset = 0;
  for (const auto& lc : cfg.layers) {
    LayerGrid g;
    g.altitude = lc.altitude;
    g.cn2_fraction = lc.cn2_fraction;
    g.levels = lc.levels;
    g.n = 1 << lc.levels;
    g.spacing = lc.spacing;
    g.offset = offset;
    offset += g.size();
    sys.layers.push_back(g);
  }
  sys.n_coeffs = offset;
  return sys;
}

double prior_at(const std::vector<double>& d, const LayerGrid& g, int row, int col) {
  return d[g.offset + static_cast<std::size_t>(row) * g.n + col];
}

TEST(Prior, SpectrumFormula) {
  // 0.023 gamma r0^(-5/3) (kappa^2 + L0^-2)^(-11/6), equivalently r0_l = r0 gamma^(-3/5).
  const double r0 = 0.157, L0 = 25, gamma = 0.15, kappa = 0.3;
  const double r0_layer = r0 * std::pow(gamma, -0.6);
  EXPECT_NEAR(fewha::von_karman_spectrum(kappa, r0, L0, gamma) /
                  fewha::von_karman_spectrum(kappa, r0_layer, L0, 1.0),
              1.0, 1e-12);
  EXPECT_NEAR(fewha::von_karman_spectrum(0.0, 1.0, 1.0, 1.0), 0.023, 1e-15);
  // Kolmogorov limit kappa >> 1/L0: 0.023 r0^(-5/3) kappa^(-11/3).
  EXPECT_NEAR(fewha::von_karman_spectrum(1e3, r0, L0, 1.0) /
                  (0.023 * std::pow(r0, -5.0 / 3.0) * std::pow(1e3, -11.0 / 3.0)),
              1.0, 1e-8);
}

TEST(Prior, ValuesByHand) {
  // Reference values computed with numpy from D = 1 / (0.023 gamma r0^(-5/3)
  // ((2^j / (n delta))^2 + L0^-2)^(-11/6)), r0 = 0.157, L0 = 25 (MAORY), at prior_scale 1.
  Config cfg;
  cfg.reconstructor.prior_scale = 1.0;
  const System sys = layers_only_system(cfg);
  const std::vector<double> d = fewha::make_prior(sys);
  ASSERT_EQ(d.size(), sys.n_coeffs);
  const LayerGrid &g0 = sys.layers[0], &g1 = sys.layers[1], &g2 = sys.layers[2];
  struct Case {
    const LayerGrid* g;
    int row, col;
    double expected;  // D
    const char* what;
  };
  const Case cases[] = {
      {&g0, 0, 0, 2.5723657529390887e-05, "layer 0 approximation, j = 0"},
      {&g0, 1, 1, 2.5723657529390887e-05, "layer 0 coarsest detail, j = 0"},
      {&g0, 64, 0, 2.6565412691533536, "layer 0 finest, j = 6"},
      {&g0, 127, 127, 2.6565412691533536, "layer 0 finest corner, j = 6"},
      {&g1, 9, 15, 0.0077322445595593295, "layer 1, j = 3"},
      {&g2, 0, 63, 1.5827333446977847, "layer 2 finest, j = 5"},
  };
  for (const Case& c : cases)
    EXPECT_NEAR(prior_at(d, *c.g, c.row, c.col) / c.expected, 1.0, 1e-12) << c.what;

  // prior_scale multiplies D.
  Config scaled = cfg;
  scaled.reconstructor.prior_scale = 0.35;
  const std::vector<double> d_scaled = fewha::make_prior(layers_only_system(scaled));
  for (std::size_t i = 0; i < d.size(); i += 997)
    EXPECT_NEAR(d_scaled[i], 0.35 * d[i], 1e-12 * d[i]);
}

TEST(Prior, ConstantPerScaleAndIncreasingWithScale) {
  const System sys = layers_only_system(Config{});
  const std::vector<double> d = fewha::make_prior(sys);
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& g = sys.layers[l];
    std::vector<double> per_scale(g.levels, -1.0);
    for (int row = 0; row < g.n; ++row)
      for (int col = 0; col < g.n; ++col) {
        const int j = fewha::kernels::dwt2_scale_of(row, col);
        const double v = prior_at(d, g, row, col);
        ASSERT_GT(v, 0.0);
        if (per_scale[j] < 0) per_scale[j] = v;
        ASSERT_EQ(v, per_scale[j]) << "layer " << l << " (" << row << ", " << col << ")";
      }
    for (int j = 1; j < g.levels; ++j)
      EXPECT_GT(per_scale[j], per_scale[j - 1]) << "layer " << l << " scale " << j;
    // At fine scales (kappa_j >> 1/L0) consecutive scales differ by about 2^(11/3) = 12.7.
    const double step = per_scale[g.levels - 1] / per_scale[g.levels - 2];
    EXPECT_NEAR(step, std::pow(2.0, 11.0 / 3.0), 0.05 * std::pow(2.0, 11.0 / 3.0)) << "layer " << l;
  }
}

TEST(Prior, MaoryPriorSize) {
  const Config cfg;
  const System sys = fewha::build_system(cfg);
  const std::vector<double> d = fewha::make_prior(sys);
  EXPECT_EQ(d.size(), 24576u) << "128^2 + 2 x 64^2 coefficients";
  EXPECT_EQ(d, fewha::make_prior(layers_only_system(cfg)))
      << "build_system's layer layout differs from docs/mathematics.md, Grids";
}

TEST(Prior, RejectsNonPositiveCn2Fraction) {
  Config cfg;
  cfg.layers[1].cn2_fraction = 0.0;
  EXPECT_THROW(fewha::make_prior(layers_only_system(cfg)), fewha::ConfigError);
}

// ---------------------------------------------------------------------------------------------
// Calibration (docs/mathematics.md, Wavelets W and the prior D): var_j of c = delta W f over
// simulated layers against 1/D_j.

// seam[k][p]: the level-k 1-D basis function at position p (either type: the scaling function and
// the wavelet of one level share their support) crosses the periodic seam between node n-1 and
// node 0. Found from the support of W^T applied to unit coefficients.
std::vector<std::vector<char>> seam_crossing_table(int n, int levels) {
  std::vector<std::vector<char>> table(levels);
  std::vector<double> unit(n * n), f(n * n), work(fewha::kernels::dwt2_work_size(n));
  for (int k = 0; k < levels; ++k) {
    table[k].resize(1 << k);
    for (int p = 0; p < (1 << k); ++p) {
      // Coefficient (0, 2^k + p): x-function the level-k wavelet at p, y-function a level-k
      // scaling function; summing |f| over y leaves the x-support.
      std::fill(unit.begin(), unit.end(), 0.0);
      unit[(1 << k) + p] = 1.0;
      fewha::kernels::dwt2_inverse(n, levels, unit.data(), f.data(), work.data());
      double first = 0, last = 0;
      for (int y = 0; y < n; ++y) {
        first += std::fabs(f[y * n]);
        last += std::fabs(f[y * n + n - 1]);
      }
      table[k][p] = first > 1e-12 && last > 1e-12;
    }
  }
  return table;
}

enum Orientation { kAxis = 0, kDiagonal = 1 };  // HL or LH (one axis' wavelet) vs HH

struct Accumulator {
  std::vector<double> sum, count;
  void resize(int levels) {
    sum.assign(levels, 0);
    count.assign(levels, 0);
  }
  void add(int j, double c2) {
    sum[j] += c2;
    count[j] += 1;
  }
  double mean(int j) const { return count[j] > 0 ? sum[j] / count[j] : NAN; }
};

struct LayerCalibration {
  int n = 0, levels = 0;
  double spacing = 0, gamma = 0;
  int windows = 0, periodic_screens = 0;
  double approx_window = 0, approx_count = 0;  // sum of c_00^2, windows
  Accumulator window_all, window_interior, periodic, axis_interior, diagonal_interior;
  std::vector<double> inv_prior;  // 1 / D_j with prior_scale 1 (= Phi(2^j / L))
  double ratio(const Accumulator& a, int j) const { return a.mean(j) / inv_prior[j]; }
};

// Accumulates (delta W f)^2 of one n x n layer f per scale; `interior` also keeps the
// coefficients whose support does not cross the seam (`seam` empty: skip those).
void accumulate_coefficients(const std::vector<double>& f, LayerCalibration& cal, Accumulator& all,
                             Accumulator* interior, const std::vector<std::vector<char>>& seam,
                             std::vector<double>& c, std::vector<double>& work) {
  const int n = cal.n;
  fewha::kernels::dwt2_forward(n, cal.levels, f.data(), c.data(), work.data());
  for (int row = 0; row < n; ++row)
    for (int col = 0; col < n; ++col) {
      if (row == 0 && col == 0) continue;  // the approximation: reported on its own
      const double v = cal.spacing * c[row * n + col];
      const int j = fewha::kernels::dwt2_scale_of(row, col), m = 1 << j;
      all.add(j, v * v);
      if (!interior || seam[j][row % m] || seam[j][col % m]) continue;
      interior->add(j, v * v);
      // HH: both indices in the detail half [m, 2m) (for j = 0: row and col both 1).
      const bool diagonal = j == 0 ? (row == 1 && col == 1) : (row >= m && col >= m);
      (diagonal ? cal.diagonal_interior : cal.axis_interior).add(j, v * v);
    }
}

// Layer l of MAORY: windows of big subharmonic screens (what a reconstructor sees of a
// non-periodic atmosphere) and periodic screens of exactly the layer size (no subharmonics).
LayerCalibration calibrate_layer(const Config& cfg, int l, int min_windows, int big_n,
                                 int min_periodic) {
  LayerCalibration cal;
  const auto& lc = cfg.layers[l];
  cal.levels = lc.levels;
  cal.n = 1 << lc.levels;
  cal.spacing = lc.spacing;
  cal.gamma = lc.cn2_fraction;
  const int n = cal.n;
  const double r0 = cfg.atmosphere.r0, L0 = cfg.atmosphere.L0;
  const double r0_layer = r0 * std::pow(cal.gamma, -0.6);  // Cn2 fraction gamma
  const double side = n * cal.spacing;
  for (int j = 0; j < cal.levels; ++j)
    cal.inv_prior.push_back(
        fewha::von_karman_spectrum(std::ldexp(1.0, j) / side, r0, L0, cal.gamma));
  for (Accumulator* a : {&cal.window_all, &cal.window_interior, &cal.periodic, &cal.axis_interior,
                         &cal.diagonal_interior})
    a->resize(cal.levels);
  const auto seam = seam_crossing_table(n, cal.levels);
  std::vector<double> f(n * n), c(n * n), work(fewha::kernels::dwt2_work_size(n));

  std::uint64_t seed = 1000 * (l + 1);
  const int tiles = big_n / n;
  while (cal.windows < min_windows) {
    const auto pair = fewha::make_von_karman_screen_pair(big_n, cal.spacing, r0_layer, L0, seed++);
    for (const fewha::PhaseScreen* s : {&pair.first, &pair.second})
      for (int ty = 0; ty < tiles; ++ty)
        for (int tx = 0; tx < tiles; ++tx) {
          for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j)
              f[i * n + j] = s->phase[static_cast<std::size_t>(ty * n + i) * big_n + tx * n + j];
          accumulate_coefficients(f, cal, cal.window_all, &cal.window_interior, seam, c, work);
          cal.approx_window += std::pow(cal.spacing * c[0], 2);
          cal.approx_count += 1;
          ++cal.windows;
        }
  }
  while (cal.periodic_screens < min_periodic) {
    const auto pair =
        fewha::make_von_karman_screen_pair(n, cal.spacing, r0_layer, L0, seed++, false);
    for (const fewha::PhaseScreen* s : {&pair.first, &pair.second}) {
      accumulate_coefficients(s->phase, cal, cal.periodic, nullptr, seam, c, work);
      ++cal.periodic_screens;
    }
  }
  return cal;
}

std::string ratio_text(const LayerCalibration& cal, const Accumulator& a, int j) {
  if (a.count[j] == 0) return "n/a";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", cal.ratio(a, j));
  return buf;
}

void print_calibration_table(const LayerCalibration& cal, int l, double L0, int big_n) {
  std::printf(
      "\nLayer %d: %d x %d at %.2f m (L = %.0f m), gamma %.2f; %d windows of %d^2 "
      "subharmonic screens, %d periodic %d^2 screens\n",
      l, cal.n, cal.n, cal.spacing, cal.n * cal.spacing, cal.gamma, cal.windows, big_n,
      cal.periodic_screens, cal.n);
  if (cal.approx_count > 0)
    std::printf("approximation c_00: var * D_0 = %.3f (windows)\n",
                cal.approx_window / cal.approx_count / cal.inv_prior[0]);
  std::printf(
      "| j | kappa_j (1/m) | kappa_j L0 | 1/D_j (rad^2 m^2) | var_j windows | ratio windows "
      "| ratio windows, interior | ratio periodic | axis (HL, LH) interior | diagonal (HH) "
      "interior |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (int j = 0; j < cal.levels; ++j) {
    const double kappa = std::ldexp(1.0, j) / (cal.n * cal.spacing);
    char var_text[32] = "n/a";
    if (cal.window_all.count[j] > 0)
      std::snprintf(var_text, sizeof var_text, "%.4g", cal.window_all.mean(j));
    std::printf("| %d | %.4f | %.2f | %.4g | %s | %s | %s | %.3f | %s | %s |\n", j, kappa,
                kappa * L0, cal.inv_prior[j], var_text, ratio_text(cal, cal.window_all, j).c_str(),
                ratio_text(cal, cal.window_interior, j).c_str(), cal.ratio(cal.periodic, j),
                ratio_text(cal, cal.axis_interior, j).c_str(),
                ratio_text(cal, cal.diagonal_interior, j).c_str());
  }
}

TEST(PriorCalibration, CoefficientVarianceAgainstInversePrior) {
  // MAORY layers 0 (128^2 at 0.5 m, gamma 0.75) and 1 (64^2 at 1 m, gamma 0.15); 400 windows each.
  const Config cfg;
  const double L0 = cfg.atmosphere.L0;
  const int big_n = 512, min_windows = 400;
  std::vector<LayerCalibration> cals;
  for (int l : {0, 1}) {
    cals.push_back(calibrate_layer(cfg, l, min_windows, big_n, min_windows));
    print_calibration_table(cals.back(), l, L0, big_n);
  }

  // Fine scales: j >= 4 (kappa_j L0 >= 6, where the spectrum is close to its power law).
  // Band for var_j D_j there, from interior window coefficients and periodic screens alike:
  // [2.3, 3.5], max/min <= 1.3 (measured 2.59 .. 3.12 for layer 0, 2.60 .. 3.04 for layer 1).
  const int fine_from = 4;
  const double band_lo = 2.3, band_hi = 3.5, max_spread = 1.3;
  double ratio_sum = 0;
  int ratio_count = 0;
  for (std::size_t l = 0; l < cals.size(); ++l) {
    const LayerCalibration& cal = cals[l];
    for (const Accumulator* a : {&cal.window_interior, &cal.periodic}) {
      const char* what = a == &cal.periodic ? "periodic screens" : "window interior";
      double lo = 1e300, hi = 0;
      for (int j = fine_from; j < cal.levels; ++j) {
        const double r = cal.ratio(*a, j);
        EXPECT_GE(r, band_lo) << "layer " << l << " j " << j << " " << what;
        EXPECT_LE(r, band_hi) << "layer " << l << " j " << j << " " << what;
        lo = std::min(lo, r);
        hi = std::max(hi, r);
        if (a == &cal.window_interior) {
          ratio_sum += r;
          ++ratio_count;
        }
      }
      EXPECT_LE(hi / lo, max_spread)
          << "layer " << l << " " << what << ": fine-scale ratios " << lo << " .. " << hi;
    }
    // Interior window coefficients and periodic screens agree (the seam is the only difference).
    for (int j = 3; j < cal.levels; ++j)
      EXPECT_NEAR(cal.ratio(cal.window_interior, j) / cal.ratio(cal.periodic, j), 1.0, 0.1)
          << "layer " << l << " j " << j;
  }
  // Both layers have L = 64 m, so kappa_j is the same and gamma must scale out of the ratio.
  for (int j = 1; j < cals[1].levels - 1; ++j)
    EXPECT_NEAR(cals[0].ratio(cals[0].periodic, j) / cals[1].ratio(cals[1].periodic, j), 1.0, 0.1)
        << "scale " << j << ": gamma does not scale out";
  const double mean_ratio = ratio_sum / ratio_count;
  std::printf(
      "\nmean var_j D_j over fine scales j >= %d (window interior, both layers): %.3f -> "
      "calibrated prior_scale = 1 / %.3f = %.3f\n",
      fine_from, mean_ratio, mean_ratio, 1.0 / mean_ratio);
}

TEST(PriorCalibration, RatioIsScaleFreeForKolmogorovSpectrum) {
  // With L0 far beyond the layer (10 km) the spectrum is a power law, the wavelet statistics are
  // self-similar and var_j D_j must not depend on j (var_j ~ 2^(-11 j / 3)) except at the
  // coarsest scale (j = 0 mixes the approximation's neighbours) and the finest (the FFT screen
  // has no power beyond its Nyquist frequency). Measured: 2.960, 2.918, 2.922, 2.926 for
  // j = 2 .. 5 of layer 0 (the Kolmogorov limit of the fine-scale ratio); 3.149 at j = 6.
  Config cfg;
  cfg.atmosphere.L0 = 1e4;
  const LayerCalibration cal = calibrate_layer(cfg, 0, 0, 512, 200);
  print_calibration_table(cal, 0, cfg.atmosphere.L0, 512);
  const double reference = cal.ratio(cal.periodic, 3);
  for (int j = 2; j < cal.levels - 1; ++j)
    EXPECT_NEAR(cal.ratio(cal.periodic, j) / reference, 1.0, 0.05)
        << "scale " << j << ": var_j D_j " << cal.ratio(cal.periodic, j) << ", at j = 3 "
        << reference << " (tolerance 5 %)";
}

}  // namespace
