// The closed-loop MCAO simulation (docs/simulation.md). Every frame i (t = i / rate):
//   1. the atmosphere (sim/atmosphere.hpp) is sampled once along every WFS line of sight and
//      every science direction on the simulator's fine grid;
//   2. for each controller (all run in lockstep on the same turbulence and the same noise):
//        WFS phase  = atmosphere - its DM surfaces (commands applied after loop.delay_frames)
//        slopes     = fine Shack-Hartmann (WFS phase) + noise + LGS tip-tilt jitter
//        commands   = controller.step(slopes)
//        science    = atmosphere - DM surfaces in each science direction -> PSF, Strehl
//   3. "uncorrected" (no DM) is evaluated alongside as the reference.
// Frames before sim.warmup_frames do not enter the long exposures.
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "sim/controllers.hpp"

namespace fewha::sim {

struct SimOptions {
  int frames = 500;
  std::string variant = "hybrid";   // kernel variant of the FEWHA/MAP controllers
  std::string ls_cache_dir;         // empty: $XDG_CACHE_HOME/fewha-bench or ~/.cache/fewha-bench
  bool progress = true;             // progress with time left on stderr
  // Realisation index: 0 runs the configuration's atmosphere.seed and sim.noise_seed, k > 0 both
  // offset by k * kSeedStride (independent screens, wind directions, noise and LGS jitter).
  int seed = 0;
  // Optional overrides of the configuration (NaN = the configuration's value).
  double r0 = std::numeric_limits<double>::quiet_NaN();       // m at 500 nm
  double photons = std::numeric_limits<double>::quiet_NaN();  // LGS and NGS, per subap and frame
};

// Distance between the seeds of consecutive realisations (a prime, so that realisation k of one
// configuration does not reuse the other stream's seed of another).
constexpr unsigned kSeedStride = 1000003u;

// The configuration of realisation `seed` (SimOptions::seed): the seeds offset, nothing else.
Config seeded_config(const Config& cfg, int seed);

struct FieldPoint {
  double offset_arcsec = 0;  // along +x
  double le_strehl = 0;      // long exposure at the science wavelength, from the PSF
  double le_marechal = 0;    // exp(-<sigma^2>)
  double mean_rms_nm = 0;    // mean residual rms over the long-exposure frames
};

struct ControllerRun {
  std::string label;
  ControllerSpec spec;
  std::vector<FieldPoint> field;             // per science direction
  std::vector<double> se_strehl_centre;      // per frame, direction 0
  std::vector<double> se_marechal_centre;    // per frame, direction 0
  std::vector<double> le_strehl_centre;      // running LE over the frames so far (0 in warm-up)
  std::vector<double> rms_nm_centre;         // per frame, direction 0
  std::vector<double> slope_rms;             // per frame: rms of the measured slopes (rad)
  double mean_iterations = 0;                // PCG iterations per frame (FEWHA, MAP)
  double median_step_ms = 0;                 // median wall time of controller.step
  bool stable = true;                        // commands finite and residual below uncorrected
};

struct SimResult {
  std::string config_name, profile_name;
  int profile_layers = 0;           // layers of the simulated atmosphere (35, or the compressed count)
  double r0 = 0, L0 = 0, lgs_photons = 0, ngs_photons = 0, wavelength = 0, rate_hz = 0;
  int frames = 0, warmup_frames = 0, samples_per_subap = 0, fft_n = 0;
  int seed = 0;                      // realisation index (SimOptions::seed)
  unsigned atmosphere_seed = 0, noise_seed = 0;  // the seeds it ran with
  std::vector<double> offsets_arcsec;
  ControllerRun uncorrected;         // the atmosphere alone (no DM)
  std::vector<ControllerRun> runs;   // in the order of the specs
  double wall_seconds = 0;
  double setup_seconds = 0;          // screens, plans, preconditioners, LS model
  // Where the loop's time went (wall seconds over all frames).
  double atmosphere_seconds = 0;     // sampling the atmosphere along every line of sight
  double wfs_seconds = 0;            // DM surfaces and slopes of every controller's WFSs
  double reconstructor_seconds = 0;  // the controllers' steps
  double science_seconds = 0;        // residual phases, PSFs and Strehl ratios
};

// Runs one simulation of `specs` on `cfg` (validated; r0 / photons overrides from opt).
// Throws ConfigError for an impossible configuration, std::invalid_argument for bad options.
SimResult run_simulation(const Config& cfg, const std::vector<ControllerSpec>& specs,
                         const SimOptions& opt);

// The default LS cache directory ($XDG_CACHE_HOME/fewha-bench, else $HOME/.cache/fewha-bench,
// else ./.fewha-cache).
std::string default_cache_dir();

}  // namespace fewha::sim
