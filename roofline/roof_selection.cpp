#include "roofline/roof_selection.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace fewha::roofline {

std::vector<LevelRoof> level_roofs(const nlohmann::json& host_entry, int threads,
                                   const std::string& set, const std::string& bandwidth_isa) {
  const std::string key = std::to_string(threads);
  if (!host_entry.contains(set) || !host_entry[set].contains(key))
    throw std::out_of_range("the ceilings have no " + set + " for " + key + " thread(s)");
  const nlohmann::json& r = host_entry[set][key];
  std::vector<LevelRoof> out;
  for (const auto& band : r.at("bands")) {
    LevelRoof lr;
    lr.level = band.at("level").get<std::string>();
    lr.min_bytes = band.at("min_bytes_per_thread").get<double>();
    const double max = band.at("max_bytes_per_thread").get<double>();
    lr.max_bytes = max < 0 ? std::numeric_limits<double>::infinity() : max;
    const bool own = !bandwidth_isa.empty() && r.contains("bandwidth_GBps_by_isa") &&
                     r["bandwidth_GBps_by_isa"].contains(bandwidth_isa);
    const nlohmann::json empty = nlohmann::json::object();
    const nlohmann::json& bws = own ? r["bandwidth_GBps_by_isa"][bandwidth_isa]
                                    : r.contains("bandwidth_GBps") ? r["bandwidth_GBps"] : empty;
    if (bws.contains(lr.level))
      for (const auto& [kernel, bw] : bws[lr.level].items())
        if (bw.get<double>() > lr.GBps) lr.GBps = bw.get<double>(), lr.kernel = kernel;
    if (lr.GBps > 0) out.push_back(lr);
  }
  if (out.empty())
    throw std::out_of_range("the ceilings have no bandwidth roofs at " + key + " thread(s)");
  return out;
}

RoofChoice home_roof(const std::vector<LevelRoof>& levels, double bytes) {
  if (levels.empty()) throw std::invalid_argument("home_roof: no level roofs");
  for (std::size_t i = 0; i < levels.size(); ++i) {
    const LevelRoof& l = levels[i];
    if (bytes <= l.max_bytes) {
      RoofChoice c;
      c.level = l.level;
      c.GBps = l.GBps;
      // Below the band's lower end: between this level and the faster one before it.
      if (i > 0 && bytes <= l.min_bytes) {
        c.home = levels[i - 1].level + "/" + l.level;
        c.level = levels[i - 1].level;
        c.GBps = levels[i - 1].GBps;
      } else {
        c.home = l.level;
      }
      return c;
    }
    // Above this band and below the next one's: handled by the next level's branch.
  }
  const LevelRoof& last = levels.back();  // a finite last band (no DRAM roof measured)
  return {last.level, last.level, last.GBps, false, false};
}

RoofChoice choose_roof(const std::vector<LevelRoof>& levels, double bytes, double achieved_GBps) {
  RoofChoice c = home_roof(levels, bytes);
  if (achieved_GBps <= c.GBps) return c;
  // The smallest faster roof that the kernel does not exceed.
  const LevelRoof* best = nullptr;
  const LevelRoof* fastest = &levels.front();
  for (const LevelRoof& l : levels) {
    if (l.GBps > fastest->GBps) fastest = &l;
    if (l.GBps > c.GBps && l.GBps >= achieved_GBps && (!best || l.GBps < best->GBps)) best = &l;
  }
  c.raised = true;
  if (!best) {
    c.exceeds = true;
    best = fastest;
  }
  c.level = best->level;
  c.GBps = std::max(c.GBps, best->GBps);
  return c;
}

double working_set_bytes(const std::string& kernel, const KernelCost& cost) {
  // axpy and xpay count y read and written (3 x 4 B per element) on 2 arrays of 4 B.
  if (kernel == "axpy" || kernel == "xpay") return cost.bytes * 2.0 / 3.0;
  return cost.bytes;
}

}  // namespace fewha::roofline
