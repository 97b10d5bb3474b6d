#include "core/geometry.hpp"

#include <algorithm>

namespace fewha {

namespace {

// Centre of subaperture (row, col) of an n x n grid of size `side` each, centred on the axis.
double centre(int index, int n, double side) { return (index + 0.5 - 0.5 * n) * side; }

}  // namespace

std::vector<GeometryArray> system_geometry(const System& sys) {
  std::vector<GeometryArray> out;
  const int n = sys.n_sub;
  const double d = sys.subap_size;
  const std::size_t n_active = sys.sh.active.size();

  GeometryArray mask{"lgs_subaperture_mask", {std::size_t(n), std::size_t(n)}, {}, "",
                     "1 where a fine subaperture is active (row y, column x), shared by the LGS "
                     "WFSs; the NGS sensor bins it"};
  mask.data.assign(sys.subap_active.begin(), sys.subap_active.end());
  out.push_back(mask);

  GeometryArray centres{"lgs_subaperture_centres", {n_active, 2}, {}, "m",
                        "x, y of each active fine subaperture's centre, in slope order"};
  for (int idx : sys.sh.active) {
    centres.data.push_back(centre(idx % n, n, d));
    centres.data.push_back(centre(idx / n, n, d));
  }
  out.push_back(centres);

  const int n_big = sys.config.ngs.n_sub, width = n / std::max(1, n_big);
  std::vector<int> big_of_slope;  // big subaperture (row-major) of each NGS big active index
  if (sys.n_ngs() > 0) {
    GeometryArray big_mask{"ngs_subaperture_mask", {std::size_t(n_big), std::size_t(n_big)},
                           std::vector<double>(std::size_t(n_big) * n_big, 0.0), "",
                           "1 where a big subaperture of the low-order NGS sensor is active"};
    GeometryArray big_centres{"ngs_subaperture_centres",
                              {sys.ngs_binning.members.size(), 2}, {}, "m",
                              "x, y of each active big subaperture's centre, in NGS slope order"};
    for (const std::vector<int>& members : sys.ngs_binning.members) {
      const int idx = sys.sh.active[members.front()];
      const int row = idx / n / width, col = idx % n / width;
      big_of_slope.push_back(row * n_big + col);
      big_mask.data[std::size_t(row) * n_big + col] = 1.0;
      big_centres.data.push_back(centre(col, n_big, d * width));
      big_centres.data.push_back(centre(row, n_big, d * width));
    }
    out.push_back(big_mask);
    out.push_back(big_centres);
  }

  GeometryArray order{"slope_order", {sys.n_slopes, 4}, {}, "",
                      "for each slope of the concatenated slope vector: WFS index, axis (0 = x, "
                      "1 = y), row and column of its subaperture (fine grid for an LGS, big grid "
                      "for an NGS)"};
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    const WavefrontSensor& w = sys.wfs[g];
    const std::size_t half = static_cast<std::size_t>(w.n_slopes) / 2;
    for (std::size_t k = 0; k < static_cast<std::size_t>(w.n_slopes); ++k) {
      const std::size_t i = k % half;
      int row, col;
      if (w.is_lgs()) {
        row = sys.sh.active[i] / n;
        col = sys.sh.active[i] % n;
      } else {
        row = big_of_slope[i] / n_big;
        col = big_of_slope[i] % n_big;
      }
      order.data.insert(order.data.end(), {double(g), k < half ? 0.0 : 1.0, double(row),
                                           double(col)});
    }
  }
  out.push_back(order);

  GeometryArray dirs{"guide_star_directions", {sys.wfs.size(), 2}, {}, "rad",
                     "theta_x, theta_y of each WFS's guide star (LGSs first)"};
  GeometryArray heights{"guide_star_heights", {sys.wfs.size()}, {}, "m",
                        "altitude of each guide star; +inf for an NGS"};
  for (const WavefrontSensor& w : sys.wfs) {
    dirs.data.push_back(w.theta_x);
    dirs.data.push_back(w.theta_y);
    heights.data.push_back(w.height);
  }
  out.push_back(dirs);
  out.push_back(heights);

  for (std::size_t m = 0; m < sys.dms.size(); ++m) {
    const DmGrid& dm = sys.dms[m];
    GeometryArray act{"dm" + std::to_string(m) + "_actuators", {dm.size(), 2}, {}, "m",
                      "x, y of each actuator of DM " + std::to_string(m) +
                          " in command order (row-major, y rows, x columns)"};
    for (int r = 0; r < dm.n_act; ++r)
      for (int c = 0; c < dm.n_act; ++c) {
        act.data.push_back(dm.origin() + c * dm.pitch);
        act.data.push_back(dm.origin() + r * dm.pitch);
      }
    out.push_back(act);
  }
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& g = sys.layers[l];
    GeometryArray nodes{"layer" + std::to_string(l) + "_nodes", {std::size_t(g.n)}, {}, "m",
                        "node coordinates of layer " + std::to_string(l) +
                            " along x (the same along y); the layer is n x n, row-major"};
    for (int k = 0; k < g.n; ++k) nodes.data.push_back(g.origin() + k * g.spacing);
    out.push_back(nodes);
  }
  return out;
}

}  // namespace fewha
