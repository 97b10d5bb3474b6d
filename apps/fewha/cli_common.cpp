#include "apps/fewha/cli_common.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "core/array_file.hpp"
#include "core/threads.hpp"

namespace fewha::cli {

std::string wfs_list(const System& sys) {
  std::string list;
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    list += (g ? ", " : "") + std::to_string(g) + " = " + sys.wfs[g].label;
  return list;
}

namespace {
std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

bool all_digits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}
}  // namespace

int parse_wfs(const System& sys, const std::string& text) {
  const std::string known = " (config " + sys.config.name + " has " +
                            std::to_string(sys.wfs.size()) +
                            " wavefront sensors: " + wfs_list(sys) + ")";
  if (all_digits(text)) {
    // Guard the conversion: a long digit string is out of range, not an exception from stoul.
    if (text.size() < 6) {
      const std::size_t g = std::stoul(text);
      if (g < sys.wfs.size()) return static_cast<int>(g);
    }
    throw std::invalid_argument("--wfs " + text + ": index out of range" + known);
  }
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    if (upper(sys.wfs[g].label) == upper(text)) return static_cast<int>(g);
  throw std::invalid_argument("--wfs " + text + ": not a wavefront sensor index or label" + known);
}

int check_layer(const System& sys, int layer) {
  if (layer >= 0 && layer < static_cast<int>(sys.layers.size())) return layer;
  std::string list;
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& g = sys.layers[l];
    list += (l ? ", " : "") + std::to_string(l) + " = " + std::to_string(g.n) + " x " +
            std::to_string(g.n) + " at " + std::to_string(static_cast<long>(g.altitude)) + " m";
  }
  throw std::invalid_argument("--layer " + std::to_string(layer) + ": out of range (config " +
                              sys.config.name + " has " + std::to_string(sys.layers.size()) +
                              " layers: " + list + ")");
}

std::string describe_slope(const System& sys, std::size_t k) {
  for (const WavefrontSensor& w : sys.wfs) {
    if (k < w.slope_offset || k >= w.slope_offset + w.n_slopes) continue;
    const std::size_t local = k - w.slope_offset, n_active = w.n_slopes / 2;
    const char* axis = local < n_active ? "x" : "y";
    const std::size_t i = local % n_active;
    std::string where;
    if (w.is_lgs()) {
      const int idx = sys.sh.active[i];
      where = " at row " + std::to_string(idx / sys.n_sub) + ", column " +
              std::to_string(idx % sys.n_sub);
    } else {
      // A big subaperture's position from any of its fine members (row-major big grid).
      const int n_big = sys.config.ngs.n_sub, width = sys.n_sub / std::max(1, n_big);
      const int idx = sys.sh.active[sys.ngs_binning.members[i].front()];
      where = " at row " + std::to_string(idx / sys.n_sub / width) + ", column " +
              std::to_string(idx % sys.n_sub / width) + " of " + std::to_string(n_big) + " x " +
              std::to_string(n_big);
    }
    return w.label + ", " + axis + ", subaperture " + std::to_string(i) + where;
  }
  return "beyond the " + std::to_string(sys.n_slopes) + " slopes";
}

std::string non_finite_name(double v) {
  if (std::isnan(v)) return "NaN";
  return v > 0 ? "+Inf" : "-Inf";
}

std::string index_text(const std::vector<std::size_t>& shape, std::size_t i) {
  if (shape.size() <= 1) return std::to_string(i);
  std::vector<std::size_t> idx(shape.size());
  for (std::size_t d = shape.size(); d-- > 0;) {
    idx[d] = shape[d] ? i % shape[d] : 0;
    i = shape[d] ? i / shape[d] : 0;
  }
  std::string text = "(";
  for (std::size_t d = 0; d < idx.size(); ++d) text += (d ? ", " : "") + std::to_string(idx[d]);
  return text + ")";
}

void require_finite(const NpyArray& a, const std::string& what,
                    const std::function<std::string(std::size_t)>& detail) {
  const std::size_t bad = first_non_finite(a);
  if (bad == NpyArray::npos) return;
  std::string msg = what + ": value at index " + index_text(a.shape, bad);
  if (detail) msg += " (" + detail(bad) + ")";
  throw std::invalid_argument(msg + " is " + non_finite_name(a.data[bad]) +
                              "; every input value must be finite");
}

void require_writable_path(const std::string& path, const std::string& option) {
  check_output_file(path, option);
}

bool is_file(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && !S_ISDIR(st.st_mode);
}

void StagedOutputs::add_npy(const std::string& path, const std::vector<std::size_t>& shape,
                            const float* data) {
  group_.add(path, array_bytes(path, shape, data));
}

void StagedOutputs::add_npy(const std::string& path, const std::vector<std::size_t>& shape,
                            const double* data) {
  group_.add(path, array_bytes(path, shape, data));
}

void StagedOutputs::add_text(const std::string& path, const std::string& text) {
  group_.add(path, text);
}

void StagedOutputs::commit() { group_.commit(); }

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  if (v.size() % 2) return v[mid];
  const double upper_half = v[mid];
  return 0.5 * (upper_half + *std::max_element(v.begin(), v.begin() + mid));
}

void ThreadOptions::add_to(CLI::App& app) {
  app.add_option("--threads", threads,
                 "OpenMP threads, pinned with hwloc to the cores this process may use (default: "
                 "those cores, " + std::to_string(machine_topology().allowed_cores) + " here)")
      ->check(CLI::Range(1, 1024));
  app.add_flag("--no-pin", no_pin,
               "Do not pin the threads (pinning is also left to the OpenMP runtime when "
               "OMP_PLACES or OMP_PROC_BIND is set)");
  app.add_flag("--show-binding", show_binding, "Print the thread-to-core binding used (stderr)");
}

void ThreadOptions::apply() const {
  set_pinning(!no_pin);
  const int n = threads > 0 ? threads : machine_topology().allowed_cores;
  const std::vector<std::string> binding = set_threads(n);
  if (show_binding)
    for (const std::string& line : binding) std::fprintf(stderr, "binding: %s\n", line.c_str());
}

}  // namespace fewha::cli
