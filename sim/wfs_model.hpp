// The simulator's sensors and mirrors, on its own phase grid (finer than the reconstructor's):
//   - PhaseGrid: the square pupil grid of n_sub * samples + 1 nodes across with spacing
//     d / samples, node (0, 0) at (-D/2, -D/2); the reconstructor's pupil corners are every
//     samples-th node.
//   - FineShackHartmann: geometric Shack-Hartmann slopes as the mean phase gradient over each
//     subaperture (trapezoidal rule along its edges: samples + 1 points), in the reconstructor's
//     units (phase difference across the subaperture, rad at 500 nm), ordered as sys.sh; an NGS
//     slope is the mean of the fine slopes of the active subapertures of its big subaperture.
//   - MirrorSurfaces: the DMs as bilinear surfaces between actuators (zero beyond the outermost
//     ones) at their altitudes, seen along a line of sight with the LGS cone.
//   - SlopeNoise: Gaussian slope noise from the configured noise model (C_g of
//     docs/mathematics.md, Noise C_eta, with the LGS spot elongation; sigma from the photon flux)
//     and random LGS tip-tilt jitter.
//
// The reconstructor instead differences the phase at the 4 corners of each subaperture: with
// samples > 1 the two models differ, which is the point (no inverse crime).
#pragma once

#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

#include "core/system.hpp"
#include "kernels/bilinear.hpp"

namespace fewha::sim {

struct PhaseGrid {
  int samples = 1;   // grid steps per subaperture side
  int n = 0;         // nodes across: n_sub * samples + 1
  double step = 0;   // m
  double origin = 0; // m, coordinate of node 0 (= -D/2)
  std::size_t size() const { return static_cast<std::size_t>(n) * n; }
};

PhaseGrid make_phase_grid(const System& sys, int samples_per_subap);

// The mean phase gradient over one subaperture (the simulator's geometric Shack-Hartmann):
// `top` is its top-left grid node, `n` the grid's row stride, `samples` the grid steps per side.
// The trapezoidal rule along the edges (samples + 1 points): sx = mean over the rows of (right
// edge - left edge), sy = mean over the columns of (bottom edge - top edge), i.e. the phase
// difference across the subaperture (no 1/d), the reconstructor's slope units.
inline void subaperture_mean_gradient(const double* top, int n, int samples, double& sx,
                                      double& sy) {
  const std::size_t stride = static_cast<std::size_t>(n);
  sx = 0.0;
  sy = 0.0;
  for (int r = 0; r <= samples; ++r) {
    const double w = (r == 0 || r == samples) ? 0.5 : 1.0;
    const double* row = top + r * stride;
    sx += w * (row[samples] - row[0]);
  }
  const double* bottom = top + samples * stride;
  for (int c = 0; c <= samples; ++c) {
    const double w = (c == 0 || c == samples) ? 0.5 : 1.0;
    sy += w * (bottom[c] - top[c]);
  }
  sx /= samples;
  sy /= samples;
}

// Per LGS subaperture (all LGSs in order, active subapertures in order) the Cholesky factor
// L = [xx 0; xy yy] of its unit-sigma noise covariance C_ij / sigma^2 = (I + k beta beta^T), the
// inverse of the System's stored noise weights: (ex, ey) = sigma L (u, v) for u, v ~ N(0, 1).
struct NoiseCholesky {
  std::vector<double> xx, xy, yy;
};
NoiseCholesky lgs_noise_cholesky(const System& sys);

// A line of sight: a WFS's guide star or a science direction.
struct LineOfSight {
  double theta_x = 0, theta_y = 0;  // rad
  double height = kInfiniteHeight;  // m
};
LineOfSight line_of_sight(const WavefrontSensor& w);

class FineShackHartmann {
 public:
  FineShackHartmann(const System& sys, const PhaseGrid& grid);
  const PhaseGrid& grid() const { return grid_; }
  // Slopes of WFS g (sys.wfs[g].n_slopes values, overwritten) from the phase on the grid.
  void slopes(int g, const double* phase, float* out) const;
  // The same in double, for the interaction matrix.
  void slopes(int g, const double* phase, double* out) const;

 private:
  const System& sys_;
  PhaseGrid grid_;
};

class MirrorSurfaces {
 public:
  MirrorSurfaces(const System& sys, const PhaseGrid& grid);
  // Registers a line of sight (plans from every DM to the grid) and returns its index.
  int add_line_of_sight(const LineOfSight& los);
  // out = sum over the DMs of the surface along line of sight k (grid.size(), overwritten);
  // commands are the concatenated actuator vector (sys.n_actuators).
  void phase(int k, const float* commands, double* out) const;
  void phase(int k, const double* commands, double* out) const;
  // The plan of DM m along line of sight k (for the interaction matrix's sparse pokes).
  const kernels::BilinearPlan& plan(int k, int m) const { return plans_[k][m]; }
  const PhaseGrid& grid() const { return grid_; }

 private:
  const System& sys_;
  PhaseGrid grid_;
  std::vector<std::vector<kernels::BilinearPlan>> plans_;  // [line of sight][dm]
};

class SlopeNoise {
 public:
  // lgs_tip_tilt_rms: random LGS tip-tilt per frame and axis, in slope units (rad); 0 = none.
  SlopeNoise(const System& sys, std::uint64_t seed, double lgs_tip_tilt_rms);
  // Adds one frame of noise (sys.n_slopes) at the photon flux the System is set to
  // (set_photons); draws in WFS order, so a seed gives the same noise for every run.
  void add(float* slopes);
  // The per-frame LGS jitter in slope units from arcsec of tilt: 2 pi d theta / lambda_ref.
  static double tip_tilt_slope_rms(const System& sys, double arcsec);

 private:
  const System& sys_;
  double tt_rms_;
  std::mt19937_64 rng_;
  NoiseCholesky chol_;  // per LGS subaperture
};

}  // namespace fewha::sim
