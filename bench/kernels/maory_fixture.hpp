// The MAORY system and the inputs that the micro-benchmarks share, built once per process:
// build_system(Config{}) (docs/mathematics.md, The MAORY default configuration), the prior, a
// recorded open-loop slope stream from the model (sim/model_stream.hpp), and per-variant operators
// and reconstructors created on first use (each Reconstructor sets up its Jacobi preconditioner,
// about half a second here).
#pragma once

#include <cstddef>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "kernels/kernel_table.hpp"
#include "sim/model_stream.hpp"

namespace fewha::bench {

struct MaoryFixture {
  System sys;
  std::vector<double> prior;
  int stream_frames = 0;
  std::vector<float> open_loop;  // stream_frames x n_slopes: A phi(t_i) + noise, frames 0..

  const float* open_loop_frame(std::size_t i) const {
    return open_loop.data() + (i % stream_frames) * sys.n_slopes;
  }
};

// Built on first call (the system in milliseconds, the slope stream in about a second).
const MaoryFixture& maory();

// Vectors of uniform random numbers in [-1, 1), seeded, for kernel inputs.
std::vector<float> random_vector(std::size_t n, unsigned seed);

// A float operator on MAORY with `kernels`, one per variant (reused across thread counts).
Tomography<float>& maory_operator(const KernelTable<float>& kernels);

// A closed-loop frame driver: the variant's reconstructor fed with the recorded open-loop
// stream minus the slopes of the DM shapes it applied two frames ago (loop.delay_frames), so
// that the loop is consistent: s_i = A phi(t_i) + noise - Gamma P_dm a_(i-d).
class ClosedLoopReplay {
 public:
  ClosedLoopReplay(const KernelTable<float>& kernels, int iterations);
  // Slopes of the next frame (untimed work: one dm_slopes through the variant's operator).
  const float* next_slopes();
  // Runs the reconstructor on the slopes returned last and queues its commands.
  FrameReport reconstruct();

 private:
  const MaoryFixture& fix_;
  Reconstructor rec_;
  CommandDelayLine delay_;
  std::size_t frame_ = 0;
  std::vector<float> slopes_, dm_slopes_, commands_;
};

// One replay per (variant, iterations), created on first use.
ClosedLoopReplay& closed_loop_replay(const KernelTable<float>& kernels, int iterations);

}  // namespace fewha::bench
