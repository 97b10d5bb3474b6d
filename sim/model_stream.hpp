// A stream of slope vectors for the benchmarks, the CLI demo and the tests: frozen-flow von
// Karman layers on the reconstructor's own layer grids, measured through the reconstructor's own
// model A = Gamma P with Gaussian noise drawn from the configured noise model.
//
// This is an inverse crime on purpose: it makes the input realistic enough for warm restart and
// augmentation to behave as on a telescope (slowly changing right-hand sides) at negligible cost.
// Quality claims come from the closed-loop simulator instead, whose model differs (finer
// sampling, 35 layers).
#pragma once

#include <cstdint>
#include <deque>
#include <random>
#include <vector>

#include "core/phase_screen.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/wfs_model.hpp"

namespace fewha {

struct ModelStreamOptions {
  std::uint64_t seed = 1;
  bool noise = true;
  double lgs_tip_tilt_rms = 0.0;  // random LGS tip-tilt per frame, slope units (rad); 0 = none
  int screen_factor = 4;          // screen side = screen_factor x layer grid side
};

// The loop delay: commands computed at frame i shape the mirror that frame i + d measures.
class CommandDelayLine {
 public:
  CommandDelayLine(std::size_t n_actuators, int delay_frames);
  const std::vector<float>& applied() const { return queue_.front(); }  // seen by this frame
  void push(const float* commands);                                      // computed this frame

 private:
  std::deque<std::vector<float>> queue_;
};

class ModelSlopeStream {
 public:
  ModelSlopeStream(const System& sys, ModelStreamOptions opt);

  // True nodal layer values at frame i (time i / loop rate), all layers (sys.n_coeffs).
  void true_layers(int frame, double* layers);
  // Open-loop slopes of frame i: A phi(t_i) + noise.
  void open_loop_slopes(int frame, float* slopes);
  // Closed-loop slopes: A phi(t_i) - Gamma P_dm a_applied + noise (the DM corrects the wavefront).
  void closed_loop_slopes(int frame, const float* applied_commands, float* slopes);

  // Wind velocity of each reconstruction layer (m/s), drawn from the profile and the seed.
  const std::vector<std::pair<double, double>>& winds() const { return wind_; }

 private:
  void add_noise(float* slopes);

  const System& sys_;
  ModelStreamOptions opt_;
  Tomography<double> model_;
  std::vector<FrozenFlowLayer> layers_;
  std::vector<std::pair<double, double>> wind_;
  std::mt19937_64 rng_;
  std::vector<double> nodal_, slopes_, actuators_, dm_slopes_;
  sim::NoiseCholesky chol_;  // per LGS subaperture: unit-sigma Cholesky (sim/wfs_model.hpp)
};

// The open-loop slopes of frames 0 .. frames-1 of a ModelSlopeStream, computed once (in double,
// with noise), and closed-loop slopes made from them cheaply:
//   s_i = s_ol,i - Gamma P_dm a_applied,
// the DM slopes from a float Tomography with `dm_kernels`. The noise is additive, so this is
// ModelSlopeStream::closed_loop_slopes up to float rounding, but a sweep of many runs replays the
// same turbulence and noise at the cost of one DM-slope evaluation per frame.
class RecordedSlopeStream {
 public:
  RecordedSlopeStream(const System& sys, ModelStreamOptions opt, int frames,
                      const KernelTable<float>& dm_kernels);

  int frames() const { return frames_; }
  const float* open_loop_slopes(int frame) const;  // sys.n_slopes values
  // Throws std::out_of_range for a frame outside [0, frames).
  void closed_loop_slopes(int frame, const float* applied_commands, float* slopes);
  std::size_t bytes() const { return open_loop_.size() * sizeof(float); }

 private:
  const System& sys_;
  int frames_;
  std::vector<float> open_loop_;  // frames x n_slopes, row-major
  Tomography<float> dm_model_;
  std::vector<float> dm_slopes_;
};

}  // namespace fewha
