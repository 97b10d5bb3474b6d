// The health of a run of frames (Algorithm 1 with its safeguards), for the summary line every
// frame-running program prints on stderr and for --strict-health: how many frames were skipped
// (no usable data), had WFSs replaced by the prediction, had the solver state reset (cold
// restart), the residual refreshed, the commands held (not finite) or reset (beyond the DM
// stroke). A refresh the configuration scheduled (residual_refresh_interval) is counted but is no
// event; a refresh forced by a growing or non-finite residual is one.
#pragma once

#include <cstddef>
#include <string>

#include "core/reconstructor.hpp"

namespace fewha {

class FrameHealth {
 public:
  void add(const FrameReport& r);
  void add(const FrameHealth& other);  // the frames of another run
  int events() const { return frames_with_events_; }  // frames with any event
  std::size_t frames() const { return frames_; }
  // "health: N frames, a skipped, b with WFSs replaced, ..." (no newline).
  std::string summary() const;

  int skipped = 0, replaced = 0, state_reset = 0, refreshed = 0, forced_refreshes = 0, held = 0,
      commands_reset = 0;

 private:
  std::size_t frames_ = 0;
  int frames_with_events_ = 0;
};

// Whether this frame's report is an event for --strict-health (see above).
bool is_health_event(const FrameReport& r);

// Prints `PROGRAM: <summary>` on stderr; with strict and any event, also
// `PROGRAM: --strict-health: K frames needed recovery` and returns false.
bool report_health(const char* program, const FrameHealth& health, bool strict);

}  // namespace fewha
