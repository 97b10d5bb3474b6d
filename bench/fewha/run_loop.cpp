#include "bench/fewha/run_loop.hpp"

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <utility>
#include <vector>

namespace fewha::bench {

double frame_work(const RunSpec& spec) { return spec.iterations + 1.0; }

RunResult run_frames(const RunInputs& in, const RunSpec& spec, const KernelTable<float>& kernels,
                     bool oversubscribed, SweepProgress& progress) {
  using clock = std::chrono::steady_clock;
  const auto wall_start = clock::now();
  const int total = in.warmup + in.frames;
  if (in.stream.frames() < total)
    throw std::invalid_argument("the recorded stream has " + std::to_string(in.stream.frames()) +
                                " frames, the run needs " + std::to_string(total));
  ReconstructorOptions opt = in.options;
  opt.iterations = spec.iterations;
  opt.loop = LoopMode::closed;
  Reconstructor rec(in.sys, kernels, opt, in.jacobi);
  CommandDelayLine mirror(in.sys.n_actuators, opt.delay_frames);
  std::vector<float> slopes(in.sys.n_slopes), commands(in.sys.n_actuators);

  std::vector<double> times;
  times.reserve(in.frames);
  RunResult r;
  r.variant = spec.variant;
  r.threads = spec.threads;
  r.iterations = spec.iterations;
  r.oversubscribed = oversubscribed;
  r.frames = in.frames;
  r.warmup = in.warmup;
  for (const auto& [name, bytes] : rec.memory_report()) r.memory_bytes += bytes;
  double residual_sum = 0, iterations_sum = 0;
  for (int i = 0; i < total; ++i) {
    // Outside the timed interval: the slopes that frame i measures through the delayed mirror.
    in.stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
    const auto start = clock::now();
    const FrameReport report = rec.reconstruct_frame(slopes.data(), commands.data());
    const double seconds = std::chrono::duration<double>(clock::now() - start).count();
    mirror.push(commands.data());
    r.health.add(report);
    if (i >= in.warmup) {
      times.push_back(seconds);
      const double relative =
          report.rhs_norm > 0 ? report.pcg.final_residual / report.rhs_norm : 0.0;
      residual_sum += relative;
      r.max_relative_residual = std::max(r.max_relative_residual, relative);
      iterations_sum += report.pcg.iterations;
      r.breakdowns += report.pcg.broke_down() ? 1 : 0;
      r.directions_dropped += report.pcg.directions_dropped() ? 1 : 0;
    }
    progress.frame_done(i);
  }
  r.time = summarize_times(times);
  r.frame_seconds = std::move(times);
  r.frames_per_second = r.time.mean > 0 ? 1.0 / r.time.mean : 0.0;
  r.mean_relative_residual = residual_sum / in.frames;
  r.mean_pcg_iterations = iterations_sum / in.frames;
  r.wall_seconds = std::chrono::duration<double>(clock::now() - wall_start).count();
  return r;
}

}  // namespace fewha::bench
