// The simulator's sensors, mirrors and noise on its fine phase grid (see sim/wfs_model.hpp;
// docs/mathematics.md, Grids to Noise C_eta).
#include "sim/wfs_model.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/shack_hartmann.hpp"

namespace fewha::sim {

namespace {

constexpr double kPi = 3.141592653589793238462643;

// Cone scale 1 - h/H of a line of sight at altitude h (1 for a star at infinity),
// docs/mathematics.md, Geometric propagation P.
double cone_scale(double altitude, double height) {
  return std::isinf(height) ? 1.0 : 1.0 - altitude / height;
}

}  // namespace

PhaseGrid make_phase_grid(const System& sys, int samples_per_subap) {
  if (samples_per_subap < 1)
    throw std::invalid_argument("make_phase_grid: samples_per_subap = " +
                                std::to_string(samples_per_subap) + ", must be >= 1");
  PhaseGrid g;
  g.samples = samples_per_subap;
  g.n = sys.n_sub * samples_per_subap + 1;
  g.step = sys.subap_size / samples_per_subap;
  g.origin = -0.5 * sys.diameter;
  return g;
}

LineOfSight line_of_sight(const WavefrontSensor& w) {
  LineOfSight los;
  los.theta_x = w.theta_x;
  los.theta_y = w.theta_y;
  los.height = w.is_lgs() ? w.height : kInfiniteHeight;
  return los;
}

// ---------------------------------------------------------------------------------------------
// FineShackHartmann

FineShackHartmann::FineShackHartmann(const System& sys, const PhaseGrid& grid)
    : sys_(sys), grid_(grid) {
  if (grid.samples < 1 || grid.n != sys.n_sub * grid.samples + 1)
    throw std::invalid_argument("FineShackHartmann: the grid is not make_phase_grid's for this system");
}

namespace {

// Fine slopes of every active subaperture of `sh`, [x (n_active); y (n_active)]: the phase
// difference across the subaperture averaged along its edge by the trapezoidal rule over the
// samples + 1 grid nodes (weights 1/2, 1, ..., 1, 1/2, over samples). With samples = 1 this is the
// corner difference of docs/mathematics.md, Shack-Hartmann Gamma.
template <class T>
void mean_gradient_slopes(const kernels::ShackHartmannPlan& sh, const PhaseGrid& grid,
                          const double* phase, T* out) {
  const int s = grid.samples, n = grid.n, n_active = sh.n_active();
  for (int a = 0; a < n_active; ++a) {
    const int i = sh.active[a] / sh.n_sub, j = sh.active[a] % sh.n_sub;
    const double* top = phase + static_cast<std::size_t>(i) * s * n + static_cast<std::size_t>(j) * s;
    double sx, sy;
    subaperture_mean_gradient(top, n, s, sx, sy);
    out[a] = static_cast<T>(sx);
    out[n_active + a] = static_cast<T>(sy);
  }
}

template <class T>
void wfs_slopes(const System& sys, const PhaseGrid& grid, int g, const double* phase, T* out) {
  if (g < 0 || g >= static_cast<int>(sys.wfs.size()))
    throw std::out_of_range("FineShackHartmann::slopes: no WFS " + std::to_string(g));
  const WavefrontSensor& w = sys.wfs[g];
  if (w.is_lgs()) {
    mean_gradient_slopes(sys.sh, grid, phase, out);
    return;
  }
  // NGS: the mean of the fine slopes of the active fine subapertures of each big one (2.3).
  std::vector<double> fine(2 * static_cast<std::size_t>(sys.sh.n_active()));
  std::vector<double> coarse(static_cast<std::size_t>(w.n_slopes));
  mean_gradient_slopes(sys.sh, grid, phase, fine.data());
  kernels::ngs_bin(sys.ngs_binning, fine.data(), coarse.data());
  for (int k = 0; k < w.n_slopes; ++k) out[k] = static_cast<T>(coarse[k]);
}

}  // namespace

void FineShackHartmann::slopes(int g, const double* phase, float* out) const {
  wfs_slopes(sys_, grid_, g, phase, out);
}

void FineShackHartmann::slopes(int g, const double* phase, double* out) const {
  wfs_slopes(sys_, grid_, g, phase, out);
}

// ---------------------------------------------------------------------------------------------
// MirrorSurfaces

MirrorSurfaces::MirrorSurfaces(const System& sys, const PhaseGrid& grid) : sys_(sys), grid_(grid) {}

int MirrorSurfaces::add_line_of_sight(const LineOfSight& los) {
  std::vector<kernels::BilinearPlan> per_dm;
  for (std::size_t m = 0; m < sys_.dms.size(); ++m) {
    const DmGrid& dm = sys_.dms[m];
    const double scale = cone_scale(dm.altitude, los.height);
    if (!(scale > 0))
      throw std::invalid_argument("MirrorSurfaces: DM " + std::to_string(m) + " at " +
                                  std::to_string(dm.altitude) +
                                  " m is not below the line of sight's source at " +
                                  std::to_string(los.height) + " m");
    // Grid node x maps to scale x + h theta on the DM; the DM is zero beyond its outermost
    // actuators (must_fit = false), as in System::dm_to_pupil.
    kernels::BilinearPlan plan;
    plan.in_n = dm.n_act;
    plan.out_n = grid_.n;
    plan.x = kernels::make_interp_1d(grid_.n, scale * grid_.origin + dm.altitude * los.theta_x,
                                     scale * grid_.step, dm.n_act, dm.origin(), dm.pitch, false);
    plan.y = kernels::make_interp_1d(grid_.n, scale * grid_.origin + dm.altitude * los.theta_y,
                                     scale * grid_.step, dm.n_act, dm.origin(), dm.pitch, false);
    per_dm.push_back(std::move(plan));
  }
  plans_.push_back(std::move(per_dm));
  return static_cast<int>(plans_.size()) - 1;
}

void MirrorSurfaces::phase(int k, const double* commands, double* out) const {
  if (k < 0 || k >= static_cast<int>(plans_.size()))
    throw std::out_of_range("MirrorSurfaces::phase: no line of sight " + std::to_string(k));
  std::fill(out, out + grid_.size(), 0.0);
  for (std::size_t m = 0; m < sys_.dms.size(); ++m)
    kernels::bilinear_apply_add<double>(plans_[k][m], commands + sys_.dms[m].offset, out);
}

void MirrorSurfaces::phase(int k, const float* commands, double* out) const {
  const std::vector<double> as_double(commands, commands + sys_.n_actuators);
  phase(k, as_double.data(), out);
}

// ---------------------------------------------------------------------------------------------
// SlopeNoise

// The LGS covariance per subaperture (docs/mathematics.md, Noise C_eta) is C_ij = sigma^2 (I + k
// beta beta^T). The System's NoiseWeightPlan stores its unit-sigma inverse (wxx, wxy, wyy,
// Sherman-Morrison, built with the System's alpha_eta); the tip-tilt projection (I - T) is a
// separate flag applied by the kernel, not folded into these fields, so the 2 x 2 inverse of (wxx,
// wxy; wxy, wyy) is exactly C_ij / sigma^2. The simulator's System is built with alpha_eta = 1 (the
// physical elongation). The noise is drawn from the photon noise alone: a model-error variance of
// the System's reconstructor settings (reconstructor.model_error_*) is not part of it.
NoiseCholesky lgs_noise_cholesky(const System& sys) {
  NoiseCholesky chol;
  for (const WavefrontSensor& w : sys.wfs) {
    if (w.noise.wxx.empty()) continue;
    const kernels::NoiseWeightPlan photon =
        w.model_error > 0 ? noise_weight_plan(sys, w, 0.0) : w.noise;
    for (int i = 0; i < photon.n_active; ++i) {
      const double a = photon.wxx[i], b = photon.wxy[i], c = photon.wyy[i];
      const double det = a * c - b * b;
      const double cxx = c / det, cxy = -b / det, cyy = a / det;
      // Cholesky C = L L^T, L = [l11 0; l21 l22]: (ex, ey) = L (u, v) has covariance C.
      const double l11 = std::sqrt(cxx), l21 = cxy / l11, l22 = std::sqrt(cyy - l21 * l21);
      chol.xx.push_back(l11);
      chol.xy.push_back(l21);
      chol.yy.push_back(l22);
    }
  }
  return chol;
}

SlopeNoise::SlopeNoise(const System& sys, std::uint64_t seed, double lgs_tip_tilt_rms)
    : sys_(sys), tt_rms_(lgs_tip_tilt_rms), rng_(seed), chol_(lgs_noise_cholesky(sys)) {
  if (!(lgs_tip_tilt_rms >= 0))
    throw std::invalid_argument("SlopeNoise: lgs_tip_tilt_rms must be >= 0");
}

// Draw order (fixed, so a seed gives the same noise): WFS by WFS; for an LGS first its x then
// its y jitter (when tt_rms > 0), then per subaperture u, v.
void SlopeNoise::add(float* slopes) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::size_t lgs_subap = 0;
  for (const WavefrontSensor& w : sys_.wfs) {
    float* s = slopes + w.slope_offset;
    const int n = w.n_slopes / 2;
    double tip = 0.0, tilt = 0.0;
    if (w.is_lgs() && tt_rms_ > 0) {
      tip = tt_rms_ * normal(rng_);
      tilt = tt_rms_ * normal(rng_);
    }
    const bool elongated = !w.noise.wxx.empty();
    for (int i = 0; i < n; ++i) {
      const double u = normal(rng_), v = normal(rng_);
      double ex = w.sigma * u, ey = w.sigma * v;
      if (elongated) {
        const std::size_t k = lgs_subap + i;
        ex = w.sigma * chol_.xx[k] * u;
        ey = w.sigma * (chol_.xy[k] * u + chol_.yy[k] * v);
      }
      s[i] += static_cast<float>(ex + tip);
      s[n + i] += static_cast<float>(ey + tilt);
    }
    if (elongated) lgs_subap += n;
  }
}

double SlopeNoise::tip_tilt_slope_rms(const System& sys, double arcsec) {
  return 2.0 * kPi * sys.subap_size * (arcsec * kArcsec) / sys.config.atmosphere.wavelength;
}

}  // namespace fewha::sim
