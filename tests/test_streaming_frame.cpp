// The streaming frame (Reconstructor::begin_frame / add_wfs / end_frame) against the one-shot
// reconstruct_frame on MAORY: bit for bit equal commands, reports and solver state at 1 and 2
// threads for every available variant and for several arrival orders (ascending, reversed, NGSs
// first, random per frame), in closed loop through bad frames (a missing WFS, NaN slopes, a dead
// WFS, a frame with no WFS at all) and in open loop; and the API's errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <stdexcept>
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

constexpr int kFrames = 8;

struct Fixture {
  System sys = build_system(load_config("maory"));
  JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
  std::vector<std::vector<float>> open_loop;
  Tomography<float> dm_model{sys, make_prior(sys), sys.config.reconstructor.alpha,
                             reference_kernels<float>()};
  Fixture() {
    ModelSlopeStream stream(sys, ModelStreamOptions{});
    open_loop.assign(kFrames, std::vector<float>(sys.n_slopes));
    for (int i = 0; i < kFrames; ++i) stream.open_loop_slopes(i, open_loop[i].data());
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

ReconstructorOptions tolerant_options(const System& sys, LoopMode loop) {
  ReconstructorOptions o = ReconstructorOptions::from_config(sys.config);
  o.bad_frames = BadFramePolicy::predict;
  o.saturation_limit = 60.0;
  o.loop = loop;
  return o;
}

// The slopes of frame i and which WFSs deliver: frame 2 misses WFS 1, frame 3 has a NaN in an
// NGS, frame 4 a dead LGS, frame 5 no WFS at all.
struct FrameInput {
  std::vector<float> slopes;
  FrameValidity validity;
};

FrameInput frame_input(const System& sys, int i, LoopMode loop, const std::vector<float>& applied) {
  Fixture& fx = fixture();
  FrameInput in{std::vector<float>(sys.n_slopes), FrameValidity::all_delivered(sys)};
  if (loop == LoopMode::closed) {
    fx.dm_model.dm_slopes(applied.data(), in.slopes.data());
    for (std::size_t k = 0; k < in.slopes.size(); ++k)
      in.slopes[k] = fx.open_loop[i][k] - in.slopes[k];
  } else {
    in.slopes = fx.open_loop[i];
  }
  const std::size_t n_wfs = sys.wfs.size();
  if (i == 2) in.validity.mark_missing(1);
  if (i == 3) in.slopes[sys.wfs[n_wfs - 1].slope_offset + 5] = std::numeric_limits<float>::quiet_NaN();
  if (i == 4)
    std::fill(in.slopes.begin() + sys.wfs[3].slope_offset,
              in.slopes.begin() + sys.wfs[3].slope_offset + sys.wfs[3].n_slopes, 0.f);
  if (i == 5) in.validity.delivered.assign(n_wfs, 0);
  return in;
}

enum class Order { ascending, reversed, ngs_first, random };
const char* order_name(Order o) {
  switch (o) {
    case Order::ascending: return "ascending";
    case Order::reversed: return "reversed";
    case Order::ngs_first: return "NGSs first";
    case Order::random: return "random";
  }
  return "";
}

std::vector<int> arrival_order(const System& sys, Order o, int frame) {
  std::vector<int> g(sys.wfs.size());
  std::iota(g.begin(), g.end(), 0);
  if (o == Order::reversed) std::reverse(g.begin(), g.end());
  if (o == Order::ngs_first)
    std::stable_partition(g.begin(), g.end(), [&](int w) { return !sys.wfs[w].is_lgs(); });
  if (o == Order::random) {
    std::mt19937 rng(1234u + static_cast<unsigned>(frame));
    std::shuffle(g.begin(), g.end(), rng);
  }
  return g;
}

// Everything a frame leaves behind, to compare bit for bit.
struct FrameRecord {
  std::vector<float> commands, c, r;
  FrameReport report;
};

std::vector<FrameRecord> run(const std::string& variant, int threads, LoopMode loop,
                             const Order* order) {
  Fixture& fx = fixture();
  const System& sys = fx.sys;
  set_threads(threads);
  Reconstructor rec(sys, select_variant(variant), tolerant_options(sys, loop), fx.jacobi);
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<FrameRecord> out;
  for (int i = 0; i < kFrames; ++i) {
    const FrameInput in = frame_input(sys, i, loop, mirror.applied());
    FrameRecord f;
    f.commands.assign(sys.n_actuators, 0.f);
    if (!order) {
      f.report = rec.reconstruct_frame(in.slopes.data(), f.commands.data(), &in.validity);
    } else {
      rec.begin_frame();
      for (int g : arrival_order(sys, *order, i))
        if (in.validity.is_delivered(g))
          rec.add_wfs(g, in.slopes.data() + sys.wfs[g].slope_offset);
      f.report = rec.end_frame(f.commands.data());
    }
    f.c = rec.coefficients();
    f.r = rec.residual();
    mirror.push(f.commands.data());
    out.push_back(std::move(f));
  }
  return out;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

void expect_same_reports(const FrameReport& a, const FrameReport& b, const std::string& where) {
  EXPECT_EQ(a.replaced_wfs, b.replaced_wfs) << where;
  EXPECT_EQ(a.missing_wfs, b.missing_wfs) << where;
  EXPECT_EQ(a.non_finite_wfs, b.non_finite_wfs) << where;
  EXPECT_EQ(a.dead_wfs, b.dead_wfs) << where;
  EXPECT_EQ(a.saturated_wfs, b.saturated_wfs) << where;
  EXPECT_EQ(a.bad_slopes, b.bad_slopes) << where;
  EXPECT_EQ(a.frame_skipped, b.frame_skipped) << where;
  EXPECT_EQ(a.pcg.iterations, b.pcg.iterations) << where;
  EXPECT_EQ(a.pcg.final_residual, b.pcg.final_residual) << where;
  EXPECT_EQ(a.rhs_norm, b.rhs_norm) << where;
}

void expect_streamed_equals_one_shot(const std::string& variant, LoopMode loop,
                                     const std::vector<Order>& orders) {
  testing::ThreadCountGuard guard;
  for (int threads : {1, 2}) {
    const std::vector<FrameRecord> want = run(variant, threads, loop, nullptr);
    for (Order o : orders) {
      const std::vector<FrameRecord> got = run(variant, threads, loop, &o);
      for (int i = 0; i < kFrames; ++i) {
        const std::string where = variant + ", " + std::to_string(threads) + " threads, " +
                                  order_name(o) + ", frame " + std::to_string(i);
        EXPECT_TRUE(bitwise_equal(got[i].commands, want[i].commands)) << where << ": commands";
        EXPECT_TRUE(bitwise_equal(got[i].c, want[i].c)) << where << ": coefficients";
        EXPECT_TRUE(bitwise_equal(got[i].r, want[i].r)) << where << ": residual";
        expect_same_reports(got[i].report, want[i].report, where);
      }
    }
    // The faults really happened (else the bad-frame path would go untested).
    EXPECT_TRUE(want[2].report.missing_wfs != 0 && want[3].report.non_finite_wfs != 0 &&
                want[4].report.dead_wfs != 0 && want[5].report.frame_skipped)
        << variant;
  }
}

class StreamingFrame : public ::testing::TestWithParam<std::string> {};

TEST_P(StreamingFrame, ClosedLoopEqualsOneShotBitwiseForEveryOrder) {
  expect_streamed_equals_one_shot(
      GetParam(), LoopMode::closed,
      {Order::ascending, Order::reversed, Order::ngs_first, Order::random});
}

TEST_P(StreamingFrame, OpenLoopEqualsOneShotBitwise) {
  expect_streamed_equals_one_shot(GetParam(), LoopMode::open, {Order::reversed, Order::random});
}

INSTANTIATE_TEST_SUITE_P(AllAvailable, StreamingFrame,
                         ::testing::ValuesIn(testing::available_variants()));

// Strict mode and calls out of sequence.
TEST(StreamingFrameErrors, SequenceAndBadDataAreRefusedClearly) {
  Fixture& fx = fixture();
  const System& sys = fx.sys;
  ReconstructorOptions o = ReconstructorOptions::from_config(sys.config);
  o.bad_frames = BadFramePolicy::strict;
  Reconstructor rec(sys, select_variant("scalar"), o, fx.jacobi);
  std::vector<float> s = fx.open_loop[0], a(sys.n_actuators);
  const float* s0 = s.data() + sys.wfs[0].slope_offset;
  EXPECT_THROW(rec.add_wfs(0, s0), std::logic_error);
  EXPECT_THROW(rec.end_frame(a.data()), std::logic_error);
  rec.begin_frame();
  EXPECT_TRUE(rec.frame_open());
  EXPECT_THROW(rec.reconstruct_frame(s.data(), a.data()), std::logic_error);
  EXPECT_THROW(rec.check_residual(), std::logic_error);
  EXPECT_THROW(rec.add_wfs(-1, s0), std::invalid_argument);
  EXPECT_THROW(rec.add_wfs(static_cast<int>(sys.wfs.size()), s0), std::invalid_argument);
  rec.add_wfs(0, s0);
  try {
    rec.add_wfs(0, s0);
    ADD_FAILURE() << "a WFS added twice was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("twice"), std::string::npos) << e.what();
  }
  // A NaN in strict mode: refused, naming the slope; the WFS is not taken, the frame stays open.
  std::vector<float> bad(s.begin() + sys.wfs[1].slope_offset,
                         s.begin() + sys.wfs[1].slope_offset + sys.wfs[1].n_slopes);
  bad[7] = std::numeric_limits<float>::quiet_NaN();
  try {
    rec.add_wfs(1, bad.data());
    ADD_FAILURE() << "a NaN slope was accepted in strict mode";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(sys.wfs[1].slope_offset + 7)),
              std::string::npos)
        << e.what();
  }
  EXPECT_TRUE(rec.frame_open());
  // WFS 1 and the rest missing at end_frame: refused, naming one, the state unchanged.
  const std::vector<float> c_before = rec.coefficients();
  try {
    rec.end_frame(a.data());
    ADD_FAILURE() << "a frame with missing WFSs was accepted in strict mode";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(sys.wfs[1].label), std::string::npos) << e.what();
  }
  EXPECT_FALSE(rec.frame_open());
  EXPECT_TRUE(bitwise_equal(rec.coefficients(), c_before));
  // A full frame afterwards works, and begin_frame drops a frame left open.
  rec.begin_frame();
  rec.add_wfs(2, s.data() + sys.wfs[2].slope_offset);
  rec.begin_frame();
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    rec.add_wfs(static_cast<int>(g), s.data() + sys.wfs[g].slope_offset);
  const FrameReport rep = rec.end_frame(a.data());
  EXPECT_FALSE(rep.frame_skipped);
  EXPECT_EQ(first_non_finite(a.data(), a.size()), a.size());
  EXPECT_GT(rep.rhs_norm, 0.0);
}

}  // namespace
}  // namespace fewha
