// Deterministic figures of the gate: the scalar reference on a fixed input stream (fixed seed),
// whose PCG iteration counts and residuals change only when the mathematics changes (or, in the
// last bits, the compiler), and the reconstructor's memory footprint.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/system.hpp"

namespace fewha::gate {

struct StreamFigures {
  std::string config;
  int frames = 0;
  std::vector<int> iterations;          // PCG iterations per frame (Algorithm 1, loop.iterations)
  std::vector<double> final_residuals;  // |r| after each frame's solve
  int breakdowns = 0, directions_dropped = 0;
  // A cold solve of frame 0's right-hand side to |r| <= tolerance |b| (no stored directions):
  // sensitive to the operator and the preconditioner, unlike the fixed iterations per frame.
  double tolerance = 1e-3;
  int iterations_to_tolerance = 0;
  std::size_t memory_bytes = 0;         // Reconstructor::memory_report total
  std::vector<std::vector<float>> recorded_slopes;  // the closed-loop input, when asked for
  double seconds = 0;
};

// `frames` closed-loop frames (2-frame delay line, loop settings of the configuration) of the
// scalar reference on a ModelSlopeStream with seed 1 and noise.
StreamFigures run_fixed_stream(const System& sys, int frames, bool record_slopes);

}  // namespace fewha::gate
