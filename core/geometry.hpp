// The system's geometry as plain arrays, so that another simulator can feed this reconstructor
// (`fewha geometry`, the Python module's System.geometry(); docs/library.md lists them).
// Coordinates are metres in the pupil (x across columns, y down rows, docs/mathematics.md Grids);
// directions are radians on the sky.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/system.hpp"

namespace fewha {

struct GeometryArray {
  std::string name;                // file stem, e.g. "lgs_subaperture_centres"
  std::vector<std::size_t> shape;  // C order
  std::vector<double> data;
  std::string unit;                // "m", "rad", "" (flags, indices)
  std::string description;         // one sentence: what each row / value is
};

// In this order:
//   lgs_subaperture_mask     (n_sub, n_sub)       1 = active fine subaperture (every LGS WFS)
//   lgs_subaperture_centres  (n_active, 2)        x, y of each active subaperture, slope order
//   ngs_subaperture_mask     (n_big, n_big)       1 = active big subaperture (when NGSs exist)
//   ngs_subaperture_centres  (n_big_active, 2)
//   slope_order              (n_slopes, 4)        wfs, axis (0 x, 1 y), row, column of each slope
//   guide_star_directions    (n_wfs, 2)           theta_x, theta_y
//   guide_star_heights       (n_wfs,)             m, +inf for an NGS
//   dm<m>_actuators          (n_act^2, 2)         x, y of each actuator of DM m, command order
//   layer<l>_nodes           (n_l,)               node coordinates along x (= along y)
std::vector<GeometryArray> system_geometry(const System& sys);

}  // namespace fewha
