// The MVM reconstructor (roofline/mvm.hpp) on `tiny`: R s equals the MAP commands F W^-1 M^-1 b
// of a converged float64 PCG; the blocked Cholesky against Eigen's; the cache round trip and its
// refusal of another configuration or shape.
#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/config.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/threads.hpp"
#include "core/tomography.hpp"
#include "roofline/mvm.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

double relative_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0, n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    d += (a[i] - b[i]) * (a[i] - b[i]);
    n += b[i] * b[i];
  }
  return std::sqrt(d / n);
}

// Commands F W^-1 M^-1 b of slopes s by float64 PCG run to |r| <= 1e-13 |b|.
std::vector<double> map_commands_by_pcg(const System& sys, const std::vector<float>& s,
                                        int* iterations) {
  Tomography<double> op(sys, make_prior(sys), sys.config.reconstructor.alpha,
                        reference_kernels<double>());
  JacobiPreconditioner jacobi(op, sys.config.reconstructor.tau);
  std::vector<double> s64(s.begin(), s.end()), b(sys.n_coeffs), c(sys.n_coeffs, 0.0);
  op.rhs(s64.data(), b.data());
  std::vector<double> r = b;
  AugmentedPcg<double> pcg(sys.n_coeffs, 1, reference_kernels<double>());
  const PcgStats stats = pcg.solve_plain([&](const double* x, double* y) { op.apply_M(x, y); },
                                         jacobi.inverse_diagonal().data(), c.data(), r.data(),
                                         StopRule::relative_to_entry(20000, 1e-13));
  *iterations = stats.iterations;
  std::vector<double> nodal(sys.n_coeffs), a(sys.n_actuators);
  op.wavelet_to_nodal(c.data(), nodal.data());
  op.fit_dms(nodal.data(), a.data());
  return a;
}

std::vector<float> tiny_slopes(const System& sys, int frame) {
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes);
  stream.open_loop_slopes(frame, s.data());
  return s;
}

std::vector<double> apply(const MvmReconstructor& mvm, const std::vector<float>& s) {
  std::vector<float> a(mvm.rows());
  mvm.apply(s.data(), a.data());
  return std::vector<double>(a.begin(), a.end());
}

TEST(Mvm, AppliedMatrixEqualsConvergedPcgMap) {
  const System sys = build_system(load_config("tiny"));
  const MvmReconstructor mvm = MvmReconstructor::build(sys);
  ASSERT_EQ(mvm.rows(), sys.n_actuators);
  ASSERT_EQ(mvm.cols(), sys.n_slopes);
  for (int frame : {0, 7}) {
    const std::vector<float> s = tiny_slopes(sys, frame);
    int iterations = 0;
    const std::vector<double> want = map_commands_by_pcg(sys, s, &iterations);
    const double diff = relative_difference(apply(mvm, s), want);
    std::printf("[ measured ] frame %d: |R s - MAP| / |MAP| = %.3g (PCG %d iterations)\n", frame,
                diff, iterations);
    EXPECT_LT(diff, 1e-4) << "frame " << frame << ": |R s - F W^-1 M^-1 b| / |F W^-1 M^-1 b| = "
                          << diff << " (PCG converged in " << iterations << " iterations)";
  }
}

TEST(Mvm, ThreadedApplyMatchesOneThread) {
  const System sys = build_system(load_config("tiny"));
  const MvmReconstructor mvm = MvmReconstructor::build(sys);
  const std::vector<float> s = tiny_slopes(sys, 3);
  set_threads(1);
  const std::vector<double> one = apply(mvm, s);
  set_threads(2);
  const std::vector<double> two = apply(mvm, s);
  const double diff = relative_difference(two, one);
  EXPECT_LT(diff, 1e-6) << "2 threads vs 1: " << diff;
}

TEST(Mvm, BlockedCholeskyMatchesEigen) {
  const int n = 157;
  std::mt19937 rng(5);
  std::normal_distribution<double> g;
  Eigen::MatrixXd x(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) x(i, j) = g(rng);
  const Eigen::MatrixXd spd = x * x.transpose() + n * Eigen::MatrixXd::Identity(n, n);
  for (int block : {1, 16, 50, 400}) {
    Eigen::MatrixXd a = spd;
    blocked_cholesky_lower(a, block);
    const Eigen::MatrixXd l = a.triangularView<Eigen::Lower>();
    const double err = (l * l.transpose() - spd).norm() / spd.norm();
    EXPECT_LT(err, 1e-13) << "block " << block << ": |L L^T - A| / |A| = " << err;
  }
  Eigen::MatrixXd indefinite = spd;
  indefinite(100, 100) = -1.0;
  EXPECT_THROW(blocked_cholesky_lower(indefinite, 16), std::runtime_error);
}

TEST(Mvm, MultipleRightHandSidesWithLeadingZeros) {
  const int n = 157, m = 37;
  std::mt19937 rng(6);
  std::normal_distribution<double> g;
  Eigen::MatrixXd x(n, n), rhs(n, m);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) x(i, j) = g(rng);
  const Eigen::MatrixXd spd = x * x.transpose() + n * Eigen::MatrixXd::Identity(n, n);
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) rhs(i, j) = i < 3 * j ? 0.0 : g(rng);  // zeros above row 3 j
  const Eigen::MatrixXd want = spd.llt().solve(rhs);
  Eigen::MatrixXd l = spd;
  blocked_cholesky_lower(l, 32);
  for (int chunk : {1, 5, 64}) {
    Eigen::MatrixXd y = rhs;
    solve_cholesky_multiple_rhs(l, y, chunk);
    const double err = (y - want).norm() / want.norm();
    EXPECT_LT(err, 1e-12) << "chunk " << chunk << ": |Y - M^-1 H| / |M^-1 H| = " << err;
  }
}

TEST(Mvm, CacheRoundTripAndRefusals) {
  const System sys = build_system(load_config("tiny"));
  const MvmReconstructor mvm = MvmReconstructor::build(sys);
  const std::string path = ::testing::TempDir() + "fewha_test_mvm_tiny.bin";
  mvm.save(path);
  const MvmReconstructor loaded = MvmReconstructor::load(path, sys);
  ASSERT_EQ(loaded.rows(), mvm.rows());
  ASSERT_EQ(loaded.cols(), mvm.cols());
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < mvm.rows() * mvm.cols(); ++i)
    mismatches += loaded.data()[i] != mvm.data()[i];
  EXPECT_EQ(mismatches, 0u) << "entries that changed through the cache";
  EXPECT_EQ(loaded.built_commit(), mvm.built_commit());
  EXPECT_NEAR(loaded.build_timings().total(), mvm.build_timings().total(), 1e-12);

  // Same shape, other model (alpha): refused by the configuration fingerprint.
  Config other = load_config("tiny");
  other.reconstructor.alpha *= 2;
  const System sys_other = build_system(other);
  EXPECT_THROW(MvmReconstructor::load(path, sys_other), std::runtime_error);
  // Other shape.
  const System half = build_system(load_config("elt-half"));
  try {
    MvmReconstructor::load(path, half);
    ADD_FAILURE() << "an elt-half system accepted the tiny cache";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("the system needs"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

}  // namespace
}  // namespace fewha
