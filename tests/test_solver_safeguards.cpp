// Solver safeguards (docs/reliability.md): PCG breakdown on zero, negative or non-finite
// curvature, a projection onto the stored directions that grows the residual, stored directions
// that lost conjugacy, a non-finite residual on entry, and the reconstructor's recovery from a
// state it cannot use (true-residual refresh, cold restart) and its periodic residual refresh.
// Every case must be detected, reported with its numbers, and leave c and r finite.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/config.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

template <class T>
bool all_finite(const std::vector<T>& v) {
  for (T x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

std::vector<double> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<double> v(n);
  for (double& x : v) x = normal(rng);
  return v;
}

double norm(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return std::sqrt(s);
}

// A diagonal operator with the given entries.
AugmentedPcg<double>::Operator diagonal(const std::vector<double>& d) {
  return [d](const double* in, double* out) {
    for (std::size_t i = 0; i < d.size(); ++i) out[i] = d[i] * in[i];
  };
}

// |r - (b - M c)| / |b| for a diagonal M.
double residual_mismatch(const std::vector<double>& d, const std::vector<double>& b,
                         const std::vector<double>& c, const std::vector<double>& r) {
  double s = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const double e = r[i] - (b[i] - d[i] * c[i]);
    s += e * e;
  }
  return std::sqrt(s) / norm(b);
}

// An indefinite M (a broken configuration: half the spectrum negative). PCG must stop at the
// first direction of non-positive curvature, before stepping along it, with c and r finite and
// still consistent (r = b - M c), and drop the stored directions.
TEST(SolverSafeguards, IndefiniteOperatorBreaksDownCleanly) {
  const std::size_t n = 400;
  std::vector<double> d(n);
  for (std::size_t i = 0; i < n; ++i) d[i] = (i % 2 ? -1.0 : 1.0) * (1.0 + 0.01 * i);
  const std::vector<double> ones(n, 1.0);
  AugmentedPcg<double> pcg(n, 4, reference_kernels<double>());
  int breakdowns = 0;
  for (int frame = 0; frame < 6; ++frame) {
    const std::vector<double> b = random_vector(n, 11 + frame);
    std::vector<double> c(n, 0.0), r = b;
    const PcgStats st = pcg.solve_augmented(diagonal(d), ones.data(), c.data(), r.data(),
                                            StopRule::iterations(50));
    ASSERT_TRUE(all_finite(c) && all_finite(r)) << "frame " << frame;
    EXPECT_LT(residual_mismatch(d, b, c, r), 1e-12) << "frame " << frame;
    if (st.broke_down()) {
      ++breakdowns;
      EXPECT_LE(st.breakdown_curvature, 0.0) << "frame " << frame;
      EXPECT_GE(st.breakdown_iteration, 0);
      EXPECT_EQ(st.iterations, st.breakdown_iteration) << "no step along the bad direction";
      EXPECT_TRUE(st.directions_dropped());
      EXPECT_EQ(st.drop_reason, DirectionDrop::breakdown) << to_string(st.drop_reason);
      EXPECT_EQ(pcg.stored_directions(), 0);
    }
  }
  // r = b random has p^T M p = sum d_i b_i^2 of either sign: most solves break down at once.
  EXPECT_GE(breakdowns, 4) << "breakdowns in 6 solves";
}

// A negative definite M breaks down at iteration 0; a zero M (no curvature) and an operator that
// returns NaN too. Nothing is changed.
TEST(SolverSafeguards, ZeroNegativeAndNanCurvature) {
  const std::size_t n = 64;
  const std::vector<double> ones(n, 1.0), b = random_vector(n, 3);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (double value : {-2.0, 0.0, nan}) {
    AugmentedPcg<double> pcg(n, 2, reference_kernels<double>());
    std::vector<double> c(n, 0.0), r = b;
    const PcgStats st = pcg.solve_augmented(diagonal(std::vector<double>(n, value)), ones.data(),
                                            c.data(), r.data(), StopRule::iterations(10));
    EXPECT_TRUE(st.broke_down()) << "M = " << value << " I";
    EXPECT_EQ(st.breakdown_iteration, 0);
    EXPECT_EQ(st.iterations, 0);
    if (std::isnan(value)) {
      EXPECT_TRUE(std::isnan(st.breakdown_curvature));
    } else {
      EXPECT_DOUBLE_EQ(st.breakdown_curvature, value * norm(b) * norm(b));
    }
    EXPECT_EQ(c, std::vector<double>(n, 0.0));
    EXPECT_EQ(r, b);
    EXPECT_DOUBLE_EQ(st.final_residual, norm(b));
  }
}

// Stored directions that mix the extreme eigenvectors of an ill-conditioned M (cond 1e8): the
// projection onto them is exact in the M norm but multiplies |r| by about 5000. It is undone,
// reported with the growth, and the solve goes on as plain PCG.
TEST(SolverSafeguards, ProjectionThatGrowsTheResidualIsUndone) {
  const std::vector<double> d = {1e4, 1e-4};
  const std::vector<double> ones(2, 1.0);
  AugmentedPcg<double> pcg(2, 1, reference_kernels<double>());
  // First solve: one iteration from r = (1e-4, 1) stores p = r, q = M p.
  std::vector<double> c = {0.0, 0.0}, r = {1e-4, 1.0};
  pcg.solve_augmented(diagonal(d), ones.data(), c.data(), r.data(), StopRule::iterations(1));
  ASSERT_EQ(pcg.stored_directions(), 1);
  // Second solve from r = (0, 1): y = p^T r / p^T M p = 1 / 2e-4, r - q y = (-5000, 0.5).
  const std::vector<double> b = {0.0, 1.0};
  c = {0.0, 0.0};
  r = b;
  const PcgStats st = pcg.solve_augmented(diagonal(d), ones.data(), c.data(), r.data(),
                                          StopRule::iterations(1));
  EXPECT_TRUE(st.drop_reason == DirectionDrop::projection_rejected);
  EXPECT_NEAR(st.projection_growth, 5000.0, 1.0) << "|r| after / before the projection";
  EXPECT_EQ(st.drop_reason, DirectionDrop::projection_rejected) << to_string(st.drop_reason);
  EXPECT_DOUBLE_EQ(st.projected_residual, 1.0) << "the undo restores r";
  EXPECT_EQ(st.iterations, 1);
  EXPECT_TRUE(all_finite(c) && all_finite(r));
  EXPECT_LT(residual_mismatch(d, b, c, r), 1e-12);
  // Plain PCG's first step from r = (0, 1) along p = r solves this 2 x 2 diagonal system's
  // second component exactly.
  EXPECT_LT(st.final_residual, 1e-12);
  // With the bound raised the same projection is accepted.
  AugmentedPcg<double> lenient(2, 1, reference_kernels<double>());
  lenient.set_safeguards({0.9, 1e6, 10.0});
  std::vector<double> c2 = {0.0, 0.0}, r2 = {1e-4, 1.0};
  lenient.solve_augmented(diagonal(d), ones.data(), c2.data(), r2.data(), StopRule::iterations(1));
  c2 = {0.0, 0.0};
  r2 = b;
  const PcgStats st2 = lenient.solve_augmented(diagonal(d), ones.data(), c2.data(), r2.data(),
                                               StopRule::iterations(0));
  EXPECT_FALSE(st2.drop_reason == DirectionDrop::projection_rejected);
  EXPECT_NEAR(st2.projected_residual, 5000.0, 1.0);
}

// A non-symmetric operator (a broken M, e.g. a wrong adjoint): the directions of one solve are no
// longer conjugate, their normalised Gram off-diagonals are large, and they are dropped. The
// healthy symmetric case keeps them with couplings at rounding level.
TEST(SolverSafeguards, DirectionsThatLostConjugacyAreDropped) {
  const std::size_t n = 200;
  std::mt19937 rng(5);
  std::normal_distribution<double> normal;
  std::vector<double> skew(n * n, 0.0), d(n);
  for (std::size_t i = 0; i < n; ++i) {
    d[i] = 1.0 + 0.05 * i;
    for (std::size_t j = 0; j < i; ++j) {
      const double v = 0.3 * normal(rng);
      skew[i * n + j] = v;
      skew[j * n + i] = -v;
    }
  }
  auto broken = [&](const double* in, double* out) {
    for (std::size_t i = 0; i < n; ++i) {
      double s = d[i] * in[i];
      for (std::size_t j = 0; j < n; ++j) s += skew[i * n + j] * in[j];
      out[i] = s;
    }
  };
  const std::vector<double> ones(n, 1.0), b = random_vector(n, 9);
  {
    AugmentedPcg<double> pcg(n, 4, reference_kernels<double>());
    std::vector<double> c(n, 0.0), r = b;
    const PcgStats st = pcg.solve_augmented(broken, ones.data(), c.data(), r.data(),
                                            StopRule::iterations(4));
    EXPECT_GT(st.gram_coupling, 0.9) << "x^T M x > 0 always, but p_i^T M p_j is not 0";
    EXPECT_TRUE(st.directions_dropped());
    EXPECT_TRUE(st.drop_reason == DirectionDrop::gram_coupling ||
                st.drop_reason == DirectionDrop::gram_not_spd)
        << to_string(st.drop_reason);
    EXPECT_EQ(pcg.stored_directions(), 0);
    EXPECT_TRUE(all_finite(c) && all_finite(r));
  }
  {
    AugmentedPcg<double> pcg(n, 4, reference_kernels<double>());
    std::vector<double> c(n, 0.0), r = b;
    const PcgStats st = pcg.solve_augmented(diagonal(d), ones.data(), c.data(), r.data(),
                                            StopRule::iterations(4));
    EXPECT_LT(st.gram_coupling, 1e-10) << "symmetric M: conjugate to rounding";
    EXPECT_FALSE(st.directions_dropped());
    EXPECT_EQ(pcg.stored_directions(), 4);
  }
}

// NaN in r on entry: nothing is computed, c is untouched, the directions are forgotten.
TEST(SolverSafeguards, NonFiniteResidualOnEntry) {
  const std::size_t n = 32;
  const std::vector<double> ones(n, 1.0);
  std::vector<double> d(n);
  for (std::size_t i = 0; i < n; ++i) d[i] = 1.0 + 0.1 * i;  // 2 iterations do not converge
  AugmentedPcg<double> pcg(n, 2, reference_kernels<double>());
  std::vector<double> c(n, 0.0), r = random_vector(n, 1);
  pcg.solve_augmented(diagonal(d), ones.data(), c.data(), r.data(), StopRule::iterations(2));
  ASSERT_EQ(pcg.stored_directions(), 2);
  const std::vector<double> c_before = c;
  r[7] = std::numeric_limits<double>::infinity();
  const PcgStats st = pcg.solve_augmented(diagonal(d), ones.data(), c.data(), r.data(),
                                          StopRule::iterations(2));
  EXPECT_TRUE(st.termination == PcgTermination::non_finite_residual);
  EXPECT_EQ(st.iterations, 0);
  EXPECT_EQ(st.drop_reason, DirectionDrop::non_finite_residual);
  EXPECT_EQ(pcg.stored_directions(), 0);
  EXPECT_EQ(c, c_before);
}

// On the real operator (tiny, float32, 2 iterations, closed loop) the safeguards stay silent:
// no breakdown, no dropped directions, couplings and projection growths far below the bounds.
TEST(SolverSafeguards, SilentOnAHealthyLoop) {
  const System sys = build_system(load_config("tiny"));
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.iterations = 3;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
  double max_coupling = 0, max_growth = 0;
  for (int i = 0; i < 40; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), s.data());
    const FrameReport rep = rec.reconstruct_frame(s.data(), a.data());
    mirror.push(a.data());
    EXPECT_FALSE(rep.pcg.broke_down() || rep.pcg.directions_dropped() || rep.pcg.residual_grew ||
                 rep.recovered())
        << "frame " << i << ": " << to_string(rep.pcg.drop_reason);
    max_coupling = std::max(max_coupling, rep.pcg.gram_coupling);
    max_growth = std::max(max_growth, rep.pcg.projection_growth);
  }
  EXPECT_LT(max_coupling, 0.3) << "bound " << opt.safeguards.max_gram_coupling;
  EXPECT_LT(max_growth, 2.0) << "bound " << opt.safeguards.max_projection_growth;
  std::printf("tiny, 3 iterations: max Gram coupling %.3g, max projection growth %.3g\n",
              max_coupling, max_growth);
}

// A bad configuration end to end: alpha < 0 makes M indefinite (the loader refuses it; here it
// is set behind its back). The loop must keep emitting finite commands, reporting breakdowns.
TEST(SolverSafeguards, ReconstructorWithIndefiniteConfigurationStaysFinite) {
  Config cfg = load_config("tiny");
  cfg.reconstructor.alpha = -50.0;
  const System sys = build_system(cfg);
  Reconstructor rec(sys, reference_kernels<float>(), ReconstructorOptions::from_config(cfg));
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  CommandDelayLine mirror(sys.n_actuators, cfg.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
  int breakdowns = 0, recoveries = 0;
  for (int i = 0; i < 30; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), s.data());
    const FrameReport rep = rec.reconstruct_frame(s.data(), a.data());
    mirror.push(a.data());
    ASSERT_TRUE(all_finite(a)) << "frame " << i;
    ASSERT_TRUE(all_finite(rec.coefficients()) && all_finite(rec.residual())) << "frame " << i;
    breakdowns += rep.pcg.broke_down();
    recoveries += rep.recovered();
  }
  EXPECT_GT(breakdowns, 0) << "alpha = -50 should give negative curvature";
  std::printf("alpha = -50 on tiny: %d breakdowns, %d recoveries in 30 frames\n", breakdowns,
              recoveries);
}

// Slopes large enough to overflow float32 in b (accepted by strict mode: they are finite): the
// frame is skipped (the estimate held), the commands stay finite and close to those of the run
// without the bad frame, and the loop continues on good data.
TEST(SolverSafeguards, OverflowingFrameIsReplacedByThePrediction) {
  const System sys = build_system(load_config("tiny"));
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.loop = LoopMode::open;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  Reconstructor ref = rec;
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators), a_ref(sys.n_actuators);
  double worst = 0, last = 0;
  for (int i = 0; i < 30; ++i) {
    stream.open_loop_slopes(i, s.data());
    ref.reconstruct_frame(s.data(), a_ref.data());
    if (i == 10)
      for (std::size_t k = 0; k < s.size(); k += 3) s[k] = 3e38f;
    const FrameReport rep = rec.reconstruct_frame(s.data(), a.data());
    ASSERT_TRUE(all_finite(a)) << "frame " << i;
    ASSERT_TRUE(all_finite(rec.coefficients()) && all_finite(rec.residual())) << "frame " << i;
    EXPECT_EQ(rep.rhs_not_finite, i == 10) << "frame " << i;
    EXPECT_EQ(rep.frame_skipped, i == 10) << "frame " << i;
    EXPECT_FALSE(rep.state_reset || rep.commands_held) << "frame " << i;
    double dd = 0, nn = 0;
    for (std::size_t k = 0; k < a.size(); ++k) {
      dd += double(a[k] - a_ref[k]) * (a[k] - a_ref[k]);
      nn += double(a_ref[k]) * a_ref[k];
    }
    last = std::sqrt(dd / nn);
    worst = std::max(worst, last);
  }
  // Measured: at most 0.077 (the skipped frame itself: tiny's turbulence moves by about that
  // much per frame), 0.015 at frame 29.
  EXPECT_LT(worst, 0.12) << "max relative command difference to the run without the bad frame";
  EXPECT_LT(last, 0.03) << "relative command difference 19 frames after the bad frame";
  std::printf("overflowing frame 10: max relative command difference %.3g, at frame 29 %.3g\n",
              worst, last);
}

// Periodic refresh every 4 frames: reported on frames 3, 7, ...; afterwards the recursive
// residual equals b - M c to float rounding, and before a refresh the drift is small.
TEST(SolverSafeguards, PeriodicResidualRefresh) {
  const System sys = build_system(load_config("tiny"));
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.residual_refresh_interval = 4;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
  for (int i = 0; i < 16; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), s.data());
    const FrameReport rep = rec.reconstruct_frame(s.data(), a.data());
    mirror.push(a.data());
    const ResidualCheck rc = rec.check_residual();
    EXPECT_EQ(rep.residual_refreshed, i % 4 == 3) << "frame " << i;
    if (rep.residual_refreshed) {
      EXPECT_NEAR(rep.true_residual, rc.true_norm, 1e-5 * rc.rhs_norm) << "frame " << i;
      EXPECT_LT(rc.difference, 1e-5 * rc.rhs_norm) << "frame " << i;
      EXPECT_NEAR(rep.recursive_residual, rep.pcg.final_residual, 0.0);
      EXPECT_LT(rep.residual_correction, 1e-4 * rc.rhs_norm) << "drift removed, frame " << i;
    }
    EXPECT_LT(rc.difference, 1e-4 * rc.rhs_norm)
        << "frame " << i << ": |r - (b - Mc)| " << rc.difference << ", |b| " << rc.rhs_norm;
  }
  ReconstructorOptions bad = opt;
  bad.residual_refresh_interval = -1;
  EXPECT_THROW(Reconstructor(sys, reference_kernels<float>(), bad), ConfigError);
}

}  // namespace
}  // namespace fewha
