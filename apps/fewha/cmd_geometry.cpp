// `fewha geometry --config C --out DIR`: writes the system's geometry (core/geometry.hpp) as one
// array file each plus geometry.json describing them, so that another simulator can produce
// slopes in this reconstructor's order and apply its commands (docs/library.md).
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "apps/fewha/cli_common.hpp"
#include "apps/fewha/commands.hpp"
#include "core/config.hpp"
#include "core/geometry.hpp"
#include "core/system.hpp"
#include "core/units.hpp"

namespace fewha::cli {

namespace {

// JSON has no infinity: an NGS's height is null.
nlohmann::json height_json(double h) {
  return std::isfinite(h) ? nlohmann::json(h) : nlohmann::json(nullptr);
}

nlohmann::json describe_system(const System& sys, const std::string& ext,
                               const std::vector<GeometryArray>& arrays) {
  nlohmann::json j;
  j["config"] = sys.config.name;
  j["units"] = {
      {"length", "m"},
      {"angle", "rad"},
      {"slopes", "rad of phase difference at the reference wavelength across one subaperture"},
      {"commands", "rad of phase at the reference wavelength; corrected = incoming - DM phase"},
      {"reference_wavelength_m", sys.config.atmosphere.wavelength},
      {"slope_rad_per_arcsec", slope_rad_per_arcsec(sys.config)},
      {"command_metres_per_rad", command_metres_per_rad(sys.config)}};
  j["telescope"] = {{"diameter", sys.diameter}, {"n_sub", sys.n_sub},
                    {"subaperture_size", sys.subap_size}, {"n_active", sys.sh.n_active()}};
  j["sizes"] = {{"n_slopes", sys.n_slopes}, {"n_actuators", sys.n_actuators},
                {"n_coeffs", sys.n_coeffs}};
  for (const WavefrontSensor& w : sys.wfs)
    j["wfs"].push_back({{"label", w.label},
                        {"kind", w.is_lgs() ? "lgs" : "ngs"},
                        {"theta_x", w.theta_x},
                        {"theta_y", w.theta_y},
                        {"height", height_json(w.height)},
                        {"slope_offset", w.slope_offset},
                        {"n_slopes", w.n_slopes},
                        {"order", "x of every active subaperture, then y, in the order of " +
                                      std::string(w.is_lgs() ? "lgs" : "ngs") +
                                      "_subaperture_centres"}});
  for (std::size_t m = 0; m < sys.dms.size(); ++m) {
    const DmGrid& d = sys.dms[m];
    j["dms"].push_back({{"altitude", d.altitude}, {"n_act", d.n_act}, {"pitch", d.pitch},
                        {"command_offset", d.offset},
                        {"actuators", "dm" + std::to_string(m) + "_actuators" + ext}});
  }
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& g = sys.layers[l];
    j["layers"].push_back({{"altitude", g.altitude}, {"n", g.n}, {"spacing", g.spacing},
                           {"levels", g.levels}, {"offset", g.offset},
                           {"nodes", "layer" + std::to_string(l) + "_nodes" + ext}});
  }
  for (const GeometryArray& a : arrays)
    j["files"][a.name + ext] = {{"shape", a.shape}, {"dtype", "float64"}, {"unit", a.unit},
                                {"description", a.description}};
  return j;
}

}  // namespace

Runner register_geometry_command(CLI::App& app) {
  struct Args {
    std::string config, out, format = "npy";
  };
  auto a = std::make_shared<Args>();
  app.add_option("--config", a->config, "Shipped configuration name or TOML file")->required();
  app.add_option("--out", a->out, "Directory to write into (created when missing)")->required();
  app.add_option("--format", a->format, "Array files: npy or fits")
      ->check(CLI::IsMember({"npy", "fits"}))
      ->capture_default_str();
  app.footer(
      "Writes lgs_subaperture_mask, lgs_subaperture_centres, ngs_subaperture_mask and _centres "
      "(when the configuration has NGSs), slope_order, guide_star_directions, "
      "guide_star_heights, dm<m>_actuators, layer<l>_nodes (float64) and geometry.json, which "
      "lists each file's shape, unit and meaning and the sizes, units and offsets of the WFSs, "
      "DMs and layers. Lengths in m, angles in rad. All files appear together or none does.");
  return [a]() -> int {
    check_output_directory(a->out, "--out", true);
    const System sys = build_system(load_config(a->config));
    const std::vector<GeometryArray> arrays = system_geometry(sys);
    const std::string ext = "." + a->format;
    StagedOutputs outputs;
    for (const GeometryArray& g : arrays)
      outputs.add_npy(a->out + "/" + g.name + ext, g.shape, g.data.data());
    outputs.add_text(a->out + "/geometry.json", describe_system(sys, ext, arrays).dump(2) + "\n");
    outputs.commit();
    std::printf("geometry: config %s: %zu arrays (%s) and geometry.json in %s\n",
                sys.config.name.c_str(), arrays.size(), a->format.c_str(), a->out.c_str());
    return 0;
  };
}

}  // namespace fewha::cli
