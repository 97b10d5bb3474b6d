// The augmented PCG with many stored directions (docs/mathematics.md, System, preconditioner and
// solver): long augmented solves, which store as many directions as they iterate, must converge
// towards the answer of plain PCG instead of diverging in float32.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

struct LoopRun {
  std::vector<double> true_rel;    // |b - M c| / |b| after each frame
  std::vector<float> commands;     // of the last frame
  int dropped = 0, discarded = 0;
};

LoopRun run_open_loop(const System& sys, int iterations, bool augment, int frames,
                  double min_pivot = 0.5) {
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.iterations = iterations;
  opt.augment = augment;
  opt.loop = LoopMode::open;
  opt.gain = 1.0;
  opt.safeguards.min_relative_pivot = min_pivot;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes);
  LoopRun run;
  run.commands.resize(sys.n_actuators);
  for (int i = 0; i < frames; ++i) {
    stream.open_loop_slopes(i, s.data());
    const FrameReport rep = rec.reconstruct_frame(s.data(), run.commands.data());
    run.dropped += rep.pcg.directions_dropped();
    run.discarded += rep.pcg.directions_discarded;
    const ResidualCheck rc = rec.check_residual();
    run.true_rel.push_back(rc.rhs_norm > 0 ? rc.true_norm / rc.rhs_norm : 0.0);
  }
  return run;
}

double relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    num += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    den += double(b[i]) * b[i];
  }
  return std::sqrt(num / den);
}

// elt-half (the small configuration whose long augmented solves diverged; tiny's 320 unknowns
// lose conjugacy so fast that the coupling bound drops its directions every frame), open loop,
// 60 iterations per frame and as many stored directions. With min_relative_pivot = 0 (every new
// direction stored, as before the bound existed) the commands run away from plain PCG's while
// |b - M c| stays small: the error grows in the poorly determined components.
TEST(SolverManyDirections, LongAugmentedSolvesConvergeToPlainPcg) {
  const System sys = build_system(load_config("elt-half"));
  const int iterations = 60, frames = 16;
  const LoopRun plain = run_open_loop(sys, iterations, false, frames);
  const LoopRun aug = run_open_loop(sys, iterations, true, frames);
  const LoopRun unbounded = run_open_loop(sys, iterations, true, frames, 0.0);
  const double diff = relative_difference(aug.commands, plain.commands);
  const double diff_unbounded = relative_difference(unbounded.commands, plain.commands);
  std::printf("elt-half, %d iterations, %d frames: last commands vs plain PCG: %.3g (pivot bound "
              "%.2g, %d directions discarded), %.3g (no bound)\n",
              iterations, frames, diff, ReconstructorOptions{}.safeguards.min_relative_pivot,
              aug.discarded, diff_unbounded);
  for (int i = 0; i < frames; ++i)
    std::printf("  frame %2d: |b - M c| / |b| augmented %.3g, no bound %.3g, plain %.3g\n", i,
                aug.true_rel[i], unbounded.true_rel[i], plain.true_rel[i]);
  EXPECT_LT(diff, 0.03) << "augmented 60-iteration commands vs plain PCG's";
  EXPECT_GT(aug.discarded, 0) << "nearly dependent directions were left out";
  EXPECT_LT(aug.dropped, frames / 4) << "frames that fell back to plain PCG (coupling bound)";
  // From frame 2 on (frame 1 is the first with stored directions) the augmented solve is at
  // least as accurate as plain PCG, frame after frame.
  for (int i = 2; i < frames; ++i)
    EXPECT_LE(aug.true_rel[i], 1.5 * plain.true_rel[i]) << "frame " << i;
  // The same run without the bound diverges (what the bound fixes): the stored directions make c
  // and r disagree until the reconstructor's recovery restarts from c = 0 (|b - M c| = |b|).
  EXPECT_GT(diff_unbounded, 0.5) << "no bound: expected the run-away of the stored directions";
}

}  // namespace
}  // namespace fewha
