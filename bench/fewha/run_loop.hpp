// One bench_fewha run: a fresh reconstructor (sharing the sweep's preconditioner) driven in
// closed loop over the recorded stream, with the loop delay between the commands it computes
// and the slopes that see them. Only reconstruct_frame is timed.
#pragma once

#include "bench/fewha/progress.hpp"
#include "bench/fewha/run_result.hpp"
#include "bench/fewha/sweep_plan.hpp"
#include "core/preconditioner.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "kernels/kernel_table.hpp"
#include "sim/model_stream.hpp"

namespace fewha::bench {

struct RunInputs {
  const System& sys;
  const JacobiPreconditioner& jacobi;  // make_reconstructor_preconditioner(sys), set up once
  RecordedSlopeStream& stream;         // at least warmup + frames frames
  ReconstructorOptions options;        // closed loop; iterations are set per run
  int warmup = 20, frames = 200;
};

// The cost of one frame of `spec` in SweepProgress work units (a frame costs about one M
// application per PCG iteration plus one for the right-hand side and the fitting).
double frame_work(const RunSpec& spec);

// Runs `spec` with `kernels`; the thread count must already be set (set_threads).
RunResult run_frames(const RunInputs& in, const RunSpec& spec, const KernelTable<float>& kernels,
                     bool oversubscribed, SweepProgress& progress);

}  // namespace fewha::bench
