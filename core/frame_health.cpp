#include "core/frame_health.hpp"

#include <cstdio>

namespace fewha {
namespace {

bool forced_refresh(const FrameReport& r) {
  return r.residual_refreshed && (r.pcg.residual_grew || r.pcg.termination == PcgTermination::non_finite_residual);
}

}  // namespace

bool is_health_event(const FrameReport& r) {
  return r.frame_skipped || r.replaced_wfs != 0 || r.state_reset || forced_refresh(r) ||
         r.commands_held || r.commands_reset;
}

void FrameHealth::add(const FrameReport& r) {
  ++frames_;
  skipped += r.frame_skipped;
  replaced += r.replaced_wfs != 0;
  state_reset += r.state_reset;
  refreshed += r.residual_refreshed;
  forced_refreshes += forced_refresh(r);
  held += r.commands_held;
  commands_reset += r.commands_reset;
  frames_with_events_ += is_health_event(r);
}

void FrameHealth::add(const FrameHealth& o) {
  frames_ += o.frames_;
  skipped += o.skipped;
  replaced += o.replaced;
  state_reset += o.state_reset;
  refreshed += o.refreshed;
  forced_refreshes += o.forced_refreshes;
  held += o.held;
  commands_reset += o.commands_reset;
  frames_with_events_ += o.frames_with_events_;
}

std::string FrameHealth::summary() const {
  return "health: " + std::to_string(frames_) + " frames, " + std::to_string(skipped) +
         " skipped, " + std::to_string(replaced) + " with WFSs replaced, " +
         std::to_string(state_reset) + " solver resets, " + std::to_string(refreshed) +
         " residual refreshes (" + std::to_string(forced_refreshes) + " forced by the residual), " +
         std::to_string(held) + " commands held, " + std::to_string(commands_reset) +
         " commands reset (beyond the DM stroke)";
}

bool report_health(const char* program, const FrameHealth& health, bool strict) {
  std::fprintf(stderr, "%s: %s\n", program, health.summary().c_str());
  if (!strict || health.events() == 0) return true;
  std::fprintf(stderr, "%s: --strict-health: %d frames needed recovery\n", program,
               health.events());
  return false;
}

}  // namespace fewha
