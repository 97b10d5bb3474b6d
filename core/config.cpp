// Configuration: reading TOML (with `base = "NAME"` inheritance), validation and the TOML dump.
// The schema mirrors the structs of core/config.hpp key for key; docs/configuration.md lists it.
#include "core/config.hpp"
#include "core/config_keys.hpp"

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

std::string format_double(double v, bool as_toml_float) {
  return format_config_double(v, as_toml_float);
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

  // An array of tables [[key]]: replaces the whole list (`resize(n)`); `fill(reader, i)` reads
  // entry i.
  template <class Resize, class Fill>
  void table_array(const char* key, Resize&& resize, Fill&& fill) {
    const toml::node* node = find(key);
    if (!node) return;
    const toml::array* array = node->as_array();
    if (!array) wrong_type(origin_, *node, key_path(key), "an array of tables ([[" +
                                                              std::string(key) + "]])");
    resize(array->size());
    for (std::size_t i = 0; i < array->size(); ++i) {
      const std::string entry_path = key_path(key) + "[" + std::to_string(i) + "]";
      const toml::table* entry = array->get(i)->as_table();
      if (!entry) wrong_type(origin_, *array->get(i), entry_path, "a table");
      TableReader reader(*entry, entry_path, origin_);
      fill(reader, i);
      reader.finish();
    }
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

// Reads one key of the registration into its Config field.
void read_key(TableReader& r, const ConfigKey& key, Config& cfg, std::size_t entry,
              const std::string& entry_keys) {
  std::visit(
      [&](auto get) {
        if (entry_keys.empty()) r.value(key.name, *get(cfg, entry));
        else r.required(key.name, *get(cfg, entry), entry_keys.c_str());
      },
      key.field);
}

// Applies every key of `root` on top of `cfg`, table by table in the registration's order
// (which is the order of the "has:" list in unknown-key messages).
void apply_table(const toml::table& root, const std::string& origin, Config& cfg) {
  TableReader top(root, "", origin);
  const std::vector<ConfigKey>& keys = config_keys();
  for (const ConfigKey& k : keys)
    if (std::string(k.table).empty()) read_key(top, k, cfg, 0, "");
  top.skip("base");
  for (const ConfigTable& t : config_tables()) {
    const std::string table = t.name;
    if (table.empty()) continue;
    if (!t.array) {
      top.table(t.name, [&](TableReader& r) {
        for (const ConfigKey& k : keys)
          if (table == k.table) read_key(r, k, cfg, 0, "");
      });
      continue;
    }
    // Every entry of an array of tables sets all of its keys (there is no sensible default).
    std::vector<std::string> names;
    for (const ConfigKey& k : keys)
      if (table == k.table) names.push_back(k.name);
    const std::string entry_keys = join(names, ", ");
    top.table_array(t.name, [&](std::size_t n) { resize_table(cfg, table, n); },
                    [&](TableReader& r, std::size_t i) {
                      for (const ConfigKey& k : keys)
                        if (table == k.table) read_key(r, k, cfg, i, entry_keys);
                    });
  }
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
  if (azimuths.size() != static_cast<std::size_t>(count))
    throw ConfigError(prefix + ".azimuths_deg has " + std::to_string(azimuths.size()) +
                      " entries but " + prefix + ".count = " + std::to_string(count) +
                      ": must list one azimuth per guide star");
}

// One rule of a key's registration (core/config_keys.hpp) on its value.
void check_rule(const std::string& key, const KeyRule& rule, double v) {
  switch (rule.kind) {
    case KeyRule::finite: check_finite(key, v); break;
    case KeyRule::positive: check_positive(key, v); break;
    case KeyRule::non_negative: check_non_negative(key, v); break;
    case KeyRule::closed: check_closed(key, v, rule.lo, rule.hi); break;
    case KeyRule::half_open: check_half_open(key, v, rule.lo, rule.hi); break;
    case KeyRule::physical: check_physical(key, v, rule.lo, rule.hi, rule.text); break;
    case KeyRule::none: break;
    default: throw std::logic_error(key + ": rule not for a number");
  }
}
void check_integer_rule(const std::string& key, const KeyRule& rule, long long v) {
  switch (rule.kind) {
    case KeyRule::int_range:
      check_int_range(key, v, static_cast<long long>(rule.lo), static_cast<long long>(rule.hi));
      break;
    case KeyRule::int_min: check_int_min(key, v, static_cast<long long>(rule.lo)); break;
    case KeyRule::none: break;
    default: throw std::logic_error(key + ": rule not for an integer");
  }
}
void check_rule(const std::string& key, const KeyRule& rule, int v) {
  check_integer_rule(key, rule, v);
}
void check_rule(const std::string& key, const KeyRule& rule, unsigned v) {
  check_integer_rule(key, rule, v);
}
void check_rule(const std::string& key, const KeyRule& rule, bool) {
  if (rule.kind != KeyRule::none) throw std::logic_error(key + ": rule not for a boolean");
}
void check_rule(const std::string& key, const KeyRule& rule, const std::string& v) {
  if (rule.kind == KeyRule::non_empty) {
    if (v.empty()) invalid(key, quote(v), "must not be empty");
  } else if (rule.kind == KeyRule::one_of) {
    // "a|b" -> must be "a" or "b"
    std::vector<std::string> values;
    std::string text = rule.text;
    for (std::size_t from = 0;;) {
      const std::size_t bar = text.find('|', from);
      values.push_back(quote(text.substr(from, bar - from)));
      if (bar == std::string::npos) break;
      from = bar + 1;
    }
    if (std::find(values.begin(), values.end(), quote(v)) == values.end())
      invalid(key, quote(v), "must be " + join(values, " or "));
  } else if (rule.kind != KeyRule::none) {
    throw std::logic_error(key + ": rule not for a string");
  }
}
void check_rule(const std::string& key, const KeyRule& rule, const std::vector<double>& v) {
  switch (rule.kind) {
    case KeyRule::each_finite: check_each_finite(key, v); break;
    case KeyRule::each_non_negative: check_each_non_negative(key, v); break;
    case KeyRule::none: break;
    default: throw std::logic_error(key + ": rule not for an array");
  }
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
  // Every key's own rules (core/config_keys.cpp), in the order of the registration.
  Config& fields = const_cast<Config&>(cfg);  // the accessors only read here
  for (const ConfigKey& key : config_keys()) {
    const std::string table = key.table;
    const bool array = table == "layers" || table == "dms";
    const std::size_t n = table_entries(cfg, table);
    for (std::size_t e = 0; e < n; ++e) {
      const std::string path = table.empty() ? std::string(key.name)
                               : array       ? item(table, e) + "." + key.name
                                             : table + "." + key.name;
      for (const KeyRule& rule : key.rules)
        std::visit([&](auto get) { check_rule(path, rule, *get(fields, e)); }, key.field);
    }
  }

  // The rules across keys.
  const TelescopeConfig& t = cfg.telescope;
  // Layers and DMs (the reconstructor's grids) come before the guide stars, whose height is
  // checked against the layers.
  if (cfg.layers.empty()) throw ConfigError("layers is empty: at least one layer is needed");
  double max_layer_altitude = 0;
  std::size_t highest_layer = 0;
  std::vector<double> fractions;
  for (std::size_t l = 0; l < cfg.layers.size(); ++l) {
    const LayerConfig& layer = cfg.layers[l];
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
    const double layer_altitude = cfg.layers[l].altitude;
    if (std::fabs(dm.altitude - layer_altitude) > 1e-9 * std::max(1.0, layer_altitude))
      invalid(item("dms", l) + ".altitude", fmt(dm.altitude),
              "must equal " + item("layers", l) + ".altitude = " + fmt(layer_altitude) +
                  " (layers are reconstructed at the DM altitudes)");
  }

  // Laser guide stars.
  const LgsConfig& lgs = cfg.lgs;
  check_star_count("lgs", lgs.count, lgs.azimuths_deg);
  if (!(lgs.height > max_layer_altitude))
    invalid("lgs.height", fmt(lgs.height),
            "must be above the highest layer (" + item("layers", highest_layer) +
                ".altitude = " + fmt(max_layer_altitude) + ")");
  const double fov = cfg.reconstructor.wfs_field_of_view_arcsec;
  const double d = t.diameter / t.n_sub;
  check_spot("lgs.spot_fwhm_arcsec", lgs.spot_fwhm_arcsec, lgs.wavelength, d, fov);

  // Natural guide stars (the low-order sensor bins the fine subapertures, docs/mathematics.md,
  // Shack-Hartmann Gamma).
  const NgsConfig& ngs = cfg.ngs;
  check_star_count("ngs", ngs.count, ngs.azimuths_deg);
  if (t.n_sub % ngs.n_sub != 0)
    invalid("ngs.n_sub", std::to_string(ngs.n_sub),
            "must divide telescope.n_sub = " + std::to_string(t.n_sub));
  if (ngs.spot_fwhm_arcsec != 0)  // 0 means lambda / d
    check_spot("ngs.spot_fwhm_arcsec", ngs.spot_fwhm_arcsec, ngs.wavelength,
               t.diameter / ngs.n_sub, fov);
  if (lgs.count + ngs.count < 1)
    throw ConfigError("lgs.count + ngs.count = 0: at least one guide star is needed");

  // Atmosphere (simulation).
  const AtmosphereConfig& a = cfg.atmosphere;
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
  check_sum("atmosphere.cn2_percent", a.cn2_percent, 100.0);
  for (std::size_t i = 0; i < a.altitudes.size(); ++i)
    if (!(a.altitudes[i] < lgs.height))
      invalid(item("atmosphere.altitudes", i), fmt(a.altitudes[i]),
              "must be below lgs.height = " + fmt(lgs.height));

  // Science evaluation.
  if (cfg.science.offsets_arcsec.empty())
    throw ConfigError("science.offsets_arcsec is empty: at least one science direction is needed");

  // Simulator: the compressed profile has at most as many layers as the profile.
  check_int_range("sim.profile_layers", cfg.sim.profile_layers, 0,
                  static_cast<long long>(cfg.atmosphere.altitudes.size()));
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
  Config& fields = const_cast<Config&>(cfg);  // the accessors only read here
  const std::vector<ConfigKey>& keys = config_keys();
  for (const ConfigTable& t : config_tables()) {
    const std::string table = t.name;
    const std::size_t n = table_entries(cfg, table);
    for (std::size_t e = 0; e < n; ++e) {
      if (t.array) w.table_array_entry(t.name);
      else if (!table.empty()) w.table(t.name);
      for (const ConfigKey& k : keys)
        if (table == k.table)
          std::visit([&](auto get) { w.key(k.name, *get(fields, e), k.note); }, k.field);
    }
  }
  return w.str();
}

}  // namespace fewha
