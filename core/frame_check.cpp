#include "core/frame_check.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

namespace fewha {

namespace {
std::uint32_t magnitude_bits(float x) {
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  return bits & 0x7fffffffu;
}
}  // namespace

const char* to_string(WfsFault fault) {
  switch (fault) {
    case WfsFault::none: return "ok";
    case WfsFault::missing: return "missing";
    case WfsFault::non_finite: return "non-finite";
    case WfsFault::saturated: return "saturated";
    case WfsFault::dead: return "dead";
  }
  return "unknown";
}

FrameValidity FrameValidity::all_delivered(const System& sys) {
  FrameValidity v;
  v.delivered.assign(sys.wfs.size(), 1);
  return v;
}

WfsCheck check_wfs(const System& sys, int g, const float* slopes, const FrameValidity* validity,
                   const SlopeLimits& limits) {
  if (validity && !validity->delivered.empty() && validity->delivered.size() != sys.wfs.size())
    throw std::invalid_argument("frame validity lists " +
                                std::to_string(validity->delivered.size()) + " WFSs, the system has " +
                                std::to_string(sys.wfs.size()));
  WfsCheck check;
  if (validity && !validity->is_delivered(g)) {
    check.fault = WfsFault::missing;
    return check;
  }
  const WavefrontSensor& w = sys.wfs[static_cast<std::size_t>(g)];
  const std::size_t begin = w.slope_offset, end = begin + static_cast<std::size_t>(w.n_slopes);
  // Fast pass on the IEEE bits: for a float, |x| ordered as an unsigned integer (sign bit
  // cleared) is monotonic in |x|, and every NaN or Inf is >= the bits of Inf. So the largest
  // magnitude word tells whether the WFS is non-finite, saturated, dead or fine, in one
  // branch-free pass; only a bad WFS is scanned again to count.
  const float bound = static_cast<float>(limits.saturation);
  const std::uint32_t inf_bits = 0x7f800000u;
  const std::uint32_t bound_bits = std::isfinite(bound) ? magnitude_bits(bound) : inf_bits;
  std::uint32_t max_bits = 0;
  for (std::size_t i = begin; i < end; ++i) max_bits = std::max(max_bits, magnitude_bits(slopes[i]));
  const bool any_non_finite = max_bits >= inf_bits;
  const bool any_saturated = !any_non_finite && max_bits > bound_bits;
  if (!any_non_finite && !any_saturated) {
    if (limits.detect_dead && max_bits == 0 && end > begin) {
      check.fault = WfsFault::dead;
      check.bad_slopes = w.n_slopes;
      check.first_bad = begin;
      check.first_value = slopes[begin];
    }
    return check;
  }
  int non_finite = 0, saturated = 0;
  std::size_t first_non_finite = end, first_saturated = end;
  for (std::size_t i = begin; i < end; ++i) {
    const std::uint32_t b = magnitude_bits(slopes[i]);
    if (b >= inf_bits) {
      if (non_finite++ == 0) first_non_finite = i;
    } else if (b > bound_bits) {
      if (saturated++ == 0) first_saturated = i;
    }
  }
  if (non_finite > 0) {
    check.fault = WfsFault::non_finite;
    check.bad_slopes = non_finite;
    check.first_bad = first_non_finite;
  } else if (saturated > 0) {
    check.fault = WfsFault::saturated;
    check.bad_slopes = saturated;
    check.first_bad = first_saturated;
  }
  if (check.fault != WfsFault::none) check.first_value = slopes[check.first_bad];
  return check;
}

std::string describe_wfs_fault(const System& sys, int g, const WfsCheck& check) {
  std::ostringstream os;
  os << sys.wfs[static_cast<std::size_t>(g)].label << " (" << to_string(check.fault);
  if (check.fault == WfsFault::non_finite || check.fault == WfsFault::saturated)
    os << ": " << check.bad_slopes << " slope" << (check.bad_slopes == 1 ? "" : "s")
       << ", first slope " << check.first_bad << " = " << check.first_value;
  os << ")";
  return os.str();
}

}  // namespace fewha
