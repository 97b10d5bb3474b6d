// Bad frames from the wavefront sensors (docs/reliability.md, "Bad frames"): classification of
// each WFS's slopes of one frame before the reconstructor uses them.
//
// A WFS is bad for a frame when it
//   - delivered nothing (FrameValidity says so: a camera or link dropout),
//   - has a slope that is NaN or Inf (a corrupted frame),
//   - has a slope with |s| above the saturation limit (a spot outside the subaperture's field:
//     its centroid is meaningless; 1 arcsec of tilt is 2 pi d / 500 nm x 4.848e-6 = 30.5 rad of
//     slope at d = 0.5 m), or
//   - has exactly zero slopes everywhere (a dead camera: real slopes always carry noise).
// The first of these that applies is the WFS's fault. What the reconstructor does with a bad
// WFS is its BadFramePolicy (core/reconstructor.hpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/system.hpp"

namespace fewha {

enum class WfsFault : unsigned char { none, missing, non_finite, saturated, dead };
const char* to_string(WfsFault fault);  // "ok", "missing", "non-finite", "saturated", "dead"

// What arrived with a frame: delivered[g] == 0 when WFS g sent nothing (its slopes in the frame
// buffer are then not read). An empty vector means every WFS delivered.
struct FrameValidity {
  std::vector<unsigned char> delivered;

  static FrameValidity all_delivered(const System& sys);
  void mark_missing(int g) { delivered.at(static_cast<std::size_t>(g)) = 0; }
  bool is_delivered(int g) const {
    return delivered.empty() || delivered[static_cast<std::size_t>(g)] != 0;
  }
};

struct SlopeLimits {
  double saturation = std::numeric_limits<double>::infinity();  // |slope| bound, rad
  bool detect_dead = true;  // all-zero slopes count as a dead WFS
};

// The verdict on one WFS for one frame, with the evidence.
struct WfsCheck {
  WfsFault fault = WfsFault::none;
  int bad_slopes = 0;             // slopes that are non-finite (or saturated, for that fault)
  std::size_t first_bad = 0;      // index into the full slope vector of the first such slope
  float first_value = 0;          // its value
};

// Classifies WFS g of a frame (`slopes` is the full vector, sys.n_slopes). `validity` may be null.
// Throws std::invalid_argument when `validity` has a size other than 0 or sys.wfs.size().
WfsCheck check_wfs(const System& sys, int g, const float* slopes, const FrameValidity* validity,
                   const SlopeLimits& limits);

// Bit g set when WFS g has the given fault (up to 64 WFSs; MAORY has 9).
inline constexpr int kMaxWfsInMask = 64;
inline std::uint64_t wfs_bit(int g) { return std::uint64_t{1} << g; }

// "LGS2 (non-finite: 3 slopes, first slope 1234 = nan), NGS1 (missing)": for logs and errors.
std::string describe_wfs_fault(const System& sys, int g, const WfsCheck& check);

}  // namespace fewha
