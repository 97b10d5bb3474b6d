// The registration table of the configuration keys (core/config_keys.hpp). The "allowed" and
// "meaning" texts are the columns of docs/configuration.md's tables; the rules are what validate()
// checks per key (core/config.cpp adds the rules across keys).
#include "core/config_keys.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <type_traits>

namespace fewha {

namespace {

template <class T>
KeyField field(FieldOf<T> f) {
  return f;
}

constexpr KeyRule finite() { return {KeyRule::finite}; }
constexpr KeyRule positive() { return {KeyRule::positive}; }
constexpr KeyRule non_negative() { return {KeyRule::non_negative}; }
constexpr KeyRule closed(double lo, double hi) { return {KeyRule::closed, lo, hi}; }
constexpr KeyRule half_open(double lo, double hi) { return {KeyRule::half_open, lo, hi}; }
constexpr KeyRule physical(double lo, double hi, const char* why) {
  return {KeyRule::physical, lo, hi, why};
}
constexpr KeyRule int_range(double lo, double hi) { return {KeyRule::int_range, lo, hi}; }
constexpr KeyRule int_min(double lo) { return {KeyRule::int_min, lo}; }
constexpr KeyRule each_finite() { return {KeyRule::each_finite}; }
constexpr KeyRule each_non_negative() { return {KeyRule::each_non_negative}; }
constexpr KeyRule one_of(const char* values) { return {KeyRule::one_of, 0, 0, values}; }
constexpr KeyRule non_empty() { return {KeyRule::non_empty}; }

const char* const kPhotonPhysics =
    "photons per subaperture and frame; below 1 there is no spot to centroid, above 1e9 no "
    "detector holds the charge (full wells are about 1e5 electrons per pixel)";

const char* const kModelErrorPhysics =
    "a slope variance in rad^2; 1e4 is a 100 rad rms phase difference across one subaperture, "
    "beyond any turbulence (the LGS photon noise at one photon is about 200 rad^2)";

std::vector<ConfigKey> make_keys() {
  return {
    {"", "name", "-", nullptr,
     "non-empty",
     "label of the configuration",
     field<std::string>([](Config& c, std::size_t i) { return &c.name; }),
     {non_empty()}},
    {"telescope", "diameter", "m", "m",
     "> 0",
     "pupil diameter D",
     field<double>([](Config& c, std::size_t i) { return &c.telescope.diameter; }),
     {positive()}},
    {"telescope", "obstruction_ratio", "-", "diameter ratio",
     "[0, 1)",
     "central obstruction as a diameter ratio (0.332^2 = 11 % of the area)",
     field<double>([](Config& c, std::size_t i) { return &c.telescope.obstruction_ratio; }),
     {half_open(0.0, 1.0)}},
    {"telescope", "n_sub", "-", "subapertures across",
     "integer >= 2",
     "subapertures across the pupil, d = D / n_sub",
     field<int>([](Config& c, std::size_t i) { return &c.telescope.n_sub; }),
     {int_min(2)}},
    {"lgs", "count", "-", nullptr,
     "integer >= 0",
     "number of LGSs",
     field<int>([](Config& c, std::size_t i) { return &c.lgs.count; }),
     {int_min(0)}},
    {"lgs", "asterism_diameter_arcsec", "arcsec", nullptr,
     ">= 0",
     "diameter of the circle the LGSs sit on",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.asterism_diameter_arcsec; }),
     {non_negative()}},
    {"lgs", "azimuths_deg", "deg", nullptr,
     "one finite entry per LGS",
     "position angle of each LGS",
     field<std::vector<double>>([](Config& c, std::size_t i) { return &c.lgs.azimuths_deg; }),
     {each_finite()}},
    {"lgs", "height", "m", "m",
     "above every layer and every `atmosphere.altitudes` entry",
     "mean sodium-layer altitude",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.height; }),
     {finite()}},
    {"lgs", "na_fwhm", "m", "m",
     ">= 0",
     "FWHM of the sodium profile (sets the spot elongation)",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.na_fwhm; }),
     {non_negative()}},
    {"lgs", "spot_fwhm_arcsec", "arcsec", nullptr,
     "in [lambda / d, `reconstructor.wfs_field_of_view_arcsec`]",
     "FWHM f of the non-elongated spot: no smaller than the subaperture's diffraction limit (0.24 "
     "arcsec at 589 nm, d = 0.5 m), no wider than its field of view",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.spot_fwhm_arcsec; }),
     {positive()}},
    {"lgs", "wavelength", "m", "m",
     "> 0",
     "LGS wavelength",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.wavelength; }),
     {positive()}},
    {"lgs", "pixels", "-", "per subaperture (informational)",
     "integer >= 1",
     "pixels per subaperture (for information only; centroiding is not modelled)",
     field<int>([](Config& c, std::size_t i) { return &c.lgs.pixels; }),
     {int_min(1)}},
    {"lgs", "launch_radius", "m", "m; negative means D/2",
     "finite",
     "radius of the laser launch point at each LGS's azimuth; negative means D/2 (side launch at "
     "the pupil edge)",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.launch_radius; }),
     {finite()}},
    {"lgs", "photons", "-", "per subaperture per frame",
     "in [1, 1e9]",
     "photons per subaperture per frame; below 1 there is no spot, above 1e9 no detector holds "
     "the charge (full wells are about 1e5 electrons per pixel) and the noise weights overflow "
     "float32",
     field<double>([](Config& c, std::size_t i) { return &c.lgs.photons; }),
     {positive(), physical(1, 1e9, kPhotonPhysics)}},
    {"ngs", "count", "-", nullptr,
     "integer >= 0",
     "number of NGSs",
     field<int>([](Config& c, std::size_t i) { return &c.ngs.count; }),
     {int_min(0)}},
    {"ngs", "asterism_diameter_arcsec", "arcsec", nullptr,
     ">= 0",
     "diameter of the NGS circle",
     field<double>([](Config& c, std::size_t i) { return &c.ngs.asterism_diameter_arcsec; }),
     {non_negative()}},
    {"ngs", "azimuths_deg", "deg", nullptr,
     "one finite entry per NGS",
     "position angles",
     field<std::vector<double>>([](Config& c, std::size_t i) { return &c.ngs.azimuths_deg; }),
     {each_finite()}},
    {"ngs", "n_sub", "-", "subapertures across the low-order sensor",
     "integer >= 1 that divides `telescope.n_sub`",
     "subapertures across the NGS sensor. Each big subaperture averages the fine slopes inside it "
     "(docs/mathematics.md, Shack-Hartmann Gamma); 1 means tip-tilt only",
     field<int>([](Config& c, std::size_t i) { return &c.ngs.n_sub; }),
     {int_min(1)}},
    {"ngs", "wavelength", "m", "m",
     "> 0",
     "NGS sensing wavelength",
     field<double>([](Config& c, std::size_t i) { return &c.ngs.wavelength; }),
     {positive()}},
    {"ngs", "spot_fwhm_arcsec", "arcsec", "0 means lambda / d_NGS",
     "0, or in [lambda / d_NGS, `reconstructor.wfs_field_of_view_arcsec`]",
     "spot FWHM; 0 means lambda / d_NGS with d_NGS = D / n_sub",
     field<double>([](Config& c, std::size_t i) { return &c.ngs.spot_fwhm_arcsec; }),
     {non_negative()}},
    {"ngs", "photons", "-", "per subaperture per frame",
     "in [1, 1e9]",
     "photons per (big) subaperture per frame (as `lgs.photons`)",
     field<double>([](Config& c, std::size_t i) { return &c.ngs.photons; }),
     {positive(), physical(1, 1e9, kPhotonPhysics)}},
    {"layers", "altitude", "m", "m",
     ">= 0",
     "layer altitude h_l",
     field<double>([](Config& c, std::size_t i) { return &c.layers[i].altitude; }),
     {non_negative()}},
    {"layers", "cn2_fraction", "-", nullptr,
     "[0, 1]; the fractions sum to 1 within 1 %",
     "gamma_l, weight of the layer in the prior",
     field<double>([](Config& c, std::size_t i) { return &c.layers[i].cn2_fraction; }),
     {closed(0.0, 1.0)}},
    {"layers", "levels", "-", "2^levels nodes across",
     "integer in [1, 12]",
     "J_l: the grid is 2^J x 2^J nodes, and the wavelet transform has J levels",
     field<int>([](Config& c, std::size_t i) { return &c.layers[i].levels; }),
     {int_range(1, 12)}},
    {"layers", "spacing", "m", "m",
     "> 0",
     "node spacing delta_l",
     field<double>([](Config& c, std::size_t i) { return &c.layers[i].spacing; }),
     {positive()}},
    {"dms", "altitude", "m", "m",
     "equal to the layer's altitude",
     "conjugation altitude",
     field<double>([](Config& c, std::size_t i) { return &c.dms[i].altitude; }),
     {finite()}},
    {"dms", "actuators", "-", "across",
     "integer >= 2",
     "actuators across; actuator k sits at (k - (n-1)/2) pitch",
     field<int>([](Config& c, std::size_t i) { return &c.dms[i].actuators; }),
     {int_min(2)}},
    {"dms", "pitch", "m", "m",
     "> 0",
     "actuator spacing",
     field<double>([](Config& c, std::size_t i) { return &c.dms[i].pitch; }),
     {positive()}},
    {"atmosphere", "r0", "m", "m at atmosphere.wavelength",
     "in [0.02, 1]",
     "Fried parameter at `wavelength`; 0.02 m is 5 arcsec of seeing and 1 m is 0.1 arcsec, beyond "
     "any observatory",
     field<double>([](Config& c, std::size_t i) { return &c.atmosphere.r0; }),
     {positive(), physical(0.02, 1.0,
                   "the Fried parameter at 500 nm; 0.02 m is 5 arcsec of seeing and 1 m is 0.1 "
                   "arcsec, beyond any observatory's range (it also sets the prior's strength)")}},
    {"atmosphere", "L0", "m", "m",
     "in [1, 1e5]",
     "outer scale; sites measure 10 to 100 m",
     field<double>([](Config& c, std::size_t i) { return &c.atmosphere.L0; }),
     {positive(), physical(1, 1e5,
                   "the outer scale; sites measure 10 to 100 m, and below 1 m the prior would "
                   "remove the turbulence a subaperture pair sees")}},
    {"atmosphere", "wavelength", "m", "m",
     "> 0",
     "reference wavelength of r0 and of all phases",
     field<double>([](Config& c, std::size_t i) { return &c.atmosphere.wavelength; }),
     {positive()}},
    {"atmosphere", "altitudes", "m", "m",
     "non-empty, >= 0, below `lgs.height`",
     "altitudes of the simulated layers",
     field<std::vector<double>>([](Config& c, std::size_t i) { return &c.atmosphere.altitudes; }),
     {each_non_negative()}},
    {"atmosphere", "cn2_percent", "%", nullptr,
     "same length as `altitudes`, >= 0, sum 100 within 1 %",
     "Cn2 fraction of each simulated layer",
     field<std::vector<double>>([](Config& c, std::size_t i) { return &c.atmosphere.cn2_percent; }),
     {each_non_negative()}},
    {"atmosphere", "wind_speeds", "m/s", "m/s",
     "same length as `altitudes`, >= 0",
     "wind speed of each simulated layer",
     field<std::vector<double>>([](Config& c, std::size_t i) { return &c.atmosphere.wind_speeds; }),
     {each_non_negative()}},
    {"atmosphere", "seed", "-", nullptr,
     "integer in [0, 4294967295]",
     "seed for the wind directions and the phase screens",
     field<unsigned>([](Config& c, std::size_t i) { return &c.atmosphere.seed; }),
     {}},
    {"loop", "mode", "-", "\"open\" or \"closed\"",
     "`\"open\"` or `\"closed\"`",
     "open loop, or closed loop with pseudo-open-loop slopes (Algorithm 1)",
     field<std::string>([](Config& c, std::size_t i) { return &c.loop.mode; }),
     {one_of("open|closed")}},
    {"loop", "rate_hz", "Hz", nullptr,
     "> 0",
     "frame rate",
     field<double>([](Config& c, std::size_t i) { return &c.loop.rate_hz; }),
     {positive()}},
    {"loop", "delay_frames", "frames", nullptr,
     "integer in [1, 100]",
     "loop delay: the slopes of frame i saw the commands of frame i - delay (2 in the paper)",
     field<int>([](Config& c, std::size_t i) { return &c.loop.delay_frames; }),
     {int_range(1, 100)}},
    {"loop", "gain", "-", nullptr,
     "[0, 1]",
     "integrator gain",
     field<double>([](Config& c, std::size_t i) { return &c.loop.gain; }),
     {closed(0.0, 1.0)}},
    {"loop", "iterations", "-", "PCG iterations per frame",
     "integer in [1, 50]",
     "PCG iterations per frame",
     field<int>([](Config& c, std::size_t i) { return &c.loop.iterations; }),
     {int_range(1, 50)}},
    {"reconstructor", "alpha", "-", nullptr,
     "in [1e-6, 1e6]",
     "weight of the prior in M (our units, tuned in the simulator); beyond six decades one of the "
     "two terms of M is below float32's 7 digits",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.alpha; }),
     {positive(), physical(1e-6, 1e6,
                   "the prior's weight against the noise (MAP is 1); beyond six decades one of "
                   "the two terms of M is below float32's 7 digits and the solution is noise or "
                   "zero")}},
    {"reconstructor", "alpha_eta", "-", nullptr,
     "[0, 1]",
     "weight of the LGS spot elongation in the noise model",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.alpha_eta; }),
     {closed(0.0, 1.0)}},
    {"reconstructor", "tau", "-", nullptr,
     "in [0, 1e6]",
     "threshold of the Jacobi preconditioner, paper eq. (12); the paper's 1e5 is in its units and "
     "turns J into a multiple of I in ours",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.tau; }),
     {non_negative(), physical(0, 1e6,
                   "the Jacobi threshold relative to alpha (tuned: 0.3 to 1); beyond 1e6 the "
                   "preconditioner's floor swamps M in float32")}},
    {"reconstructor", "prior_scale", "-", nullptr,
     "in [1e-3, 1e3]",
     "calibration constant on the prior D (docs/mathematics.md, Wavelets W and the prior D); 0.35 "
     "= 1/2.83 from the measured coefficient variances of simulated layers "
     "(docs/prior-calibration.md)",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.prior_scale; }),
     {positive(), physical(1e-3, 1e3,
                   "the calibration factor on the prior's D (calibrated: 0.35); three decades "
                   "away the prior no longer describes von Karman turbulence")}},
    {"reconstructor", "tip_tilt_removal", "bool", nullptr,
     "true / false",
     "apply (I - T) C^-1 (I - T) to the LGS slopes",
     field<bool>([](Config& c, std::size_t i) { return &c.reconstructor.tip_tilt_removal; }),
     {}},
    {"reconstructor", "model_error_lgs", "rad^2", "rad^2 per slope, added to the photon noise",
     "in [0, 1e4]",
     "model-error variance of every LGS slope (500 nm phase difference across d), added to the "
     "photon noise in C_g before the elongation inverse and the tip-tilt removal "
     "(docs/mathematics.md, Noise C_eta); 0 = photon noise only",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.model_error_lgs; }),
     {non_negative(), physical(0, 1e4, kModelErrorPhysics)}},
    {"reconstructor", "model_error_ngs", "rad^2", "rad^2 per slope, added to the photon noise",
     "in [0, 1e4]",
     "model-error variance of every NGS slope (mean of fine slopes, same unit), added to the "
     "photon noise in C_g (docs/mathematics.md, Noise C_eta); 0 = photon noise only",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.model_error_ngs; }),
     {non_negative(), physical(0, 1e4, kModelErrorPhysics)}},
    {"reconstructor", "model_error_shape", "-", "\"isotropic\" or \"elongated\"",
     "\"isotropic\" / \"elongated\"",
     "shape of the LGS model error per subaperture: isotropic adds model_error_lgs I, elongated "
     "model_error_lgs (I + k beta beta^T) in the shape of the photon covariance (docs/mathematics.md, "
     "Noise C_eta)",
     field<std::string>([](Config& c, std::size_t i) { return &c.reconstructor.model_error_shape; }),
     {one_of("isotropic|elongated")}},
    {"reconstructor", "bad_frames", "-", "\"strict\" or \"predict\"",
     "\"strict\" / \"predict\"",
     "what a frame with a bad WFS does (docs/reliability.md): strict refuses non-finite slopes "
     "and missing WFSs; predict replaces the WFS by the model's prediction for that frame",
     field<std::string>([](Config& c, std::size_t i) { return &c.reconstructor.bad_frames; }),
     {one_of("strict|predict")}},
    {"reconstructor", "wfs_field_of_view_arcsec", "arcsec", "of a subaperture",
     "in [0.1, 3600]",
     "field of view of one Shack-Hartmann subaperture (MAORY's LGS WFS: about 16 arcsec); sets "
     "the default saturation limit and bounds the spot sizes",
     field<double>([](Config& c, std::size_t i) {
        return &c.reconstructor.wfs_field_of_view_arcsec;
      }),
     {physical(0.1, 3600,
                   "the field of view of one Shack-Hartmann subaperture (MAORY's LGS WFS: about "
                   "16 arcsec)")}},
    {"reconstructor", "saturation_limit_arcsec", "arcsec", "0 = half the field of view",
     ">= 0",
     "largest tilt across a subaperture a slope can measure; 0 = half the field of view (below). "
     "A WFS with a larger slope counts as saturated: predict replaces it for that frame, and "
     "`fewha reconstruct` refuses such slopes under strict",
     field<double>([](Config& c, std::size_t i) {
        return &c.reconstructor.saturation_limit_arcsec;
      }),
     {non_negative()}},
    {"reconstructor", "dm_stroke_um", "um", "wavefront; beyond it the loop is reset",
     "in [0.1, 1000]",
     "DM stroke as wavefront (optical path; about the ELT M4's); a command beyond it cannot be "
     "applied, and the reconstructor then resets its solver and the commands to a flat DM "
     "(docs/reliability.md)",
     field<double>([](Config& c, std::size_t i) { return &c.reconstructor.dm_stroke_um; }),
     {positive(), physical(0.1, 1000,
                   "the DM stroke as wavefront; deformable mirrors have a few to a few hundred "
                   "um")}},
    {"science", "wavelength", "m", "m",
     "> 0",
     "evaluation wavelength (K band)",
     field<double>([](Config& c, std::size_t i) { return &c.science.wavelength; }),
     {positive()}},
    {"science", "offsets_arcsec", "arcsec", nullptr,
     "non-empty, finite",
     "off-axis distances of the science directions",
     field<std::vector<double>>([](Config& c, std::size_t i) { return &c.science.offsets_arcsec; }),
     {each_finite()}},
    {"sim", "samples_per_subap", "-", "phase samples per subaperture side",
     "integer in [1, 16]",
     "phase samples per subaperture side of the simulator's grid (spacing d / samples)",
     field<int>([](Config& c, std::size_t i) { return &c.sim.samples_per_subap; }),
     {int_range(1, 16)}},
    {"sim", "profile_layers", "-", "0 = full profile",
     "integer in [0, number of profile layers]",
     "0: the full `[atmosphere]` profile (35 layers); k: compressed to k layers of about equal "
     "Cn2 (\"eso35-compressed-k\")",
     field<int>([](Config& c, std::size_t i) { return &c.sim.profile_layers; }),
     {}},
    {"sim", "subharmonics", "bool", nullptr,
     "true / false",
     "low-frequency compensation of the FFT phase screens",
     field<bool>([](Config& c, std::size_t i) { return &c.sim.subharmonics; }),
     {}},
    {"sim", "lgs_tip_tilt_rms_arcsec", "arcsec", nullptr,
     ">= 0",
     "random LGS tip-tilt jitter per frame and axis (unknown to every reconstructor)",
     field<double>([](Config& c, std::size_t i) { return &c.sim.lgs_tip_tilt_rms_arcsec; }),
     {non_negative()}},
    {"sim", "psf_padding", "-", nullptr,
     "[1, 8]",
     "FFT size / pupil samples of the science PSFs (2 = Nyquist)",
     field<double>([](Config& c, std::size_t i) { return &c.sim.psf_padding; }),
     {closed(1.0, 8.0)}},
    {"sim", "warmup_frames", "frames", nullptr,
     "integer >= 0",
     "frames left out of the long exposures",
     field<int>([](Config& c, std::size_t i) { return &c.sim.warmup_frames; }),
     {int_min(0)}},
    {"sim", "ls_condition", "-", nullptr,
     "[1, 1e12]",
     "least squares: eigenvalues of D^T D below max / ls_condition are cut",
     field<double>([](Config& c, std::size_t i) { return &c.sim.ls_condition; }),
     {closed(1.0, 1e12)}},
    {"sim", "ls_gain", "-", nullptr,
     "[0, 1]",
     "least squares: integrator gain",
     field<double>([](Config& c, std::size_t i) { return &c.sim.ls_gain; }),
     {closed(0.0, 1.0)}},
    {"sim", "noise_seed", "-", nullptr,
     "unsigned",
     "WFS noise and LGS jitter (the phase screens use `atmosphere.seed`)",
     field<unsigned>([](Config& c, std::size_t i) { return &c.sim.noise_seed; }),
     {}},
  };
}

std::string default_text(const ConfigKey& key) {
  Config defaults;
  const std::string table = key.table;
  std::string text;
  const std::size_t n = table_entries(defaults, table);
  for (std::size_t i = 0; i < n; ++i) {
    if (i) text += ", ";
    std::visit(
        [&](auto get) {
          using T = std::remove_pointer_t<decltype(get(defaults, i))>;
          const T& v = *get(defaults, i);
          if constexpr (std::is_same_v<T, double>) {
            text += format_config_double(v, true);
          } else if constexpr (std::is_same_v<T, bool>) {
            text += v ? "true" : "false";
          } else if constexpr (std::is_same_v<T, std::string>) {
            text += "`\"" + v + "\"`";
          } else if constexpr (std::is_same_v<T, std::vector<double>>) {
            // Long arrays (the 35-layer profile) are named, not listed: `--dump` prints them.
            if (v.size() > 8) {
              text += std::to_string(v.size()) + " values (the ESO 35-layer median profile)";
            } else {
              text += "[";
              for (std::size_t k = 0; k < v.size(); ++k)
                text += (k ? ", " : "") + format_config_double(v[k], false);
              text += "]";
            }
          } else {
            text += std::to_string(v);
          }
        },
        key.field);
  }
  return text;
}

}  // namespace

const char* ConfigKey::type_name() const {
  switch (field.index()) {
    case 0: return "number";
    case 1: return "integer";
    case 2: return "integer >= 0";
    case 3: return "boolean";
    case 4: return "string";
    default: return "array of numbers";
  }
}

const std::vector<ConfigKey>& config_keys() {
  static const std::vector<ConfigKey> keys = make_keys();
  return keys;
}

const std::vector<ConfigTable>& config_tables() {
  static const std::vector<ConfigTable> tables = [] {
    std::vector<ConfigTable> t;
    for (const ConfigKey& k : config_keys()) {
      const std::string name = k.table;
      if (t.empty() || name != t.back().name)
        t.push_back({k.table, name == "layers" || name == "dms"});
    }
    return t;
  }();
  return tables;
}

std::size_t table_entries(const Config& cfg, const std::string& table) {
  if (table == "layers") return cfg.layers.size();
  if (table == "dms") return cfg.dms.size();
  return 1;
}

void resize_table(Config& cfg, const std::string& table, std::size_t entries) {
  if (table == "layers") cfg.layers.assign(entries, LayerConfig{});
  else if (table == "dms") cfg.dms.assign(entries, DmConfig{});
  else if (entries != 1) throw std::logic_error("resize_table: " + table + " is not an array");
}

std::string config_keys_markdown(const std::string& table) {
  const bool array = table == "layers" || table == "dms";
  std::string md = std::string("| key | type | unit | ") + (array ? "MAORY" : "default") +
                   " | allowed | meaning |\n|---|---|---|---|---|---|\n";
  for (const ConfigKey& k : config_keys()) {
    if (table != k.table) continue;
    md += std::string("| `") + k.name + "` | " + k.type_name() + " | " + k.unit + " | " +
          default_text(k) + " | " + k.allowed + " | " + k.help + " |\n";
  }
  return md;
}

// Shortest %g text (15, 16 or 17 significant digits) that reads back to exactly `v`, with a tidy
// exponent ("5.89e-7", not "5.89e-07").
std::string format_config_double(double v, bool as_toml_float) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[40];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  const auto e = s.find('e');
  if (e != std::string::npos) {
    std::string exponent = s.substr(e + 1);
    const bool negative = exponent[0] == '-';
    std::size_t first = (exponent[0] == '-' || exponent[0] == '+') ? 1 : 0;
    while (first + 1 < exponent.size() && exponent[first] == '0') ++first;
    s = s.substr(0, e) + "e" + (negative ? "-" : "") + exponent.substr(first);
  } else if (as_toml_float && s.find('.') == std::string::npos) {
    s += ".0";
  }
  return s;
}

}  // namespace fewha
