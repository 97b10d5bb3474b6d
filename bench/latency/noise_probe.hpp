// bench_latency's machine noise-floor probe (docs/latency.md, "The machine's noise floor"): the
// same work every sample, so that its jitter is the machine's alone. The work is `repeats`
// applications of the reconstructor's operator M (eqs. 9-11: W^-T A^T C^-1 A W^-1 + alpha D) to one
// fixed coefficient vector, on the frame's team of threads; the repeat count is chosen so that a
// sample lasts about as long as the streaming end_frame, whose jitter it is compared with.
#pragma once

#include <vector>

#include "core/tomography.hpp"

namespace fewha::latency {

class NoiseProbe {
 public:
  // `op` (outliving the probe, used by nothing else meanwhile) applies M; `input` is the fixed c.
  // Applies M once, untimed, to build the operator's schedule and keep the reference output.
  NoiseProbe(Tomography<float>& op, std::vector<float> input);

  void set_repeats(int repeats);  // >= 1
  int repeats() const { return repeats_; }
  // One sample's work: out = M c, `repeats` times (identical instructions and data each time).
  void run();
  // Whether every run so far gave the reference output bit for bit (checked by check_output).
  bool output_identical() const { return identical_; }
  void check_output();  // compares the last output with the reference (outside the timing)

 private:
  Tomography<float>& op_;
  std::vector<float> input_, out_, reference_;
  int repeats_ = 1;
  bool identical_ = true;
};

}  // namespace fewha::latency
