// Bad frames (docs/reliability.md): a WFS whose slopes are NaN or Inf, missing, saturated or
// all zero for some frames, in the closed loop on elt-half (model stream, 2-frame command delay).
// With BadFramePolicy::predict the bad WFS is replaced by the model prediction A_g W^-1 c; the
// commands must stay finite and close to those of the same run without the fault, the state
// (c, r) finite, and the loop must return to the fault-free commands within a few frames.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/frame_check.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

constexpr int kFrames = 48;       // per run
constexpr int kFaultStart = 20;   // the loop has settled by then (residual slopes flat)
constexpr int kFaultFrames = 5;   // the fault lasts frames [20, 25)
constexpr int kFaultEnd = kFaultStart + kFaultFrames;
// A saturation limit well above every slope of the fault-free run (measured max |s| below 11 rad
// in closed loop after the first frames, 27 rad in frame 0): 1 arcsec of tilt is 30.5 rad.
constexpr double kSaturationLimit = 60.0;

double norm(const float* x, std::size_t n) {
  double s = 0;
  for (std::size_t i = 0; i < n; ++i) s += double(x[i]) * x[i];
  return std::sqrt(s);
}

double relative_difference(const std::vector<float>& a, const std::vector<float>& ref) {
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d += double(a[i] - ref[i]) * (a[i] - ref[i]);
  return std::sqrt(d) / norm(ref.data(), ref.size());
}

bool all_finite(const std::vector<float>& v) { return first_non_finite(v.data(), v.size()) == v.size(); }

// elt-half, its open-loop slopes of kFrames frames (with noise), the DM model that turns them
// into closed-loop slopes, and reconstructors in the initial state to copy (set-up once).
struct Fixture {
  System sys = build_system(load_config("elt-half"));
  std::vector<std::vector<float>> open_loop;
  Tomography<float> dm_model{sys, make_prior(sys), sys.config.reconstructor.alpha,
                             reference_kernels<float>()};
  Reconstructor predict{sys, reference_kernels<float>(), options(BadFramePolicy::predict)};
  Reconstructor strict{sys, reference_kernels<float>(), options(BadFramePolicy::strict)};

  Fixture() {
    ModelSlopeStream stream(sys, ModelStreamOptions{});
    open_loop.assign(kFrames, std::vector<float>(sys.n_slopes));
    for (int i = 0; i < kFrames; ++i) stream.open_loop_slopes(i, open_loop[i].data());
  }
  ReconstructorOptions options(BadFramePolicy policy) const {
    ReconstructorOptions o = ReconstructorOptions::from_config(sys.config);
    o.loop = LoopMode::closed;
    o.bad_frames = policy;
    o.saturation_limit = kSaturationLimit;
    return o;
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

enum class Fault { none, nan, inf, missing, saturated, dead };

struct Scenario {
  Fault fault;
  int wfs;
  const char* name;
};

// What a broken WFS delivers during the fault (validity marks a missing one).
void inject(const System& sys, const Scenario& sc, std::vector<float>& s, FrameValidity& v) {
  const WavefrontSensor& w = sys.wfs[sc.wfs];
  float* sg = s.data() + w.slope_offset;
  const int n = w.n_slopes;
  switch (sc.fault) {
    case Fault::none: break;
    case Fault::nan:  // a few corrupted words
      sg[0] = sg[n / 2] = sg[n - 1] = std::numeric_limits<float>::quiet_NaN();
      break;
    case Fault::inf:
      sg[1] = std::numeric_limits<float>::infinity();
      sg[n - 2] = -std::numeric_limits<float>::infinity();
      break;
    case Fault::missing:  // nothing arrived: the buffer holds garbage that must not be read
      for (int i = 0; i < n; ++i) sg[i] = std::numeric_limits<float>::quiet_NaN();
      v.mark_missing(sc.wfs);
      break;
    case Fault::saturated:  // spots outside the field: centroids pinned at the edge
      for (int i = 0; i < n; i += 7) sg[i] = static_cast<float>(2.0 * kSaturationLimit);
      break;
    case Fault::dead:
      for (int i = 0; i < n; ++i) sg[i] = 0.f;
      break;
  }
}

struct LoopRun {
  std::vector<std::vector<float>> commands;
  std::vector<FrameReport> reports;
  bool state_finite = true;
  int first_bad_state_frame = -1;
};

// The closed loop over the recorded stream; `sc` applies during [kFaultStart, kFaultEnd).
LoopRun run_loop(Fixture& fx, const Reconstructor& initial, const Scenario& sc) {
  const System& sys = fx.sys;
  Reconstructor rec = initial;
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
  LoopRun out;
  for (int i = 0; i < kFrames; ++i) {
    // Closed-loop slopes: s = s_ol - Gamma P_dm a_applied.
    fx.dm_model.dm_slopes(mirror.applied().data(), s.data());
    for (std::size_t k = 0; k < s.size(); ++k) s[k] = fx.open_loop[i][k] - s[k];
    FrameValidity v = FrameValidity::all_delivered(sys);
    if (i >= kFaultStart && i < kFaultEnd) inject(sys, sc, s, v);
    out.reports.push_back(rec.reconstruct_frame(s.data(), a.data(), &v));
    out.commands.push_back(a);
    if (!all_finite(rec.coefficients()) || !all_finite(rec.residual())) {
      if (out.state_finite) out.first_bad_state_frame = i;
      out.state_finite = false;
    }
    mirror.push(a.data());
  }
  return out;
}

const LoopRun& reference_run() {
  static const LoopRun r = run_loop(fixture(), fixture().predict, {Fault::none, 0, "none"});
  return r;
}

std::uint64_t fault_mask(const FrameReport& r, Fault f) {
  switch (f) {
    case Fault::nan:
    case Fault::inf: return r.non_finite_wfs;
    case Fault::missing: return r.missing_wfs;
    case Fault::saturated: return r.saturated_wfs;
    case Fault::dead: return r.dead_wfs;
    case Fault::none: return 0;
  }
  return 0;
}

class BadFrames : public ::testing::TestWithParam<Scenario> {};

// Bounds, from the measured values (docs/reliability.md lists them per scenario). The fault-free
// commands change by 2-8 % of their norm from frame to frame here, and the pseudo-open-loop
// slopes of both runs are identical outside the fault, so the difference left after it is the
// solver's memory of the 5 frames (2 PCG iterations per frame shrink it slowly):
//   during the fault  |a - a_ref| / |a_ref| <= 0.05   (measured at most 0.021, an LGS missing)
//   recovered         <= 1e-2 in every frame from 8 frames after the fault on
//                     (measured from 6 frames after for a missing LGS, 3 for a dead one, at once
//                     for the NGSs)
//   decay             the difference in the last frame (23 frames after) <= 0.35 x its peak
//                     (measured 0.17 for a missing LGS)
constexpr double kDuringFaultBound = 0.05;
constexpr double kRecoveredTolerance = 1e-2;
constexpr int kRecoveryFrames = 8;
constexpr double kDecayFactor = 0.35;

TEST_P(BadFrames, CommandsStayFiniteCloseAndRecover) {
  Fixture& fx = fixture();
  const Scenario sc = GetParam();
  const LoopRun& ref = reference_run();
  const LoopRun run = run_loop(fx, fx.predict, sc);
  ASSERT_TRUE(run.state_finite) << sc.name << ": c or r not finite from frame "
                                << run.first_bad_state_frame;
  double worst_during = 0, peak = 0;
  int settled = kFrames;  // first frame from which on every difference is within tolerance
  std::vector<double> diff(kFrames);
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE(all_finite(run.commands[i])) << sc.name << ": frame " << i;
    const FrameReport& rep = run.reports[i];
    const bool faulty = i >= kFaultStart && i < kFaultEnd;
    // Reported: exactly the broken WFS during the fault, for the right reason; nothing else.
    EXPECT_EQ(rep.replaced_wfs, faulty ? wfs_bit(sc.wfs) : 0u) << sc.name << ": frame " << i;
    EXPECT_EQ(fault_mask(rep, sc.fault), faulty ? wfs_bit(sc.wfs) : 0u)
        << sc.name << ": frame " << i;
    EXPECT_FALSE(rep.state_reset || rep.commands_held) << sc.name << ": frame " << i;
    diff[i] = relative_difference(run.commands[i], ref.commands[i]);
    if (i < kFaultStart) {
      EXPECT_EQ(diff[i], 0.0) << sc.name << ": frame " << i << " before the fault";
    }
    if (faulty) worst_during = std::max(worst_during, diff[i]);
    peak = std::max(peak, diff[i]);
  }
  for (int i = kFrames - 1; i >= kFaultEnd && diff[i] <= kRecoveredTolerance; --i) settled = i;
  if (sc.fault == Fault::nan || sc.fault == Fault::inf || sc.fault == Fault::saturated) {
    const int n = fx.sys.wfs[sc.wfs].n_slopes;
    int expected = sc.fault == Fault::nan ? (n > 2 ? 3 : 2) : 2;
    if (sc.fault == Fault::saturated) expected = (n + 6) / 7;
    EXPECT_EQ(run.reports[kFaultStart].bad_slopes, expected) << sc.name;
  }
  const int recovery = settled - kFaultEnd;
  EXPECT_LE(worst_during, kDuringFaultBound)
      << sc.name << ": max relative command difference during the fault " << worst_during;
  EXPECT_LE(recovery, kRecoveryFrames)
      << sc.name << ": frames after the fault until the difference stays within "
      << kRecoveredTolerance;
  EXPECT_LE(diff[kFrames - 1], kDecayFactor * peak)
      << sc.name << ": difference in the last frame " << diff[kFrames - 1] << ", peak " << peak;
  RecordProperty("max_difference_during_fault", std::to_string(worst_during));
  RecordProperty("recovery_frames", std::to_string(recovery));
  std::printf("  %-14s during the fault max %.4f; within %.0e from %d frames after; last %.4f\n",
              sc.name, worst_during, kRecoveredTolerance, recovery, diff[kFrames - 1]);
}

// elt-half: wfs 0-5 are the LGSs, 6-8 the NGSs (tip-tilt sensors).
INSTANTIATE_TEST_SUITE_P(
    EltHalf, BadFrames,
    ::testing::Values(Scenario{Fault::nan, 1, "nan_lgs"}, Scenario{Fault::inf, 2, "inf_lgs"},
                      Scenario{Fault::missing, 0, "missing_lgs"},
                      Scenario{Fault::missing, 7, "missing_ngs"},
                      Scenario{Fault::saturated, 3, "saturated_lgs"},
                      Scenario{Fault::dead, 4, "dead_lgs"}, Scenario{Fault::nan, 6, "nan_ngs"}),
    [](const ::testing::TestParamInfo<Scenario>& i) { return std::string(i.param.name); });

// With good data the tolerant policy changes nothing: bitwise the commands of strict mode.
TEST(BadFramesPolicy, PredictEqualsStrictOnGoodData) {
  Fixture& fx = fixture();
  const LoopRun strict = run_loop(fx, fx.strict, {Fault::none, 0, "none"});
  const LoopRun& predict = reference_run();
  for (int i = 0; i < kFrames; ++i)
    ASSERT_EQ(strict.commands[i], predict.commands[i]) << "frame " << i;
}

// What the policy buys: a dead or saturated WFS used as delivered (strict mode does so) pulls
// the commands much further from the fault-free run than the prediction does.
TEST(BadFramesPolicy, PredictionBeatsUsingTheBadData) {
  Fixture& fx = fixture();
  const LoopRun& ref = reference_run();
  for (const Scenario sc : {Scenario{Fault::dead, 4, "dead_lgs"},
                            Scenario{Fault::saturated, 3, "saturated_lgs"}}) {
    const LoopRun used = run_loop(fx, fx.strict, sc), replaced = run_loop(fx, fx.predict, sc);
    double worst_used = 0, worst_replaced = 0;
    for (int i = kFaultStart; i < kFrames; ++i) {
      worst_used = std::max(worst_used, relative_difference(used.commands[i], ref.commands[i]));
      worst_replaced =
          std::max(worst_replaced, relative_difference(replaced.commands[i], ref.commands[i]));
    }
    EXPECT_LT(3 * worst_replaced, worst_used)
        << sc.name << ": max difference with the prediction " << worst_replaced
        << ", with the bad data used " << worst_used;
    std::printf("  %-14s max difference: bad data used %.4f, replaced by the prediction %.4f\n",
                sc.name, worst_used, worst_replaced);
  }
}

// Strict mode refuses a missing WFS (and, as before, a NaN) without touching the state.
TEST(BadFramesPolicy, StrictRefusesMissingWfsAndKeepsState) {
  Fixture& fx = fixture();
  Reconstructor rec = fx.strict;
  std::vector<float> s = fx.open_loop[0], a(fx.sys.n_actuators);
  rec.reconstruct_frame(s.data(), a.data());
  const std::vector<float> c = rec.coefficients(), r = rec.residual();
  FrameValidity v = FrameValidity::all_delivered(fx.sys);
  v.mark_missing(2);
  try {
    rec.reconstruct_frame(s.data(), a.data(), &v);
    FAIL() << "a missing WFS was accepted in strict mode";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fx.sys.wfs[2].label), std::string::npos) << e.what();
  }
  s[5] = std::numeric_limits<float>::infinity();
  EXPECT_THROW(rec.reconstruct_frame(s.data(), a.data()), std::invalid_argument);
  EXPECT_EQ(rec.coefficients(), c);
  EXPECT_EQ(rec.residual(), r);
  FrameValidity wrong;
  wrong.delivered.assign(3, 1);
  EXPECT_THROW(rec.reconstruct_frame(fx.open_loop[1].data(), a.data(), &wrong),
               std::invalid_argument);
}

// Every WFS missing for a frame: the frame is skipped (no new information, the estimate held),
// the commands stay finite and the loop continues.
TEST(BadFramesPolicy, AllWfsMissingForOneFrame) {
  Fixture& fx = fixture();
  Reconstructor rec = fx.predict;
  std::vector<float> a(fx.sys.n_actuators);
  for (int i = 0; i < 6; ++i) rec.reconstruct_frame(fx.open_loop[i].data(), a.data());
  FrameValidity none;
  none.delivered.assign(fx.sys.wfs.size(), 0);
  std::vector<float> garbage(fx.sys.n_slopes, std::numeric_limits<float>::quiet_NaN());
  const std::vector<float> c_before = rec.coefficients();
  const FrameReport rep = rec.reconstruct_frame(garbage.data(), a.data(), &none);
  EXPECT_EQ(rep.replaced_wfs, (std::uint64_t{1} << fx.sys.wfs.size()) - 1);
  EXPECT_TRUE(rep.frame_skipped);
  EXPECT_TRUE(all_finite(a));
  EXPECT_EQ(rec.coefficients(), c_before) << "a frame without data leaves the estimate alone";
  EXPECT_FALSE(rep.state_reset);
  // The next good frame continues from the held estimate.
  rec.reconstruct_frame(fx.open_loop[7].data(), a.data());
  EXPECT_TRUE(all_finite(a));
}

// The classification itself, on hand-made slopes.
TEST(FrameCheck, ClassifiesEachFaultWithEvidence) {
  const System& sys = fixture().sys;
  const int g = 1;
  const std::size_t off = sys.wfs[g].slope_offset;
  std::vector<float> s(sys.n_slopes, 0.25f);
  SlopeLimits lim{10.0, true};
  EXPECT_EQ(check_wfs(sys, g, s.data(), nullptr, lim).fault, WfsFault::none);
  s[off + 3] = -10.5f;
  WfsCheck c = check_wfs(sys, g, s.data(), nullptr, lim);
  EXPECT_EQ(c.fault, WfsFault::saturated);
  EXPECT_EQ(c.first_bad, off + 3);
  EXPECT_EQ(c.first_value, -10.5f);
  s[off + 5] = std::numeric_limits<float>::quiet_NaN();
  c = check_wfs(sys, g, s.data(), nullptr, lim);
  EXPECT_EQ(c.fault, WfsFault::non_finite) << "non-finite takes precedence over saturated";
  EXPECT_EQ(c.bad_slopes, 1);
  EXPECT_EQ(c.first_bad, off + 5);
  EXPECT_NE(describe_wfs_fault(sys, g, c).find(sys.wfs[g].label + " (non-finite: 1 slope"),
            std::string::npos)
      << describe_wfs_fault(sys, g, c);
  // Exactly zero (also -0) is dead; a single tiny value is not.
  for (int i = 0; i < sys.wfs[g].n_slopes; ++i) s[off + i] = (i % 2) ? 0.f : -0.f;
  EXPECT_EQ(check_wfs(sys, g, s.data(), nullptr, lim).fault, WfsFault::dead);
  s[off + 7] = 1e-30f;
  EXPECT_EQ(check_wfs(sys, g, s.data(), nullptr, lim).fault, WfsFault::none);
  // Neighbouring WFSs are not looked at.
  EXPECT_EQ(check_wfs(sys, g + 1, s.data(), nullptr, lim).fault, WfsFault::none);
  FrameValidity v = FrameValidity::all_delivered(sys);
  v.mark_missing(g);
  EXPECT_EQ(check_wfs(sys, g, s.data(), &v, lim).fault, WfsFault::missing);
  EXPECT_EQ(check_wfs(sys, g + 1, s.data(), &v, lim).fault, WfsFault::none);
}

}  // namespace
}  // namespace fewha

namespace fewha {
namespace {

// The bad-frame policy and the saturation limit come from the configuration's [reconstructor]
// table; the limit in arcsec of tilt becomes 2 pi d theta / lambda_ref in slope units.
TEST(BadFramesConfig, PolicyAndSaturationLimitFromTheConfiguration) {
  Config cfg = load_config("elt-half");
  ReconstructorOptions o = ReconstructorOptions::from_config(cfg);
  EXPECT_EQ(o.bad_frames, BadFramePolicy::strict);
  // By default a slope saturates at half the WFS field of view (16 arcsec): 8 arcsec of tilt.
  EXPECT_NEAR(o.saturation_limit, 8 * 30.46, 0.5) << o.saturation_limit;
  cfg.reconstructor.bad_frames = "predict";
  cfg.reconstructor.saturation_limit_arcsec = 2.0;
  o = ReconstructorOptions::from_config(cfg);
  EXPECT_EQ(o.bad_frames, BadFramePolicy::predict);
  const double d = cfg.telescope.diameter / cfg.telescope.n_sub;  // 0.5 m
  const double expected = 2.0 * M_PI * d * 2.0 * kArcsec / cfg.atmosphere.wavelength;
  EXPECT_NEAR(o.saturation_limit, expected, 1e-12 * expected);
  EXPECT_NEAR(o.saturation_limit, 2 * 30.46, 0.1) << "1 arcsec at d = 0.5 m is 30.46 rad";
}

}  // namespace
}  // namespace fewha
