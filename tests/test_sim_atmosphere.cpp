// The simulated atmosphere (sim/atmosphere.hpp): profile and compression, the structure function
// of the screens against von Karman theory, line-of-sight geometry (angle shift, LGS cone, ground
// layer, frozen flow, range checks), determinism, and the cost of the MAORY atmosphere.
#include "sim/atmosphere.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numeric>
#include <vector>

#include "core/config.hpp"

namespace fewha::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kArcsec = kPi / 180.0 / 3600.0;
constexpr double kStar = std::numeric_limits<double>::infinity();

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// ----- profile -----

TEST(SimProfile, Eso35IsNormalised) {
  Config cfg;
  const auto p = turbulence_profile(cfg.atmosphere);
  ASSERT_EQ(p.size(), 35u);
  double sum = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    sum += p[i].cn2_fraction;
    EXPECT_EQ(p[i].altitude, cfg.atmosphere.altitudes[i]);
    EXPECT_EQ(p[i].wind_speed, cfg.atmosphere.wind_speeds[i]);
  }
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_NEAR(p[0].cn2_fraction, 0.242, 1e-3);  // the percentages sum to 100 within rounding
}

TEST(SimProfile, InvalidListsNameTheKey) {
  auto message = [](const AtmosphereConfig& a) {
    try {
      turbulence_profile(a);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  AtmosphereConfig a;
  a.wind_speeds.pop_back();
  EXPECT_NE(message(a).find("atmosphere.wind_speeds"), std::string::npos) << message(a);
  a = AtmosphereConfig();
  a.cn2_percent.push_back(1.0);
  EXPECT_NE(message(a).find("atmosphere.cn2_percent"), std::string::npos) << message(a);
  a = AtmosphereConfig();
  a.altitudes[3] = -1;
  EXPECT_NE(message(a).find("atmosphere.altitudes[3]"), std::string::npos) << message(a);
  a = AtmosphereConfig();
  a.cn2_percent[2] = std::nan("");
  EXPECT_NE(message(a).find("atmosphere.cn2_percent[2]"), std::string::npos) << message(a);
  a = AtmosphereConfig();
  std::fill(a.cn2_percent.begin(), a.cn2_percent.end(), 0.0);
  EXPECT_NE(message(a).find("atmosphere.cn2_percent"), std::string::npos) << message(a);
  a = AtmosphereConfig();
  a.altitudes.clear();
  EXPECT_NE(message(a).find("atmosphere.altitudes"), std::string::npos) << message(a);
}

// Recovers the bins of a compression from the cumulative fractions (bins are consecutive layers
// in altitude order) and checks each bin's fraction, altitude and wind against their definitions.
void check_compression(const std::vector<ProfileLayer>& full, int k) {
  const auto c = compress_profile(full, k);
  ASSERT_EQ(c.size(), static_cast<std::size_t>(k));
  std::size_t begin = 0;
  double total = 0;
  for (int b = 0; b < k; ++b) {
    // Extend the bin while the source prefix is below the compressed prefix.
    double sum = 0, wh = 0, wv = 0;
    std::size_t end = begin;
    while (end < full.size() && sum < c[b].cn2_fraction - 1e-12) {
      sum += full[end].cn2_fraction;
      wh += full[end].cn2_fraction * std::pow(full[end].altitude, 5.0 / 3.0);
      wv += full[end].cn2_fraction * std::pow(full[end].wind_speed, 5.0 / 3.0);
      ++end;
    }
    ASSERT_GT(end, begin) << "bin " << b << " of " << k << " is empty";
    EXPECT_NEAR(sum, c[b].cn2_fraction, 1e-12) << "bin " << b << " is not a run of layers";
    EXPECT_GE(c[b].altitude, full[begin].altitude) << "bin " << b;
    EXPECT_LE(c[b].altitude, full[end - 1].altitude) << "bin " << b;
    EXPECT_NEAR(c[b].altitude, std::pow(wh / sum, 0.6), 1e-9 * (1 + c[b].altitude)) << "bin " << b;
    EXPECT_NEAR(c[b].wind_speed, std::pow(wv / sum, 0.6), 1e-12 * (1 + c[b].wind_speed));
    if (b > 0) {
      EXPECT_GT(c[b].altitude, c[b - 1].altitude) << "altitudes not increasing";
    }
    total += c[b].cn2_fraction;
    begin = end;
  }
  EXPECT_EQ(begin, full.size()) << "the bins do not cover all layers";
  EXPECT_NEAR(total, 1.0, 1e-12);
}

TEST(SimProfile, CompressionKeepsCn2AndBinRanges) {
  const auto full = turbulence_profile(AtmosphereConfig());
  for (int k : {1, 2, 3, 5, 10, 20, 34}) {
    SCOPED_TRACE("k = " + std::to_string(k));
    check_compression(full, k);
  }
  const auto ten = compress_profile(full, 10);
  // About equal Cn2: the 24.2 % ground layer is a bin of its own, no bin above 24.2 %.
  EXPECT_NEAR(ten[0].cn2_fraction, full[0].cn2_fraction, 1e-15);
  for (const auto& l : ten) EXPECT_LE(l.cn2_fraction, 0.2421);
  for (const auto& l : ten)
    std::printf("compressed-10: h %8.1f m  %.4f  v %5.2f m/s\n", l.altitude, l.cn2_fraction,
                l.wind_speed);
  const auto same = compress_profile(full, 35);
  ASSERT_EQ(same.size(), full.size());
  for (std::size_t i = 0; i < full.size(); ++i) {
    EXPECT_EQ(same[i].altitude, full[i].altitude);
    EXPECT_EQ(same[i].cn2_fraction, full[i].cn2_fraction);
    EXPECT_EQ(same[i].wind_speed, full[i].wind_speed);
  }
  EXPECT_THROW(compress_profile(full, 0), std::invalid_argument);
  EXPECT_THROW(compress_profile(full, 36), std::invalid_argument);
}

TEST(SimProfile, SimulationProfileNames) {
  Config cfg;
  std::string name;
  EXPECT_EQ(simulation_profile(cfg, &name).size(), 35u);
  EXPECT_EQ(name, "eso35");
  cfg.sim.profile_layers = 10;
  EXPECT_EQ(simulation_profile(cfg, &name).size(), 10u);
  EXPECT_EQ(name, "eso35-compressed-10");
  cfg.atmosphere.altitudes = {0, 8000};
  cfg.atmosphere.cn2_percent = {70, 30};
  cfg.atmosphere.wind_speeds = {5, 20};
  cfg.sim.profile_layers = 1;
  const auto one = simulation_profile(cfg, &name);
  EXPECT_EQ(name, "profile2-compressed-1");
  ASSERT_EQ(one.size(), 1u);
  EXPECT_NEAR(one[0].altitude, std::pow(0.3 * std::pow(8000.0, 5.0 / 3.0), 0.6), 1e-9);
  cfg.sim.profile_layers = 3;
  EXPECT_THROW(simulation_profile(cfg, &name), ConfigError);
}

// ----- structure function -----

// The closed form for the 0.023 r0^(-5/3) (k^2 + L0^-2)^(-11/6) spectrum, D = 2 (B(0) - B(r)):
// B(r) = 0.023 r0^(-5/3) 2 pi (b / 2a)^(5/6) K_5/6(a b) / Gamma(11/6), b = 2 pi r, a = 1 / L0
// (Gradshteyn & Ryzhik 6.565.4), B(0) = 0.023 r0^(-5/3) 2 pi (3/5) L0^(5/3).
double closed_form_structure_function(double r, double r0, double L0) {
  const double c = 0.023 * std::pow(r0, -5.0 / 3.0) * 2 * kPi;
  const double a = 1 / L0, b = 2 * kPi * r;
  const double B0 = c * 0.6 * std::pow(L0, 5.0 / 3.0);
  const double Br = c * std::pow(b / (2 * a), 5.0 / 6.0) * std::cyl_bessel_k(5.0 / 6.0, a * b) /
                    std::tgamma(11.0 / 6.0);
  return 2 * (B0 - Br);
}

TEST(SimStructureFunction, KolmogorovLimitAndClosedForm) {
  const double r0 = 0.157;
  // Kolmogorov: D = K (r / r0)^(5/3) for r << L0, with K = 6.88 in the literature; the 0.023 of
  // the spectrum gives K = 2 0.023 2 pi Gamma(1/6) pi^(5/3) / (Gamma(11/6) 5/3) = 6.915 (6.88
  // belongs to 0.0229). The von Karman deficit is 1.485 (r / L0)^(1/3) to first order: 0.15 % at
  // L0 = 1e8 m, 3.2 % at L0 = 1e4 m (r = 0.1 m).
  const double exact_k = 2 * 0.023 * 2 * kPi * std::tgamma(1.0 / 6) * std::pow(kPi, 5.0 / 3) /
                         (std::tgamma(11.0 / 6) * 5.0 / 3);
  const double kolmogorov = exact_k * std::pow(0.1 / r0, 5.0 / 3.0);
  const double literature = 6.88 * std::pow(0.1 / r0, 5.0 / 3.0);
  const double far = von_karman_structure_function(0.1, r0, 1e8);
  EXPECT_NEAR(far / literature, 1.0, 0.01) << "D(0.1 m, L0 = 1e8 m) = " << far
                                           << " rad^2, 6.88 (r / r0)^(5/3) = " << literature;
  EXPECT_NEAR(far / kolmogorov, 1.0, 0.002) << "D(0.1 m, L0 = 1e8 m) = " << far
                                            << " rad^2, " << exact_k << " (r / r0)^(5/3) = "
                                            << kolmogorov;
  const double near = von_karman_structure_function(0.1, r0, 1e4);
  const double first_order = kolmogorov * (1 - 1.485 * std::cbrt(0.1 / 1e4));
  EXPECT_NEAR(near / first_order, 1.0, 0.001)
      << "D(0.1 m, L0 = 1e4 m) = " << near << " rad^2, Kolmogorov with the first L0 term "
      << first_order << ", Kolmogorov alone " << kolmogorov;
  double worst = 0;
  for (double L0 : {1.0, 25.0, 100.0}) {
    for (double r : {1e-3, 0.01, 0.1, 0.25, 1.0, 8.0, 37.0, 200.0}) {
      const double q = von_karman_structure_function(r, r0, L0);
      const double exact = closed_form_structure_function(r, r0, L0);
      worst = std::max(worst, std::abs(q / exact - 1));
      EXPECT_NEAR(q / exact, 1.0, 1e-6) << "r = " << r << " L0 = " << L0 << ": quadrature " << q
                                        << ", closed form " << exact;
    }
  }
  std::printf("quadrature vs closed form: largest relative difference %.2g; D(0.1 m) / "
              "Kolmogorov %.5f (L0 1e8 m), %.5f (L0 1e4 m)\n",
              worst, far / kolmogorov, near / kolmogorov);
  EXPECT_EQ(von_karman_structure_function(0.0, r0, 25.0), 0.0);
  EXPECT_THROW(von_karman_structure_function(1.0, -1.0, 25.0), std::invalid_argument);
}

// Mean of (phi(x + s) - phi(x))^2 over all pairs of nodes s apart along x and along y.
double measured_structure_function(const PhaseScreen& s, int shift) {
  double sum = 0;
  long count = 0;
  const int n = s.n;
  for (int i = 0; i < n; ++i) {
    const double* row = &s.phase[static_cast<std::size_t>(i) * n];
    for (int j = 0; j + shift < n; ++j) {
      const double d = row[j + shift] - row[j];
      sum += d * d;
    }
    count += n - shift;
  }
  for (int i = 0; i + shift < n; ++i) {
    const double* a = &s.phase[static_cast<std::size_t>(i) * n];
    const double* b = &s.phase[static_cast<std::size_t>(i + shift) * n];
    for (int j = 0; j < n; ++j) {
      const double d = b[j] - a[j];
      sum += d * d;
    }
    count += n;
  }
  return sum / static_cast<double>(count);
}

// Mean D over the layers of atmospheres of equal ground layers, one per seed.
std::vector<double> mean_structure_function(int layers, double D, bool subharmonics,
                                            const std::vector<int>& shifts, int* screens,
                                            int* screen_n) {
  const std::vector<ProfileLayer> profile(layers, ProfileLayer{0.0, 1.0 / layers, 0.0});
  const AtmosphereGeometry geometry{D, 0.0, 0.0, 0.125};
  std::vector<double> measured(shifts.size(), 0.0);
  *screens = 0;
  for (std::uint64_t seed : {11u, 12u, 13u, 14u}) {
    const Atmosphere atm(profile, 0.157, 25.0, geometry, seed, subharmonics);
    for (std::size_t l = 0; l < atm.n_layers(); ++l) {
      *screen_n = atm.layer(l).screen().n;
      for (std::size_t k = 0; k < shifts.size(); ++k)
        measured[k] += measured_structure_function(atm.layer(l).screen(), shifts[k]);
      ++*screens;
    }
  }
  for (double& m : measured) m /= *screens;
  return measured;
}

TEST(SimStructureFunction, ScreensFollowVonKarman) {
  // Four ground layers of a quarter of the Cn2 each (two screen pairs per atmosphere, each screen
  // with r0_l = r0 0.25^(-3/5)), 4 seeds: 16 screens of 512 x 512 nodes, 0.125 m (64 m).
  const double r0_layer = 0.157 * std::pow(0.25, -0.6), L0 = 25.0;
  const std::vector<int> shifts = {2, 4, 8, 16, 32, 64};  // 0.25 .. 8 m
  int screens = 0, n = 0;
  const auto measured = mean_structure_function(4, 60.0, true, shifts, &screens, &n);
  ASSERT_EQ(n, 512);
  for (std::size_t k = 0; k < shifts.size(); ++k) {
    const double r = shifts[k] * 0.125;
    const double theory = von_karman_structure_function(r, r0_layer, L0);
    std::printf("512^2 screens: D(%.3g m) = %.4g rad^2, von Karman %.4g, ratio %.3f\n", r,
                measured[k], theory, measured[k] / theory);
    EXPECT_NEAR(measured[k] / theory, 1.0, 0.15)
        << "D(" << r << " m) measured over " << screens << " screens " << measured[k]
        << " rad^2, von Karman " << theory << " (r0_l " << r0_layer << " m, L0 " << L0
        << " m); tolerance 15 %";
  }
}

TEST(SimStructureFunction, SubharmonicsRestoreLargeScalesOfSmallScreens) {
  // A 16 m screen (128 nodes) misses the power below 1/16 m^-1 that a 25 m outer scale still
  // has; the subharmonics put it back. 16 layers x 4 seeds = 64 screens per case.
  const double r0_layer = 0.157 * std::pow(1.0 / 16, -0.6);
  const std::vector<int> shifts = {8, 32, 64};  // 1, 4, 8 m
  int screens = 0, n = 0;
  const auto with = mean_structure_function(16, 15.0, true, shifts, &screens, &n);
  const auto without = mean_structure_function(16, 15.0, false, shifts, &screens, &n);
  ASSERT_EQ(n, 128);
  for (std::size_t k = 0; k < shifts.size(); ++k) {
    const double r = shifts[k] * 0.125;
    const double theory = von_karman_structure_function(r, r0_layer, 25.0);
    std::printf("128^2 screens: D(%.3g m) / von Karman: %.3f with subharmonics, %.3f without\n",
                r, with[k] / theory, without[k] / theory);
    if (r >= 8) {  // at 4 m the two differ by less than the scatter of 64 screens
      EXPECT_LT(std::abs(with[k] / theory - 1), std::abs(without[k] / theory - 1))
          << "at " << r << " m: with " << with[k] / theory << ", without "
          << without[k] / theory;
      EXPECT_NEAR(with[k] / theory, 1.0, 0.2) << "at " << r << " m, tolerance 20 %";
    }
  }
}

// ----- line-of-sight geometry -----

std::vector<ProfileLayer> three_layers() {
  return {{0.0, 0.5, 10.0}, {5000.0, 0.3, 15.0}, {12000.0, 0.2, 20.0}};
}
constexpr double kRadius = 30 * kArcsec;
const AtmosphereGeometry kGeometry{8.0, kRadius, 0.5, 0.125};
constexpr int kN = 65;  // the 8 m pupil at 0.125 m
constexpr double kOrigin = -4.0, kStep = 0.125;

std::vector<double> grid_sample(const Atmosphere& atm, int layer, double t, double tx, double ty,
                                double height, int n = kN, double origin = kOrigin,
                                double step = kStep) {
  std::vector<double> out(static_cast<std::size_t>(n) * n, -999.0);
  if (layer < 0) {
    atm.sample(t, tx, ty, height, n, origin, step, out.data());
  } else {
    atm.sample_layer(layer, t, tx, ty, height, n, origin, step, out.data());
  }
  return out;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return std::sqrt(s / v.size());
}

TEST(SimAtmosphereGeometry, ScreensAreLargeEnoughAndFftFriendly) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  std::size_t bytes = 0;
  for (std::size_t l = 0; l < atm.n_layers(); ++l) {
    const auto& f = atm.layer(l);
    const int n = f.screen().n;
    int odd = n;
    while (odd % 2 == 0) odd /= 2;
    EXPECT_TRUE(odd == 1 || odd == 3) << "layer " << l << ": n = " << n;
    const double h = atm.profile_layer(l).altitude, v = atm.profile_layer(l).wind_speed;
    EXPECT_NEAR(std::hypot(f.vx(), f.vy()), v, 1e-12);
    // Each axis sweeps D + 2 R h + |v_axis| T; the screen is square.
    const double needed =
        8.0 + 2 * kRadius * h + std::max(std::abs(f.vx()), std::abs(f.vy())) * kGeometry.duration;
    EXPECT_GE((n - 1) * 0.125, needed) << "layer " << l << ": n = " << n;
    const int previous = odd == 1 ? 3 * n / 4 : 2 * n / 3;  // the next smaller 2^k or 3 x 2^k
    EXPECT_LT((previous - 1) * 0.125, needed + 4 * 0.125)
        << "layer " << l << ": n = " << n << " is larger than it needs (" << needed << " m)";
    bytes += static_cast<std::size_t>(n) * n * sizeof(double);
  }
  EXPECT_EQ(atm.bytes(), bytes);
}

TEST(SimAtmosphereGeometry, AngleShiftsTheLayer) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  const double t = 0.2;
  for (int l : {1, 2}) {
    const double h = atm.profile_layer(l).altitude;
    // theta h = (p, q) grid steps: the direction's grid is the on-axis grid moved by (q, p).
    const int p = 3, q = -2;
    const double tx = p * kStep / h, ty = q * kStep / h;
    ASSERT_LE(std::hypot(tx, ty), kRadius);
    const auto off = grid_sample(atm, l, t, tx, ty, kStar);
    const int pad = 4, big = kN + 2 * pad;
    const auto on = grid_sample(atm, l, t, 0, 0, kStar, big, kOrigin - pad * kStep);
    const double scale = rms(on);
    double worst = 0;
    for (int i = 0; i < kN; ++i)
      for (int j = 0; j < kN; ++j)
        worst = std::max(worst, std::abs(off[i * kN + j] - on[(i + pad + q) * big + j + pad + p]));
    EXPECT_LT(worst, 1e-9 * scale) << "layer " << l << ": largest difference " << worst
                                   << " rad, phase rms " << scale;
  }
}

TEST(SimAtmosphereGeometry, LgsConeScalesTheFootprint) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  const double H = 90000.0, tx = 10 * kArcsec, ty = -20 * kArcsec, t = 0.3;
  for (int l : {1, 2}) {
    const double cone = 1 - atm.profile_layer(l).altitude / H;
    const auto lgs = grid_sample(atm, l, t, tx, ty, H);
    const auto star = grid_sample(atm, l, t, tx, ty, kStar, kN, kOrigin * cone, kStep * cone);
    double worst = 0;
    for (std::size_t k = 0; k < lgs.size(); ++k) worst = std::max(worst, std::abs(lgs[k] - star[k]));
    EXPECT_LT(worst, 1e-9 * rms(star)) << "layer " << l << ": cone " << cone << ", difference "
                                       << worst;
    // And the cone matters: the unscaled star footprint differs.
    const auto unscaled = grid_sample(atm, l, t, tx, ty, kStar);
    double diff = 0;
    for (std::size_t k = 0; k < lgs.size(); ++k) diff = std::max(diff, std::abs(lgs[k] - unscaled[k]));
    EXPECT_GT(diff, 1e-3 * rms(star));
  }
}

TEST(SimAtmosphereGeometry, GroundLayerIsTheSameInEveryDirection) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  const auto a = grid_sample(atm, 0, 0.1, 0, 0, kStar);
  const auto b = grid_sample(atm, 0, 0.1, kRadius, 0, 90000.0);
  const auto c = grid_sample(atm, 0, 0.1, -0.6 * kRadius, 0.8 * kRadius, kStar);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(a.data(), c.data(), a.size() * sizeof(double)), 0);
  EXPECT_GT(rms(a), 1.0);  // not trivially zero
}

TEST(SimAtmosphereGeometry, FrozenFlowMovesWithTheWind) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  for (int l : {1, 2}) {
    const auto& f = atm.layer(l);
    const double h = atm.profile_layer(l).altitude, t = kGeometry.duration;
    const double tx = 5 * kArcsec, ty = -5 * kArcsec;
    // Looking v t / h further downwind at t sees at t = 0's place: x + theta h + v t - v t.
    const auto later = grid_sample(atm, l, t, tx + f.vx() * t / h, ty + f.vy() * t / h, kStar);
    const auto before = grid_sample(atm, l, 0.0, tx, ty, kStar);
    double worst = 0;
    for (std::size_t k = 0; k < later.size(); ++k)
      worst = std::max(worst, std::abs(later[k] - before[k]));
    EXPECT_LT(worst, 1e-9 * rms(before)) << "layer " << l << ": difference " << worst;
    // The same direction at t does see a different phase (the layer has moved v t = 7.5 m or
    // 10 m).
    const auto moved = grid_sample(atm, l, t, tx, ty, kStar);
    double diff = 0;
    for (std::size_t k = 0; k < later.size(); ++k) diff = std::max(diff, std::abs(moved[k] - before[k]));
    EXPECT_GT(diff, 0.1 * rms(before));
  }
}

TEST(SimAtmosphereGeometry, InRangeOverTheDurationOutOfRangeThrows) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  // Every direction within the field radius, at both ends of the duration, stars and LGS.
  for (double t : {0.0, 0.25, kGeometry.duration})
    for (int k = 0; k < 16; ++k) {
      const double phi = 2 * kPi * k / 16;
      for (double height : {kStar, 90000.0})
        EXPECT_NO_THROW(grid_sample(atm, -1, t, kRadius * std::cos(phi), kRadius * std::sin(phi),
                                    height))
            << "t " << t << " azimuth " << phi;
    }
  EXPECT_THROW(grid_sample(atm, -1, kGeometry.duration + 100.0, 0, 0, kStar), std::out_of_range);
  EXPECT_THROW(grid_sample(atm, -1, -100.0, 0, 0, kStar), std::out_of_range);
  EXPECT_THROW(grid_sample(atm, 2, 0.0, 20 * kRadius, 0, kStar), std::out_of_range);
  EXPECT_THROW(grid_sample(atm, 2, 0.0, 0, -20 * kRadius, kStar), std::out_of_range);
  // A grid much larger than the pupil leaves the ground screen too.
  EXPECT_THROW(grid_sample(atm, 0, 0.0, 0, 0, kStar, 400, -25.0, 0.125), std::out_of_range);
  EXPECT_THROW(grid_sample(atm, 3, 0.0, 0, 0, kStar), std::out_of_range);  // no layer 3
  EXPECT_THROW(grid_sample(atm, 2, 0.0, 0, 0, 10000.0), std::invalid_argument);  // LGS below h
}

TEST(SimAtmosphereGeometry, SampleIsTheSumOfTheLayers) {
  const Atmosphere atm(three_layers(), 0.157, 25.0, kGeometry, 7);
  const double t = 0.37, tx = 12 * kArcsec, ty = 7 * kArcsec;
  const auto total = grid_sample(atm, -1, t, tx, ty, 90000.0);
  std::vector<double> sum(total.size(), 0.0);
  for (int l = 0; l < 3; ++l) {
    const auto part = grid_sample(atm, l, t, tx, ty, 90000.0);
    for (std::size_t k = 0; k < sum.size(); ++k) sum[k] += part[k];
  }
  double worst = 0;
  for (std::size_t k = 0; k < sum.size(); ++k) worst = std::max(worst, std::abs(sum[k] - total[k]));
  EXPECT_LT(worst, 1e-12 * rms(total)) << worst;
}

TEST(SimAtmosphereGeometry, SameSeedSamePhaseBitForBit) {
  // Also independent of the thread count that draws the screens.
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const Atmosphere a(three_layers(), 0.157, 25.0, kGeometry, 99);
  omp_set_num_threads(2);
  const Atmosphere b(three_layers(), 0.157, 25.0, kGeometry, 99);
  omp_set_num_threads(threads);
  const Atmosphere c(three_layers(), 0.157, 25.0, kGeometry, 100);
  const auto pa = grid_sample(a, -1, 0.4, 10 * kArcsec, 3 * kArcsec, 90000.0);
  const auto pb = grid_sample(b, -1, 0.4, 10 * kArcsec, 3 * kArcsec, 90000.0);
  const auto pc = grid_sample(c, -1, 0.4, 10 * kArcsec, 3 * kArcsec, 90000.0);
  EXPECT_EQ(std::memcmp(pa.data(), pb.data(), pa.size() * sizeof(double)), 0);
  double diff = 0;
  for (std::size_t k = 0; k < pa.size(); ++k) diff = std::max(diff, std::abs(pa[k] - pc[k]));
  EXPECT_GT(diff, 0.5 * rms(pa)) << "seeds 99 and 100 give nearly the same phase";
  for (std::size_t l = 0; l < 3; ++l) {
    EXPECT_EQ(a.layer(l).vx(), b.layer(l).vx());
    EXPECT_NE(a.layer(l).vx(), c.layer(l).vx());
  }
}

// ----- cost of the MAORY atmosphere -----

TEST(SimAtmosphereCost, MaoryBuildAndSample) {
  const Config cfg = load_config("maory");
  std::string name;
  const auto profile = simulation_profile(cfg, &name);
  const AtmosphereGeometry geometry{37.0, 60 * kArcsec, 1.0, 0.125};
  auto t0 = std::chrono::steady_clock::now();
  const Atmosphere atm(profile, cfg.atmosphere.r0, cfg.atmosphere.L0, geometry,
                       cfg.atmosphere.seed, cfg.sim.subharmonics);
  const double build = seconds_since(t0);
  const int n = 297;  // 74 subapertures x 4 + 1
  std::vector<double> out(static_cast<std::size_t>(n) * n);
  // One warm-up, then the best of 10 (the machine is shared).
  atm.sample(0.5, 45 * kArcsec, 0, 90000.0, n, -18.5, 0.125, out.data());
  double best = 1e9;
  for (int rep = 0; rep < 10; ++rep) {
    t0 = std::chrono::steady_clock::now();
    atm.sample(0.5, 45 * kArcsec, 0, 90000.0, n, -18.5, 0.125, out.data());
    best = std::min(best, seconds_since(t0));
  }
  std::printf("MAORY atmosphere (%s, %zu layers): build %.2f s, %.1f MB of screens; sample of "
              "%d x %d through all layers %.2f ms (%.2f ns per point and layer)\n",
              name.c_str(), atm.n_layers(), build, atm.bytes() / 1e6, n, n, best * 1e3,
              best * 1e9 / (double(n) * n * atm.n_layers()));
  for (std::size_t l = 0; l < atm.n_layers(); l += 5)
    std::printf("  layer %zu at %.0f m: %d x %d nodes\n", l, atm.profile_layer(l).altitude,
                atm.layer(l).screen().n, atm.layer(l).screen().n);
  EXPECT_EQ(atm.n_layers(), 35u);
  EXPECT_GT(rms(out), 1.0);
  // Every direction of the 60 arcsec field at both ends of the second.
  for (double t : {0.0, 1.0})
    for (int k = 0; k < 8; ++k) {
      const double phi = 2 * kPi * k / 8;
      EXPECT_NO_THROW(atm.sample(t, 60 * kArcsec * std::cos(phi), 60 * kArcsec * std::sin(phi),
                                 kStar, n, -18.5, 0.125, out.data()));
    }
}

}  // namespace
}  // namespace fewha::sim
