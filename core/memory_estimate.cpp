#include "core/memory_estimate.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace fewha {

std::string byte_text(double bytes) {
  const char* units[] = {"B", "kB", "MB", "GB", "TB", "PB", "EB"};
  int u = 0;
  while (bytes >= 1000 && u < 6) {
    bytes /= 1000;
    ++u;
  }
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.3g %s", bytes, units[u]);
  return buf;
}

MemoryEstimate estimate_memory(const Config& cfg) {
  // In double: the sizes of an absurd configuration overflow any integer type.
  const double n_sub = cfg.telescope.n_sub;
  const double active = 0.785 * n_sub * n_sub;  // a filled circle of the square grid
  const double ngs_active = cfg.ngs.count * 0.785 * cfg.ngs.n_sub * cfg.ngs.n_sub;
  const double slopes = 2.0 * (cfg.lgs.count * active + ngs_active);
  double coeffs = 0;
  for (const LayerConfig& l : cfg.layers) coeffs += std::pow(4.0, l.levels);
  double actuators = 0;
  for (const DmConfig& d : cfg.dms) actuators += static_cast<double>(d.actuators) * d.actuators;

  // Subaperture mask (1 byte) and active indices (int); measured, pseudo-open-loop and DM slopes
  // (float); noise weights wxx, wxy, wyy per LGS subaperture (double).
  const double grid = n_sub * n_sub + 4.0 * active;
  const double slope_bytes = 3.0 * 4.0 * slopes + 3.0 * 8.0 * cfg.lgs.count * active;
  // c, b, b_prev, r, W^-1 c and the PCG's vectors (float), two stored directions per iteration,
  // the preconditioner's diagonal (double and float), the set-up's double operator.
  const double coeff_bytes =
      coeffs * (4.0 * (5 + 4 + 2.0 * cfg.loop.iterations) + 8.0 + 4.0 + 8.0 * 4);
  const double command_bytes = 4.0 * actuators * (cfg.loop.delay_frames + 3);

  MemoryEstimate e;
  e.bytes = grid + slope_bytes + coeff_bytes + command_bytes;
  e.breakdown = "subaperture grid " + byte_text(grid) + ", slopes and noise weights " +
                byte_text(slope_bytes) + ", wavelet coefficients " + byte_text(coeff_bytes) +
                ", DM commands " + byte_text(command_bytes);
  return e;
}

double physical_memory_bytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  return pages > 0 && page > 0 ? static_cast<double>(pages) * static_cast<double>(page) : 0.0;
}

void require_memory_fits(const Config& cfg) {
  const MemoryEstimate e = estimate_memory(cfg);
  const double physical = physical_memory_bytes();
  if (physical > 0 && e.bytes > physical)
    throw ConfigError("config " + cfg.name + " needs an estimated " + byte_text(e.bytes) +
                      " of memory (" + e.breakdown + ") but this machine has " +
                      byte_text(physical) +
                      " of physical memory: reduce telescope.n_sub or layers[*].levels");
}

}  // namespace fewha
