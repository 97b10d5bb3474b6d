#include "core/units.hpp"

#include <cmath>

#include "core/system.hpp"

namespace fewha {

double slope_rad_per_arcsec(const Config& cfg) {
  const double d = cfg.telescope.diameter / cfg.telescope.n_sub;
  return 2.0 * M_PI * d * kArcsec / cfg.atmosphere.wavelength;
}

double command_metres_per_rad(const Config& cfg) { return cfg.atmosphere.wavelength / (2.0 * M_PI); }

}  // namespace fewha
