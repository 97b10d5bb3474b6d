#include "bench/gate/gate_deterministic.hpp"

#include <chrono>

#include "core/augmented_pcg.hpp"
#include "core/reconstructor.hpp"
#include "sim/model_stream.hpp"

namespace fewha::gate {

StreamFigures run_fixed_stream(const System& sys, int frames, bool record_slopes) {
  const auto t0 = std::chrono::steady_clock::now();
  StreamFigures fig;
  fig.config = sys.config.name;
  fig.frames = frames;
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.loop = LoopMode::closed;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  for (const auto& [name, bytes] : rec.memory_report()) fig.memory_bytes += bytes;

  ModelStreamOptions so;
  so.seed = 1;
  so.noise = true;
  ModelSlopeStream stream(sys, so);
  CommandDelayLine mirror(sys.n_actuators, opt.delay_frames);
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators), first_slopes;
  for (int i = 0; i < frames; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
    if (i == 0) first_slopes = slopes;
    if (record_slopes) fig.recorded_slopes.push_back(slopes);
    const FrameReport rep = rec.reconstruct_frame(slopes.data(), commands.data());
    mirror.push(commands.data());
    fig.iterations.push_back(rep.pcg.iterations);
    fig.final_residuals.push_back(rep.pcg.final_residual);
    fig.breakdowns += rep.pcg.broke_down();
    fig.directions_dropped += rep.pcg.directions_dropped();
  }

  // Cold solve of frame 0 (the mirror was flat, so these are open-loop slopes) to the tolerance.
  Tomography<float>& op = rec.tomography();
  std::vector<float> b(sys.n_coeffs), c(sys.n_coeffs, 0.f);
  op.rhs(first_slopes.data(), b.data());
  std::vector<float> r = b;
  AugmentedPcg<float> pcg(sys.n_coeffs, 1, reference_kernels<float>());
  // r = b on entry, so the tolerance relative to the entry residual is one on |r| / |b|.
  const PcgStats st =
      pcg.solve_plain([&op](const float* in, float* out) { op.apply_M(in, out); },
                      rec.inverse_jacobi().data(), c.data(), r.data(),
                      StopRule::relative_to_entry(500, fig.tolerance));
  fig.iterations_to_tolerance = st.iterations;
  fig.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return fig;
}

}  // namespace fewha::gate
