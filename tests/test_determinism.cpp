// Determinism of the whole frame (docs/reliability.md, "Determinism"), every available variant,
// elt-half, closed loop:
//  - thread count: from the same reconstructor state and the same input slopes, the commands of
//    1, 2, 3 and 4 threads agree per frame (over 3 frames) up to a stated tolerance;
//  - run to run: at 1, 3 and 4 threads two runs give bitwise the same commands, also through
//    the tolerant bad-frame path (a missing WFS, NaN slopes, a dead WFS replaced by the
//    prediction). test_variants_operator covers 2 threads on the plain path.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"
#include "tests/variant_test_support.hpp"
#include "variants/registry.hpp"

namespace fewha {
namespace {

constexpr int kWarmupFrames = 6;
constexpr int kComparedFrames = 3;
constexpr int kRunFrames = 10;

// elt-half and its open-loop slopes (with noise), shared by every test.
struct Fixture {
  System sys = build_system(load_config("elt-half"));
  std::vector<std::vector<float>> open_loop;
  Tomography<float> dm_model{sys, make_prior(sys), sys.config.reconstructor.alpha,
                             reference_kernels<float>()};
  // Reconstructors in the initial state, one per variant, to copy (one preconditioner set-up).
  std::map<std::string, std::unique_ptr<Reconstructor>> initial;
  Fixture() {
    ModelSlopeStream stream(sys, ModelStreamOptions{});
    const int frames = std::max(kWarmupFrames + kComparedFrames, kRunFrames);
    open_loop.assign(frames, std::vector<float>(sys.n_slopes));
    for (int i = 0; i < frames; ++i) stream.open_loop_slopes(i, open_loop[i].data());
  }
  void closed_loop_slopes(int frame, const std::vector<float>& applied, std::vector<float>& s) {
    dm_model.dm_slopes(applied.data(), s.data());
    for (std::size_t k = 0; k < s.size(); ++k) s[k] = open_loop[frame][k] - s[k];
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

ReconstructorOptions tolerant_options(const System& sys) {
  ReconstructorOptions o = ReconstructorOptions::from_config(sys.config);
  o.bad_frames = BadFramePolicy::predict;
  o.saturation_limit = 60.0;
  return o;
}

// A fresh reconstructor of `variant` (a copy of one set up once).
Reconstructor fresh_reconstructor(const std::string& variant) {
  Fixture& fx = fixture();
  auto& slot = fx.initial[variant];
  if (!slot)
    slot = std::make_unique<Reconstructor>(fx.sys, select_variant(variant),
                                           tolerant_options(fx.sys));
  return *slot;
}

double relative_difference(const std::vector<float>& a, const std::vector<float>& ref) {
  double d = 0, n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    d += double(a[i] - ref[i]) * (a[i] - ref[i]);
    n += double(ref[i]) * ref[i];
  }
  return std::sqrt(d / n);
}

using testing::ThreadCountGuard;

class Determinism : public ::testing::TestWithParam<std::string> {};

// Per-frame agreement across thread counts. Every variant is bitwise independent of the thread
// count by design (core/tomography.hpp: each element is computed by one thread in a fixed order;
// core/execution.hpp: dot products sum fixed blocks in block order), and that is asserted; the
// 1e-5 relative bound stays as the looser check it was.
constexpr double kThreadTolerance = 1e-5;

TEST_P(Determinism, ThreadCountsAgreePerFrameFromTheSameState) {
  Fixture& fx = fixture();
  const System& sys = fx.sys;
  ThreadCountGuard guard;
  set_threads(1);
  Reconstructor rec = fresh_reconstructor(GetParam());
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
  for (int i = 0; i < kWarmupFrames; ++i) {
    fx.closed_loop_slopes(i, mirror.applied(), s);
    rec.reconstruct_frame(s.data(), a.data());
    mirror.push(a.data());
  }
  // The fixed input: the slopes the 1-thread loop sees in the compared frames.
  std::vector<std::vector<float>> inputs, reference;
  {
    Reconstructor one = rec;
    CommandDelayLine m = mirror;
    for (int i = 0; i < kComparedFrames; ++i) {
      fx.closed_loop_slopes(kWarmupFrames + i, m.applied(), s);
      inputs.push_back(s);
      one.reconstruct_frame(s.data(), a.data());
      reference.push_back(a);
      m.push(a.data());
    }
  }
  for (int threads : {1, 2, 3, 4}) {
    set_threads(threads);
    Reconstructor copy = rec;
    double worst = 0;
    for (int i = 0; i < kComparedFrames; ++i) {
      copy.reconstruct_frame(inputs[i].data(), a.data());
      const double d = relative_difference(a, reference[i]);
      worst = std::max(worst, d);
      EXPECT_LE(d, kThreadTolerance) << GetParam() << ", " << threads << " threads, frame " << i;
    }
    // Every partition computes each element in the same order and the dot products sum block
    // partials in block order: bitwise the same for every thread count.
    EXPECT_EQ(worst, 0.0) << GetParam() << ", " << threads << " threads: not bitwise equal";
    std::printf("  %-7s %d threads: max relative difference to 1 thread %.3g\n",
                GetParam().c_str(), threads, worst);
  }
}

// The commands of one closed-loop run with faults on the tolerant path: frames 3-5 miss an LGS,
// frame 4 has NaNs in an NGS, frame 7 a dead LGS, frame 8 no WFS at all (a skipped frame).
std::vector<float> faulty_run(const std::string& variant, int threads) {
  Fixture& fx = fixture();
  const System& sys = fx.sys;
  set_threads(threads);
  Reconstructor rec = fresh_reconstructor(variant);
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators), all;
  int replaced = 0;
  for (int i = 0; i < kRunFrames; ++i) {
    fx.closed_loop_slopes(i, mirror.applied(), s);
    FrameValidity v = FrameValidity::all_delivered(sys);
    if (i >= 3 && i <= 5) v.mark_missing(1);
    if (i == 4) s[sys.wfs[6].slope_offset] = std::numeric_limits<float>::quiet_NaN();
    if (i == 7)
      std::fill(s.begin() + sys.wfs[3].slope_offset,
                s.begin() + sys.wfs[3].slope_offset + sys.wfs[3].n_slopes, 0.f);
    if (i == 8) v.delivered.assign(sys.wfs.size(), 0);
    const FrameReport rep = rec.reconstruct_frame(s.data(), a.data(), &v);
    replaced += rep.replaced_wfs != 0;
    mirror.push(a.data());
    all.insert(all.end(), a.begin(), a.end());
  }
  EXPECT_EQ(replaced, 5) << "frames with a replaced WFS";
  return all;
}

TEST_P(Determinism, BitwiseRunToRunWithBadFramesAt1_3_4Threads) {
  ThreadCountGuard guard;
  for (int threads : {1, 3, 4}) {
    const std::vector<float> first = faulty_run(GetParam(), threads);
    const std::vector<float> second = faulty_run(GetParam(), threads);
    ASSERT_EQ(first.size(), second.size());
    EXPECT_EQ(first_non_finite(first.data(), first.size()), first.size());
    EXPECT_EQ(0, std::memcmp(first.data(), second.data(), first.size() * sizeof(float)))
        << GetParam() << ": two identical runs at " << threads << " threads differ";
  }
}

INSTANTIATE_TEST_SUITE_P(AllAvailable, Determinism,
                         ::testing::ValuesIn(testing::available_variants()));

}  // namespace
}  // namespace fewha
