// The soak's input: open-loop slopes of a few hundred frames of the model stream (frozen flow,
// noise), computed once and played back and forth (0, 1, ..., n-1, n-2, ..., 1, 0, 1, ...) so
// that a run of any length sees a continuous wavefront (the wind reverses at each end instead of
// the turbulence jumping). Closed-loop slopes are s_ol - Gamma P_dm a_applied, the DM slopes
// from a float Tomography. Generating MAORY slopes costs about 5 ms per frame in double, ten
// times a reconstruction, so a 100,000-frame soak replays instead of generating.
#pragma once

#include <vector>

#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"

namespace fewha::soak {

class ReplayStream {
 public:
  ReplayStream(const System& sys, ModelStreamOptions opt, int recorded_frames,
               const KernelTable<float>& dm_kernels);

  int recorded_frames() const { return static_cast<int>(open_loop_.size()); }
  // Index of the recorded frame that soak frame i plays.
  int recorded_index(long long frame) const;
  // Closed-loop slopes of soak frame i with the DM commands it sees.
  void closed_loop_slopes(long long frame, const float* applied_commands, float* slopes);
  double generation_seconds() const { return generation_seconds_; }

 private:
  const System& sys_;
  std::vector<std::vector<float>> open_loop_;
  Tomography<float> dm_model_;
  std::vector<float> dm_slopes_;
  double generation_seconds_ = 0;
};

}  // namespace fewha::soak
