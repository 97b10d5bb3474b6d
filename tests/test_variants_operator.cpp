// The composite operators (A, A^T, M, b, the DM slopes and the fitting) and the full PCG step
// of every variant this CPU runs, against the float64 reference, on tiny and on MAORY.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <thread>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/execution.hpp"
#include "core/config.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"
#include "tests/variant_test_support.hpp"

namespace fewha {
namespace {

using testing::relative_error;

struct Fixture {
  explicit Fixture(const std::string& config) : sys(build_system(load_config(config))) {
    prior = make_prior(sys);
  }
  System sys;
  std::vector<double> prior;
};

// Built once per configuration: MAORY's system takes a moment.
Fixture& fixture(const std::string& config) {
  static std::map<std::string, std::unique_ptr<Fixture>> cache;
  auto& f = cache[config];
  if (!f) f = std::make_unique<Fixture>(config);
  return *f;
}

class VariantOperator : public testing::VariantTest {
 protected:
  void expect_matches_float64_reference(const std::string& config);
  void expect_bitwise_same_at_every_thread_count(const std::string& config);
  void expect_fused_bitwise_equals_phased(const std::string& config);
};

// Every operator of one variant in float32 against the float64 reference. A chain of up to eight
// float32 kernels rounds more than one kernel does; 1e-5 relative still holds with margin.
void VariantOperator::expect_matches_float64_reference(const std::string& config) {
  const Fixture& fx = fixture(config);
  const System& sys = fx.sys;
  const double alpha = sys.config.reconstructor.alpha;
  Tomography<double> ref(sys, fx.prior, alpha, reference_kernels<double>());
  Tomography<float> op(sys, fx.prior, alpha, k);
  const auto c = testing::random_values<double>(sys.n_coeffs, 1);
  const auto s = testing::random_values<double>(sys.n_slopes, 2);
  const auto a = testing::random_values<double>(sys.n_actuators, 3);
  const std::vector<float> cf(c.begin(), c.end()), sf(s.begin(), s.end()), af(a.begin(), a.end());

  std::vector<double> want(sys.n_coeffs), want_s(sys.n_slopes), want_a(sys.n_actuators);
  std::vector<float> got = testing::poisoned(sys.n_coeffs), got_s = testing::poisoned(sys.n_slopes),
                     got_a = testing::poisoned(sys.n_actuators);
  const double tol = 1e-5;

  ref.apply_M(c.data(), want.data());
  op.apply_M(cf.data(), got.data());
  EXPECT_LT(relative_error(got, want), tol) << "apply_M";

  got = testing::poisoned(sys.n_coeffs);
  ref.rhs(s.data(), want.data());
  op.rhs(sf.data(), got.data());
  EXPECT_LT(relative_error(got, want), tol) << "rhs";

  ref.tomography(c.data(), want_s.data());
  op.tomography(cf.data(), got_s.data());
  EXPECT_LT(relative_error(got_s, want_s), tol) << "tomography A";

  got = testing::poisoned(sys.n_coeffs);
  ref.tomography_adjoint(s.data(), want.data());
  op.tomography_adjoint(sf.data(), got.data());
  EXPECT_LT(relative_error(got, want), tol) << "tomography adjoint A^T";

  got_s = testing::poisoned(sys.n_slopes);
  ref.dm_slopes(a.data(), want_s.data());
  op.dm_slopes(af.data(), got_s.data());
  EXPECT_LT(relative_error(got_s, want_s), tol) << "DM slopes";

  ref.fit_dms(c.data(), want_a.data());
  op.fit_dms(cf.data(), got_a.data());
  EXPECT_LT(relative_error(got_a, want_a), tol) << "fitting F";
}

// Every operator at 1, 2, 3 and 5 threads: bitwise the result of 1 thread (the partitions of
// core/schedule.hpp change who computes an element, never how), and that result matches the
// float64 reference (the MatchesFloat64Reference tests).
void VariantOperator::expect_bitwise_same_at_every_thread_count(const std::string& config) {
  const Fixture& fx = fixture(config);
  const System& sys = fx.sys;
  const auto c = testing::random_values<float>(sys.n_coeffs, 5);
  const auto s = testing::random_values<float>(sys.n_slopes, 6);
  const auto a = testing::random_values<float>(sys.n_actuators, 7);
  std::vector<std::vector<float>> first;
  for (int threads : testing::determinism_thread_counts()) {
    set_threads(threads);
    Tomography<float> op(sys, fx.prior, sys.config.reconstructor.alpha, k);
    std::vector<std::vector<float>> results;
    auto run = [&](std::size_t n, auto&& f) {
      std::vector<float> out = testing::poisoned(n);
      f(out.data());
      results.push_back(out);
    };
    run(sys.n_coeffs, [&](float* o) { op.apply_M(c.data(), o); });
    run(sys.n_coeffs, [&](float* o) { op.apply_data_term(c.data(), o); });
    run(sys.n_coeffs, [&](float* o) { op.rhs(s.data(), o); });
    run(sys.n_slopes, [&](float* o) { op.tomography(c.data(), o); });
    run(sys.n_coeffs, [&](float* o) { op.tomography_adjoint(s.data(), o); });
    run(sys.n_slopes, [&](float* o) { op.dm_slopes(a.data(), o); });
    run(sys.n_actuators, [&](float* o) { op.fit_dms(c.data(), o); });
    run(sys.n_coeffs, [&](float* o) { op.wavelet_to_nodal(c.data(), o); });
    run(sys.n_coeffs, [&](float* o) { op.nodal_to_wavelet(c.data(), o); });
    if (first.empty()) {
      first = results;
      continue;
    }
    const char* names[] = {"apply_M", "data term", "rhs", "A", "A^T", "DM slopes", "fitting",
                           "W^-1", "W^-T"};
    for (std::size_t i = 0; i < results.size(); ++i)
      EXPECT_EQ(0, std::memcmp(results[i].data(), first[i].data(), results[i].size() * sizeof(float)))
          << variant() << " on " << config << ": " << names[i] << " at " << threads
          << " threads differs from 1 thread";
  }
}

// apply_M and the data term through the fused per-WFS pass against the four phases with
// barriers (DataTermPass): bitwise equal at 1 thread (where the fused pass also applies P^T per
// WFS, from one scratch pupil) and at 2 threads (whole WFSs per thread, then the P^T gather).
void VariantOperator::expect_fused_bitwise_equals_phased(const std::string& config) {
  const Fixture& fx = fixture(config);
  const System& sys = fx.sys;
  const auto c = testing::random_values<float>(sys.n_coeffs, 11);
  for (int threads : {1, 2}) {
    set_threads(threads);
    Tomography<float> op(sys, fx.prior, sys.config.reconstructor.alpha, k);
    auto run = [&](DataTermPass pass, bool data_term) {
      op.set_data_term_pass(pass);
      std::vector<float> out = testing::poisoned(sys.n_coeffs);
      if (data_term)
        op.apply_data_term(c.data(), out.data());
      else
        op.apply_M(c.data(), out.data());
      return out;
    };
    for (bool data_term : {false, true}) {
      const std::vector<float> fused = run(DataTermPass::fused, data_term);
      const std::vector<float> phased = run(DataTermPass::phased, data_term);
      EXPECT_EQ(0, std::memcmp(fused.data(), phased.data(), fused.size() * sizeof(float)))
          << variant() << " on " << config << " at " << threads << " threads: "
          << (data_term ? "data term" : "apply_M") << " fused differs from phased";
      EXPECT_EQ(0, std::memcmp(run(DataTermPass::automatic, data_term).data(), fused.data(),
                               fused.size() * sizeof(float)));
    }
  }
}

TEST_P(VariantOperator, FusedDataTermBitwiseEqualsPhasedOnTiny) {
  expect_fused_bitwise_equals_phased("tiny");
}
TEST_P(VariantOperator, FusedDataTermBitwiseEqualsPhasedOnMaory) {
  expect_fused_bitwise_equals_phased("maory");
}

TEST_P(VariantOperator, MatchesFloat64ReferenceOnTiny) { expect_matches_float64_reference("tiny"); }
TEST_P(VariantOperator, MatchesFloat64ReferenceOnMaory) {
  expect_matches_float64_reference("maory");
}
TEST_P(VariantOperator, BitwiseSameAtEveryThreadCountOnTiny) {
  expect_bitwise_same_at_every_thread_count("tiny");
}
TEST_P(VariantOperator, BitwiseSameAtEveryThreadCountOnMaory) {
  expect_bitwise_same_at_every_thread_count("maory");
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantOperator);

// The full PCG step on MAORY against the scalar variant. Two views:
// (1) one per-frame solve as the real-time loop runs it (warm start, projection onto the stored
//     directions, 4 iterations), from the same state: the solution agrees with scalar's to 1e-4.
//     (Over many frames the trajectories of two variants drift apart by ~1 % in the poorly
//     determined components: a truncated Krylov solve amplifies float32 rounding through the
//     stored directions. Both stay equally good; see README "Determinism".)
// (2) a solve to convergence (relative residual 3e-3, about 60 iterations): the same number of
//     iterations. Its solution agrees to 1e-3 relative, not 1e-4: over 60 float32 iterations the
//     per-kernel rounding differences (~1e-7) are amplified by the conditioning of M, and the
//     scalar float32 solve itself differs from a float64 run of the same iterations by the same
//     order (the test measures and prints that floor).
class VariantPcg : public testing::VariantTest {};

TEST_P(VariantPcg, AugmentedStepMatchesScalarOnMaory) {
  const Fixture& f = fixture("maory");
  const System& sys = f.sys;
  Tomography<double> ref(sys, f.prior, sys.config.reconstructor.alpha, reference_kernels<double>());
  const JacobiPreconditioner jacobi(ref, sys.config.reconstructor.tau);
  const std::vector<float> inv_j(jacobi.inverse_diagonal().begin(), jacobi.inverse_diagonal().end());
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  const int iterations = 4;

  // Three frames of the scalar solver give a warm start and stored directions...
  const KernelTable<float>& scalar = reference_kernels<float>();
  Tomography<float> op_scalar(sys, f.prior, sys.config.reconstructor.alpha, scalar);
  AugmentedPcg<float> pcg_scalar(sys.n_coeffs, iterations, scalar);
  auto apply_scalar = [&](const float* in, float* out) { op_scalar.apply_M(in, out); };
  std::vector<float> s(sys.n_slopes), b(sys.n_coeffs), b_prev(sys.n_coeffs, 0.f),
      c(sys.n_coeffs, 0.f), r(sys.n_coeffs, 0.f);
  for (int i = 0; i < 4; ++i) {
    stream.open_loop_slopes(i, s.data());
    op_scalar.rhs(s.data(), b.data());
    for (std::size_t k = 0; k < b.size(); ++k) r[k] += b[k] - b_prev[k];  // Algorithm 1, line 7
    b_prev = b;
    if (i == 3) break;
    pcg_scalar.solve_augmented(apply_scalar, inv_j.data(), c.data(), r.data(),
                               StopRule::iterations(iterations));
  }
  // ... from which both variants take the same augmented step (projection + 4 iterations).
  Tomography<float> op(sys, f.prior, sys.config.reconstructor.alpha, k);
  AugmentedPcg<float> pcg(pcg_scalar, k);
  auto apply = [&](const float* in, float* out) { op.apply_M(in, out); };
  std::vector<float> c_ref = c, r_ref = r;
  const PcgStats st_ref = pcg_scalar.solve_augmented(apply_scalar, inv_j.data(), c_ref.data(),
                                                     r_ref.data(),
                                                     StopRule::iterations(iterations));
  const PcgStats st = pcg.solve_augmented(apply, inv_j.data(), c.data(), r.data(),
                                          StopRule::iterations(iterations));
  EXPECT_EQ(pcg.stored_directions(), iterations);
  EXPECT_EQ(st.iterations, st_ref.iterations);
  const double diff = relative_error(c, std::vector<double>(c_ref.begin(), c_ref.end()));
  std::printf("%s: augmented step, solution vs scalar %.3g\n", GetParam().c_str(), diff);
  EXPECT_LT(diff, 1e-4) << GetParam() << ": one augmented PCG step from the same state";
}

TEST_P(VariantPcg, ConvergedSolveMatchesScalarOnMaory) {
  const Fixture& f = fixture("maory");
  const System& sys = f.sys;
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes);
  stream.open_loop_slopes(0, s.data());
  Tomography<double> ref(sys, f.prior, sys.config.reconstructor.alpha, reference_kernels<double>());
  const JacobiPreconditioner jacobi(ref, sys.config.reconstructor.tau);
  const std::vector<float> inv_j(jacobi.inverse_diagonal().begin(), jacobi.inverse_diagonal().end());
  const double tol = 3e-3;

  auto solve = [&](const KernelTable<float>& k, PcgStats& st) {
    Tomography<float> op(sys, f.prior, sys.config.reconstructor.alpha, k);
    std::vector<float> b(sys.n_coeffs), c(sys.n_coeffs, 0.f);
    op.rhs(s.data(), b.data());
    AugmentedPcg<float> pcg(sys.n_coeffs, 4, k);
    auto apply = [&](const float* in, float* out) { op.apply_M(in, out); };
    st = pcg.solve_plain(apply, inv_j.data(), c.data(), b.data(),
                         StopRule::relative_to_entry(500, tol));
    return c;
  };
  PcgStats st_ref, st;
  const std::vector<float> c_ref = solve(reference_kernels<float>(), st_ref);
  const std::vector<float> c = solve(k, st);
  EXPECT_EQ(st.iterations, st_ref.iterations) << GetParam() << " vs scalar";

  // The float32 floor: the same iterations in float64.
  std::vector<double> s64(s.begin(), s.end()), b(sys.n_coeffs), c64(sys.n_coeffs, 0.0);
  ref.rhs(s64.data(), b.data());
  AugmentedPcg<double> pcg64(sys.n_coeffs, 4, reference_kernels<double>());
  auto apply64 = [&](const double* in, double* out) { ref.apply_M(in, out); };
  pcg64.solve_plain(apply64, jacobi.inverse_diagonal().data(), c64.data(), b.data(),
                    StopRule::iterations(st_ref.iterations));
  const double floor = relative_error(c_ref, c64);
  const double diff = relative_error(c, std::vector<double>(c_ref.begin(), c_ref.end()));
  std::printf("%s: %d iterations (scalar %d); solution vs scalar %.3g; scalar float32 vs float64 %.3g\n",
              GetParam().c_str(), st.iterations, st_ref.iterations, diff, floor);
  EXPECT_LT(diff, 1e-3) << GetParam() << " after " << st.iterations << " iterations";
}

// The solve as the reconstructor runs it, on a team of 1, 2, 3 and 5 threads in one parallel
// region (apply_M on the same team): bitwise the serial solve's iterate, residual and stats.
TEST_P(VariantPcg, TeamSolveBitwiseEqualsSerialSolve) {
  const Fixture& f = fixture("maory");
  const System& sys = f.sys;
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes), b(sys.n_coeffs);
  stream.open_loop_slopes(0, s.data());
  const std::vector<float> inv_j = testing::random_values<float>(sys.n_coeffs, 9);
  std::vector<float> d(inv_j.size());
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = 1e-3f * (1.5f + std::tanh(inv_j[i]));
  std::vector<float> c_first, r_first;
  PcgStats st_first;
  for (int threads : testing::determinism_thread_counts()) {
    set_threads(threads);
    Tomography<float> op(sys, f.prior, sys.config.reconstructor.alpha, k);
    op.rhs(s.data(), b.data());
    AugmentedPcg<float> pcg(sys.n_coeffs, 3, k);
    auto apply = [&](const float* in, float* out) { op.apply_M(in, out); };
    std::vector<float> c(sys.n_coeffs, 0.f), r = b;
    PcgStats st;
    // Two frames: the second one projects onto the directions of the first.
    for (int frame = 0; frame < 2; ++frame) {
      const int team_size = team_threads(k.strategy);
      op.prepare(team_size);
      pcg.prepare(team_size);
      TeamShared shared(sys.n_coeffs);
      run_team(team_size, shared, [&](Team& team) {
        const PcgStats mine = pcg.solve_augmented(team, apply, d.data(), c.data(), r.data(),
                                                  StopRule::iterations(3));
        if (team.leader()) st = mine;
      });
    }
    EXPECT_EQ(pcg.stored_directions(), 3);
    if (c_first.empty()) {
      c_first = c;
      r_first = r;
      st_first = st;
      continue;
    }
    EXPECT_EQ(0, std::memcmp(c.data(), c_first.data(), c.size() * sizeof(float)))
        << GetParam() << ": c at " << threads << " threads";
    EXPECT_EQ(0, std::memcmp(r.data(), r_first.data(), r.size() * sizeof(float)))
        << GetParam() << ": r at " << threads << " threads";
    EXPECT_EQ(st.final_residual, st_first.final_residual) << threads << " threads";
    EXPECT_EQ(st.iterations, st_first.iterations) << threads << " threads";
  }
}

// The solver's monitor on a team: called by the leader alone, once at the start and once per
// step, with the residual the stats report; the solve is bitwise the one without a monitor.
TEST_P(VariantPcg, MonitorSeesEveryIterationOnTheLeaderOnly) {
  const Fixture& f = fixture("maory");
  const System& sys = f.sys;
  const KernelTable<float>& k = select_variant(GetParam());
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes), b(sys.n_coeffs);
  stream.open_loop_slopes(0, s.data());
  Tomography<float> op(sys, f.prior, sys.config.reconstructor.alpha, k);
  op.rhs(s.data(), b.data());
  const std::vector<float> inv_j(sys.n_coeffs, 1e-3f);
  auto apply = [&](const float* in, float* out) { op.apply_M(in, out); };
  const int team_size = team_threads(k.strategy);
  op.prepare(team_size);
  std::vector<PcgIteration> seen;
  std::vector<std::thread::id> callers;
  std::thread::id leader;
  auto solve = [&](const PcgMonitor& monitor, std::vector<float>& c, std::vector<float>& r) {
    AugmentedPcg<float> pcg(sys.n_coeffs, 4, k);
    pcg.prepare(team_size);
    TeamShared shared(sys.n_coeffs);
    PcgStats st;
    run_team(team_size, shared, [&](Team& team) {
      const PcgStats mine = pcg.solve_plain(team, apply, inv_j.data(), c.data(), r.data(),
                                            StopRule::iterations(4), monitor);
      if (team.leader()) {
        st = mine;
        leader = std::this_thread::get_id();
      }
    });
    return st;
  };
  std::vector<float> c(sys.n_coeffs, 0.f), r = b, c_quiet = c, r_quiet = b;
  const PcgStats st = solve(
      [&](const PcgIteration& it) {
        seen.push_back(it);
        callers.push_back(std::this_thread::get_id());
      },
      c, r);
  const PcgStats quiet = solve({}, c_quiet, r_quiet);
  ASSERT_EQ(seen.size(), static_cast<std::size_t>(st.iterations) + 1);
  for (std::size_t i = 0; i < seen.size(); ++i) {
    EXPECT_EQ(seen[i].iteration, static_cast<int>(i));
    EXPECT_EQ(callers[i], leader) << "call " << i << " not on the leader";
  }
  EXPECT_EQ(seen.front().residual, st.initial_residual);
  EXPECT_EQ(seen.back().residual, st.final_residual);
  EXPECT_DOUBLE_EQ(seen.back().relative_residual, st.final_residual / st.initial_residual);
  EXPECT_GT(seen.back().alpha, 0.0);
  EXPECT_GT(seen.back().curvature, 0.0);
  EXPECT_EQ(st.termination, PcgTermination::iteration_limit);
  EXPECT_EQ(0, std::memcmp(c.data(), c_quiet.data(), c.size() * sizeof(float))) << GetParam();
  EXPECT_EQ(0, std::memcmp(r.data(), r_quiet.data(), r.size() * sizeof(float))) << GetParam();
  EXPECT_EQ(st.final_residual, quiet.final_residual);
}

// At a fixed thread count a variant is bitwise reproducible from run to run (no unordered
// reductions): the commands of two identical runs are equal to the bit.
TEST_P(VariantPcg, BitwiseReproducibleRunToRun) {
  const System& sys = fixture("elt-half").sys;
  set_threads(2);
  auto run = [&]() {
    Reconstructor rec(sys, k, ReconstructorOptions::from_config(sys.config));
    ModelSlopeStream stream(sys, ModelStreamOptions{});
    CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
    std::vector<float> s(sys.n_slopes), a(sys.n_actuators), all;
    for (int i = 0; i < 8; ++i) {
      stream.closed_loop_slopes(i, mirror.applied().data(), s.data());
      rec.reconstruct_frame(s.data(), a.data());
      mirror.push(a.data());
      all.insert(all.end(), a.begin(), a.end());
    }
    return all;
  };
  const std::vector<float> first = run(), second = run();
  ASSERT_EQ(first.size(), second.size());
  EXPECT_EQ(0, std::memcmp(first.data(), second.data(), first.size() * sizeof(float)))
      << GetParam() << ": two identical runs at 2 threads differ";
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantPcg);

}  // namespace
}  // namespace fewha
