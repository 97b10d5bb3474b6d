// Configuration of the AO system and the reconstructor.
//
// The defaults of every field are the MAORY system of docs/mathematics.md, The MAORY default
// configuration. A TOML file overrides any value; shipped configurations (configs/*.toml, embedded
// at build time) are such overrides. Units: metres and radians inside the code; arcsec and degrees
// only in the TOML text.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace fewha {

// Raised for any invalid configuration; the message names the key, the value and what is allowed.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct TelescopeConfig {
  double diameter = 37.0;            // m
  double obstruction_ratio = 0.332;  // central obstruction, diameter ratio (11 % of the area)
  int n_sub = 74;                    // subapertures across the pupil (reconstruction grid)
};

struct LgsConfig {
  int count = 6;
  double asterism_diameter_arcsec = 90.0;
  std::vector<double> azimuths_deg = {0, 60, 120, 180, 240, 300};
  double height = 90000.0;           // m, sodium layer mean altitude
  double na_fwhm = 11400.0;          // m, FWHM of the sodium density profile
  double spot_fwhm_arcsec = 1.1;     // FWHM of the non-elongated spot (f)
  double wavelength = 589e-9;        // m
  int pixels = 12;                   // per subaperture (informational, centroiding not modelled)
  // Launch position: the pupil edge (radius launch_radius) at each LGS's azimuth (side launch).
  double launch_radius = -1.0;       // m; negative means D/2
  double photons = 10000.0;          // per subaperture per frame
};

struct NgsConfig {
  int count = 3;
  double asterism_diameter_arcsec = 110.0;
  std::vector<double> azimuths_deg = {60, 180, 300};
  int n_sub = 2;                     // the 2 x 2 low-order sensor
  double wavelength = 1650e-9;       // m
  double spot_fwhm_arcsec = 0.0;     // 0 means lambda / d_NGS (d_NGS = D / n_sub)
  double photons = 10000.0;          // per (big) subaperture per frame
};

struct LayerConfig {
  double altitude = 0.0;      // m
  double cn2_fraction = 0.0;  // gamma_l, used by the prior
  int levels = 0;             // J_l: the layer grid is 2^J x 2^J nodes
  double spacing = 0.0;       // delta_l, m
};

struct DmConfig {
  double altitude = 0.0;  // m
  int actuators = 0;      // across
  double pitch = 0.0;     // m
};

struct AtmosphereConfig {
  double r0 = 0.157;            // m at 500 nm
  double L0 = 25.0;             // m, outer scale
  double wavelength = 500e-9;   // m, phase reference wavelength
  // The ESO 35-layer median profile (simulation only; the reconstructor uses `layers`).
  std::vector<double> altitudes = {30, 90, 150, 200, 245, 300, 390, 600, 1130, 1880, 2630, 3500,
                                   4500, 5500, 6500, 7500, 8500, 9500, 10500, 11500, 12500, 13500,
                                   14500, 15500, 16500, 17500, 18500, 19500, 20500, 21500, 22500,
                                   23500, 24500, 25500, 26500};
  std::vector<double> cn2_percent = {24.2, 12, 9.68, 5.9, 4.73, 4.73, 4.73, 4.73, 3.99, 3.24,
                                     1.62, 2.6, 1.56, 1.04, 1.0, 1.2, 0.4, 1.4, 1.3, 0.7, 1.6,
                                     2.59, 1.9, 0.99, 0.62, 0.4, 0.25, 0.22, 0.19, 0.14, 0.11,
                                     0.06, 0.09, 0.05, 0.04};
  std::vector<double> wind_speeds = {5.5, 5.5, 5.1, 5.5, 5.6, 5.7, 5.8, 6.0, 6.5, 7.0, 7.5, 8.5,
                                     9.5, 11.5, 17.5, 23, 26, 29, 32, 27, 22, 14.5, 9.5, 6.3, 5.5,
                                     6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10, 10};
  unsigned seed = 1234;         // wind directions and phase screens
};

struct LoopConfig {
  std::string mode = "closed";  // "open" or "closed"
  double rate_hz = 500.0;
  int delay_frames = 2;
  double gain = 0.8;
  int iterations = 2;           // PCG iterations per frame
};

struct ReconstructorConfig {
  double alpha = 1.0;           // regularisation weight (our units; tuned in the simulator)
  double alpha_eta = 0.2;       // LGS spot-elongation weight in the noise model
  // Preconditioner threshold, eq. (12). The paper's 1e5 is in its units; ours have D < ~1, where
  // 1e5 turns J into alpha tau I (plain CG). 1.0 gave the fewest PCG iterations on elt-half
  // (tests/test_preconditioner.cpp scan); the closed-loop tuning refines it.
  double tau = 1.0;
  // Calibration constant on D (docs/mathematics.md, Wavelets W and the prior D): the variance of
  // simulated von Karman wavelet coefficients is 2.83 / D at the fine scales
  // (docs/prior-calibration.md), so D is scaled by 0.35.
  double prior_scale = 0.35;
  bool tip_tilt_removal = true; // (I - T) C^-1 (I - T) for the LGS
  // Model-error slope variance per slope, rad^2 of 500 nm phase difference across d, added to
  // each WFS's photon-noise covariance in C_g (docs/mathematics.md, Noise C_eta): the part of the
  // data error that does not fall with the flux. 0 = photon noise only.
  double model_error_lgs = 0.0;
  double model_error_ngs = 0.0;
  // "isotropic": m I per LGS subaperture; "elongated": m (I + k beta beta^T), in the shape of the
  // photon covariance (the elongation term then grows with m as well).
  std::string model_error_shape = "isotropic";
  // Bad frames (docs/reliability.md): "strict" rejects a frame with a non-finite slope or a
  // missing WFS; "predict" replaces a bad WFS by the model's prediction for that frame.
  std::string bad_frames = "strict";
  // Field of view of a Shack-Hartmann subaperture, arcsec: a spot moved by more than half of it
  // leaves the subaperture, so no measured tilt can be larger (the saturation limit's default).
  double wfs_field_of_view_arcsec = 16.0;
  // |slope| above which a WFS counts as saturated, in arcsec of tilt across a subaperture;
  // 0 = half the field of view. Under "predict" such a WFS is replaced; `fewha reconstruct`
  // refuses such slopes under "strict".
  double saturation_limit_arcsec = 0.0;
  // DM stroke as wavefront (optical path), um: a command beyond it cannot be applied, and the
  // reconstructor resets its solver and the commands when one appears (docs/reliability.md).
  double dm_stroke_um = 50.0;
};

struct ScienceConfig {
  double wavelength = 2.2e-6;                       // m, K band
  std::vector<double> offsets_arcsec = {0, 10, 20, 30};
};

// The closed-loop simulator (sim/, docs/simulation.md). Its model differs from the
// reconstructor's on purpose: a finer phase grid, the full turbulence profile, LGS tip-tilt jitter.
struct SimConfig {
  int samples_per_subap = 4;        // the simulator's phase grid has d / samples_per_subap spacing
  int profile_layers = 0;           // 0: the full [atmosphere] profile; k > 0: compressed to k layers
  bool subharmonics = true;         // low-frequency compensation of the FFT phase screens
  double lgs_tip_tilt_rms_arcsec = 0.5;  // random LGS jitter per frame and axis (unknown to all)
  double psf_padding = 2.0;         // FFT size / pupil samples (2 = Nyquist sampling of the PSF)
  int warmup_frames = 50;           // frames left out of the long exposure (loop convergence)
  double ls_condition = 1000.0;     // LS: eigenvalues of D^T D below max / ls_condition are cut
  double ls_gain = 0.5;             // LS integrator gain
  unsigned noise_seed = 4321;       // WFS noise and LGS jitter (the screens use atmosphere.seed)
};

struct Config {
  std::string name = "maory";
  TelescopeConfig telescope;
  LgsConfig lgs;
  NgsConfig ngs;
  std::vector<LayerConfig> layers = {{0.0, 0.75, 7, 0.5}, {4000.0, 0.15, 6, 1.0},
                                     {12700.0, 0.10, 6, 1.0}};
  std::vector<DmConfig> dms = {{0.0, 75, 0.5}, {4000.0, 47, 1.0}, {12700.0, 37, 1.0}};
  AtmosphereConfig atmosphere;
  LoopConfig loop;
  ReconstructorConfig reconstructor;
  ScienceConfig science;
  SimConfig sim;
};

// Loads a configuration: `name_or_path` is a shipped configuration's name (maory, tiny, elt-half,
// ...) or the path of a TOML file. A file may start from a shipped configuration with
// `base = "NAME"`; otherwise it overrides the MAORY defaults. The result is validated.
// Throws ConfigError naming the key, the value and the allowed range.
Config load_config(const std::string& name_or_path);

// Parses TOML text (the same rules as load_config); `origin` names it in error messages.
Config parse_config(const std::string& toml_text, const std::string& origin);

// Checks every value; throws ConfigError on the first invalid one.
void validate(const Config& cfg);

// The effective configuration as TOML text that parse_config reads back to the same Config.
std::string dump_toml(const Config& cfg);

// Names of the shipped configurations ("maory" first).
std::vector<std::string> shipped_config_names();

}  // namespace fewha
