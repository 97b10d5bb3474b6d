// Configuration: reading TOML (with `base = "NAME"` inheritance), validation and the TOML dump.
// The schema mirrors the structs of core/config.hpp key for key; docs/configuration.md lists it.
#include "core/config.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace fewha {

// Defined in the source that CMake generates from configs/*.toml (cmake/embed_configs.cmake):
// shipped configuration name (file stem) -> TOML text.
const std::map<std::string, std::string>& shipped_configs();

namespace {

// ---------------------------------------------------------------------------------------------
// Number and string formatting

// Shortest %g text (15, 16 or 17 significant digits) that reads back to exactly `v`, with a tidy
// exponent ("5.89e-7", not "5.89e-07"). `as_toml_float` appends ".0" to integral values so that
// the TOML type stays floating point.
std::string format_double(double v, bool as_toml_float) {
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

std::string fmt(double v) { return format_double(v, false); }

// A TOML basic string literal.
std::string quote(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    if (c == '"') out += "\\\"";
    else if (c == '\\') out += "\\\\";
    else if (c < 0x20 || c == 0x7f) {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\u%04x", c);
      out += esc;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}

std::string join(const std::vector<std::string>& items, const char* sep) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) out += (i ? sep : "") + items[i];
  return out;
}

std::string shipped_list() { return join(shipped_config_names(), ", "); }

// ---------------------------------------------------------------------------------------------
// Reading TOML nodes into the structs

const char* type_name(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a float";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    default: return "nothing";
  }
}

// Errors while reading carry the origin and the TOML line: "tiny.toml:12: lgs.photons: ...".
[[noreturn]] void read_error(const std::string& origin, const toml::node* node,
                             const std::string& message) {
  std::string where = origin;
  if (node && node->source().begin.line > 0)
    where += ":" + std::to_string(node->source().begin.line);
  throw ConfigError(where + ": " + message);
}

[[noreturn]] void wrong_type(const std::string& origin, const toml::node& node,
                             const std::string& path, const std::string& expected) {
  read_error(origin, &node, path + ": expected " + expected + ", got " +
                                type_name(node));
}

// Integers are accepted where doubles are expected (TOML writes `diameter = 37` naturally).
void read_value(const toml::node& node, const std::string& path, const std::string& origin,
                double& out) {
  if (auto* f = node.as_floating_point()) out = f->get();
  else if (auto* i = node.as_integer()) out = static_cast<double>(i->get());
  else wrong_type(origin, node, path, "a number");
}

template <class Int>
void read_integer(const toml::node& node, const std::string& path, const std::string& origin,
                  Int& out, long long lo, long long hi) {
  auto* i = node.as_integer();
  if (!i) wrong_type(origin, node, path, "an integer");
  const long long v = i->get();
  if (v < lo || v > hi)
    read_error(origin, &node, path + " = " + std::to_string(v) + ": must be an integer in [" +
                                  std::to_string(lo) + ", " + std::to_string(hi) + "]");
  out = static_cast<Int>(v);
}

void read_value(const toml::node& node, const std::string& path, const std::string& origin,
                int& out) {
  read_integer(node, path, origin, out, INT_MIN, INT_MAX);
}

void read_value(const toml::node& node, const std::string& path, const std::string& origin,
                unsigned& out) {
  read_integer(node, path, origin, out, 0, UINT_MAX);
}

void read_value(const toml::node& node, const std::string& path, const std::string& origin,
                bool& out) {
  if (auto* b = node.as_boolean()) out = b->get();
  else wrong_type(origin, node, path, "a boolean (true or false)");
}

void read_value(const toml::node& node, const std::string& path, const std::string& origin,
                std::string& out) {
  if (auto* s = node.as_string()) out = s->get();
  else wrong_type(origin, node, path, "a string");
}

void read_value(const toml::node& node, const std::string& path, const std::string& origin,
                std::vector<double>& out) {
  auto* array = node.as_array();
  if (!array) wrong_type(origin, node, path, "an array of numbers");
  std::vector<double> values(array->size());
  for (std::size_t i = 0; i < array->size(); ++i)
    read_value(*array->get(i), path + "[" + std::to_string(i) + "]", origin, values[i]);
  out = std::move(values);
}

// Reads the keys of one TOML table; finish() rejects every key that no read asked for.
class TableReader {
 public:
  TableReader(const toml::table& table, std::string path, const std::string& origin)
      : table_(table), path_(std::move(path)), origin_(origin) {}

  template <class T>
  void value(const char* key, T& out) {
    if (const toml::node* node = find(key)) read_value(*node, key_path(key), origin_, out);
  }

  // A key that every entry of an array of tables must set (there is no sensible default).
  template <class T>
  void required(const char* key, T& out, const char* entry_keys) {
    const toml::node* node = find(key);
    if (!node)
      read_error(origin_, &table_, key_path(key) + ": missing (every entry sets " +
                                       std::string(entry_keys) + ")");
    read_value(*node, key_path(key), origin_, out);
  }

  // A sub-table [key]: `fill(reader)` reads its keys.
  template <class Fill>
  void table(const char* key, Fill&& fill) {
    const toml::node* node = find(key);
    if (!node) return;
    const toml::table* sub = node->as_table();
    if (!sub) wrong_type(origin_, *node, key_path(key), "a table");
    TableReader reader(*sub, key_path(key), origin_);
    fill(reader);
    reader.finish();
  }

  // An array of tables [[key]]: replaces the whole list; `fill(reader, item)` reads one entry.
  template <class Item, class Fill>
  void table_array(const char* key, std::vector<Item>& out, Fill&& fill) {
    const toml::node* node = find(key);
    if (!node) return;
    const toml::array* array = node->as_array();
    if (!array) wrong_type(origin_, *node, key_path(key), "an array of tables ([[" +
                                                              std::string(key) + "]])");
    std::vector<Item> items(array->size());
    for (std::size_t i = 0; i < array->size(); ++i) {
      const std::string entry_path = key_path(key) + "[" + std::to_string(i) + "]";
      const toml::table* entry = array->get(i)->as_table();
      if (!entry) wrong_type(origin_, *array->get(i), entry_path, "a table");
      TableReader reader(*entry, entry_path, origin_);
      fill(reader, items[i]);
      reader.finish();
    }
    out = std::move(items);
  }

  // Marks a key as known without reading it (handled elsewhere, e.g. `base`).
  void skip(const char* key) { known_.push_back(key); }

  void finish() const {
    for (auto&& [key, node] : table_) {
      const std::string k(key.str());
      if (std::find(known_.begin(), known_.end(), k) != known_.end()) continue;
      const std::string where = path_.empty() ? "the top level" : "[" + path_ + "]";
      read_error(origin_, &node, key_path(k.c_str()) + ": unknown key (" + where + " has: " +
                                     join(known_, ", ") + ")");
    }
  }

 private:
  const toml::node* find(const char* key) {
    known_.push_back(key);
    return table_.get(key);
  }
  std::string key_path(const char* key) const {
    return path_.empty() ? std::string(key) : path_ + "." + key;
  }

  const toml::table& table_;
  std::string path_;
  const std::string& origin_;
  std::vector<std::string> known_;
};

constexpr const char* kLayerKeys = "altitude, cn2_fraction, levels, spacing";
constexpr const char* kDmKeys = "altitude, actuators, pitch";

// Applies every key of `root` on top of `cfg`. The order of the reads is the order of the
// "has:" list in unknown-key messages, so it follows the structs.
void apply_table(const toml::table& root, const std::string& origin, Config& cfg) {
  TableReader top(root, "", origin);
  top.value("name", cfg.name);
  top.skip("base");
  top.table("telescope", [&](TableReader& r) {
    r.value("diameter", cfg.telescope.diameter);
    r.value("obstruction_ratio", cfg.telescope.obstruction_ratio);
    r.value("n_sub", cfg.telescope.n_sub);
  });
  top.table("lgs", [&](TableReader& r) {
    LgsConfig& l = cfg.lgs;
    r.value("count", l.count);
    r.value("asterism_diameter_arcsec", l.asterism_diameter_arcsec);
    r.value("azimuths_deg", l.azimuths_deg);
    r.value("height", l.height);
    r.value("na_fwhm", l.na_fwhm);
    r.value("spot_fwhm_arcsec", l.spot_fwhm_arcsec);
    r.value("wavelength", l.wavelength);
    r.value("pixels", l.pixels);
    r.value("launch_radius", l.launch_radius);
    r.value("photons", l.photons);
  });
  top.table("ngs", [&](TableReader& r) {
    NgsConfig& n = cfg.ngs;
    r.value("count", n.count);
    r.value("asterism_diameter_arcsec", n.asterism_diameter_arcsec);
    r.value("azimuths_deg", n.azimuths_deg);
    r.value("n_sub", n.n_sub);
    r.value("wavelength", n.wavelength);
    r.value("spot_fwhm_arcsec", n.spot_fwhm_arcsec);
    r.value("photons", n.photons);
  });
  top.table_array("layers", cfg.layers, [&](TableReader& r, LayerConfig& layer) {
    r.required("altitude", layer.altitude, kLayerKeys);
    r.required("cn2_fraction", layer.cn2_fraction, kLayerKeys);
    r.required("levels", layer.levels, kLayerKeys);
    r.required("spacing", layer.spacing, kLayerKeys);
  });
  top.table_array("dms", cfg.dms, [&](TableReader& r, DmConfig& dm) {
    r.required("altitude", dm.altitude, kDmKeys);
    r.required("actuators", dm.actuators, kDmKeys);
    r.required("pitch", dm.pitch, kDmKeys);
  });
  top.table("atmosphere", [&](TableReader& r) {
    AtmosphereConfig& a = cfg.atmosphere;
    r.value("r0", a.r0);
    r.value("L0", a.L0);
    r.value("wavelength", a.wavelength);
    r.value("altitudes", a.altitudes);
    r.value("cn2_percent", a.cn2_percent);
    r.value("wind_speeds", a.wind_speeds);
    r.value("seed", a.seed);
  });
  top.table("loop", [&](TableReader& r) {
    r.value("mode", cfg.loop.mode);
    r.value("rate_hz", cfg.loop.rate_hz);
    r.value("delay_frames", cfg.loop.delay_frames);
    r.value("gain", cfg.loop.gain);
    r.value("iterations", cfg.loop.iterations);
  });
  top.table("reconstructor", [&](TableReader& r) {
    ReconstructorConfig& rc = cfg.reconstructor;
    r.value("alpha", rc.alpha);
    r.value("alpha_eta", rc.alpha_eta);
    r.value("tau", rc.tau);
    r.value("prior_scale", rc.prior_scale);
    r.value("tip_tilt_removal", rc.tip_tilt_removal);
    r.value("bad_frames", rc.bad_frames);
    r.value("wfs_field_of_view_arcsec", rc.wfs_field_of_view_arcsec);
    r.value("saturation_limit_arcsec", rc.saturation_limit_arcsec);
    r.value("dm_stroke_um", rc.dm_stroke_um);
  });
  top.table("science", [&](TableReader& r) {
    r.value("wavelength", cfg.science.wavelength);
    r.value("offsets_arcsec", cfg.science.offsets_arcsec);
  });
  top.table("sim", [&](TableReader& r) {
    SimConfig& sc = cfg.sim;
    r.value("samples_per_subap", sc.samples_per_subap);
    r.value("profile_layers", sc.profile_layers);
    r.value("subharmonics", sc.subharmonics);
    r.value("lgs_tip_tilt_rms_arcsec", sc.lgs_tip_tilt_rms_arcsec);
    r.value("psf_padding", sc.psf_padding);
    r.value("warmup_frames", sc.warmup_frames);
    r.value("ls_condition", sc.ls_condition);
    r.value("ls_gain", sc.ls_gain);
    r.value("noise_seed", sc.noise_seed);
  });
  top.finish();
}

struct Parsed {
  Config config;
  bool name_set = false;  // the text itself (not its base) set `name`
};

// Parses without validating (a base is only complete once the overrides are applied).
// `chain` holds the shipped configurations already being parsed, to reject base cycles.
Parsed parse_unvalidated(const std::string& text, const std::string& origin,
                         std::vector<std::string>& chain) {
  toml::table root;
  try {
    root = toml::parse(text, origin);
  } catch (const toml::parse_error& e) {
    throw ConfigError(origin + ":" + std::to_string(e.source().begin.line) + ":" +
                      std::to_string(e.source().begin.column) +
                      ": TOML syntax error: " + std::string(e.description()));
  }
  Parsed parsed;
  if (const toml::node* base_node = root.get("base")) {
    std::string base;
    read_value(*base_node, "base", origin, base);
    const auto& shipped = shipped_configs();
    const auto it = shipped.find(base);
    if (it == shipped.end())
      read_error(origin, base_node, "base = " + quote(base) +
                                        ": not a shipped configuration (shipped: " +
                                        shipped_list() + ")");
    if (std::find(chain.begin(), chain.end(), base) != chain.end())
      read_error(origin, base_node, "base = " + quote(base) + ": cycle of bases (" +
                                        join(chain, " -> ") + " -> " + base + ")");
    chain.push_back(base);
    parsed.config = parse_unvalidated(it->second, "shipped configuration '" + base + "'",
                                      chain).config;
    chain.pop_back();
  }
  parsed.name_set = root.contains("name");
  apply_table(root, origin, parsed.config);
  return parsed;
}

Config validated(Config cfg, const std::string& origin) {
  try {
    validate(cfg);
  } catch (const ConfigError& e) {
    throw ConfigError(origin + ": " + e.what());
  }
  return cfg;
}

// ---------------------------------------------------------------------------------------------
// Validation: each check throws "key = value: rule".

[[noreturn]] void invalid(const std::string& key, const std::string& value,
                          const std::string& rule) {
  throw ConfigError(key + " = " + value + ": " + rule);
}

void check_finite(const std::string& key, double v) {
  if (!std::isfinite(v)) invalid(key, fmt(v), "must be a finite number");
}
void check_positive(const std::string& key, double v) {
  check_finite(key, v);
  if (!(v > 0)) invalid(key, fmt(v), "must be > 0");
}
void check_non_negative(const std::string& key, double v) {
  check_finite(key, v);
  if (!(v >= 0)) invalid(key, fmt(v), "must be >= 0");
}
// A value no instrument or atmosphere gives, or one that makes the reconstructor's float32
// arithmetic meaningless: `why` states the physics in the message.
void check_physical(const std::string& key, double v, double lo, double hi,
                    const std::string& why) {
  check_finite(key, v);
  if (!(v >= lo && v <= hi))
    invalid(key, fmt(v), "must be in [" + fmt(lo) + ", " + fmt(hi) + "]: " + why);
}
constexpr double kArcsecRad = 3.141592653589793238462643 / (180.0 * 3600.0);

std::string fmt3(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

const char* const kPhotonPhysics =
    "photons per subaperture and frame; below 1 there is no spot to centroid, above 1e9 no "
    "detector holds the charge (full wells are about 1e5 electrons per pixel)";
// A spot's FWHM: at least the subaperture's diffraction limit lambda / d, at most its field of
// view (a wider spot cannot be centroided).
void check_spot(const std::string& key, double fwhm_arcsec, double wavelength, double d,
                double fov_arcsec) {
  const double diffraction = wavelength / d / kArcsecRad;
  if (!(fwhm_arcsec >= diffraction && fwhm_arcsec <= fov_arcsec))
    invalid(key, fmt(fwhm_arcsec),
            "must be in [" + fmt3(diffraction) + ", " + fmt(fov_arcsec) +
                "]: a spot is at least the diffraction limit lambda / d of its subaperture and "
                "at most the field of view (reconstructor.wfs_field_of_view_arcsec)");
}
void check_closed(const std::string& key, double v, double lo, double hi) {
  check_finite(key, v);
  if (!(v >= lo && v <= hi))
    invalid(key, fmt(v), "must be in [" + fmt(lo) + ", " + fmt(hi) + "]");
}
void check_half_open(const std::string& key, double v, double lo, double hi) {
  check_finite(key, v);
  if (!(v >= lo && v < hi))
    invalid(key, fmt(v), "must be in [" + fmt(lo) + ", " + fmt(hi) + ")");
}
void check_int_range(const std::string& key, long long v, long long lo, long long hi) {
  if (v < lo || v > hi)
    invalid(key, std::to_string(v), "must be an integer in [" + std::to_string(lo) + ", " +
                                        std::to_string(hi) + "]");
}
void check_int_min(const std::string& key, long long v, long long lo) {
  if (v < lo) invalid(key, std::to_string(v), "must be an integer >= " + std::to_string(lo));
}

std::string item(const std::string& key, std::size_t i) {
  return key + "[" + std::to_string(i) + "]";
}

void check_each_finite(const std::string& key, const std::vector<double>& values) {
  for (std::size_t i = 0; i < values.size(); ++i) check_finite(item(key, i), values[i]);
}
void check_each_non_negative(const std::string& key, const std::vector<double>& values) {
  for (std::size_t i = 0; i < values.size(); ++i) check_non_negative(item(key, i), values[i]);
}

// "sums to S: must sum to T (within 1 %)"
void check_sum(const std::string& what, const std::vector<double>& values, double target) {
  double sum = 0;
  for (double v : values) sum += v;
  if (!(std::fabs(sum - target) <= 0.01 * target)) {
    char text[32];  // a derived number: 6 digits read better than the exact sum
    std::snprintf(text, sizeof text, "%.6g", sum);
    throw ConfigError(what + " sums to " + text + ": must sum to " + fmt(target) +
                      " (within 1 %)");
  }
}

void check_star_count(const std::string& prefix, int count, const std::vector<double>& azimuths) {
  check_int_min(prefix + ".count", count, 0);
  if (azimuths.size() != static_cast<std::size_t>(count))
    throw ConfigError(prefix + ".azimuths_deg has " + std::to_string(azimuths.size()) +
                      " entries but " + prefix + ".count = " + std::to_string(count) +
                      ": must list one azimuth per guide star");
  check_each_finite(prefix + ".azimuths_deg", azimuths);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public interface

std::vector<std::string> shipped_config_names() {
  std::vector<std::string> names;
  const auto& shipped = shipped_configs();
  if (shipped.count("maory")) names.push_back("maory");
  for (const auto& [name, text] : shipped)
    if (name != "maory") names.push_back(name);
  return names;
}

Config parse_config(const std::string& toml_text, const std::string& origin) {
  std::vector<std::string> chain;
  return validated(parse_unvalidated(toml_text, origin, chain).config, origin);
}

Config load_config(const std::string& name_or_path) {
  const auto& shipped = shipped_configs();
  const auto it = shipped.find(name_or_path);
  if (it != shipped.end()) {
    std::vector<std::string> chain{name_or_path};
    const std::string origin = "shipped configuration '" + name_or_path + "'";
    return validated(parse_unvalidated(it->second, origin, chain).config, origin);
  }

  const std::string hint = " (shipped configurations: " + shipped_list() + ")";
  std::error_code ec;
  if (std::filesystem::is_directory(name_or_path, ec))
    throw ConfigError("cannot read configuration file '" + name_or_path +
                      "': is a directory" + hint);
  std::ifstream in(name_or_path, std::ios::binary);
  if (!in)
    throw ConfigError("cannot read configuration file '" + name_or_path +
                      "': " + std::strerror(errno) + hint);
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad())
    throw ConfigError("cannot read configuration file '" + name_or_path +
                      "': read error" + hint);

  std::vector<std::string> chain;
  Parsed parsed = parse_unvalidated(text.str(), name_or_path, chain);
  // A file that does not name itself is named after the file (not after its base), so that
  // results never carry a shipped name for a modified system.
  if (!parsed.name_set) parsed.config.name = std::filesystem::path(name_or_path).stem().string();
  return validated(std::move(parsed.config), name_or_path);
}

void validate(const Config& cfg) {
  if (cfg.name.empty()) throw ConfigError("name = \"\": must not be empty");

  // Telescope (docs/mathematics.md, Grids).
  const TelescopeConfig& t = cfg.telescope;
  check_positive("telescope.diameter", t.diameter);
  check_half_open("telescope.obstruction_ratio", t.obstruction_ratio, 0.0, 1.0);
  check_int_min("telescope.n_sub", t.n_sub, 2);

  // Layers and DMs (the reconstructor's grids) come before the guide stars, whose height is
  // checked against the layers.
  if (cfg.layers.empty()) throw ConfigError("layers is empty: at least one layer is needed");
  double max_layer_altitude = 0;
  std::size_t highest_layer = 0;
  std::vector<double> fractions;
  for (std::size_t l = 0; l < cfg.layers.size(); ++l) {
    const LayerConfig& layer = cfg.layers[l];
    const std::string key = item("layers", l);
    check_non_negative(key + ".altitude", layer.altitude);
    check_closed(key + ".cn2_fraction", layer.cn2_fraction, 0.0, 1.0);
    check_int_range(key + ".levels", layer.levels, 1, 12);
    check_positive(key + ".spacing", layer.spacing);
    fractions.push_back(layer.cn2_fraction);
    if (layer.altitude > max_layer_altitude) {
      max_layer_altitude = layer.altitude;
      highest_layer = l;
    }
  }
  check_sum("layers[*].cn2_fraction", fractions, 1.0);

  if (cfg.dms.size() != cfg.layers.size())
    throw ConfigError("dms has " + std::to_string(cfg.dms.size()) + " entries but layers has " +
                      std::to_string(cfg.layers.size()) +
                      ": must be equal (one DM per layer; layers are reconstructed at the DM "
                      "altitudes)");
  for (std::size_t l = 0; l < cfg.dms.size(); ++l) {
    const DmConfig& dm = cfg.dms[l];
    const std::string key = item("dms", l);
    check_finite(key + ".altitude", dm.altitude);
    const double layer_altitude = cfg.layers[l].altitude;
    if (std::fabs(dm.altitude - layer_altitude) > 1e-9 * std::max(1.0, layer_altitude))
      invalid(key + ".altitude", fmt(dm.altitude),
              "must equal " + item("layers", l) + ".altitude = " + fmt(layer_altitude) +
                  " (layers are reconstructed at the DM altitudes)");
    check_int_min(key + ".actuators", dm.actuators, 2);
    check_positive(key + ".pitch", dm.pitch);
  }

  // Laser guide stars.
  const LgsConfig& lgs = cfg.lgs;
  check_star_count("lgs", lgs.count, lgs.azimuths_deg);
  check_non_negative("lgs.asterism_diameter_arcsec", lgs.asterism_diameter_arcsec);
  check_finite("lgs.height", lgs.height);
  if (!(lgs.height > max_layer_altitude))
    invalid("lgs.height", fmt(lgs.height),
            "must be above the highest layer (" + item("layers", highest_layer) +
                ".altitude = " + fmt(max_layer_altitude) + ")");
  check_non_negative("lgs.na_fwhm", lgs.na_fwhm);
  check_positive("lgs.spot_fwhm_arcsec", lgs.spot_fwhm_arcsec);
  check_positive("lgs.wavelength", lgs.wavelength);
  check_int_min("lgs.pixels", lgs.pixels, 1);
  check_finite("lgs.launch_radius", lgs.launch_radius);  // negative means D/2
  check_positive("lgs.photons", lgs.photons);
  const double fov = cfg.reconstructor.wfs_field_of_view_arcsec;
  check_physical("reconstructor.wfs_field_of_view_arcsec", fov, 0.1, 3600,
                 "the field of view of one Shack-Hartmann subaperture (MAORY's LGS WFS: about "
                 "16 arcsec)");
  const double d = t.diameter / t.n_sub;
  check_spot("lgs.spot_fwhm_arcsec", lgs.spot_fwhm_arcsec, lgs.wavelength, d, fov);
  check_physical("lgs.photons", lgs.photons, 1, 1e9, kPhotonPhysics);

  // Natural guide stars (the low-order sensor bins the fine subapertures, docs/mathematics.md,
  // Shack-Hartmann Gamma).
  const NgsConfig& ngs = cfg.ngs;
  check_star_count("ngs", ngs.count, ngs.azimuths_deg);
  check_non_negative("ngs.asterism_diameter_arcsec", ngs.asterism_diameter_arcsec);
  check_int_min("ngs.n_sub", ngs.n_sub, 1);
  if (t.n_sub % ngs.n_sub != 0)
    invalid("ngs.n_sub", std::to_string(ngs.n_sub),
            "must divide telescope.n_sub = " + std::to_string(t.n_sub));
  check_positive("ngs.wavelength", ngs.wavelength);
  check_non_negative("ngs.spot_fwhm_arcsec", ngs.spot_fwhm_arcsec);  // 0 means lambda / d
  if (ngs.spot_fwhm_arcsec != 0)
    check_spot("ngs.spot_fwhm_arcsec", ngs.spot_fwhm_arcsec, ngs.wavelength,
               t.diameter / ngs.n_sub, fov);
  check_positive("ngs.photons", ngs.photons);
  check_physical("ngs.photons", ngs.photons, 1, 1e9, kPhotonPhysics);
  if (lgs.count + ngs.count < 1)
    throw ConfigError("lgs.count + ngs.count = 0: at least one guide star is needed");

  // Atmosphere (simulation).
  const AtmosphereConfig& a = cfg.atmosphere;
  check_positive("atmosphere.r0", a.r0);
  check_physical("atmosphere.r0", a.r0, 0.02, 1.0,
                 "the Fried parameter at 500 nm; 0.02 m is 5 arcsec of seeing and 1 m is 0.1 "
                 "arcsec, beyond any observatory's range (it also sets the prior's strength)");
  check_positive("atmosphere.L0", a.L0);
  check_physical("atmosphere.L0", a.L0, 1, 1e5,
                 "the outer scale; sites measure 10 to 100 m, and below 1 m the prior would "
                 "remove the turbulence a subaperture pair sees");
  check_positive("atmosphere.wavelength", a.wavelength);
  if (a.altitudes.empty())
    throw ConfigError("atmosphere.altitudes is empty: at least one turbulent layer is needed");
  auto check_length = [&](const char* key, const std::vector<double>& values) {
    if (values.size() != a.altitudes.size())
      throw ConfigError(std::string(key) + " has " + std::to_string(values.size()) +
                        " entries but atmosphere.altitudes has " +
                        std::to_string(a.altitudes.size()) + ": must be equal");
  };
  check_length("atmosphere.cn2_percent", a.cn2_percent);
  check_length("atmosphere.wind_speeds", a.wind_speeds);
  check_each_non_negative("atmosphere.altitudes", a.altitudes);
  check_each_non_negative("atmosphere.cn2_percent", a.cn2_percent);
  check_each_non_negative("atmosphere.wind_speeds", a.wind_speeds);
  check_sum("atmosphere.cn2_percent", a.cn2_percent, 100.0);
  for (std::size_t i = 0; i < a.altitudes.size(); ++i)
    if (!(a.altitudes[i] < lgs.height))
      invalid(item("atmosphere.altitudes", i), fmt(a.altitudes[i]),
              "must be below lgs.height = " + fmt(lgs.height));

  // Loop (Algorithm 1).
  const LoopConfig& loop = cfg.loop;
  if (loop.mode != "open" && loop.mode != "closed")
    invalid("loop.mode", quote(loop.mode), "must be \"open\" or \"closed\"");
  check_positive("loop.rate_hz", loop.rate_hz);
  // The control law uses the command the measurement saw, so at least one frame of delay.
  check_int_range("loop.delay_frames", loop.delay_frames, 1, 100);
  check_closed("loop.gain", loop.gain, 0.0, 1.0);
  check_int_range("loop.iterations", loop.iterations, 1, 50);

  // Reconstructor (docs/mathematics.md, Noise C_eta to System, preconditioner and solver).
  const ReconstructorConfig& r = cfg.reconstructor;
  check_positive("reconstructor.alpha", r.alpha);
  check_physical("reconstructor.alpha", r.alpha, 1e-6, 1e6,
                 "the prior's weight against the noise (MAP is 1); beyond six decades one of the "
                 "two terms of M is below float32's 7 digits and the solution is noise or zero");
  check_closed("reconstructor.alpha_eta", r.alpha_eta, 0.0, 1.0);
  check_non_negative("reconstructor.tau", r.tau);
  check_physical("reconstructor.tau", r.tau, 0, 1e6,
                 "the Jacobi threshold relative to alpha (tuned: 0.3 to 1); beyond 1e6 the "
                 "preconditioner's floor swamps M in float32");
  check_positive("reconstructor.prior_scale", r.prior_scale);
  check_physical("reconstructor.prior_scale", r.prior_scale, 1e-3, 1e3,
                 "the calibration factor on the prior's D (calibrated: 0.35); three decades "
                 "away the prior no longer describes von Karman turbulence");
  if (r.bad_frames != "strict" && r.bad_frames != "predict")
    invalid("reconstructor.bad_frames", quote(r.bad_frames), "must be \"strict\" or \"predict\"");
  check_non_negative("reconstructor.saturation_limit_arcsec", r.saturation_limit_arcsec);
  check_positive("reconstructor.dm_stroke_um", r.dm_stroke_um);
  check_physical("reconstructor.dm_stroke_um", r.dm_stroke_um, 0.1, 1000,
                 "the DM stroke as wavefront; deformable mirrors have a few to a few hundred um");

  // Science evaluation.
  check_positive("science.wavelength", cfg.science.wavelength);
  if (cfg.science.offsets_arcsec.empty())
    throw ConfigError("science.offsets_arcsec is empty: at least one science direction is needed");
  check_each_finite("science.offsets_arcsec", cfg.science.offsets_arcsec);

  // Simulator.
  const SimConfig& sc = cfg.sim;
  check_int_range("sim.samples_per_subap", sc.samples_per_subap, 1, 16);
  check_int_range("sim.profile_layers", sc.profile_layers, 0,
                  static_cast<long long>(cfg.atmosphere.altitudes.size()));
  check_non_negative("sim.lgs_tip_tilt_rms_arcsec", sc.lgs_tip_tilt_rms_arcsec);
  check_closed("sim.psf_padding", sc.psf_padding, 1.0, 8.0);
  check_int_min("sim.warmup_frames", sc.warmup_frames, 0);
  check_closed("sim.ls_condition", sc.ls_condition, 1.0, 1e12);
  check_closed("sim.ls_gain", sc.ls_gain, 0.0, 1.0);
}

// ---------------------------------------------------------------------------------------------
// Dump

namespace {

class TomlWriter {
 public:
  void comment(const std::string& text) { out_ << "# " << text << "\n"; }
  void table(const char* name) { out_ << "\n[" << name << "]\n"; }
  void table_array_entry(const char* name) { out_ << "\n[[" << name << "]]\n"; }

  void key(const char* k, double v, const char* note = nullptr) {
    line(k, format_double(v, true), note);
  }
  void key(const char* k, int v, const char* note = nullptr) { line(k, std::to_string(v), note); }
  void key(const char* k, unsigned v, const char* note = nullptr) {
    line(k, std::to_string(v), note);
  }
  void key(const char* k, bool v, const char* note = nullptr) {
    line(k, v ? "true" : "false", note);
  }
  void key(const char* k, const std::string& v, const char* note = nullptr) {
    line(k, quote(v), note);
  }
  // Short arrays on one line; long ones wrapped at about 100 columns.
  void key(const char* k, const std::vector<double>& values, const char* note = nullptr) {
    std::vector<std::string> items;
    std::size_t width = 0;
    for (double v : values) {
      items.push_back(format_double(v, true));
      width += items.back().size() + 2;
    }
    if (std::string(k).size() + width + 5 <= 100) {
      line(k, "[" + join(items, ", ") + "]", note);
      return;
    }
    if (note) comment(std::string(k) + ": " + note);
    out_ << k << " = [\n";
    std::string row;
    for (const auto& s : items) {
      if (!row.empty() && row.size() + s.size() + 2 > 100) {
        out_ << row << "\n";
        row.clear();
      }
      row += (row.empty() ? "  " : " ") + s + ",";
    }
    out_ << row << "\n]\n";
  }

  std::string str() const { return out_.str(); }

 private:
  void line(const char* k, const std::string& value, const char* note) {
    out_ << k << " = " << value;
    if (note) out_ << "  # " << note;
    out_ << "\n";
  }
  std::ostringstream out_;
};

}  // namespace

std::string dump_toml(const Config& cfg) {
  TomlWriter w;
  w.comment("Effective FEWHA configuration (every key; see docs/configuration.md).");
  w.comment("Lengths in metres, angles in arcsec or degrees as the key names say.");
  w.key("name", cfg.name);

  w.table("telescope");
  w.key("diameter", cfg.telescope.diameter, "m");
  w.key("obstruction_ratio", cfg.telescope.obstruction_ratio, "diameter ratio");
  w.key("n_sub", cfg.telescope.n_sub, "subapertures across");

  const LgsConfig& lgs = cfg.lgs;
  w.table("lgs");
  w.key("count", lgs.count);
  w.key("asterism_diameter_arcsec", lgs.asterism_diameter_arcsec);
  w.key("azimuths_deg", lgs.azimuths_deg);
  w.key("height", lgs.height, "m");
  w.key("na_fwhm", lgs.na_fwhm, "m");
  w.key("spot_fwhm_arcsec", lgs.spot_fwhm_arcsec);
  w.key("wavelength", lgs.wavelength, "m");
  w.key("pixels", lgs.pixels, "per subaperture (informational)");
  w.key("launch_radius", lgs.launch_radius, "m; negative means D/2");
  w.key("photons", lgs.photons, "per subaperture per frame");

  const NgsConfig& ngs = cfg.ngs;
  w.table("ngs");
  w.key("count", ngs.count);
  w.key("asterism_diameter_arcsec", ngs.asterism_diameter_arcsec);
  w.key("azimuths_deg", ngs.azimuths_deg);
  w.key("n_sub", ngs.n_sub, "subapertures across the low-order sensor");
  w.key("wavelength", ngs.wavelength, "m");
  w.key("spot_fwhm_arcsec", ngs.spot_fwhm_arcsec, "0 means lambda / d_NGS");
  w.key("photons", ngs.photons, "per subaperture per frame");

  for (const LayerConfig& layer : cfg.layers) {
    w.table_array_entry("layers");
    w.key("altitude", layer.altitude, "m");
    w.key("cn2_fraction", layer.cn2_fraction);
    w.key("levels", layer.levels, "2^levels nodes across");
    w.key("spacing", layer.spacing, "m");
  }
  for (const DmConfig& dm : cfg.dms) {
    w.table_array_entry("dms");
    w.key("altitude", dm.altitude, "m");
    w.key("actuators", dm.actuators, "across");
    w.key("pitch", dm.pitch, "m");
  }

  const AtmosphereConfig& a = cfg.atmosphere;
  w.table("atmosphere");
  w.key("r0", a.r0, "m at atmosphere.wavelength");
  w.key("L0", a.L0, "m");
  w.key("wavelength", a.wavelength, "m");
  w.key("altitudes", a.altitudes, "m");
  w.key("cn2_percent", a.cn2_percent);
  w.key("wind_speeds", a.wind_speeds, "m/s");
  w.key("seed", a.seed);

  w.table("loop");
  w.key("mode", cfg.loop.mode, "\"open\" or \"closed\"");
  w.key("rate_hz", cfg.loop.rate_hz);
  w.key("delay_frames", cfg.loop.delay_frames);
  w.key("gain", cfg.loop.gain);
  w.key("iterations", cfg.loop.iterations, "PCG iterations per frame");

  const ReconstructorConfig& r = cfg.reconstructor;
  w.table("reconstructor");
  w.key("alpha", r.alpha);
  w.key("alpha_eta", r.alpha_eta);
  w.key("tau", r.tau);
  w.key("prior_scale", r.prior_scale);
  w.key("tip_tilt_removal", r.tip_tilt_removal);
  w.key("bad_frames", r.bad_frames, "\"strict\" or \"predict\"");
  w.key("wfs_field_of_view_arcsec", r.wfs_field_of_view_arcsec, "of a subaperture");
  w.key("saturation_limit_arcsec", r.saturation_limit_arcsec, "0 = half the field of view");
  w.key("dm_stroke_um", r.dm_stroke_um, "wavefront; beyond it the loop is reset");

  w.table("science");
  w.key("wavelength", cfg.science.wavelength, "m");
  w.key("offsets_arcsec", cfg.science.offsets_arcsec);

  const SimConfig& sc = cfg.sim;
  w.table("sim");
  w.key("samples_per_subap", sc.samples_per_subap, "phase samples per subaperture side");
  w.key("profile_layers", sc.profile_layers, "0 = full profile");
  w.key("subharmonics", sc.subharmonics);
  w.key("lgs_tip_tilt_rms_arcsec", sc.lgs_tip_tilt_rms_arcsec);
  w.key("psf_padding", sc.psf_padding);
  w.key("warmup_frames", sc.warmup_frames);
  w.key("ls_condition", sc.ls_condition);
  w.key("ls_gain", sc.ls_gain);
  w.key("noise_seed", sc.noise_seed);
  return w.str();
}

}  // namespace fewha
