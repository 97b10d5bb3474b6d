// Builds the discretised AO system from a Config (docs/mathematics.md, Grids to Noise C_eta; see
// core/system.hpp).
#include "core/system.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "core/memory_estimate.hpp"

namespace fewha {
namespace {

constexpr double kPi = 3.141592653589793238462643;
constexpr double kDeg = kPi / 180.0;

// Antiderivative of sqrt(R^2 - x^2) on [-R, R].
double half_chord_integral(double R, double x) {
  const double u = std::clamp(x / R, -1.0, 1.0);
  const double xc = u * R;
  return 0.5 * (xc * std::sqrt(std::max(0.0, R * R - xc * xc)) + R * R * std::asin(u));
}

// Exact area of the disk of radius R (centred at the origin) inside [x0, x1] x [y0, y1]:
// integrate over x the length of [y0, y1] cut by [-s(x), s(x)], s = sqrt(R^2 - x^2). Between the
// breakpoints (where s(x) = |y0| or |y1|) each bound of the cut is either a constant or +-s.
double disk_rectangle_area(double R, double x0, double x1, double y0, double y1) {
  if (R <= 0) return 0.0;
  x0 = std::max(x0, -R);
  x1 = std::min(x1, R);
  if (x1 <= x0 || y1 <= y0) return 0.0;
  std::vector<double> cuts = {x0, x1};
  for (double y : {y0, y1}) {
    if (std::abs(y) < R) {
      const double xb = std::sqrt(R * R - y * y);
      for (double c : {-xb, xb})
        if (c > x0 && c < x1) cuts.push_back(c);
    }
  }
  std::sort(cuts.begin(), cuts.end());
  double area = 0.0;
  for (std::size_t p = 0; p + 1 < cuts.size(); ++p) {
    const double a = cuts[p], b = cuts[p + 1];
    if (b <= a) continue;
    const double m = 0.5 * (a + b);
    const double s = std::sqrt(std::max(0.0, R * R - m * m));
    if (std::min(y1, s) <= std::max(y0, -s)) continue;  // the strip misses the disk here
    const double chord = half_chord_integral(R, b) - half_chord_integral(R, a);
    const double upper = (y1 < s) ? y1 * (b - a) : chord;
    const double lower = (y0 > -s) ? y0 * (b - a) : -chord;
    area += upper - lower;
  }
  return area;
}

// Fraction of subaperture (row i, column j) inside the annulus (docs/mathematics.md, Grids).
double annulus_fraction(int i, int j, int n_sub, double d, double r_out, double r_in) {
  const double x0 = (j - 0.5 * n_sub) * d, y0 = (i - 0.5 * n_sub) * d;
  const double inside = disk_rectangle_area(r_out, x0, x0 + d, y0, y0 + d) -
                        disk_rectangle_area(r_in, x0, x0 + d, y0, y0 + d);
  return inside / (d * d);
}

std::string metres(double v) {
  std::ostringstream os;
  os << v << " m";
  return os.str();
}

// 1-D plan of the map x -> scale x + shift, sampled on the pupil corners x_p = (p - n_sub/2) d
// (or any grid given by out_n, out_x0, out_step), onto a grid with n nodes from origin, step.
kernels::Interp1D mapped_axis(int out_n, double out_x0, double out_step, double scale, double shift,
                              int in_n, double in_origin, double in_step, bool must_fit) {
  return kernels::make_interp_1d(out_n, scale * out_x0 + shift, scale * out_step, in_n, in_origin,
                                 in_step, must_fit);
}

// Cone scale 1 - h/H (1 for an NGS at infinite height).
double cone_scale(double altitude, double height) {
  return std::isinf(height) ? 1.0 : 1.0 - altitude / height;
}

void build_pupil(System& sys) {
  const TelescopeConfig& t = sys.config.telescope;
  if (!(t.diameter > 0)) throw ConfigError("telescope.diameter must be > 0, got " + metres(t.diameter));
  if (t.n_sub < 1) throw ConfigError("telescope.n_sub must be >= 1, got " + std::to_string(t.n_sub));
  if (!(t.obstruction_ratio >= 0 && t.obstruction_ratio < 1))
    throw ConfigError("telescope.obstruction_ratio must be in [0, 1), got " +
                      std::to_string(t.obstruction_ratio));
  sys.diameter = t.diameter;
  sys.n_sub = t.n_sub;
  sys.subap_size = t.diameter / t.n_sub;
  sys.pupil_n = t.n_sub + 1;
  const double r_out = 0.5 * t.diameter, r_in = 0.5 * t.obstruction_ratio * t.diameter;
  sys.subap_active.assign(static_cast<std::size_t>(t.n_sub) * t.n_sub, 0);
  sys.sh.n_sub = t.n_sub;
  sys.sh.active.clear();
  // "At least half": a tiny tolerance keeps an exact half (possible by symmetry) active.
  for (int i = 0; i < t.n_sub; ++i)
    for (int j = 0; j < t.n_sub; ++j)
      if (annulus_fraction(i, j, t.n_sub, sys.subap_size, r_out, r_in) >= 0.5 - 1e-12) {
        sys.subap_active[static_cast<std::size_t>(i) * t.n_sub + j] = 1;
        sys.sh.active.push_back(i * t.n_sub + j);
      }
  if (sys.sh.active.empty()) throw ConfigError("telescope: no active subaperture");
  kernels::finalize_plan(sys.sh);  // per-row runs of active subapertures for the SIMD kernels
}

void build_ngs_binning(System& sys) {
  const int n_big = sys.config.ngs.n_sub;
  if (sys.config.ngs.count == 0) {
    sys.ngs_binning = {};
    sys.ngs_binning.n_fine_active = sys.sh.n_active();
    kernels::finalize_ngs_binning(sys.ngs_binning);
    return;
  }
  if (n_big < 1 || sys.n_sub % n_big != 0)
    throw ConfigError("ngs.n_sub = " + std::to_string(n_big) + " must divide telescope.n_sub = " +
                      std::to_string(sys.n_sub));
  const int width = sys.n_sub / n_big;
  std::vector<std::vector<int>> per_big(static_cast<std::size_t>(n_big) * n_big);
  for (int a = 0; a < sys.sh.n_active(); ++a) {
    const int i = sys.sh.active[a] / sys.n_sub, j = sys.sh.active[a] % sys.n_sub;
    per_big[static_cast<std::size_t>(i / width) * n_big + j / width].push_back(a);
  }
  sys.ngs_binning.n_fine_active = sys.sh.n_active();
  sys.ngs_binning.members.clear();
  for (auto& m : per_big)  // row-major over big subapertures, active when not empty
    if (!m.empty()) sys.ngs_binning.members.push_back(std::move(m));
  kernels::finalize_ngs_binning(sys.ngs_binning);  // member runs, unbinned list: the variants
}

void build_wavefront_sensors(System& sys) {
  const Config& c = sys.config;
  const double lambda_ref = c.atmosphere.wavelength;
  if (static_cast<int>(c.lgs.azimuths_deg.size()) != c.lgs.count)
    throw ConfigError("lgs.azimuths_deg has " + std::to_string(c.lgs.azimuths_deg.size()) +
                      " entries, lgs.count = " + std::to_string(c.lgs.count));
  if (static_cast<int>(c.ngs.azimuths_deg.size()) != c.ngs.count)
    throw ConfigError("ngs.azimuths_deg has " + std::to_string(c.ngs.azimuths_deg.size()) +
                      " entries, ngs.count = " + std::to_string(c.ngs.count));
  sys.wfs.clear();
  std::size_t offset = 0;
  const double r_lgs = 0.5 * c.lgs.asterism_diameter_arcsec * kArcsec;
  const double r_launch = c.lgs.launch_radius < 0 ? 0.5 * sys.diameter : c.lgs.launch_radius;
  for (int g = 0; g < c.lgs.count; ++g) {
    WavefrontSensor w;
    w.kind = WavefrontSensor::Kind::lgs;
    w.label = "LGS" + std::to_string(g + 1);
    const double az = c.lgs.azimuths_deg[g] * kDeg;
    w.theta_x = r_lgs * std::cos(az);
    w.theta_y = r_lgs * std::sin(az);
    w.height = c.lgs.height;
    w.launch_x = r_launch * std::cos(az);
    w.launch_y = r_launch * std::sin(az);
    w.photons = c.lgs.photons;
    w.spot_fwhm = c.lgs.spot_fwhm_arcsec * kArcsec;
    w.sigma = slope_noise_sigma(sys.subap_size, w.spot_fwhm, w.photons, lambda_ref);
    w.n_slopes = 2 * sys.sh.n_active();
    w.slope_offset = offset;
    offset += w.n_slopes;
    sys.wfs.push_back(std::move(w));
  }
  const double r_ngs = 0.5 * c.ngs.asterism_diameter_arcsec * kArcsec;
  for (int g = 0; g < c.ngs.count; ++g) {
    WavefrontSensor w;
    w.kind = WavefrontSensor::Kind::ngs;
    w.label = "NGS" + std::to_string(g + 1);
    const double az = c.ngs.azimuths_deg[g] * kDeg;
    w.theta_x = r_ngs * std::cos(az);
    w.theta_y = r_ngs * std::sin(az);
    w.height = kInfiniteHeight;
    w.photons = c.ngs.photons;
    // Diffraction-limited spot of the big subaperture unless configured (docs/mathematics.md, The
    // MAORY default configuration).
    w.spot_fwhm = c.ngs.spot_fwhm_arcsec > 0 ? c.ngs.spot_fwhm_arcsec * kArcsec
                                             : c.ngs.wavelength / (sys.diameter / c.ngs.n_sub);
    // Slopes are means of fine slopes, so they are in units of the fine subaperture d (2.4).
    w.sigma = slope_noise_sigma(sys.subap_size, w.spot_fwhm, w.photons, lambda_ref);
    w.n_slopes = 2 * sys.ngs_binning.n_big_active();
    w.slope_offset = offset;
    offset += w.n_slopes;
    sys.wfs.push_back(std::move(w));
  }
  sys.n_slopes = offset;
}

void build_grids(System& sys) {
  const Config& c = sys.config;
  if (c.layers.empty()) throw ConfigError("layers: at least one layer is required");
  if (c.dms.size() != c.layers.size())
    throw ConfigError("dms: " + std::to_string(c.dms.size()) + " mirrors for " +
                      std::to_string(c.layers.size()) + " layers (dms[l] is conjugated to layers[l])");
  sys.layers.clear();
  std::size_t offset = 0;
  for (std::size_t l = 0; l < c.layers.size(); ++l) {
    const LayerConfig& lc = c.layers[l];
    if (lc.levels < 1 || lc.levels > 14 || !(lc.spacing > 0))
      throw ConfigError("layers[" + std::to_string(l) + "]: levels must be in [1, 14] and spacing > 0");
    LayerGrid g;
    g.altitude = lc.altitude;
    g.cn2_fraction = lc.cn2_fraction;
    g.levels = lc.levels;
    g.n = 1 << lc.levels;
    g.spacing = lc.spacing;
    g.offset = offset;
    offset += g.size();
    sys.layers.push_back(g);
  }
  sys.n_coeffs = offset;
  sys.dms.clear();
  offset = 0;
  for (std::size_t m = 0; m < c.dms.size(); ++m) {
    const DmConfig& dc = c.dms[m];
    if (dc.actuators < 2 || !(dc.pitch > 0))
      throw ConfigError("dms[" + std::to_string(m) + "]: actuators must be >= 2 and pitch > 0");
    DmGrid g;
    g.altitude = dc.altitude;
    g.n_act = dc.actuators;
    g.pitch = dc.pitch;
    g.offset = offset;
    offset += g.size();
    sys.dms.push_back(g);
  }
  sys.n_actuators = offset;
}

void build_interpolation_plans(System& sys) {
  const double x0 = -0.5 * sys.n_sub * sys.subap_size;  // pupil corner p = 0
  const double d = sys.subap_size;
  sys.layer_to_pupil.assign(sys.wfs.size(), {});
  sys.dm_to_pupil.assign(sys.wfs.size(), {});
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    const WavefrontSensor& w = sys.wfs[g];
    for (std::size_t l = 0; l < sys.layers.size(); ++l) {
      const LayerGrid& lay = sys.layers[l];
      const double scale = cone_scale(lay.altitude, w.height);
      if (!(scale > 0))
        throw ConfigError("layer " + std::to_string(l) + " (" + metres(lay.altitude) +
                          ") is not below guide star " + w.label + " (" + metres(w.height) + ")");
      kernels::BilinearPlan plan;
      plan.in_n = lay.n;
      plan.out_n = sys.pupil_n;
      try {
        plan.x = mapped_axis(sys.pupil_n, x0, d, scale, lay.altitude * w.theta_x, lay.n,
                             lay.origin(), lay.spacing, true);
        plan.y = mapped_axis(sys.pupil_n, x0, d, scale, lay.altitude * w.theta_y, lay.n,
                             lay.origin(), lay.spacing, true);
      } catch (const std::out_of_range& e) {
        std::ostringstream os;
        os << "guide star " << w.label << " footprint on layer " << l << " (" << lay.altitude
           << " m) leaves the layer grid: footprint x in [" << scale * x0 + lay.altitude * w.theta_x
           << ", " << -scale * x0 + lay.altitude * w.theta_x << "], y in ["
           << scale * x0 + lay.altitude * w.theta_y << ", " << -scale * x0 + lay.altitude * w.theta_y
           << "] m, grid nodes span [" << lay.origin() << ", "
           << lay.origin() + (lay.n - 1) * lay.spacing << "] m (" << e.what() << ")";
        throw ConfigError(os.str());
      }
      sys.layer_to_pupil[g].push_back(std::move(plan));
    }
    for (const DmGrid& dm : sys.dms) {
      const double scale = cone_scale(dm.altitude, w.height);
      kernels::BilinearPlan plan;
      plan.in_n = dm.n_act;
      plan.out_n = sys.pupil_n;
      plan.x = mapped_axis(sys.pupil_n, x0, d, scale, dm.altitude * w.theta_x, dm.n_act,
                           dm.origin(), dm.pitch, false);
      plan.y = mapped_axis(sys.pupil_n, x0, d, scale, dm.altitude * w.theta_y, dm.n_act,
                           dm.origin(), dm.pitch, false);
      sys.dm_to_pupil[g].push_back(std::move(plan));
    }
  }
  // Fitting F: layer l sampled at the actuators of DM l (same altitude, so no cone or shift).
  sys.layer_to_dm.clear();
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& lay = sys.layers[l];
    const DmGrid& dm = sys.dms[l];
    kernels::BilinearPlan plan;
    plan.in_n = lay.n;
    plan.out_n = dm.n_act;
    plan.x = kernels::make_interp_1d(dm.n_act, dm.origin(), dm.pitch, lay.n, lay.origin(),
                                     lay.spacing, false);
    plan.y = plan.x;
    sys.layer_to_dm.push_back(std::move(plan));
  }
}

void build_noise_plans(System& sys) {
  for (WavefrontSensor& w : sys.wfs) {
    w.model_error = w.is_lgs() ? sys.config.reconstructor.model_error_lgs
                               : sys.config.reconstructor.model_error_ngs;
    w.noise = noise_weight_plan(sys, w, w.model_error);
  }
}

}  // namespace

// C_g^-1 (docs/mathematics.md, Noise C_eta): per LGS subaperture the Sherman-Morrison inverse of
// I + k beta beta^T, k = alpha_eta^2 / f^2, beta = (FWHM_Na / H^2)(xbar - x_LL). A model error m
// makes C = sigma^2 (I + k beta beta^T) + m I = (sigma^2 + m)(I + k' beta beta^T) with
// k' = k sigma^2 / (sigma^2 + m): the same form, so every kernel applies it unchanged. The
// "elongated" shape adds m (I + k beta beta^T) instead: (sigma^2 + m)(I + k beta beta^T).
kernels::NoiseWeightPlan noise_weight_plan(const System& sys, const WavefrontSensor& w,
                                           double model_error) {
  const Config& c = sys.config;
  const int n_sub = sys.n_sub;
  const double d = sys.subap_size;
  const double s2 = w.sigma * w.sigma;
  kernels::NoiseWeightPlan p;
  // m = 0 keeps the photon-only arithmetic (bitwise the results without the key).
  p.inv_sigma2 = model_error > 0 ? 1.0 / (s2 + model_error) : 1.0 / s2;
  if (!w.is_lgs()) {
    p.n_active = sys.ngs_binning.n_big_active();
    p.remove_tip_tilt = false;
    return p;
  }
  p.n_active = sys.sh.n_active();
  p.remove_tip_tilt = c.reconstructor.tip_tilt_removal;
  double k = c.reconstructor.alpha_eta * c.reconstructor.alpha_eta / (w.spot_fwhm * w.spot_fwhm);
  if (model_error > 0 && c.reconstructor.model_error_shape != "elongated")
    k *= s2 / (s2 + model_error);
  const double elong = c.lgs.na_fwhm / (w.height * w.height);
  p.wxx.resize(p.n_active);
  p.wxy.resize(p.n_active);
  p.wyy.resize(p.n_active);
  for (int a = 0; a < p.n_active; ++a) {
    const int i = sys.sh.active[a] / n_sub, j = sys.sh.active[a] % n_sub;
    const double xbar = (j + 0.5 - 0.5 * n_sub) * d, ybar = (i + 0.5 - 0.5 * n_sub) * d;
    const double bx = elong * (xbar - w.launch_x), by = elong * (ybar - w.launch_y);
    const double q = k / (1.0 + k * (bx * bx + by * by));
    p.wxx[a] = 1.0 - q * bx * bx;
    p.wxy[a] = -q * bx * by;
    p.wyy[a] = 1.0 - q * by * by;
  }
  return p;
}

int System::n_lgs() const {
  return static_cast<int>(std::count_if(wfs.begin(), wfs.end(), [](const auto& w) { return w.is_lgs(); }));
}

int System::n_ngs() const { return static_cast<int>(wfs.size()) - n_lgs(); }

double slope_noise_sigma(double subap_size, double spot_fwhm, double photons, double lambda_ref) {
  if (!(photons > 0)) throw ConfigError("photons must be > 0, got " + std::to_string(photons));
  // Centroid error of a spot of FWHM f (Gaussian sigma f / 2.355) with n photons, as an angle,
  // times 2 pi d / lambda_ref: the phase difference across the subaperture.
  return (2.0 * kPi * subap_size / lambda_ref) * spot_fwhm / (2.355 * std::sqrt(photons));
}

void set_photons(System& sys, double lgs_photons, double ngs_photons) {
  sys.config.lgs.photons = lgs_photons;
  sys.config.ngs.photons = ngs_photons;
  for (WavefrontSensor& w : sys.wfs) {
    w.photons = w.is_lgs() ? lgs_photons : ngs_photons;
    w.sigma = slope_noise_sigma(sys.subap_size, w.spot_fwhm, w.photons, sys.config.atmosphere.wavelength);
    if (w.model_error > 0)
      w.noise = noise_weight_plan(sys, w, w.model_error);
    else
      w.noise.inv_sigma2 = 1.0 / (w.sigma * w.sigma);
  }
}

System build_system(const Config& cfg) {
  require_memory_fits(cfg);  // a clear refusal instead of std::bad_alloc part-way
  System sys;
  sys.config = cfg;
  build_pupil(sys);
  build_ngs_binning(sys);
  build_grids(sys);
  build_wavefront_sensors(sys);
  build_interpolation_plans(sys);
  build_noise_plans(sys);
  return sys;
}

}  // namespace fewha
