// Tests of the discretised AO system (core/system.hpp, docs/mathematics.md, Grids to Noise C_eta
// and The MAORY default configuration).
#include "core/system.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace fewha;

namespace {

constexpr double kPi = 3.141592653589793238462643;

const System& maory() {
  static const System sys = build_system(Config{});
  return sys;
}

// Coordinate of output sample i of a 1-D plan, in the input grid's metres.
double sampled_coordinate(const kernels::Interp1D& axis, int i, double in_origin, double in_step) {
  const double w = axis.w0[i] + axis.w1[i];
  return in_origin + (axis.k[i] + axis.w1[i] / w) * in_step;
}

Config tiny_config() {
  Config c;
  c.name = "tiny";
  c.telescope.diameter = 4.0;
  c.telescope.n_sub = 8;
  c.layers = {{0.0, 0.8, 4, 0.5}, {4000.0, 0.2, 3, 1.0}};
  c.dms = {{0.0, 9, 0.5}, {4000.0, 5, 1.0}};
  c.lgs.count = 4;
  c.lgs.azimuths_deg = {0, 90, 180, 270};
  c.lgs.asterism_diameter_arcsec = 30.0;
  c.ngs.count = 2;
  c.ngs.azimuths_deg = {45, 225};
  c.ngs.asterism_diameter_arcsec = 40.0;
  return c;
}

}  // namespace

TEST(System, MaoryActiveSubaperturesMatchAnIndependentSampling) {
  const System& sys = maory();
  const int n = sys.n_sub;
  ASSERT_EQ(n, 74);
  EXPECT_DOUBLE_EQ(sys.subap_size, 0.5);
  EXPECT_EQ(sys.pupil_n, 75);
  // Independent estimate: 48 x 48 midpoint samples per subaperture. Where the sampled fraction
  // is clearly away from 1/2 the exact-geometry mask must agree.
  const int s = 48;
  const double r_out2 = 18.5 * 18.5, r_in2 = std::pow(0.5 * 0.332 * 37.0, 2);
  int sampled_active = 0, disagreements = 0, borderline = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      int inside = 0;
      for (int a = 0; a < s; ++a)
        for (int b = 0; b < s; ++b) {
          const double y = (i - n / 2.0 + (a + 0.5) / s) * 0.5, x = (j - n / 2.0 + (b + 0.5) / s) * 0.5;
          const double r2 = x * x + y * y;
          inside += (r2 <= r_out2 && r2 >= r_in2);
        }
      const double f = static_cast<double>(inside) / (s * s);
      sampled_active += f >= 0.5;
      if (std::abs(f - 0.5) < 0.02) {
        ++borderline;
        continue;
      }
      if ((f >= 0.5) != (sys.subap_active[i * n + j] != 0)) ++disagreements;
    }
  const int active = sys.sh.n_active();
  std::printf("MAORY active subapertures (exact area): %d of %d; sampled estimate %d, %d borderline\n",
              active, n * n, sampled_active, borderline);
  EXPECT_EQ(disagreements, 0);
  EXPECT_EQ(active, sampled_active);
  EXPECT_EQ(active, 3836) << "docs/mathematics.md, Grids quotes 3836 for 74 x 74, ratio 0.332";
  int mask_count = 0;
  for (unsigned char m : sys.subap_active) mask_count += m;
  EXPECT_EQ(mask_count, active);
  EXPECT_TRUE(std::is_sorted(sys.sh.active.begin(), sys.sh.active.end()));
  EXPECT_EQ(sys.sh.n_sub, 74);
}

TEST(System, MaskHasTheSymmetriesOfTheAnnulus) {
  const System& sys = maory();
  const int n = sys.n_sub;
  auto at = [&](int i, int j) { return sys.subap_active[i * n + j]; };
  int broken = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      broken += at(i, j) != at(n - 1 - i, j) || at(i, j) != at(i, n - 1 - j) || at(i, j) != at(j, i);
  EXPECT_EQ(broken, 0);
  EXPECT_FALSE(at(n / 2, n / 2)) << "the centre is obstructed";
  EXPECT_FALSE(at(0, 0)) << "the corner is outside the pupil";
  EXPECT_TRUE(at(n / 2, 0)) << "the edge at mid-height is inside";
}

TEST(System, MaoryGuideStarsGridsAndSizes) {
  const System& sys = maory();
  ASSERT_EQ(sys.wfs.size(), 9u);
  EXPECT_EQ(sys.n_lgs(), 6);
  EXPECT_EQ(sys.n_ngs(), 3);
  const int n_active = sys.sh.n_active();
  std::size_t offset = 0;
  for (int g = 0; g < 9; ++g) {
    const WavefrontSensor& w = sys.wfs[g];
    const bool lgs = g < 6;
    EXPECT_EQ(w.is_lgs(), lgs) << g;
    EXPECT_EQ(w.label, (lgs ? "LGS" : "NGS") + std::to_string(lgs ? g + 1 : g - 5));
    EXPECT_EQ(w.n_slopes, lgs ? 2 * n_active : 2 * 4) << w.label;
    EXPECT_EQ(w.slope_offset, offset) << w.label;
    offset += w.n_slopes;
    if (lgs) EXPECT_DOUBLE_EQ(w.height, 90000.0);
    else EXPECT_TRUE(std::isinf(w.height));
    EXPECT_EQ(w.noise.n_active, lgs ? n_active : 4) << w.label;
    EXPECT_EQ(w.noise.remove_tip_tilt, lgs) << w.label;
    EXPECT_EQ(w.noise.wxx.size(), lgs ? static_cast<std::size_t>(n_active) : 0u) << w.label;
  }
  EXPECT_EQ(sys.n_slopes, static_cast<std::size_t>(6 * 2 * n_active + 3 * 2 * 4));
  EXPECT_EQ(sys.n_coeffs, 24576u);
  EXPECT_EQ(sys.n_actuators, 9203u);
  ASSERT_EQ(sys.layers.size(), 3u);
  EXPECT_EQ(sys.layers[0].n, 128);
  EXPECT_EQ(sys.layers[1].offset, 16384u);
  EXPECT_EQ(sys.layers[2].offset, 16384u + 4096u);
  ASSERT_EQ(sys.dms.size(), 3u);
  EXPECT_EQ(sys.dms[1].offset, 5625u);
  EXPECT_EQ(sys.dms[2].offset, 5625u + 2209u);
  EXPECT_DOUBLE_EQ(sys.dms[0].origin(), -18.5);
  EXPECT_DOUBLE_EQ(sys.layers[0].origin(), -32.0);
  EXPECT_EQ(sys.layer_to_pupil.size(), 9u);
  EXPECT_EQ(sys.dm_to_pupil.size(), 9u);
  EXPECT_EQ(sys.layer_to_dm.size(), 3u);
}

TEST(System, Directions) {
  const System& sys = maory();
  const WavefrontSensor& lgs1 = sys.wfs[0];
  EXPECT_NEAR(lgs1.theta_x, 45 * kArcsec, 1e-18);
  EXPECT_NEAR(lgs1.theta_y, 0.0, 1e-18);
  EXPECT_NEAR(lgs1.launch_x, 18.5, 1e-12);
  EXPECT_NEAR(lgs1.launch_y, 0.0, 1e-12);
  const WavefrontSensor& lgs2 = sys.wfs[1];  // azimuth 60 deg
  EXPECT_NEAR(lgs2.theta_x, 45 * kArcsec * 0.5, 1e-18);
  EXPECT_NEAR(lgs2.theta_y, 45 * kArcsec * std::sqrt(3.0) / 2, 1e-18);
  EXPECT_NEAR(lgs2.launch_y, 18.5 * std::sqrt(3.0) / 2, 1e-12);
  const WavefrontSensor& ngs2 = sys.wfs[7];  // azimuth 180 deg, 110 arcsec diameter
  EXPECT_NEAR(ngs2.theta_x, -55 * kArcsec, 1e-18);
  EXPECT_NEAR(ngs2.theta_y, 0.0, 1e-18);
  for (const auto& w : sys.wfs)
    EXPECT_NEAR(std::hypot(w.theta_x, w.theta_y), (w.is_lgs() ? 45 : 55) * kArcsec, 1e-18) << w.label;
}

TEST(System, FootprintCoordinates) {
  const System& sys = maory();
  const int centre = sys.n_sub / 2;
  for (int g : {0, 1, 6}) {
    const WavefrontSensor& w = sys.wfs[g];
    for (int l = 0; l < 3; ++l) {
      const LayerGrid& lay = sys.layers[l];
      const kernels::BilinearPlan& p = sys.layer_to_pupil[g][l];
      ASSERT_EQ(p.out_n, sys.pupil_n);
      ASSERT_EQ(p.in_n, lay.n);
      const double h = lay.altitude;
      const double scale = w.is_lgs() ? 1 - h / w.height : 1.0;
      // The pupil centre maps to h theta.
      EXPECT_NEAR(sampled_coordinate(p.x, centre, lay.origin(), lay.spacing), h * w.theta_x, 1e-9)
          << w.label << " layer " << l;
      EXPECT_NEAR(sampled_coordinate(p.y, centre, lay.origin(), lay.spacing), h * w.theta_y, 1e-9)
          << w.label << " layer " << l;
      // The first corner maps to -scale D/2 + h theta (the cone shrinks the LGS footprint).
      EXPECT_NEAR(sampled_coordinate(p.x, 0, lay.origin(), lay.spacing), -scale * 18.5 + h * w.theta_x, 1e-9)
          << w.label << " layer " << l;
      EXPECT_NEAR(sampled_coordinate(p.y, 74, lay.origin(), lay.spacing), scale * 18.5 + h * w.theta_y, 1e-9)
          << w.label << " layer " << l;
    }
  }
  // DM 0 (75 actuators, 0.5 m, at 0 m): pupil corner p sits on actuator p exactly.
  const kernels::BilinearPlan& dm0 = sys.dm_to_pupil[0][0];
  for (int p : {0, 10, 37, 74}) {
    EXPECT_NEAR(dm0.x.k[p] + dm0.x.w1[p], p, 1e-12);
    EXPECT_DOUBLE_EQ(dm0.x.w0[p] + dm0.x.w1[p], 1.0);
  }
  // Beyond the outermost actuators of DM2 (37 at 1 m, +-18 m) an NGS footprint at 12.7 km
  // (x up to 18.5 + 3.39 m) reads zero.
  const kernels::BilinearPlan& dm2 = sys.dm_to_pupil[6][2];  // NGS1, azimuth 60 deg
  EXPECT_EQ(dm2.x.w0[74] + dm2.x.w1[74], 0.0);
  // Fitting: actuator k of DM 1 (47 at 1 m) sits at (k - 23) m on layer 1 (node index k + 9).
  const kernels::BilinearPlan& fit1 = sys.layer_to_dm[1];
  ASSERT_EQ(fit1.out_n, 47);
  ASSERT_EQ(fit1.in_n, 64);
  for (int k : {0, 23, 46}) EXPECT_NEAR(fit1.x.k[k] + fit1.x.w1[k], k + 9, 1e-12);
}

TEST(System, FootprintLeavingTheLayerGridThrows) {
  Config c;
  c.layers[0] = {0.0, 0.75, 5, 0.5};  // a 16 m grid under a 37 m pupil
  try {
    build_system(c);
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("guide star LGS1"), std::string::npos) << what;
    EXPECT_NE(what.find("layer 0"), std::string::npos) << what;
  }
  Config high;
  high.layers[2] = {12700.0, 0.1, 5, 1.0};  // 32 m at 12.7 km: LGS1 reaches 15.9 + 2.8 m
  try {
    build_system(high);
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("guide star LGS1"), std::string::npos) << what;
    EXPECT_NE(what.find("layer 2 (12700 m)"), std::string::npos) << what;
  }
  Config odd;
  odd.ngs.n_sub = 3;  // does not divide 74
  EXPECT_THROW(build_system(odd), ConfigError);
}

TEST(System, SlopeNoiseSigmaForMaoryFluxes) {
  System sys = build_system(Config{});
  // sigma = (2 pi d / 500 nm) f / (2.355 sqrt(n)), d = 0.5 m (docs/mathematics.md, Noise C_eta).
  const double phase_per_angle = 2 * kPi * 0.5 / 500e-9;
  const double f_lgs = 1.1 * kPi / (180.0 * 3600.0);
  const double f_ngs = 1650e-9 / (37.0 / 2);
  const double lgs_high = phase_per_angle * f_lgs / (2.355 * 100.0);
  const double ngs_high = phase_per_angle * f_ngs / (2.355 * 100.0);
  std::printf("MAORY sigma, 10000 photons: LGS %.6f rad, NGS %.6f rad\n", lgs_high, ngs_high);
  for (const auto& w : sys.wfs) {
    const double expected = w.is_lgs() ? lgs_high : ngs_high;
    EXPECT_NEAR(w.sigma, expected, 1e-12 * expected) << w.label;
    EXPECT_NEAR(w.spot_fwhm, w.is_lgs() ? f_lgs : f_ngs, 1e-20) << w.label;
    EXPECT_NEAR(w.noise.inv_sigma2, 1 / (expected * expected), 1e-9 / (expected * expected)) << w.label;
  }
  EXPECT_NEAR(slope_noise_sigma(0.5, f_lgs, 500, 500e-9), lgs_high * std::sqrt(20.0), 1e-12);

  // Low flux: sigma^2 grows by 10000 / 500, inv_sigma2 shrinks by 0.05, nothing else changes.
  std::vector<double> before;
  for (const auto& w : sys.wfs) before.push_back(w.noise.inv_sigma2);
  const auto wxx_before = sys.wfs[0].noise.wxx;
  set_photons(sys, 500, 500);
  std::printf("MAORY sigma, 500 photons: LGS %.6f rad, NGS %.6f rad\n", sys.wfs[0].sigma, sys.wfs[6].sigma);
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    EXPECT_NEAR(sys.wfs[g].noise.inv_sigma2, 0.05 * before[g], 1e-12 * before[g]) << sys.wfs[g].label;
    EXPECT_DOUBLE_EQ(sys.wfs[g].photons, 500.0);
  }
  EXPECT_EQ(sys.wfs[0].noise.wxx, wxx_before);
  set_photons(sys, 10000, 250);
  EXPECT_NEAR(sys.wfs[0].sigma, lgs_high, 1e-12 * lgs_high);
  EXPECT_NEAR(sys.wfs[8].sigma, ngs_high * std::sqrt(40.0), 1e-12 * ngs_high);
}

TEST(System, LgsNoiseBlocksInvertTheElongatedCovariance) {
  const System& sys = maory();
  const double k = 0.2 * 0.2 / std::pow(1.1 * kArcsec, 2);
  double worst = 0, max_elongation = 0;
  for (int g = 0; g < sys.n_lgs(); ++g) {
    const WavefrontSensor& w = sys.wfs[g];
    for (int a = 0; a < sys.sh.n_active(); ++a) {
      const int i = sys.sh.active[a] / 74, j = sys.sh.active[a] % 74;
      // beta = (FWHM_Na / H^2)(xbar - x_LL), subaperture centre xbar.
      const double bx = 11400.0 / (9e4 * 9e4) * ((j - 36.5) * 0.5 - w.launch_x);
      const double by = 11400.0 / (9e4 * 9e4) * ((i - 36.5) * 0.5 - w.launch_y);
      max_elongation = std::max(max_elongation, std::hypot(bx, by));
      const double cxx = 1 + k * bx * bx, cxy = k * bx * by, cyy = 1 + k * by * by;
      const double wxx = w.noise.wxx[a], wxy = w.noise.wxy[a], wyy = w.noise.wyy[a];
      worst = std::max({worst, std::abs(wxx * cxx + wxy * cxy - 1), std::abs(wxx * cxy + wxy * cyy),
                        std::abs(wxy * cxx + wyy * cxy), std::abs(wxy * cxy + wyy * cyy - 1)});
    }
  }
  std::printf("max LGS elongation %.3f arcsec; max |W C - I| = %.3g\n", max_elongation / kArcsec, worst);
  EXPECT_LT(worst, 1e-13);
  // The farthest subaperture from the launch is ~37 m away: 11400 / 9e4^2 * 37 m = 10.7 arcsec.
  EXPECT_NEAR(max_elongation / kArcsec, 10.7, 0.2);
}

TEST(System, TinySystemBuilds) {
  const System sys = build_system(tiny_config());
  EXPECT_EQ(sys.n_sub, 8);
  EXPECT_EQ(sys.pupil_n, 9);
  EXPECT_EQ(sys.n_lgs(), 4);
  EXPECT_EQ(sys.n_ngs(), 2);
  EXPECT_EQ(sys.n_coeffs, 16u * 16u + 8u * 8u);
  EXPECT_EQ(sys.n_actuators, 81u + 25u);
  EXPECT_GT(sys.sh.n_active(), 0);
  EXPECT_EQ(sys.n_slopes, static_cast<std::size_t>(4 * 2 * sys.sh.n_active() +
                                                   2 * 2 * sys.ngs_binning.n_big_active()));
  EXPECT_EQ(sys.ngs_binning.n_big_active(), 4);
  std::printf("tiny: %d active subapertures of 64\n", sys.sh.n_active());
  ASSERT_EQ(sys.layer_to_pupil.size(), 6u);
  for (const auto& row : sys.layer_to_pupil) ASSERT_EQ(row.size(), 2u);
}

TEST(System, NgsBinningCoversEveryActiveSubapertureOnce) {
  const System& sys = maory();
  const kernels::NgsBinningPlan& b = sys.ngs_binning;
  EXPECT_EQ(b.n_fine_active, sys.sh.n_active());
  ASSERT_EQ(b.n_big_active(), 4);
  std::vector<int> seen(sys.sh.n_active(), 0);
  for (int big = 0; big < 4; ++big) {
    const int bi = big / 2, bj = big % 2;
    EXPECT_NEAR(static_cast<double>(b.members[big].size()), sys.sh.n_active() / 4.0, 0.0)
        << "quadrants are equal by symmetry";
    for (int a : b.members[big]) {
      ASSERT_GE(a, 0);
      ASSERT_LT(a, sys.sh.n_active());
      ++seen[a];
      const int i = sys.sh.active[a] / 74, j = sys.sh.active[a] % 74;
      EXPECT_EQ(i / 37, bi);
      EXPECT_EQ(j / 37, bj);
    }
  }
  EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int s) { return s == 1; }));
}
