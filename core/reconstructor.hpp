// The per-frame driver of the paper, Algorithm 1 (augmented wavelet reconstructor):
//   closed loop:  s  = s + Gamma a^(i-1)                  (pseudo-open-loop slopes, line 4)
//                 b  = W^-T A^T C^-1 s                      (line 6)
//                 r0 = (b - b^(i)) + r^(i)                  (line 7: no extra M application)
//                 [c, r, P, Q] = augPCG(c^(i), r0, J, P, Q) (line 8)
//                 a~ = F W^-1 c                             (line 9)
//   closed loop:  a^(i+1) = a^(i) + gain (a~ - a^(i-1))     (line 11)
//   open loop:    a^(i+1) = (1 - gain) a^(i) + gain a~       (line 13)
// Everything on the frame path runs in float32 through one KernelTable (the variant).
// The paper's loop has a 2-frame delay: the slopes of frame i+1 saw a^(i-1). For a delay of d
// frames (loop.delay_frames) we use a^(i+1-d) in both places; d = 2 is the paper's algorithm
// and d = 1 is the textbook pseudo-open-loop integrator.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/preconditioner.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"

namespace fewha {

enum class LoopMode { open, closed };
LoopMode parse_loop_mode(const std::string& text);  // "open" / "closed", else ConfigError

struct ReconstructorOptions {
  int iterations = 2;
  int delay_frames = 2;
  LoopMode loop = LoopMode::closed;
  double gain = 0.8;
  bool augment = true;  // reuse the previous frame's search directions
  // Options from the configuration's [loop] and [reconstructor] tables.
  static ReconstructorOptions from_config(const Config& cfg);
};

struct FrameReport {
  PcgStats pcg;
  double rhs_norm = 0;
};

// Bytes the reconstructor allocated, by component (for the memory report).
using MemoryReport = std::vector<std::pair<std::string, std::size_t>>;

class Reconstructor {
 public:
  // Sets up the prior, the operator and the preconditioner (computed once, in double).
  Reconstructor(const System& sys, const KernelTable<float>& kernels, ReconstructorOptions opt);

  // One frame: slopes (sys.n_slopes, as measured: closed-loop residual slopes in closed loop)
  // -> commands (sys.n_actuators). Throws std::invalid_argument naming the first non-finite
  // slope; the state is then unchanged.
  FrameReport reconstruct_frame(const float* slopes, float* commands);

  void reset();  // back to the state before the first frame
  const ReconstructorOptions& options() const { return opt_; }
  void set_gain(double gain) { opt_.gain = gain; }
  const System& system() const { return sys_; }
  Tomography<float>& tomography() { return op_; }
  const JacobiPreconditioner& preconditioner() const { return jacobi_; }
  const std::vector<float>& coefficients() const { return c_; }
  const std::vector<float>& inverse_jacobi() const { return inv_jacobi_; }
  MemoryReport memory_report() const;

 private:
  const System& sys_;
  ReconstructorOptions opt_;
  Tomography<float> op_;
  JacobiPreconditioner jacobi_;
  std::vector<float> inv_jacobi_;
  AugmentedPcg<float> pcg_;
  std::vector<float> c_, b_, b_prev_, r_;       // coefficients, rhs, previous rhs, residual
  std::vector<float> s_pol_, dm_slopes_;        // pseudo-open-loop slopes
  std::vector<float> nodal_, a_fit_;            // W^-1 c and F W^-1 c
  // a^(i), a^(i-1), ..., a^(i+1-d): history_[(newest_ + d - k) % d] is a^(i-k).
  std::vector<std::vector<float>> history_;
  std::size_t newest_ = 0;
  const std::vector<float>& newest() const { return history_[newest_]; }
  const std::vector<float>& oldest() const { return history_[(newest_ + 1) % history_.size()]; }
};

// Index of the first non-finite value of x[0..n), or n when all are finite.
std::size_t first_non_finite(const float* x, std::size_t n);

}  // namespace fewha
