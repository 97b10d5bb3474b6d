// The system M = W^-T A^T C^-1 A W^-1 + alpha D and its solvers (docs/mathematics.md, System,
// preconditioner and solver):
// M is symmetric positive definite, PCG converges to the dense Cholesky solution, and the
// augmented PCG needs fewer iterations than plain PCG on correlated right-hand sides.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/config.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

struct TinySystem {
  System sys = build_system(load_config("tiny"));
  std::vector<double> prior = make_prior(sys);
  Tomography<double> op{sys, prior, sys.config.reconstructor.alpha, reference_kernels<double>()};
};

Eigen::MatrixXd assemble(Tomography<double>& op) {
  const std::size_t n = op.n_coeffs();
  Eigen::MatrixXd M(n, n);
  std::vector<double> e(n, 0.0), col(n);
  for (std::size_t k = 0; k < n; ++k) {
    e[k] = 1.0;
    op.apply_M(e.data(), col.data());
    e[k] = 0.0;
    for (std::size_t i = 0; i < n; ++i) M(i, k) = col[i];
  }
  return M;
}

std::vector<double> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<double> v(n);
  for (double& x : v) x = normal(rng);
  return v;
}

TEST(Solver, MIsSymmetricPositiveDefiniteOnTiny) {
  TinySystem t;
  const Eigen::MatrixXd M = assemble(t.op);
  const double asym = (M - M.transpose()).norm() / M.norm();
  EXPECT_LT(asym, 1e-13) << "relative asymmetry of the assembled M";
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (M + M.transpose()));
  const double lmin = eig.eigenvalues().minCoeff(), lmax = eig.eigenvalues().maxCoeff();
  EXPECT_GT(lmin, 0.0) << "smallest eigenvalue " << lmin << ", largest " << lmax;
  RecordProperty("condition_number", std::to_string(lmax / lmin));
  EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(M).info(), Eigen::Success);
}

TEST(Solver, PcgToConvergenceEqualsDenseCholesky) {
  TinySystem t;
  const Eigen::MatrixXd M = assemble(t.op);
  const std::vector<double> s = random_vector(t.sys.n_slopes, 7);
  std::vector<double> b(t.sys.n_coeffs);
  t.op.rhs(s.data(), b.data());
  const Eigen::VectorXd exact = M.llt().solve(Eigen::Map<const Eigen::VectorXd>(b.data(), b.size()));

  JacobiPreconditioner jacobi(t.op, t.sys.config.reconstructor.tau);
  AugmentedPcg<double> pcg(t.sys.n_coeffs, 1, reference_kernels<double>());
  std::vector<double> c(t.sys.n_coeffs, 0.0), r = b;
  auto apply = [&](const double* in, double* out) { t.op.apply_M(in, out); };
  const PcgStats st = pcg.solve_plain(apply, jacobi.inverse_diagonal().data(), c.data(),
                                      r.data(), StopRule::relative_to_entry(5000, 1e-13));
  const double err = (Eigen::Map<Eigen::VectorXd>(c.data(), c.size()) - exact).norm() / exact.norm();
  EXPECT_LT(err, 1e-9) << "PCG after " << st.iterations << " iterations vs dense Cholesky";
  EXPECT_FALSE(st.broke_down());
}

// The stop rule converts a tolerance on |r| / |b| or on |r| / |r_0| into the |r| target; the
// termination says which rule ended the solve.
TEST(Solver, StopRuleTargetsAndTermination) {
  EXPECT_EQ(StopRule::iterations(5).target(3.0), 0.0);
  EXPECT_EQ(StopRule::relative_to_entry(5, 1e-3).target(4.0), 4e-3);
  EXPECT_DOUBLE_EQ(StopRule::relative_to_rhs(5, 1e-3, 2.0).target(7.0), 2e-3);
  EXPECT_EQ(StopRule::relative_to_rhs(5, 1e-3, 2.0).target(0.0), 0.0);
  EXPECT_EQ(StopRule::relative_to_rhs(5, 0.0, 2.0).target(7.0), 0.0) << "no tolerance";
  EXPECT_EQ(StopRule::relative_to_rhs(5, 1e-3, 2.0).reference(7.0), 2.0);
  EXPECT_EQ(StopRule::relative_to_entry(5, 1e-3).reference(7.0), 7.0);

  TinySystem t;
  const std::vector<double> s = random_vector(t.sys.n_slopes, 7);
  std::vector<double> b(t.sys.n_coeffs);
  t.op.rhs(s.data(), b.data());
  JacobiPreconditioner jacobi(t.op, t.sys.config.reconstructor.tau);
  auto apply = [&](const double* in, double* out) { t.op.apply_M(in, out); };
  double b_norm = 0;
  for (double v : b) b_norm += v * v;
  b_norm = std::sqrt(b_norm);
  // A warm start whose |r_0| is 4 |b|: the two relative rules differ by that factor.
  std::vector<double> c(t.sys.n_coeffs, 0.0), r(t.sys.n_coeffs);
  for (std::size_t i = 0; i < r.size(); ++i) r[i] = 4.0 * b[i];
  AugmentedPcg<double> pcg(t.sys.n_coeffs, 1, reference_kernels<double>());
  std::vector<double> c2 = c, r2 = r;
  const PcgStats to_rhs = pcg.solve_plain(apply, jacobi.inverse_diagonal().data(), c.data(),
                                          r.data(), StopRule::relative_to_rhs(5000, 1e-3, b_norm));
  const PcgStats to_entry = pcg.solve_plain(apply, jacobi.inverse_diagonal().data(), c2.data(),
                                            r2.data(), StopRule::relative_to_entry(5000, 1e-3));
  EXPECT_EQ(to_rhs.termination, PcgTermination::converged) << to_string(to_rhs.termination);
  EXPECT_LE(to_rhs.final_residual, 1e-3 * b_norm);
  EXPECT_LE(to_entry.final_residual, 4e-3 * b_norm);
  EXPECT_LT(to_entry.iterations, to_rhs.iterations);
  std::vector<double> c3(t.sys.n_coeffs, 0.0), r3 = b;
  const PcgStats limited = pcg.solve_plain(apply, jacobi.inverse_diagonal().data(), c3.data(),
                                           r3.data(), StopRule::relative_to_rhs(3, 1e-9, b_norm));
  EXPECT_EQ(limited.termination, PcgTermination::iteration_limit);
  EXPECT_EQ(limited.iterations, 3);
}

TEST(Solver, FloatOperatorMatchesDouble) {
  TinySystem t;
  Tomography<float> opf(t.sys, t.prior, t.sys.config.reconstructor.alpha, reference_kernels<float>());
  const std::vector<double> c = random_vector(t.sys.n_coeffs, 3);
  std::vector<float> cf(c.begin(), c.end()), outf(c.size());
  std::vector<double> out(c.size());
  t.op.apply_M(c.data(), out.data());
  opf.apply_M(cf.data(), outf.data());
  double num = 0, den = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    num += (outf[i] - out[i]) * (outf[i] - out[i]);
    den += out[i] * out[i];
  }
  EXPECT_LT(std::sqrt(num / den), 1e-5) << "float32 M apply, relative 2-norm error";
}

// Frozen-flow slopes give slowly changing right-hand sides; reusing the previous frame's search
// directions (augmentation) must save iterations over warm-started plain PCG for the same target.
TEST(Solver, AugmentedPcgNeedsFewerIterationsOnFrozenFlow) {
  const Config cfg = load_config("tiny");
  const System sys = build_system(cfg);
  const std::vector<double> prior = make_prior(sys);
  Tomography<double> op(sys, prior, cfg.reconstructor.alpha, reference_kernels<double>());
  JacobiPreconditioner jacobi(op, cfg.reconstructor.tau);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  auto apply = [&](const double* in, double* out) { op.apply_M(in, out); };

  const int frames = 30, capacity = 8, max_iterations = 300;
  const double tol = 1e-3;  // relative to |b| of each frame
  int total[2] = {0, 0};
  for (int mode = 0; mode < 2; ++mode) {
    const bool augment = mode == 1;
    AugmentedPcg<double> pcg(sys.n_coeffs, capacity, reference_kernels<double>());
    std::vector<double> c(sys.n_coeffs, 0.0), r(sys.n_coeffs), b(sys.n_coeffs), mc(sys.n_coeffs);
    std::vector<float> sf(sys.n_slopes);
    std::vector<double> s(sys.n_slopes);
    for (int i = 0; i < frames; ++i) {
      stream.open_loop_slopes(i, sf.data());
      s.assign(sf.begin(), sf.end());
      op.rhs(s.data(), b.data());
      op.apply_M(c.data(), mc.data());
      double bnorm = 0;
      for (std::size_t k = 0; k < b.size(); ++k) {
        r[k] = b[k] - mc[k];
        bnorm += b[k] * b[k];
      }
      const StopRule stop = StopRule::relative_to_rhs(max_iterations, tol, std::sqrt(bnorm));
      const double* inv_j = jacobi.inverse_diagonal().data();
      const PcgStats st = augment ? pcg.solve_augmented(apply, inv_j, c.data(), r.data(), stop)
                                  : pcg.solve_plain(apply, inv_j, c.data(), r.data(), stop);
      if (i > 0) total[mode] += st.iterations;  // frame 0 has nothing to reuse
    }
  }
  std::printf("iterations over %d frames: augmented %d, plain %d\n", frames - 1, total[1], total[0]);
  EXPECT_LT(total[1], total[0]) << "iterations over " << frames - 1
                                << " frames: augmented " << total[1] << ", plain " << total[0];
}

}  // namespace
}  // namespace fewha
