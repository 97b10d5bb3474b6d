// The science camera of the closed-loop simulator (sim/science.hpp): PSFs and Strehl ratios by
// FFT against cases with known answers (flat and integer-pixel tilted wavefronts, 2 pi wrapping at
// the science wavelength, Parseval), the Marechal approximation for a small random phase, the
// long exposure, concurrent directions, and the cost at MAORY size.
//
// Note (as COMPASS reports it): the SE Strehl is the peak of the PSF wherever it lies, so a pure
// tip-tilt does not lower it (up to the sub-pixel sampling of the peak), while the Marechal
// estimate exp(-sigma^2) counts the tilt's variance. Only the long exposure sees the image motion.
#include "sim/science.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <ctime>
#include <random>
#include <stdexcept>
#include <vector>

#include "core/config.hpp"
#include "core/phase_screen.hpp"
#include "core/system.hpp"

namespace {

using fewha::System;
using fewha::sim::FrameStrehl;
using fewha::sim::PhaseGrid;
using fewha::sim::ScienceCamera;

constexpr double kPi = 3.141592653589793238462643;
constexpr double kLambdaRef = 500e-9;
constexpr double kLambdaK = 2.2e-6;
constexpr double kScale = kLambdaRef / kLambdaK;  // science phase = reference phase * kScale

const System& tiny() {
  static const System sys = fewha::build_system(fewha::load_config("tiny"));
  return sys;
}
const System& elt_half() {
  static const System sys = fewha::build_system(fewha::load_config("elt-half"));
  return sys;
}

// The simulator's grid (sim/wfs_model.hpp).
PhaseGrid grid_for(const System& sys, int samples) {
  return fewha::sim::make_phase_grid(sys, samples);
}

// The test's own pupil mask (annulus at the grid nodes, rim included).
std::vector<unsigned char> pupil_mask(const System& sys, const PhaseGrid& g) {
  std::vector<unsigned char> mask(g.size(), 0);
  const double R = 0.5 * sys.diameter, r_in = R * sys.config.telescope.obstruction_ratio;
  for (int i = 0; i < g.n; ++i)
    for (int j = 0; j < g.n; ++j) {
      const double r = std::hypot(g.origin + j * g.step, g.origin + i * g.step);
      mask[static_cast<std::size_t>(i) * g.n + j] = r <= R * (1 + 1e-9) && r >= r_in * (1 - 1e-9);
    }
  return mask;
}

// Reference phase (rad at 500 nm) that is a tilt of (mx, my) FFT pixels at 2.2 um.
std::vector<double> pixel_tilt(const PhaseGrid& g, int fft_n, int mx, int my) {
  std::vector<double> phase(g.size());
  for (int i = 0; i < g.n; ++i)
    for (int j = 0; j < g.n; ++j)
      phase[static_cast<std::size_t>(i) * g.n + j] = 2 * kPi * (mx * j + my * i) / fft_n / kScale;
  return phase;
}

// Location of the maximum of a PSF as (row, column).
std::pair<int, int> peak_of(const std::vector<float>& psf, int n) {
  const auto it = std::max_element(psf.begin(), psf.end());
  const int q = static_cast<int>(it - psf.begin());
  return {q / n, q % n};
}

// A smooth von Karman phase on the grid, tip, tilt and piston removed by a least-squares plane fit
// over the pupil nodes, scaled to `sigma_k` rad rms at 2.2 um.
std::vector<double> small_random_phase(const System& sys, const PhaseGrid& g, double sigma_k,
                                       std::uint64_t seed) {
  const int n_screen = g.n + (g.n % 2);
  const fewha::PhaseScreen screen =
      fewha::make_von_karman_screen(n_screen, g.step, 0.157, 25.0, seed, false);
  const std::vector<unsigned char> mask = pupil_mask(sys, g);
  std::vector<double> phase(g.size());
  for (int i = 0; i < g.n; ++i)
    for (int j = 0; j < g.n; ++j)
      phase[static_cast<std::size_t>(i) * g.n + j] =
          screen.phase[static_cast<std::size_t>(i) * n_screen + j];
  // Plane fit a + b x + c y over the pupil (normal equations, 3 x 3, Cramer).
  double s[3][3] = {}, t[3] = {};
  for (int i = 0; i < g.n; ++i)
    for (int j = 0; j < g.n; ++j) {
      const std::size_t q = static_cast<std::size_t>(i) * g.n + j;
      if (!mask[q]) continue;
      const double b[3] = {1.0, static_cast<double>(j), static_cast<double>(i)};
      for (int r = 0; r < 3; ++r) {
        t[r] += b[r] * phase[q];
        for (int c = 0; c < 3; ++c) s[r][c] += b[r] * b[c];
      }
    }
  auto det3 = [](const double m[3][3]) {
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
           m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  };
  const double d = det3(s);
  double coef[3];
  for (int c = 0; c < 3; ++c) {
    double m[3][3];
    for (int r = 0; r < 3; ++r)
      for (int cc = 0; cc < 3; ++cc) m[r][cc] = cc == c ? t[r] : s[r][cc];
    coef[c] = det3(m) / d;
  }
  double sum2 = 0;
  std::size_t count = 0;
  for (int i = 0; i < g.n; ++i)
    for (int j = 0; j < g.n; ++j) {
      const std::size_t q = static_cast<std::size_t>(i) * g.n + j;
      phase[q] -= coef[0] + coef[1] * j + coef[2] * i;
      if (mask[q]) sum2 += phase[q] * phase[q], ++count;
    }
  const double factor = sigma_k / (std::sqrt(sum2 / count) * kScale);
  for (double& p : phase) p *= factor;
  return phase;
}

TEST(SimScience, FftSizeIsTheSmallestFftwFriendlySize) {
  const PhaseGrid g = grid_for(tiny(), 4);  // n = 33
  EXPECT_EQ(ScienceCamera(tiny(), g, kLambdaK, kLambdaRef, 1, 2.0).fft_n(), 72);  // >= 66
  EXPECT_EQ(ScienceCamera(tiny(), g, kLambdaK, kLambdaRef, 1, 1.0).fft_n(), 36);  // >= 33
  EXPECT_EQ(ScienceCamera(tiny(), g, kLambdaK, kLambdaRef, 1, 1.5).fft_n(), 50);  // >= 50
  const PhaseGrid h = grid_for(elt_half(), 4);  // n = 149
  EXPECT_EQ(ScienceCamera(elt_half(), h, kLambdaK, kLambdaRef, 1, 2.0).fft_n(), 300);  // >= 298
}

TEST(SimScience, FlatPhaseIsDiffractionLimitedAndCentred) {
  for (const System* sys : {&tiny(), &elt_half()}) {
    const PhaseGrid g = grid_for(*sys, 4);
    ScienceCamera cam(*sys, g, kLambdaK, kLambdaRef, 2, 2.0);
    const std::vector<double> flat(g.size(), 0.7);  // a piston is flat
    for (int f = 0; f < 3; ++f) {
      const FrameStrehl s = cam.add_frame(1, flat.data());
      EXPECT_NEAR(s.strehl, 1.0, 1e-6) << sys->config.name;
      EXPECT_NEAR(s.marechal, 1.0, 1e-12);
      EXPECT_NEAR(s.rms_nm, 0.0, 1e-9);
    }
    EXPECT_EQ(cam.accumulated_frames(1), 3);
    EXPECT_EQ(cam.accumulated_frames(0), 0);
    EXPECT_NEAR(cam.long_exposure_strehl(1), 1.0, 1e-6);
    EXPECT_NEAR(cam.long_exposure_marechal(1), 1.0, 1e-12);
    EXPECT_EQ(cam.long_exposure_strehl(0), 0.0) << "no frame yet";
    const int N = cam.fft_n();
    const std::vector<float> psf = cam.long_exposure_psf(1);
    ASSERT_EQ(psf.size(), static_cast<std::size_t>(N) * N);
    const auto peak = peak_of(psf, N);
    EXPECT_EQ(peak.first, N / 2);
    EXPECT_EQ(peak.second, N / 2);
    EXPECT_NEAR(psf[static_cast<std::size_t>(N / 2) * N + N / 2], 1.0f, 1e-6);
  }
}

// Parseval: sum |FFT|^2 = fft_n^2 sum |field|^2 = fft_n^2 N_p, i.e. sum of the normalised PSF
// = fft_n^2 / N_p, with N_p counted by the test's own mask. Any phase: a random one here.
TEST(SimScience, PsfEnergyFollowsParseval) {
  for (const System* sys : {&tiny(), &elt_half()}) {
    const PhaseGrid g = grid_for(*sys, 4);
    const std::vector<unsigned char> mask = pupil_mask(*sys, g);
    const double n_pupil = std::count(mask.begin(), mask.end(), 1);
    ScienceCamera cam(*sys, g, kLambdaK, kLambdaRef, 1, 2.0);
    std::mt19937_64 rng(7);
    std::normal_distribution<double> normal(0.0, 3.0);
    std::vector<double> phase(g.size());
    for (double& p : phase) p = normal(rng);
    cam.add_frame(0, phase.data());
    const std::vector<float> psf = cam.long_exposure_psf(0);
    double sum = 0;
    for (float v : psf) sum += v;
    const double expected = static_cast<double>(cam.fft_n()) * cam.fft_n() / n_pupil;
    EXPECT_NEAR(sum / expected, 1.0, 1e-5)
        << sys->config.name << ": N_p = " << n_pupil << ", sum " << sum << " vs " << expected;
  }
}

TEST(SimScience, IntegerPixelTiltMovesThePeakButKeepsTheShortExposureStrehl) {
  const System& sys = elt_half();
  const PhaseGrid g = grid_for(sys, 4);
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  const int N = cam.fft_n();
  const std::vector<double> tilt = pixel_tilt(g, N, 3, -2);  // given at 500 nm
  const FrameStrehl s = cam.add_frame(0, tilt.data());
  EXPECT_NEAR(s.strehl, 1.0, 1e-5) << "SE Strehl (PSF peak) is tip-tilt-insensitive";
  const double sigma2 = cam.phase_variance(tilt.data()) * kScale * kScale;
  EXPECT_NEAR(s.marechal, std::exp(-sigma2), 1e-12);
  EXPECT_LT(s.marechal, 0.05) << "Marechal counts the tilt: sigma^2 = " << sigma2 << " rad^2";
  EXPECT_NEAR(s.rms_nm, std::sqrt(cam.phase_variance(tilt.data())) * kLambdaRef / (2 * kPi) * 1e9,
              1e-9);
  // The peak moves by (+3, -2) pixels (x, y) at 2.2 um: the 0.5 / 2.2 scaling is applied.
  const auto peak = peak_of(cam.long_exposure_psf(0), N);
  EXPECT_EQ(peak.first, N / 2 - 2);
  EXPECT_EQ(peak.second, N / 2 + 3);
  // Half a pixel of tilt puts the peak between samples: the sampled peak drops (to the Airy
  // pattern at lambda / (4 D) with padding 2, ~0.8), a sampling limit of any FFT Strehl.
  std::vector<double> half_pixel = pixel_tilt(g, N, 1, 0);
  for (double& p : half_pixel) p *= 0.5;
  const double s_half = cam.add_frame(0, half_pixel.data(), false).strehl;
  EXPECT_GT(s_half, 0.7);
  EXPECT_LT(s_half, 0.9) << "half-pixel tilt: sampled SE Strehl " << s_half;
  std::printf("half-pixel tilt: sampled SE Strehl %.4f\n", s_half);
}

// A phase of 2 pi (2.2 / 0.5) k at 500 nm, k an integer per node, is 2 pi k at 2.2 um: invisible.
TEST(SimScience, PhaseWrapsAtTheScienceWavelength) {
  const System& sys = tiny();
  const PhaseGrid g = grid_for(sys, 4);
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<int> integer(-2, 2);
  std::vector<double> wrapped(g.size()), half_wave(g.size());
  for (std::size_t q = 0; q < g.size(); ++q) {
    const int k = integer(rng);
    wrapped[q] = 2 * kPi * k / kScale;
    half_wave[q] = 0.5 * wrapped[q];  // pi k at 2.2 um: +-1 per node, not flat
  }
  const FrameStrehl s = cam.add_frame(0, wrapped.data());
  EXPECT_NEAR(s.strehl, 1.0, 1e-6);
  EXPECT_LT(s.marechal, 1e-6) << "the variance is not wrapped";
  const FrameStrehl h = cam.add_frame(0, half_wave.data(), false);
  EXPECT_LT(h.strehl, 0.5) << "pi k at 2.2 um scrambles the pupil";
}

// Small smooth phase (sigma 0.3 rad at 2.2 um, tip-tilt removed): the PSF Strehl is the Marechal
// value within 5 %, and at least the on-axis value |mean exp(i phi)|^2 (the peak is a maximum).
TEST(SimScience, SmallRandomPhaseFollowsMarechal) {
  const System& sys = elt_half();
  const PhaseGrid g = grid_for(sys, 4);
  const std::vector<unsigned char> mask = pupil_mask(sys, g);
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const std::vector<double> phase = small_random_phase(sys, g, 0.3, seed);
    const FrameStrehl s = cam.add_frame(0, phase.data(), false);
    EXPECT_NEAR(s.marechal, std::exp(-0.09), 1e-9);
    EXPECT_NEAR(s.strehl / s.marechal, 1.0, 0.05)
        << "seed " << seed << ": PSF Strehl " << s.strehl << ", Marechal " << s.marechal;
    std::complex<double> mean = 0;
    double count = 0;
    for (std::size_t q = 0; q < g.size(); ++q)
      if (mask[q]) mean += std::polar(1.0, phase[q] * kScale), ++count;
    const double on_axis = std::norm(mean / count);
    EXPECT_GE(s.strehl, on_axis * (1 - 1e-5)) << "seed " << seed;
    EXPECT_NEAR(s.strehl, on_axis, 0.01)
        << "seed " << seed << ": peak at the centre after TT removal";
    std::printf("seed %llu: PSF Strehl %.4f, on-axis %.4f, Marechal %.4f\n",
                static_cast<unsigned long long>(seed), s.strehl, on_axis, s.marechal);
  }
}

// Image motion: alternating +-2 pixel tilts keep every SE Strehl at 1 but split the long exposure
// into two peaks of half height.
TEST(SimScience, LongExposureOfAlternatingTiltsIsBelowTheShortExposure) {
  const System& sys = elt_half();
  const PhaseGrid g = grid_for(sys, 4);
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  const int N = cam.fft_n();
  const std::vector<double> left = pixel_tilt(g, N, -2, 0), right = pixel_tilt(g, N, 2, 0);
  double se_min = 1;
  for (int f = 0; f < 6; ++f)
    se_min = std::min(se_min, cam.add_frame(0, (f % 2 ? left : right).data()).strehl);
  const double le = cam.long_exposure_strehl(0);
  EXPECT_GT(se_min, 1 - 1e-5);
  EXPECT_LT(le, se_min - 0.3) << "LE " << le << ", SE " << se_min;
  EXPECT_NEAR(le, 0.5, 0.02) << "two half-height peaks 4 pixels (2 lambda/D) apart";
  const std::vector<float> psf = cam.long_exposure_psf(0);
  EXPECT_NEAR(*std::max_element(psf.begin(), psf.end()), le, 1e-6);
  EXPECT_NEAR(psf[static_cast<std::size_t>(N / 2) * N + N / 2 + 2], le, 1e-6);
  EXPECT_NEAR(psf[static_cast<std::size_t>(N / 2) * N + N / 2 - 2], le, 1e-6);
  EXPECT_NEAR(cam.long_exposure_marechal(0), cam.add_frame(0, left.data(), false).marechal, 1e-12);
}

TEST(SimScience, WarmUpFramesAndResetLeaveTheLongExposure) {
  const System& sys = tiny();
  const PhaseGrid g = grid_for(sys, 4);
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  const std::vector<double> tilt = pixel_tilt(g, cam.fft_n(), 1, 1);
  const std::vector<double> rough = small_random_phase(sys, g, 1.0, 5);
  cam.add_frame(0, rough.data(), false);  // warm-up: not accumulated
  cam.add_frame(0, tilt.data());
  EXPECT_EQ(cam.accumulated_frames(0), 1);
  EXPECT_NEAR(cam.long_exposure_strehl(0), 1.0, 1e-5);
  cam.reset();
  EXPECT_EQ(cam.accumulated_frames(0), 0);
  EXPECT_EQ(cam.long_exposure_strehl(0), 0.0);
  EXPECT_EQ(cam.long_exposure_marechal(0), 0.0);
  const std::vector<float> psf = cam.long_exposure_psf(0);
  EXPECT_EQ(*std::max_element(psf.begin(), psf.end()), 0.0f);
}

// A frame does not depend on the previous one (the zero padding survives the transforms).
TEST(SimScience, FramesAreIndependent) {
  const System& sys = elt_half();
  const PhaseGrid g = grid_for(sys, 4);
  const std::vector<double> a = small_random_phase(sys, g, 2.0, 21);
  const std::vector<double> b = small_random_phase(sys, g, 0.5, 22);
  ScienceCamera used(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  ScienceCamera fresh(sys, g, kLambdaK, kLambdaRef, 1, 2.0);
  used.add_frame(0, a.data(), false);
  EXPECT_EQ(used.add_frame(0, b.data()).strehl, fresh.add_frame(0, b.data()).strehl);
  EXPECT_EQ(used.long_exposure_psf(0), fresh.long_exposure_psf(0));
}

TEST(SimScience, ConcurrentDirectionsMatchSerial) {
  const System& sys = elt_half();
  const PhaseGrid g = grid_for(sys, 4);
  const int directions = 4, frames = 3;
  std::vector<std::vector<double>> phases;
  for (int k = 0; k < directions * frames; ++k)
    phases.push_back(small_random_phase(sys, g, 0.5 + 0.1 * k, 100 + k));
  ScienceCamera serial(sys, g, kLambdaK, kLambdaRef, directions, 2.0);
  ScienceCamera parallel(sys, g, kLambdaK, kLambdaRef, directions, 2.0);
  std::vector<double> se_serial(directions * frames), se_parallel(directions * frames);
  for (int f = 0; f < frames; ++f) {
    for (int k = 0; k < directions; ++k)
      se_serial[f * directions + k] = serial.add_frame(k, phases[f * directions + k].data()).strehl;
#pragma omp parallel for num_threads(2) schedule(dynamic, 1)
    for (int k = 0; k < directions; ++k)
      se_parallel[f * directions + k] =
          parallel.add_frame(k, phases[f * directions + k].data()).strehl;
  }
  EXPECT_EQ(se_serial, se_parallel);
  for (int k = 0; k < directions; ++k) {
    EXPECT_EQ(serial.long_exposure_strehl(k), parallel.long_exposure_strehl(k)) << k;
    EXPECT_EQ(serial.long_exposure_psf(k), parallel.long_exposure_psf(k)) << k;
  }
}

TEST(SimScience, RejectsBadArguments) {
  const System& sys = tiny();
  const PhaseGrid g = grid_for(sys, 2);
  EXPECT_THROW(ScienceCamera(sys, g, kLambdaK, kLambdaRef, 1, 0.99), std::invalid_argument);
  EXPECT_THROW(ScienceCamera(sys, g, 0.0, kLambdaRef, 1, 2.0), std::invalid_argument);
  EXPECT_THROW(ScienceCamera(sys, g, -1e-6, kLambdaRef, 1, 2.0), std::invalid_argument);
  EXPECT_THROW(ScienceCamera(sys, g, kLambdaK, 0.0, 1, 2.0), std::invalid_argument);
  EXPECT_THROW(ScienceCamera(sys, g, kLambdaK, kLambdaRef, 0, 2.0), std::invalid_argument);
  EXPECT_THROW(ScienceCamera(sys, g, std::nan(""), kLambdaRef, 1, 2.0), std::invalid_argument);
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 2, 2.0);
  const std::vector<double> flat(g.size(), 0.0);
  EXPECT_THROW(cam.add_frame(2, flat.data()), std::invalid_argument);
  EXPECT_THROW(cam.add_frame(-1, flat.data()), std::invalid_argument);
  EXPECT_THROW(cam.long_exposure_strehl(2), std::invalid_argument);
  EXPECT_THROW(cam.long_exposure_psf(-1), std::invalid_argument);
  EXPECT_THROW(cam.accumulated_frames(5), std::invalid_argument);
  EXPECT_THROW(cam.long_exposure_marechal(2), std::invalid_argument);
}

// Cost at MAORY size (grid 297, padding 2 -> fft_n 600), single thread; a loose bound only (the
// machine is shared), the median is printed for the record.
TEST(SimScience, MaoryFrameCost) {
  System sys;  // the camera reads only the diameter and the obstruction
  sys.config = fewha::load_config("maory");
  sys.diameter = sys.config.telescope.diameter;
  sys.n_sub = sys.config.telescope.n_sub;
  sys.subap_size = sys.diameter / sys.n_sub;
  const PhaseGrid g = grid_for(sys, sys.config.sim.samples_per_subap);
  ASSERT_EQ(g.n, 297);
  const auto t0 = std::chrono::steady_clock::now();
  ScienceCamera cam(sys, g, kLambdaK, kLambdaRef, 4, sys.config.sim.psf_padding);
  const double setup_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(cam.fft_n(), 600);
  std::mt19937_64 rng(1);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> phase(g.size());
  for (double& p : phase) p = normal(rng);
  // Thread CPU time as well as wall time: the 2 shared cores are often oversubscribed.
  auto cpu_ms = [] {
    timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
  };
  std::vector<double> with_le, without_le, cpu_with_le, cpu_without_le;
  for (int r = 0; r < 21; ++r) {
    const auto a = std::chrono::steady_clock::now();
    const double ca = cpu_ms();
    cam.add_frame(r % 4, phase.data(), true);
    const auto b = std::chrono::steady_clock::now();
    const double cb = cpu_ms();
    cam.add_frame(r % 4, phase.data(), false);
    const auto c = std::chrono::steady_clock::now();
    const double cc = cpu_ms();
    with_le.push_back(std::chrono::duration<double, std::milli>(b - a).count());
    without_le.push_back(std::chrono::duration<double, std::milli>(c - b).count());
    cpu_with_le.push_back(cb - ca);
    cpu_without_le.push_back(cc - cb);
  }
  for (auto* v : {&with_le, &without_le, &cpu_with_le, &cpu_without_le})
    std::sort(v->begin(), v->end());
  std::printf("MAORY science frame (fft_n 600), median of 21: with LE %.2f ms wall / %.2f ms CPU, "
              "without LE %.2f ms wall / %.2f ms CPU; camera of 4 directions built in %.1f ms\n",
              with_le[10], cpu_with_le[10], without_le[10], cpu_without_le[10], setup_ms);
  EXPECT_LT(cpu_with_le[10], 30.0) << "median add_frame CPU time at MAORY size, ms";
}

}  // namespace
