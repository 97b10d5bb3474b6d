// The simulator's WFS model, mirrors and noise (sim/wfs_model.hpp; docs/mathematics.md, Grids to
// Noise C_eta): with one sample per subaperture it is the reconstructor's model exactly; with more
// it is the mean gradient (exact on tilts and quadratics, the trapezoidal rule's known error on a
// cubic) and differs from the corner model on von Karman phase; the mirrors along lines of sight;
// the noise covariance, the LGS jitter and determinism; and the speed on MAORY.
#include "sim/wfs_model.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <vector>

#include "core/config.hpp"
#include "core/phase_screen.hpp"
#include "core/system.hpp"
#include "kernels/bilinear.hpp"
#include "kernels/shack_hartmann.hpp"

namespace {

using fewha::System;
using fewha::WavefrontSensor;
using fewha::build_system;
using fewha::load_config;
using fewha::sim::FineShackHartmann;
using fewha::sim::LineOfSight;
using fewha::sim::MirrorSurfaces;
using fewha::sim::PhaseGrid;
using fewha::sim::SlopeNoise;
using fewha::sim::line_of_sight;
using fewha::sim::make_phase_grid;

const System& tiny() {
  static const System sys = build_system(load_config("tiny"));
  return sys;
}

const System& elt_half() {
  static const System sys = build_system(load_config("elt-half"));
  return sys;
}

int first_ngs(const System& sys) {
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    if (!sys.wfs[g].is_lgs()) return static_cast<int>(g);
  return -1;
}

std::vector<double> random_vector(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = u(rng);
  return v;
}

template <class F>
std::vector<double> sample_on_grid(const PhaseGrid& grid, F f) {
  std::vector<double> phase(grid.size());
  for (int i = 0; i < grid.n; ++i)
    for (int j = 0; j < grid.n; ++j)
      phase[static_cast<std::size_t>(i) * grid.n + j] =
          f(grid.origin + j * grid.step, grid.origin + i * grid.step);
  return phase;
}

double max_abs_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

// Centre of active subaperture a (docs/mathematics.md, Grids).
void subap_centre(const System& sys, int a, double* x, double* y) {
  const int i = sys.sh.active[a] / sys.n_sub, j = sys.sh.active[a] % sys.n_sub;
  *x = (j + 0.5 - 0.5 * sys.n_sub) * sys.subap_size;
  *y = (i + 0.5 - 0.5 * sys.n_sub) * sys.subap_size;
}

TEST(PhaseGrid, OneSampleIsTheCornerGridAndBadSamplesThrow) {
  const System& sys = tiny();
  EXPECT_THROW(make_phase_grid(sys, 0), std::invalid_argument);
  EXPECT_THROW(make_phase_grid(sys, -2), std::invalid_argument);
  const PhaseGrid g1 = make_phase_grid(sys, 1);
  EXPECT_EQ(g1.n, sys.pupil_n);
  EXPECT_DOUBLE_EQ(g1.step, sys.subap_size);
  EXPECT_DOUBLE_EQ(g1.origin, -0.5 * sys.n_sub * sys.subap_size);  // corner p = 0
  const PhaseGrid g4 = make_phase_grid(sys, 4);
  EXPECT_EQ(g4.n, 4 * sys.n_sub + 1);
  EXPECT_DOUBLE_EQ(g4.step, sys.subap_size / 4);
  EXPECT_EQ(g4.size(), static_cast<std::size_t>(g4.n) * g4.n);
}

TEST(LineOfSight, TakesTheGuideStarDirectionAndHeight) {
  const System& sys = tiny();
  const LineOfSight lgs = line_of_sight(sys.wfs[1]);
  EXPECT_EQ(lgs.theta_x, sys.wfs[1].theta_x);
  EXPECT_EQ(lgs.theta_y, sys.wfs[1].theta_y);
  EXPECT_EQ(lgs.height, sys.config.lgs.height);
  const LineOfSight ngs = line_of_sight(sys.wfs[first_ngs(sys)]);
  EXPECT_TRUE(std::isinf(ngs.height));
}

// With samples = 1 the fine model is Gamma of docs/mathematics.md, Shack-Hartmann Gamma (and B
// Gamma for an NGS).
void expect_one_sample_is_gamma(const System& sys) {
  const PhaseGrid grid = make_phase_grid(sys, 1);
  const FineShackHartmann sh(sys, grid);
  const std::vector<double> phase = random_vector(grid.size(), 7);
  std::vector<double> ref(2 * sys.sh.n_active()), fine(ref.size());
  fewha::kernels::shack_hartmann<double>(sys.sh, phase.data(), ref.data());
  sh.slopes(0, phase.data(), fine.data());
  EXPECT_LE(max_abs_diff(fine, ref), 1e-12) << sys.config.name << " LGS";
  std::vector<float> fine_f(ref.size());
  sh.slopes(0, phase.data(), fine_f.data());
  for (std::size_t k = 0; k < ref.size(); ++k)
    ASSERT_EQ(fine_f[k], static_cast<float>(fine[k])) << "float output is the double one rounded";

  const int g = first_ngs(sys);
  ASSERT_GE(g, 0);
  std::vector<double> ref_ngs(sys.wfs[g].n_slopes), ngs(ref_ngs.size());
  fewha::kernels::ngs_bin<double>(sys.ngs_binning, ref.data(), ref_ngs.data());
  sh.slopes(g, phase.data(), ngs.data());
  EXPECT_LE(max_abs_diff(ngs, ref_ngs), 1e-12) << sys.config.name << " NGS";
}

TEST(FineShackHartmann, OneSampleEqualsTheCornerModelTiny) { expect_one_sample_is_gamma(tiny()); }
TEST(FineShackHartmann, OneSampleEqualsTheCornerModelEltHalf) {
  expect_one_sample_is_gamma(elt_half());
}

TEST(FineShackHartmann, TiltGivesExactSlopesForAnySampling) {
  const System& sys = tiny();
  const double a = 0.37, b = -1.9, d = sys.subap_size;
  for (int s = 1; s <= 5; ++s) {
    const PhaseGrid grid = make_phase_grid(sys, s);
    const FineShackHartmann sh(sys, grid);
    const auto phase = sample_on_grid(grid, [&](double x, double y) { return a * x + b * y + 3.0; });
    std::vector<double> out(2 * sys.sh.n_active());
    sh.slopes(0, phase.data(), out.data());
    const int n = sys.sh.n_active();
    for (int k = 0; k < n; ++k) {
      ASSERT_NEAR(out[k], a * d, 1e-12) << "samples " << s << " subap " << k;
      ASSERT_NEAR(out[n + k], b * d, 1e-12) << "samples " << s << " subap " << k;
    }
  }
}

// A quadratic's difference across the subaperture is linear along the edge, so the mean gradient
// is the gradient at the centre exactly. For x y^2 the x difference d y^2 is quadratic along the
// edge: the trapezoidal rule with step h = d/s overestimates its mean by h^2/6, so
//   s_x = d (ybar^2 + d^2/12 + h^2/6) -> the analytic mean gradient d (ybar^2 + d^2/12),
// and s_y = 2 xbar ybar d exactly.
TEST(FineShackHartmann, QuadraticAndCubicPhaseGiveTheMeanGradient) {
  const System& sys = tiny();
  const double d = sys.subap_size;
  const int n = sys.sh.n_active();
  const double a = 0.8, b = -0.45, c = 1.3;
  for (int s : {1, 2, 4, 7}) {
    const PhaseGrid grid = make_phase_grid(sys, s);
    const FineShackHartmann sh(sys, grid);
    const auto quad =
        sample_on_grid(grid, [&](double x, double y) { return a * x * x + b * x * y + c * y * y; });
    const auto cubic = sample_on_grid(grid, [&](double x, double y) { return x * y * y; });
    std::vector<double> q(2 * n), k3(2 * n);
    sh.slopes(0, quad.data(), q.data());
    sh.slopes(0, cubic.data(), k3.data());
    const double h = d / s;
    double worst_analytic = 0;
    for (int i = 0; i < n; ++i) {
      double xb, yb;
      subap_centre(sys, i, &xb, &yb);
      ASSERT_NEAR(q[i], d * (2 * a * xb + b * yb), 1e-12) << "samples " << s;
      ASSERT_NEAR(q[n + i], d * (b * xb + 2 * c * yb), 1e-12) << "samples " << s;
      ASSERT_NEAR(k3[i], d * (yb * yb + d * d / 12 + h * h / 6), 1e-12) << "samples " << s;
      ASSERT_NEAR(k3[n + i], 2 * xb * yb * d, 1e-12) << "samples " << s;
      worst_analytic = std::max(worst_analytic, std::abs(k3[i] - d * (yb * yb + d * d / 12)));
    }
    // The gap to the analytic mean gradient is the trapezoidal error d h^2 / 6 (shrinks as 1/s^2).
    EXPECT_NEAR(worst_analytic, d * h * h / 6, 1e-12) << "samples " << s;
  }
}

TEST(FineShackHartmann, NgsSlopesAreTheMeanOfTheFineSlopes) {
  const System& sys = tiny();
  const PhaseGrid grid = make_phase_grid(sys, 3);
  const FineShackHartmann sh(sys, grid);
  const std::vector<double> phase = random_vector(grid.size(), 11);
  const int n = sys.sh.n_active();
  std::vector<double> fine(2 * n);
  sh.slopes(0, phase.data(), fine.data());
  const int g = first_ngs(sys);
  const int n_big = sys.ngs_binning.n_big_active();
  ASSERT_EQ(sys.wfs[g].n_slopes, 2 * n_big);
  std::vector<double> ngs(2 * n_big);
  sh.slopes(g, phase.data(), ngs.data());
  for (int b = 0; b < n_big; ++b) {
    const auto& members = sys.ngs_binning.members[b];
    ASSERT_FALSE(members.empty());
    double mx = 0, my = 0;
    for (int a : members) {
      mx += fine[a];
      my += fine[n + a];
    }
    mx /= members.size();
    my /= members.size();
    EXPECT_NEAR(ngs[b], mx, 1e-12) << "big subaperture " << b;
    EXPECT_NEAR(ngs[n_big + b], my, 1e-12) << "big subaperture " << b;
  }
  std::vector<float> ngs_f(2 * n_big);
  sh.slopes(g, phase.data(), ngs_f.data());
  for (int k = 0; k < 2 * n_big; ++k) EXPECT_EQ(ngs_f[k], static_cast<float>(ngs[k]));
  EXPECT_THROW(sh.slopes(static_cast<int>(sys.wfs.size()), phase.data(), ngs.data()),
               std::out_of_range);
}

// No inverse crime: on von Karman phase sampled d/4 apart, the mean gradient and the corner
// difference (the same phase at the corners only) differ by a sizeable fraction of the slopes.
TEST(FineShackHartmann, FineModelDiffersFromTheCornerModelOnVonKarmanPhase) {
  const System& sys = elt_half();
  const int s = 4;
  const PhaseGrid grid = make_phase_grid(sys, s);
  const fewha::PhaseScreen screen =
      fewha::make_von_karman_screen(256, grid.step, sys.config.atmosphere.r0,
                                    sys.config.atmosphere.L0, 99, false);
  ASSERT_GE(screen.n, grid.n);
  std::vector<double> fine_phase(grid.size());
  const PhaseGrid corner_grid = make_phase_grid(sys, 1);
  std::vector<double> corner_phase(corner_grid.size());
  for (int i = 0; i < grid.n; ++i)
    for (int j = 0; j < grid.n; ++j) {
      const double v = screen.phase[static_cast<std::size_t>(i) * screen.n + j];
      fine_phase[static_cast<std::size_t>(i) * grid.n + j] = v;
      if (i % s == 0 && j % s == 0)
        corner_phase[static_cast<std::size_t>(i / s) * corner_grid.n + j / s] = v;
    }
  const FineShackHartmann sh(sys, grid);
  std::vector<double> fine(2 * sys.sh.n_active()), corner(fine.size());
  sh.slopes(0, fine_phase.data(), fine.data());
  fewha::kernels::shack_hartmann<double>(sys.sh, corner_phase.data(), corner.data());
  double diff2 = 0, ref2 = 0;
  for (std::size_t k = 0; k < fine.size(); ++k) {
    diff2 += (fine[k] - corner[k]) * (fine[k] - corner[k]);
    ref2 += corner[k] * corner[k];
  }
  const double relative = std::sqrt(diff2 / ref2);
  std::printf("fine (samples 4) vs corner slopes on von Karman phase: rms difference %.4f of the "
              "slope rms %.4f rad\n", relative, std::sqrt(ref2 / fine.size()));
  EXPECT_GT(relative, 0.02) << "the two models should differ measurably";
  EXPECT_LT(relative, 0.5) << "but both measure the same wavefront";
}

// With one sample per subaperture the mirror plans are System::dm_to_pupil's.
void expect_mirrors_match_dm_to_pupil(const System& sys) {
  const PhaseGrid grid = make_phase_grid(sys, 1);
  MirrorSurfaces mirrors(sys, grid);
  const std::vector<double> commands = random_vector(sys.n_actuators, 5);
  std::vector<float> commands_f(commands.size());
  for (std::size_t i = 0; i < commands.size(); ++i) commands_f[i] = static_cast<float>(commands[i]);
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    const int k = mirrors.add_line_of_sight(line_of_sight(sys.wfs[g]));
    ASSERT_EQ(k, static_cast<int>(g));
    std::vector<double> ref(sys.pupil_size(), 0.0), out(sys.pupil_size());
    for (std::size_t m = 0; m < sys.dms.size(); ++m)
      fewha::kernels::bilinear_apply_add<double>(sys.dm_to_pupil[g][m],
                                                 commands.data() + sys.dms[m].offset, ref.data());
    mirrors.phase(k, commands.data(), out.data());
    EXPECT_LE(max_abs_diff(out, ref), 1e-12) << sys.config.name << " " << sys.wfs[g].label;
    // Float commands are converted, then the same double surface.
    std::vector<double> ref_f(sys.pupil_size(), 0.0);
    std::vector<double> commands_fd(commands_f.begin(), commands_f.end());
    for (std::size_t m = 0; m < sys.dms.size(); ++m)
      fewha::kernels::bilinear_apply_add<double>(sys.dm_to_pupil[g][m],
                                                 commands_fd.data() + sys.dms[m].offset,
                                                 ref_f.data());
    mirrors.phase(k, commands_f.data(), out.data());
    EXPECT_LE(max_abs_diff(out, ref_f), 1e-12) << sys.config.name << " " << sys.wfs[g].label;
  }
}

TEST(MirrorSurfaces, OneSampleMatchesDmToPupilTiny) { expect_mirrors_match_dm_to_pupil(tiny()); }
TEST(MirrorSurfaces, OneSampleMatchesDmToPupilEltHalf) {
  expect_mirrors_match_dm_to_pupil(elt_half());
}

// A constant command on one DM is a constant surface where the line of sight meets the DM inside
// its outermost actuators, and exactly 0 beyond them.
TEST(MirrorSurfaces, ConstantCommandIsConstantInsideTheFootprintAndZeroOutside) {
  const System& sys = tiny();
  const PhaseGrid grid = make_phase_grid(sys, 4);
  MirrorSurfaces mirrors(sys, grid);
  // Off axis by 40 arcsec at 4 km: a 0.78 m shift, so part of the pupil misses the 4 km DM.
  const double theta = 40 * fewha::kArcsec;
  const LineOfSight off_axis{theta, -0.5 * theta, sys.config.lgs.height};
  const int k = mirrors.add_line_of_sight(off_axis);
  EXPECT_THROW(mirrors.phase(k + 1, std::vector<double>(sys.n_actuators).data(),
                             std::vector<double>(grid.size()).data()),
               std::out_of_range);
  EXPECT_THROW(mirrors.add_line_of_sight(LineOfSight{0, 0, 3000.0}), std::invalid_argument)
      << "a DM above the source";
  for (std::size_t m = 0; m < sys.dms.size(); ++m) {
    const fewha::DmGrid& dm = sys.dms[m];
    std::vector<double> commands(sys.n_actuators, 0.0);
    std::fill(commands.begin() + dm.offset, commands.begin() + dm.offset + dm.size(), 2.5);
    std::vector<double> out(grid.size());
    mirrors.phase(k, commands.data(), out.data());
    const double scale = 1.0 - dm.altitude / off_axis.height;
    const double lo = dm.origin(), hi = dm.origin() + (dm.n_act - 1) * dm.pitch;
    int inside = 0, outside = 0;
    for (int i = 0; i < grid.n; ++i)
      for (int j = 0; j < grid.n; ++j) {
        const double x = scale * (grid.origin + j * grid.step) + dm.altitude * off_axis.theta_x;
        const double y = scale * (grid.origin + i * grid.step) + dm.altitude * off_axis.theta_y;
        const double v = out[static_cast<std::size_t>(i) * grid.n + j];
        const double margin = 1e-6;
        if (x > lo + margin && x < hi - margin && y > lo + margin && y < hi - margin) {
          ++inside;
          ASSERT_NEAR(v, 2.5, 1e-12) << "DM " << m << " node " << i << "," << j;
        } else if (x < lo - margin || x > hi + margin || y < lo - margin || y > hi + margin) {
          ++outside;
          ASSERT_EQ(v, 0.0) << "DM " << m << " node " << i << "," << j;
        }
      }
    EXPECT_GT(inside, grid.n * grid.n / 4) << "DM " << m;
    if (dm.altitude > 0) {
      EXPECT_GT(outside, grid.n) << "DM " << m << " should be partly missed";
    }
    EXPECT_EQ(mirrors.plan(k, static_cast<int>(m)).out_n, grid.n);
    EXPECT_EQ(mirrors.plan(k, static_cast<int>(m)).in_n, dm.n_act);
  }
}

// The simulator's System: the physical elongation (alpha_eta = 1).
const System& tiny_physical() {
  static const System sys = [] {
    fewha::Config cfg = load_config("tiny");
    cfg.reconstructor.alpha_eta = 1.0;
    return build_system(cfg);
  }();
  return sys;
}

TEST(SlopeNoise, NgsVarianceIsSigmaSquared) {
  const System& sys = tiny_physical();
  SlopeNoise noise(sys, 21, 0.0);
  const int frames = 20000;
  std::vector<float> s(sys.n_slopes);
  double sum2 = 0, sum = 0;
  long count = 0;
  for (int f = 0; f < frames; ++f) {
    std::fill(s.begin(), s.end(), 0.f);
    noise.add(s.data());
    for (const WavefrontSensor& w : sys.wfs) {
      if (w.is_lgs()) continue;
      for (int k = 0; k < w.n_slopes; ++k) {
        const double v = s[w.slope_offset + k] / w.sigma;
        sum += v;
        sum2 += v * v;
        ++count;
      }
    }
  }
  const double var = sum2 / count, mean = sum / count;
  std::printf("NGS noise: variance / sigma^2 = %.4f, mean / sigma = %.4f (%ld samples)\n", var,
              mean, count);
  EXPECT_NEAR(var, 1.0, 0.02) << "NGS variance / sigma^2 over " << count << " samples: " << var;
  EXPECT_NEAR(mean, 0.0, 0.01) << "NGS mean / sigma";
}

// One strongly elongated LGS subaperture: its 2x2 sample covariance against
// sigma^2 (I + beta beta^T / f^2) computed here from the geometry (docs/mathematics.md, Noise
// C_eta).
TEST(SlopeNoise, LgsSubapertureCovarianceIsTheElongatedSpot) {
  const System& sys = tiny_physical();
  const WavefrontSensor& w = sys.wfs[0];
  ASSERT_TRUE(w.is_lgs());
  const int n = w.n_slopes / 2;
  const double elong = sys.config.lgs.na_fwhm / (w.height * w.height);
  int best = 0;
  double best_b2 = -1, bx = 0, by = 0;
  for (int a = 0; a < n; ++a) {
    double xb, yb;
    subap_centre(sys, a, &xb, &yb);
    const double ex = elong * (xb - w.launch_x), ey = elong * (yb - w.launch_y);
    if (ex * ex + ey * ey > best_b2) {
      best_b2 = ex * ex + ey * ey;
      best = a;
      bx = ex;
      by = ey;
    }
  }
  const double k = 1.0 / (w.spot_fwhm * w.spot_fwhm);
  const double s2 = w.sigma * w.sigma;
  const double cxx = s2 * (1 + k * bx * bx), cxy = s2 * k * bx * by, cyy = s2 * (1 + k * by * by);
  ASSERT_GT(cxx / cyy, 1.5) << "the test needs a clearly elongated spot";

  SlopeNoise noise(sys, 8, 0.0);
  const int frames = 40000;
  std::vector<float> s(sys.n_slopes);
  double sxx = 0, sxy = 0, syy = 0;
  for (int f = 0; f < frames; ++f) {
    std::fill(s.begin(), s.end(), 0.f);
    noise.add(s.data());
    const double ex = s[w.slope_offset + best], ey = s[w.slope_offset + n + best];
    sxx += ex * ex;
    sxy += ex * ey;
    syy += ey * ey;
  }
  sxx /= frames;
  sxy /= frames;
  syy /= frames;
  std::printf("LGS1 subaperture %d: sample C = [%.5f %.5f; %.5f] expected [%.5f %.5f; %.5f]\n",
              best, sxx, sxy, syy, cxx, cxy, cyy);
  EXPECT_NEAR(sxx / cxx, 1.0, 0.03) << "C_xx sample " << sxx << " expected " << cxx;
  EXPECT_NEAR(syy / cyy, 1.0, 0.03) << "C_yy sample " << syy << " expected " << cyy;
  EXPECT_NEAR((sxy - cxy) / std::sqrt(cxx * cyy), 0.0, 0.02)
      << "C_xy sample " << sxy << " expected " << cxy;
}

TEST(SlopeNoise, LgsJitterHasTheRequestedRms) {
  System sys = tiny_physical();
  fewha::set_photons(sys, 1e14, 1e14);  // the centroid noise becomes negligible
  const double tt = SlopeNoise::tip_tilt_slope_rms(sys, 0.5);
  // 2 pi d theta / lambda with d = 0.5 m, 0.5 arcsec, 500 nm.
  EXPECT_NEAR(tt, 2 * M_PI * 0.5 * (0.5 / 206264.806247) / 500e-9, 1e-9);
  SlopeNoise noise(sys, 3, tt);
  const int frames = 10000;
  std::vector<float> s(sys.n_slopes);
  double sum2x = 0, sum2y = 0, sumxy = 0, sum01 = 0, ngs2 = 0, spread = 0;
  long lgs_count = 0, ngs_count = 0;
  for (int f = 0; f < frames; ++f) {
    std::fill(s.begin(), s.end(), 0.f);
    noise.add(s.data());
    std::vector<double> tip;
    for (const WavefrontSensor& w : sys.wfs) {
      const float* v = s.data() + w.slope_offset;
      const int n = w.n_slopes / 2;
      if (!w.is_lgs()) {
        for (int k = 0; k < w.n_slopes; ++k) ngs2 += v[k] * v[k];
        ngs_count += w.n_slopes;
        continue;
      }
      // One jitter for all x slopes and one for all y slopes.
      for (int k = 1; k < n; ++k) {
        spread = std::max(spread, static_cast<double>(std::abs(v[k] - v[0])));
        spread = std::max(spread, static_cast<double>(std::abs(v[n + k] - v[n])));
      }
      sum2x += v[0] * v[0];
      sum2y += v[n] * v[n];
      sumxy += v[0] * v[n];
      tip.push_back(v[0]);
      ++lgs_count;
    }
    sum01 += tip[0] * tip[1];
  }
  const double rms_x = std::sqrt(sum2x / lgs_count), rms_y = std::sqrt(sum2y / lgs_count);
  std::printf("LGS jitter: requested %.4f rad, rms x %.4f, y %.4f\n", tt, rms_x, rms_y);
  EXPECT_NEAR(rms_x / tt, 1.0, 0.02) << "x jitter rms " << rms_x << " requested " << tt;
  EXPECT_NEAR(rms_y / tt, 1.0, 0.02) << "y jitter rms " << rms_y << " requested " << tt;
  EXPECT_NEAR(sumxy / lgs_count / (tt * tt), 0.0, 0.03) << "x and y jitter independent";
  EXPECT_NEAR(sum01 / frames / (tt * tt), 0.0, 0.04) << "LGS 1 and 2 jitter independent";
  EXPECT_LT(spread, 1e-3 * tt) << "all slopes of one LGS axis share the jitter";
  EXPECT_LT(std::sqrt(ngs2 / ngs_count), 1e-3 * tt) << "the NGSs are not jittered";
}

TEST(SlopeNoise, SameSeedSameNoise) {
  const System& sys = tiny_physical();
  SlopeNoise a(sys, 77, 0.3), b(sys, 77, 0.3), c(sys, 78, 0.3);
  for (int f = 0; f < 3; ++f) {
    std::vector<float> sa(sys.n_slopes, 1.f), sb(sys.n_slopes, 1.f), sc(sys.n_slopes, 1.f);
    a.add(sa.data());
    b.add(sb.data());
    c.add(sc.data());
    EXPECT_EQ(sa, sb) << "frame " << f;
    EXPECT_NE(sa, sc) << "frame " << f;
  }
  EXPECT_THROW(SlopeNoise(sys, 1, -1.0), std::invalid_argument);
}

// Speed on MAORY (74 x 74 subapertures, samples 4: a 297 x 297 grid). The bounds are loose
// because the machine is shared; the measured times are printed.
TEST(WfsModelSpeed, MaoryFineSlopesAndMirrors) {
  const System sys = build_system(load_config("maory"));
  const PhaseGrid grid = make_phase_grid(sys, 4);
  ASSERT_EQ(grid.n, 297);
  const FineShackHartmann sh(sys, grid);
  MirrorSurfaces mirrors(sys, grid);
  const int k = mirrors.add_line_of_sight(line_of_sight(sys.wfs[0]));
  const std::vector<double> phase = random_vector(grid.size(), 1);
  const std::vector<double> commands = random_vector(sys.n_actuators, 2);
  std::vector<float> commands_f(commands.begin(), commands.end());
  std::vector<float> lgs(sys.wfs[0].n_slopes);
  const int g_ngs = first_ngs(sys);
  std::vector<float> ngs(sys.wfs[g_ngs].n_slopes);
  std::vector<double> surface(grid.size());

  auto best_ms = [](auto&& f) {
    double best = 1e300;
    for (int r = 0; r < 30; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      f();
      const auto t1 = std::chrono::steady_clock::now();
      best = std::min(best, std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
    return best;
  };
  const double t_lgs = best_ms([&] { sh.slopes(0, phase.data(), lgs.data()); });
  const double t_ngs = best_ms([&] { sh.slopes(g_ngs, phase.data(), ngs.data()); });
  const double t_dm = best_ms([&] { mirrors.phase(k, commands.data(), surface.data()); });
  const double t_dm_f = best_ms([&] { mirrors.phase(k, commands_f.data(), surface.data()); });
  std::printf("MAORY, 297 x 297 grid (best of 30): LGS slopes %.3f ms, NGS slopes %.3f ms, "
              "3-DM surface %.3f ms (float commands %.3f ms)\n", t_lgs, t_ngs, t_dm, t_dm_f);
  EXPECT_LT(t_lgs, 5.0);
  EXPECT_LT(t_ngs, 5.0);
  EXPECT_LT(t_dm, 10.0);
}

}  // namespace
