// The closed loop never diverges silently (docs/reliability.md, "Loop health"): one frame of huge
// but finite slopes drives the commands beyond the DM stroke; the reconstructor then resets its
// solver and the commands (reported as commands_reset) instead of carrying the error on forever.
// Also the physical defaults behind it: the saturation limit from the WFS field of view and the
// stroke limit from reconstructor.dm_stroke_um.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/frame_health.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

struct LoopOutcome {
  int resets = 0;
  int recoveries = 0;  // frames with any recovery (what --strict-health fails on)
  int first_reset = -1;
  double last_max_abs = 0;  // max |command| over the last 5 frames
};

constexpr int kFrames = 30;

FrameHealth clean_health() {
  FrameHealth h;
  h.add(FrameReport{});
  return h;
}

// Closed-loop slopes of tiny recorded with the reconstructor in the loop, as `fewha reconstruct`
// replays them.
std::vector<float> recorded_slopes(const System& sys) {
  Reconstructor rec(sys, reference_kernels<float>(), ReconstructorOptions::from_config(sys.config));
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> slopes(kFrames * sys.n_slopes), a(sys.n_actuators);
  for (int f = 0; f < kFrames; ++f) {
    float* s = &slopes[f * sys.n_slopes];
    stream.closed_loop_slopes(f, mirror.applied().data(), s);
    rec.reconstruct_frame(s, a.data());
    mirror.push(a.data());
  }
  return slopes;
}

// The recording replayed with frame 5's slopes scaled by `spike` (finite in float32).
LoopOutcome replay(const System& sys, ReconstructorOptions opt, std::vector<float> slopes,
                   float spike) {
  for (std::size_t k = 0; k < sys.n_slopes; ++k) slopes[5 * sys.n_slopes + k] *= spike;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  std::vector<float> a(sys.n_actuators);
  LoopOutcome out;
  for (int f = 0; f < kFrames; ++f) {
    const FrameReport r = rec.reconstruct_frame(&slopes[f * sys.n_slopes], a.data());
    out.recoveries += r.recovered() || r.replaced_wfs != 0;
    if (r.commands_reset) {
      ++out.resets;
      if (out.first_reset < 0) out.first_reset = f;
    }
    if (f >= kFrames - 5)
      for (float v : a) out.last_max_abs = std::max(out.last_max_abs, double(std::fabs(v)));
  }
  return out;
}

TEST(LoopHealth, PhysicalDefaultsFromTheFieldOfViewAndTheStroke) {
  const Config cfg = load_config("maory");
  const ReconstructorOptions o = ReconstructorOptions::from_config(cfg);
  // d = 0.5 m, half of 16 arcsec, 500 nm: 2 pi 0.5 m 8 arcsec / 500 nm = 243.7 rad.
  EXPECT_NEAR(o.saturation_limit, 2 * M_PI * 0.5 * 8 * kArcsec / 500e-9, 1e-9);
  EXPECT_NEAR(o.saturation_limit, 243.7, 0.1);
  // 50 um of wavefront at 500 nm: 2 pi 100 = 628.3 rad.
  EXPECT_NEAR(o.stroke_limit, 628.3, 0.1);
  Config explicit_limit = cfg;
  explicit_limit.reconstructor.saturation_limit_arcsec = 2.0;
  EXPECT_NEAR(ReconstructorOptions::from_config(explicit_limit).saturation_limit, 60.9, 0.1);
}

TEST(LoopHealth, AFrameOfHugeSlopesResetsTheLoopInsteadOfPoisoningIt) {
  const System sys = build_system(load_config("tiny"));
  const ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  ASSERT_TRUE(std::isfinite(opt.stroke_limit));

  const std::vector<float> slopes = recorded_slopes(sys);
  const LoopOutcome healthy = replay(sys, opt, slopes, 1.f);
  EXPECT_EQ(healthy.resets, 0) << "the stroke bound must not touch a healthy loop";
  EXPECT_EQ(healthy.recoveries, 0) << "a healthy loop must pass fewha reconstruct --strict-health";
  ASSERT_LT(healthy.last_max_abs, opt.stroke_limit);

  // Without the bound the spike stays in the loop (the scenario is a real one).
  ReconstructorOptions unbounded = opt;
  unbounded.stroke_limit = std::numeric_limits<double>::infinity();
  const LoopOutcome poisoned = replay(sys, unbounded, slopes, 1e6f);
  EXPECT_GT(poisoned.last_max_abs, opt.stroke_limit);

  const LoopOutcome bounded = replay(sys, opt, slopes, 1e6f);
  EXPECT_GE(bounded.resets, 1);
  EXPECT_GE(bounded.first_reset, 5);
  EXPECT_LE(bounded.first_reset, 5 + sys.config.loop.delay_frames + 1);
  EXPECT_LT(bounded.last_max_abs, 10 * healthy.last_max_abs + 1e-3)
      << "the loop came back to the healthy level after the reset";
}

// The health line's counts (core/frame_health.hpp): every kind of event counted, a frame with
// several events counted once, a scheduled residual refresh counted but no event.
TEST(LoopHealth, HealthCountsEventsAndNotScheduledRefreshes) {
  FrameHealth h;
  FrameReport clean;
  h.add(clean);
  FrameReport scheduled;
  scheduled.residual_refreshed = true;  // periodic: the residual neither grew nor was NaN
  h.add(scheduled);
  EXPECT_EQ(h.events(), 0);
  EXPECT_EQ(h.refreshed, 1);
  EXPECT_FALSE(is_health_event(scheduled));

  FrameReport forced = scheduled;
  forced.pcg.residual_grew = true;
  FrameReport skipped;
  skipped.frame_skipped = true;
  FrameReport replaced;
  replaced.replaced_wfs = 0b101;
  FrameReport reset_and_held;
  reset_and_held.state_reset = reset_and_held.commands_held = true;
  FrameReport stroke;
  stroke.commands_reset = true;
  for (const FrameReport& r : {forced, skipped, replaced, reset_and_held, stroke}) {
    EXPECT_TRUE(is_health_event(r));
    h.add(r);
  }
  EXPECT_EQ(h.frames(), 7u);
  EXPECT_EQ(h.events(), 5);
  EXPECT_EQ(h.forced_refreshes, 1);
  FrameHealth sweep;
  sweep.add(h);
  sweep.add(h);
  EXPECT_EQ(sweep.events(), 10);
  EXPECT_EQ(sweep.summary(),
            "health: 14 frames, 2 skipped, 2 with WFSs replaced, 2 solver resets, 4 residual "
            "refreshes (2 forced by the residual), 2 commands held, 2 commands reset (beyond the "
            "DM stroke)");
  EXPECT_TRUE(report_health("test", clean_health(), true));
  EXPECT_FALSE(report_health("test", h, true)) << "--strict-health fails on any event";
  EXPECT_TRUE(report_health("test", h, false));
}

}  // namespace
}  // namespace fewha
