// Which bandwidth roof each kernel is held against (docs/roofline.md, "Which roof").
//
// A kernel is held against the level that holds its working set: the distinct bytes one call
// touches (not its traffic: axpy reads x and y and writes y back, 12 bytes of traffic per
// element on an 8-byte working set). The level's roof is the highest bandwidth that any of the
// bandwidth kernels of roofline/ceilings.hpp (read, triad, update) reached at working sets inside
// the level's band. A working set between two bands (the L1/L2 boundary: partly in each) is held
// against the faster level, the upper bound of the two. A ceiling that a kernel beats is not an
// upper bound there: the kernel is then held against the next faster level whose roof it does not
// exceed (`raised`), and if it beats every roof the point is flagged (`exceeds`).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "roofline/kernel_costs.hpp"

namespace fewha::roofline {

struct LevelRoof {
  std::string level;      // "L1", "L2", "L3", "DRAM"
  double min_bytes = 0;   // the level's band of per-thread working sets: (min, max]
  double max_bytes = 0;   // (DRAM: +inf)
  double GBps = 0;        // highest bandwidth of any bandwidth kernel inside the band
  std::string kernel;     // which bandwidth kernel reached it ("read", "triad", "update")
};

struct RoofChoice {
  std::string home;      // the level that holds the working set, "L1/L2" between two bands
  std::string level;     // the level whose roof is used
  double GBps = 0;       // that roof
  bool raised = false;   // the home roof was exceeded: a faster level's roof is used
  bool exceeds = false;  // above every roof (flagged in the report)
};

// The level roofs at `threads` from a ceilings host entry (fastest level first). `set` is "roofs"
// or "roofs_best". `bandwidth_isa` ("avx2", "avx512", roofline/ceilings.hpp) picks the roofs
// measured with that ISA's loads and stores; empty, or a ceilings file without per-ISA roofs,
// gives the default ones. Ceilings files written before the update kernel existed give read and
// triad.
std::vector<LevelRoof> level_roofs(const nlohmann::json& host_entry, int threads,
                                   const std::string& set, const std::string& bandwidth_isa = "");

// The level holding a per-thread working set of `bytes`, and its roof. Throws
// std::invalid_argument when `levels` is empty.
RoofChoice home_roof(const std::vector<LevelRoof>& levels, double bytes);

// home_roof, raised while the achieved bandwidth (GB/s, per thread count as the roofs are)
// exceeds the chosen roof.
RoofChoice choose_roof(const std::vector<LevelRoof>& levels, double bytes, double achieved_GBps);

// Distinct bytes that one call of `kernel` touches: the compulsory traffic of kernel_costs.hpp
// less the second count of an output that the kernel reads and writes in place (axpy, xpay: y).
double working_set_bytes(const std::string& kernel, const KernelCost& cost);

}  // namespace fewha::roofline
