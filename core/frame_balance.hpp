// The load balance that the static partitions of a schedule predict for one frame of Algorithm 1:
// per phase, the largest thread's FLOPs against the mean, and for the whole frame the time the
// barriers impose (each phase lasts as long as its most loaded thread) against perfect balance.
// Computed from the partition itself with the FLOP model (roofline/kernel_costs.hpp): no timing.
#pragma once

#include <string>
#include <vector>

#include "core/tomography.hpp"

namespace fewha {

struct PhaseLoad {
  std::string name;
  int calls = 0;          // times the phase runs in one frame
  double largest = 0;     // FLOPs of the most loaded thread, per call
  double mean = 0;        // mean FLOPs per thread, per call
  double balance() const { return mean > 0 ? largest / mean : 0; }
};

struct FrameBalance {
  int threads = 0;
  std::vector<PhaseLoad> phases;
  // sum(calls x largest) / sum(calls x mean): the frame's predicted slowdown against a perfect
  // split of the same work (1 = perfect).
  double frame() const;
};

// One closed- or open-loop frame with `iterations` PCG iterations and `stored` stored directions.
FrameBalance frame_balance(const OperatorSchedule& schedule, std::size_t n_coeffs, int iterations,
                           int stored, bool closed_loop);

}  // namespace fewha
