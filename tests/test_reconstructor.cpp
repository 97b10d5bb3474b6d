// The per-frame driver (Algorithm 1): its recursions, the control laws and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "core/config.hpp"
#include "core/execution.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

double norm(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += double(x) * x;
  return std::sqrt(s);
}

// Line 7 of Algorithm 1 updates the residual without applying M: r0 = (b - b_prev) + r_prev.
// That recursion must stay equal to the true residual b - M c.
TEST(Reconstructor, RecursiveResidualEqualsTrueResidual) {
  const System sys = build_system(load_config("tiny"));
  ReconstructorOptions opt;
  opt.loop = LoopMode::open;
  opt.iterations = 3;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
  std::vector<float> b(sys.n_coeffs), mc(sys.n_coeffs);
  for (int i = 0; i < 10; ++i) {
    stream.open_loop_slopes(i, s.data());
    const FrameReport rep = rec.reconstruct_frame(s.data(), a.data());
    rec.tomography().rhs(s.data(), b.data());
    rec.tomography().apply_M(rec.coefficients().data(), mc.data());
    double true_r = 0;
    for (std::size_t k = 0; k < b.size(); ++k) true_r += double(b[k] - mc[k]) * (b[k] - mc[k]);
    true_r = std::sqrt(true_r);
    EXPECT_NEAR(rep.pcg.final_residual, true_r, 1e-3 * norm(b) + 1e-4 * true_r)
        << "frame " << i << ": recursive |r| " << rep.pcg.final_residual << ", true |b - Mc| "
        << true_r;
  }
}

// Open loop with gain 1 outputs the fitted reconstruction a~ = F W^-1 c itself.
// The operator's partitions (a FLOP model over every row of every phase) are set-up work: the
// constructor builds them for the thread count the frames will use, so no frame pays for them.
TEST(Reconstructor, BuildsTheScheduleBeforeTheFirstFrame) {
  const System sys = build_system(load_config("tiny"));
  Reconstructor rec(sys, reference_kernels<float>(), ReconstructorOptions{});
  EXPECT_TRUE(rec.tomography().has_schedule(team_threads(reference_kernels<float>().strategy)));
  EXPECT_FALSE(rec.tomography().has_schedule(team_threads(reference_kernels<float>().strategy) + 7));
}

TEST(Reconstructor, OpenLoopGainOneIsTheFit) {
  const System sys = build_system(load_config("tiny"));
  ReconstructorOptions opt;
  opt.loop = LoopMode::open;
  opt.gain = 1.0;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators), nodal(sys.n_coeffs),
      fit(sys.n_actuators);
  stream.open_loop_slopes(0, s.data());
  rec.reconstruct_frame(s.data(), a.data());
  rec.tomography().wavelet_to_nodal(rec.coefficients().data(), nodal.data());
  rec.tomography().fit_dms(nodal.data(), fit.data());
  for (std::size_t i = 0; i < a.size(); ++i) ASSERT_FLOAT_EQ(a[i], fit[i]) << "actuator " << i;
}

// Closed loop against the model: with the DM shapes applied after the 2-frame delay, the
// residual slopes fall well below the open-loop slopes and the loop stays stable.
TEST(Reconstructor, ClosedLoopReducesResidualSlopes) {
  const System sys = build_system(load_config("tiny"));
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.loop = LoopMode::closed;
  opt.gain = 0.5;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelStreamOptions so;
  so.noise = false;
  ModelSlopeStream stream(sys, so);
  const int frames = 60;
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), ol(sys.n_slopes), a(sys.n_actuators);
  double residual = 0, open_loop = 0;
  for (int i = 0; i < frames; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), s.data());
    stream.open_loop_slopes(i, ol.data());
    rec.reconstruct_frame(s.data(), a.data());
    for (float x : a) ASSERT_TRUE(std::isfinite(x)) << "frame " << i;
    mirror.push(a.data());
    if (i >= frames / 2) {
      residual += norm(s);
      open_loop += norm(ol);
    }
  }
  EXPECT_LT(residual, 0.5 * open_loop)
      << "mean |closed-loop slopes| " << residual / (frames / 2) << " vs open loop "
      << open_loop / (frames / 2);
}

TEST(Reconstructor, RejectsNonFiniteSlopesAndKeepsState) {
  const System sys = build_system(load_config("tiny"));
  Reconstructor rec(sys, reference_kernels<float>(), ReconstructorOptions{});
  std::vector<float> s(sys.n_slopes, 0.01f), a(sys.n_actuators, 0.f);
  rec.reconstruct_frame(s.data(), a.data());
  const std::vector<float> c_before = rec.coefficients();
  s[17] = std::numeric_limits<float>::quiet_NaN();
  try {
    rec.reconstruct_frame(s.data(), a.data());
    FAIL() << "NaN slope accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("slope 17"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rec.coefficients(), c_before);
}

TEST(Reconstructor, MemoryReportCountsEveryComponent) {
  const System sys = build_system(load_config("tiny"));
  Reconstructor rec(sys, reference_kernels<float>(), ReconstructorOptions{});
  std::size_t total = 0;
  for (const auto& [name, bytes] : rec.memory_report()) {
    EXPECT_GT(bytes, 0u) << name;
    total += bytes;
  }
  // At least the state vectors c, b, b_prev, r, the directions P and Q and J^-1.
  EXPECT_GE(total, sizeof(float) * sys.n_coeffs * 7);
}

}  // namespace
}  // namespace fewha
