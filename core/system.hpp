// The discretised AO system: pupil mask, guide stars, layer and DM grids, and the plans of the
// kernels (interpolation, Shack-Hartmann, NGS binning, noise weights), built once from a Config.
//
// Coordinates (docs/mathematics.md, Grids), metres, x across columns and y down rows:
//   pupil corner p:  x_p = (p - n_sub/2) d,          p = 0 .. n_sub, d = D / n_sub
//   layer node k:    x_k = (k - n_l/2) delta_l,      k = 0 .. n_l - 1
//   DM actuator k:   x_k = (k - (n_act-1)/2) pitch,  k = 0 .. n_act - 1 (centred on the axis)
// Every guide star's footprint on every layer must lie inside the layer grid (checked at build;
// no periodic wrap is needed); a DM is zero beyond its outermost actuators.
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "kernels/bilinear.hpp"
#include "kernels/noise_weight.hpp"
#include "kernels/shack_hartmann.hpp"

namespace fewha {

inline constexpr double kArcsec = 3.141592653589793238462643 / (180.0 * 3600.0);  // rad
inline constexpr double kInfiniteHeight = std::numeric_limits<double>::infinity();

struct WavefrontSensor {
  enum class Kind { lgs, ngs };
  Kind kind = Kind::lgs;
  std::string label;               // "LGS1" .. "NGS3"
  double theta_x = 0, theta_y = 0; // direction, rad
  double height = kInfiniteHeight; // guide star altitude, m (infinite for an NGS)
  double launch_x = 0, launch_y = 0;  // LGS laser launch position, m
  double photons = 0;              // per subaperture per frame
  double spot_fwhm = 0;            // rad
  double sigma = 0;                // slope noise standard deviation (rad of 500 nm phase)
  double model_error = 0;          // model-error variance per slope, rad^2 (added in C_g)
  int n_slopes = 0;                // 2 * active (fine for LGS, big for NGS)
  std::size_t slope_offset = 0;    // into the concatenated slope vector
  kernels::NoiseWeightPlan noise;  // C_g^-1 (with tip-tilt removal for an LGS)
  bool is_lgs() const { return kind == Kind::lgs; }
};

struct LayerGrid {
  double altitude = 0;
  double cn2_fraction = 0;
  int levels = 0;                 // J_l
  int n = 0;                      // 2^J_l nodes across
  double spacing = 0;             // delta_l, m
  std::size_t offset = 0;         // into the concatenated coefficient / nodal vector
  std::size_t size() const { return static_cast<std::size_t>(n) * n; }
  double origin() const { return -0.5 * n * spacing; }
};

struct DmGrid {
  double altitude = 0;
  int n_act = 0;
  double pitch = 0;
  std::size_t offset = 0;         // into the concatenated actuator vector
  std::size_t size() const { return static_cast<std::size_t>(n_act) * n_act; }
  double origin() const { return -0.5 * (n_act - 1) * pitch; }
};

struct System {
  Config config;
  double diameter = 0;
  double subap_size = 0;          // d
  int n_sub = 0;
  int pupil_n = 0;                // n_sub + 1 corner nodes across
  std::vector<unsigned char> subap_active;  // n_sub^2, 1 where >= half the area is in the annulus

  std::vector<WavefrontSensor> wfs;  // the LGSs first, then the NGSs
  std::vector<LayerGrid> layers;
  std::vector<DmGrid> dms;           // dms[l] is conjugated to layers[l]

  kernels::ShackHartmannPlan sh;     // the fine sensor (all WFSs share the pupil grid)
  kernels::NgsBinningPlan ngs_binning;
  std::vector<std::vector<kernels::BilinearPlan>> layer_to_pupil;  // [wfs][layer]: P_{g,l}
  std::vector<std::vector<kernels::BilinearPlan>> dm_to_pupil;     // [wfs][dm]
  std::vector<kernels::BilinearPlan> layer_to_dm;                  // [l]: fitting F, layer -> DM l

  std::size_t n_coeffs = 0;     // sum of layer sizes (unknowns)
  std::size_t n_slopes = 0;     // all WFSs
  std::size_t n_actuators = 0;  // all DMs

  std::size_t pupil_size() const { return static_cast<std::size_t>(pupil_n) * pupil_n; }
  int n_lgs() const;
  int n_ngs() const;
};

// Builds the system; throws ConfigError when the geometry is impossible (e.g. a footprint that
// leaves a layer grid, an n_sub that the NGS sensor does not divide).
System build_system(const Config& cfg);

// Slope noise standard deviation (docs/mathematics.md, Noise C_eta): photon-noise-limited centroid
// of a spot of FWHM f with n photons, expressed as 500 nm phase difference across the subaperture
// d:
//   sigma = (2 pi d / lambda_ref) * f / (2.355 sqrt(n)).
double slope_noise_sigma(double subap_size, double spot_fwhm, double photons, double lambda_ref);

// The noise weight C_g^-1 of WFS w (docs/mathematics.md, Noise C_eta) with the model-error
// variance `model_error` (rad^2 per slope) added to its photon noise: C_g = sigma^2 C_1 + m I,
// stored as inv_sigma2 = 1 / (sigma^2 + m) times the unit blocks of C_1 with the elongation
// weight k scaled by sigma^2 / (sigma^2 + m). model_error = 0 is the photon-noise model (what
// the simulated noise draws from).
kernels::NoiseWeightPlan noise_weight_plan(const System& sys, const WavefrontSensor& w,
                                           double model_error);

// Sets every WFS's photon count (and so sigma and noise.inv_sigma2) without rebuilding the rest.
// With a model error the noise plan is rebuilt (its LGS blocks depend on sigma^2 / (sigma^2 + m)),
// so a JacobiPreconditioner::update_flux afterwards keeps the set-up's blocks for those LGSs: a
// valid but no longer exact diagonal; construct the preconditioner again for the exact one.
void set_photons(System& sys, double lgs_photons, double ngs_photons);

}  // namespace fewha
