// The Jacobi preconditioner (paper eq. 12): the probed data-term diagonal against brute force
// (e_k^T M_data e_k for every k), per WFS and in total, with and without tip-tilt removal; the
// flux update; tau; set-up time at elt-half and MAORY; and PCG iterations with and without it.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/config.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "kernels/dwt.hpp"
#include "kernels/kernel_table.hpp"

namespace fewha {
namespace {

// A system and its operator (the operator keeps a reference to the system: never moved).
template <class T>
struct Problem {
  explicit Problem(const Config& cfg)
      : sys(build_system(cfg)), prior(make_prior(sys)),
        op(sys, prior, cfg.reconstructor.alpha, reference_kernels<T>()) {}
  System sys;
  std::vector<double> prior;
  Tomography<T> op;
};

Config tiny_config(bool tip_tilt_removal) {
  Config cfg = load_config("tiny");
  cfg.reconstructor.tip_tilt_removal = tip_tilt_removal;
  return cfg;
}

// tiny with layer grids fine enough that many probes share one application (the 16 x 16 and
// 8 x 8 grids of tiny are probed almost one coefficient at a time).
Config tiny_fine_config(bool tip_tilt_removal) {
  Config cfg = tiny_config(tip_tilt_removal);
  cfg.name = "tiny-fine";
  cfg.layers[0].levels = 6;  // 64 x 64 nodes, 0.125 m: [-4, 3.875] m
  cfg.layers[0].spacing = 0.125;
  cfg.layers[1].levels = 5;  // 32 x 32 nodes, 0.25 m: [-4, 3.75] m
  cfg.layers[1].spacing = 0.25;
  return cfg;
}

// Brute force, every WFS g at unit noise: b^T C_g b with b = A_g W^-1 e_k (forward operators
// only, so independent of the adjoints the preconditioner uses). Result [g][i] for k = ks[i].
std::vector<std::vector<double>> brute_force_per_wfs(Tomography<double>& op,
                                                     const std::vector<std::size_t>& ks) {
  const System& sys = op.system();
  std::vector<double> e(sys.n_coeffs, 0.0), f(sys.n_coeffs);
  std::vector<std::vector<double>> out(sys.wfs.size());
  for (std::size_t k : ks) {
    e[k] = 1.0;
    op.wavelet_to_nodal(e.data(), f.data());
    e[k] = 0.0;
    for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
      kernels::NoiseWeightPlan unit = sys.wfs[g].noise;
      unit.inv_sigma2 = 1.0;
      std::vector<double> s(sys.wfs[g].n_slopes), w(sys.wfs[g].n_slopes);
      op.tomography_wfs(static_cast<int>(g), f.data(), s.data());
      op.kernels().noise_weight(unit, s.data(), w.data());
      double d = 0;
      for (std::size_t i = 0; i < s.size(); ++i) d += s[i] * w[i];
      out[g].push_back(d);
    }
  }
  return out;
}

// Brute force, all WFSs at their actual noise: e_k^T (M - alpha D) e_k.
std::vector<double> brute_force_total(Tomography<double>& op, const std::vector<std::size_t>& ks) {
  const std::size_t n = op.n_coeffs();
  std::vector<double> e(n, 0.0), me(n), out;
  for (std::size_t k : ks) {
    e[k] = 1.0;
    op.apply_data_term(e.data(), me.data());
    out.push_back(me[k]);
    e[k] = 0.0;
  }
  return out;
}

std::vector<std::size_t> all_indices(std::size_t n) {
  std::vector<std::size_t> ks(n);
  for (std::size_t k = 0; k < n; ++k) ks[k] = k;
  return ks;
}

// Coefficients of every band of every layer: `per_band` positions spread over each band.
std::vector<std::size_t> sample_every_band(const System& sys, int per_band) {
  std::vector<std::size_t> ks;
  std::mt19937 rng(11);
  for (const LayerGrid& l : sys.layers) {
    ks.push_back(l.offset);  // the approximation
    for (int k = 0; k < l.levels; ++k) {
      const int s = 1 << k;
      const int origins[3][2] = {{0, s}, {s, 0}, {s, s}};
      for (const auto& o : origins) {
        std::uniform_int_distribution<int> pos(0, s - 1);
        for (int i = 0; i < std::min(per_band, s * s); ++i)
          ks.push_back(l.offset + static_cast<std::size_t>(o[0] + pos(rng)) * l.n + o[1] +
                       pos(rng));
      }
    }
  }
  std::sort(ks.begin(), ks.end());
  ks.erase(std::unique(ks.begin(), ks.end()), ks.end());
  return ks;
}

// Largest |probed - brute| relative to the largest |brute| entry of the same layer (the
// diagonal spans many decades across scales and piston-like entries are 0 in exact arithmetic,
// so an entry-wise ratio is meaningless for those), plus the worst entry-wise relative error
// over the entries above 1e-6 of their layer's maximum.
struct Comparison {
  double layer_relative = 0;
  double entry_relative = 0;
};

Comparison compare(const System& sys, const std::vector<std::size_t>& ks,
                   const std::vector<double>& probed_full, const std::vector<double>& brute) {
  std::vector<double> layer_max(sys.layers.size(), 0.0);
  auto layer_of = [&](std::size_t k) {
    std::size_t l = 0;
    while (l + 1 < sys.layers.size() && k >= sys.layers[l + 1].offset) ++l;
    return l;
  };
  for (std::size_t i = 0; i < ks.size(); ++i)
    layer_max[layer_of(ks[i])] = std::max(layer_max[layer_of(ks[i])], std::abs(brute[i]));
  Comparison c;
  for (std::size_t i = 0; i < ks.size(); ++i) {
    const double m = layer_max[layer_of(ks[i])];
    if (m == 0) continue;
    const double err = std::abs(probed_full[ks[i]] - brute[i]);
    c.layer_relative = std::max(c.layer_relative, err / m);
    if (std::abs(brute[i]) > 1e-6 * m)
      c.entry_relative = std::max(c.entry_relative, err / std::abs(brute[i]));
  }
  return c;
}

std::vector<double> total_data_diagonal(const System& sys, const JacobiPreconditioner& jac) {
  std::vector<double> total(sys.n_coeffs, 0.0);
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    for (std::size_t k = 0; k < sys.n_coeffs; ++k)
      total[k] += sys.wfs[g].noise.inv_sigma2 * jac.data_diagonal_per_wfs()[g][k];
  return total;
}

// Probed diagonal against brute force on the coefficients `ks`, per WFS and in total.
void expect_exact(Problem<double>& p, const JacobiPreconditioner& jac,
                  const std::vector<std::size_t>& ks, double tol, const char* what) {
  ASSERT_EQ(jac.data_diagonal_per_wfs().size(), p.sys.wfs.size());
  const std::vector<std::vector<double>> per_wfs = brute_force_per_wfs(p.op, ks);
  for (std::size_t g = 0; g < p.sys.wfs.size(); ++g) {
    const Comparison c = compare(p.sys, ks, jac.data_diagonal_per_wfs()[g], per_wfs[g]);
    std::printf("[%s] %s: max error / layer max %.2e, worst entry-wise relative %.2e\n", what,
                p.sys.wfs[g].label.c_str(), c.layer_relative, c.entry_relative);
    EXPECT_LE(c.layer_relative, tol) << what << " WFS " << p.sys.wfs[g].label;
    EXPECT_LE(c.entry_relative, 1e3 * tol) << what << " WFS " << p.sys.wfs[g].label;
  }
  const std::vector<double> brute = brute_force_total(p.op, ks);
  const Comparison c = compare(p.sys, ks, total_data_diagonal(p.sys, jac), brute);
  std::printf("[%s] total (apply_data_term): max error / layer max %.2e, entry-wise %.2e\n", what,
              c.layer_relative, c.entry_relative);
  EXPECT_LE(c.layer_relative, tol) << what << " total";
  EXPECT_LE(c.entry_relative, 1e3 * tol) << what << " total";
}

TEST(JacobiPreconditioner, ProbedDiagonalEqualsBruteForceOnTiny) {
  for (bool tt : {true, false}) {
    Problem<double> p(tiny_config(tt));
    ASSERT_EQ(p.sys.wfs[0].noise.remove_tip_tilt, tt);
    JacobiPreconditioner jac(p.op, p.sys.config.reconstructor.tau);
    expect_exact(p, jac, all_indices(p.sys.n_coeffs), 1e-12, tt ? "tiny, TT removed" : "tiny, no TT removal");
  }
}

// With a model-error variance in C_g (reconstructor.model_error_*) the LGS blocks carry a smaller
// elongation term and every WFS a smaller weight; the probed diagonal stays exact.
TEST(JacobiPreconditioner, ProbedDiagonalIsExactWithAModelError) {
  Config cfg = tiny_config(true);
  cfg.reconstructor.alpha_eta = 0.5;
  cfg.reconstructor.model_error_lgs = 0.03;
  cfg.reconstructor.model_error_ngs = 2e-5;
  Problem<double> p(cfg);
  JacobiPreconditioner jac(p.op, p.sys.config.reconstructor.tau);
  expect_exact(p, jac, all_indices(p.sys.n_coeffs), 1e-12, "tiny, model error");
}

TEST(JacobiPreconditioner, BatchedProbingIsExact) {
  for (bool tt : {true, false}) {
    Problem<double> p(tiny_fine_config(tt));
    JacobiPreconditioner jac(p.op, p.sys.config.reconstructor.tau);
    std::printf("tiny-fine: %zu coefficients probed with %d patterns, set-up %.3f s\n",
                p.sys.n_coeffs, jac.probe_patterns(), jac.setup_seconds());
    // The batching must actually happen here, or this test would not test it.
    EXPECT_LT(jac.probe_patterns() * 4, static_cast<int>(p.sys.n_coeffs))
        << jac.probe_patterns() << " patterns for " << p.sys.n_coeffs << " coefficients";
    // Every coefficient with tip-tilt removal; a sample of every band without (for time).
    expect_exact(p, jac, tt ? all_indices(p.sys.n_coeffs) : sample_every_band(p.sys, 40), 1e-12,
                 tt ? "tiny-fine, TT removed" : "tiny-fine, no TT removal (sample)");
  }
}

TEST(JacobiPreconditioner, FloatOperatorAgreesWithDouble) {
  Problem<double> pd(tiny_fine_config(true));
  Problem<float> pf(tiny_fine_config(true));
  JacobiPreconditioner jd(pd.op, 1e5), jf(pf.op, 1e5);
  double worst = 0, scale = 0;
  for (std::size_t g = 0; g < pd.sys.wfs.size(); ++g)
    for (std::size_t k = 0; k < pd.sys.n_coeffs; ++k) {
      scale = std::max(scale, jd.data_diagonal_per_wfs()[g][k]);
      worst = std::max(worst, std::abs(jd.data_diagonal_per_wfs()[g][k] -
                                       jf.data_diagonal_per_wfs()[g][k]));
    }
  std::printf("float vs double set-up: max difference / max entry %.2e\n", worst / scale);
  EXPECT_LE(worst / scale, 1e-5);
}

TEST(JacobiPreconditioner, UpdateFluxEqualsFreshComputation) {
  Problem<double> p(tiny_config(true));
  JacobiPreconditioner updated(p.op, 1e5);
  const double lgs_before = p.sys.wfs[0].noise.inv_sigma2;
  set_photons(p.sys, 500.0, 80.0);
  ASSERT_NE(p.sys.wfs[0].noise.inv_sigma2, lgs_before);
  updated.update_flux(p.sys, p.op.alpha(), p.prior);
  JacobiPreconditioner fresh(p.op, 1e5);
  double worst = 0;
  for (std::size_t k = 0; k < p.sys.n_coeffs; ++k) {
    const double a = updated.inverse_diagonal()[k], b = fresh.inverse_diagonal()[k];
    worst = std::max(worst, std::abs(a - b) / std::abs(b));
  }
  std::printf("update_flux vs fresh: worst relative difference %.2e\n", worst);
  EXPECT_LE(worst, 1e-13);
}

TEST(JacobiPreconditioner, InverseDiagonalIsPositiveAndMatchesEq12) {
  Problem<double> p(tiny_config(true));
  const double tau = 1e5;
  JacobiPreconditioner jac(p.op, tau);
  ASSERT_EQ(jac.inverse_diagonal().size(), p.sys.n_coeffs);
  const std::vector<double> data = total_data_diagonal(p.sys, jac);
  for (std::size_t k = 0; k < p.sys.n_coeffs; ++k) {
    const double inv = jac.inverse_diagonal()[k];
    ASSERT_TRUE(inv > 0 && std::isfinite(inv)) << "k " << k << ": " << inv;
    const double expected = 1.0 / (data[k] + p.op.alpha() * std::max(p.prior[k], tau));
    EXPECT_NEAR(inv, expected, 1e-14 * expected) << "k " << k;
  }
}

TEST(JacobiPreconditioner, TauZeroIsPlainDiagonalAndLargeTauDominates) {
  Problem<double> p(tiny_config(true));
  // tau = 0: J = diag(M), checked against e_k^T M e_k.
  JacobiPreconditioner plain(p.op, 0.0);
  std::vector<double> e(p.sys.n_coeffs, 0.0), me(p.sys.n_coeffs);
  double worst = 0;
  for (std::size_t k = 0; k < p.sys.n_coeffs; ++k) {
    e[k] = 1.0;
    p.op.apply_M(e.data(), me.data());
    e[k] = 0.0;
    worst = std::max(worst, std::abs(plain.inverse_diagonal()[k] * me[k] - 1.0));
  }
  std::printf("tau = 0: max |J^-1_kk M_kk - 1| = %.2e\n", worst);
  EXPECT_LE(worst, 1e-12);

  // Huge tau: J ~ alpha tau for every coefficient (data and D negligible beside it).
  const double tau = 1e30;
  JacobiPreconditioner huge(p.op, tau);
  for (std::size_t k = 0; k < p.sys.n_coeffs; ++k)
    EXPECT_NEAR(huge.inverse_diagonal()[k] * p.op.alpha() * tau, 1.0, 1e-9) << "k " << k;

  // Intermediate tau: exactly the coefficients with D < tau change, to alpha tau + data.
  const std::vector<double> data = total_data_diagonal(p.sys, plain);
  std::vector<double> sorted = p.prior;
  std::sort(sorted.begin(), sorted.end());
  const double mid = sorted[sorted.size() / 2];
  JacobiPreconditioner half(p.op, mid);
  int raised = 0;
  for (std::size_t k = 0; k < p.sys.n_coeffs; ++k) {
    const double j = 1.0 / half.inverse_diagonal()[k];
    const double expect = data[k] + p.op.alpha() * (p.prior[k] < mid ? mid : p.prior[k]);
    EXPECT_NEAR(j, expect, 1e-13 * expect) << "k " << k;
    raised += p.prior[k] < mid;
  }
  EXPECT_GT(raised, 0);
}

// Iterations of plain PCG (no augmentation) from c = 0 on b = W^-T A^T C^-1 s, s random.
template <class T>
int pcg_iterations(Problem<T>& p, const std::vector<double>& inv_jacobi, double rel_tol) {
  const std::size_t n = p.sys.n_coeffs;
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  std::vector<T> slopes(p.sys.n_slopes);
  for (T& s : slopes) s = static_cast<T>(normal(rng));
  std::vector<T> b(n), c(n, T(0)), inv(inv_jacobi.begin(), inv_jacobi.end());
  p.op.rhs(slopes.data(), b.data());
  auto apply_M = [&](const T* in, T* out) { p.op.apply_M(in, out); };
  AugmentedPcg<T> pcg(n, 1, p.op.kernels());
  const PcgStats stats = pcg.solve_plain(apply_M, inv.data(), c.data(), b.data(),
                                         StopRule::relative_to_entry(10000, rel_tol));
  EXPECT_FALSE(stats.broke_down());
  EXPECT_LE(stats.final_residual, rel_tol * stats.initial_residual) << stats.iterations;
  return stats.iterations;
}

TEST(JacobiPreconditioner, PcgNeedsFewerIterationsThanCg) {
  // On tiny, plain Jacobi (tau = 0) does not pay: its ill-conditioning is mostly tomographic
  // (modes of the two layers that the few directions barely tell apart) and its smallest
  // diagonal entries are the prior's tiny coarse-scale D. The paper's threshold is what helps:
  // tau = 100 (above every D of tiny, <= 1) keeps alpha tau as a floor under the data diagonal.
  // Measured scan (rel_tol 1e-8): CG 1469; tau 0: 1537, 1: 1503, 10: 1344, 100: 1120,
  // 1e5: 1480. The configured 1e5 (the paper's value in the paper's units) makes J ~ alpha tau I,
  // i.e. CG; it is reported, not asserted, until tau is tuned in the simulator.
  Problem<double> p(tiny_config(true));
  const std::vector<double> ones(p.sys.n_coeffs, 1.0);
  const int cg = pcg_iterations(p, ones, 1e-8);
  const int plain = pcg_iterations(p, JacobiPreconditioner(p.op, 0.0).inverse_diagonal(), 1e-8);
  const int floored =
      pcg_iterations(p, JacobiPreconditioner(p.op, 100.0).inverse_diagonal(), 1e-8);
  const double tau = p.sys.config.reconstructor.tau;
  const int configured = pcg_iterations(p, JacobiPreconditioner(p.op, tau).inverse_diagonal(), 1e-8);
  std::printf("tiny, rel_tol 1e-8: CG %d iterations; Jacobi PCG tau 0: %d, tau 100: %d, "
              "tau %g (configured): %d\n", cg, plain, floored, tau, configured);
  EXPECT_LT(floored, 0.9 * cg) << "tau 100: " << floored << " iterations, CG " << cg;

  // Plain Jacobi still cuts the condition number (dense 320 x 320 eigenvalues); what it cannot
  // fix is the clustering CG would need.
  const std::size_t n = p.sys.n_coeffs;
  Eigen::MatrixXd M(n, n);
  std::vector<double> e(n, 0.0), me(n);
  for (std::size_t k = 0; k < n; ++k) {
    e[k] = 1.0;
    p.op.apply_M(e.data(), me.data());
    e[k] = 0.0;
    for (std::size_t i = 0; i < n; ++i) M(i, k) = me[i];
  }
  const JacobiPreconditioner jacobi0(p.op, 0.0);
  Eigen::VectorXd s(n);
  for (std::size_t i = 0; i < n; ++i) s(i) = std::sqrt(jacobi0.inverse_diagonal()[i]);
  const Eigen::MatrixXd scaled = s.asDiagonal() * M * s.asDiagonal();
  const Eigen::VectorXd ev_m = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(M).eigenvalues();
  const Eigen::VectorXd ev_s =
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(scaled).eigenvalues();
  const double cond_m = ev_m(n - 1) / ev_m(0), cond_s = ev_s(n - 1) / ev_s(0);
  std::printf("tiny: cond(M) %.3e, cond(J^-1/2 M J^-1/2) %.3e (tau 0)\n", cond_m, cond_s);
  EXPECT_GT(ev_m(0), 0.0);
  EXPECT_LT(cond_s, 0.25 * cond_m);
}

TEST(JacobiPreconditioner, PcgNeedsFewerIterationsThanCgOnEltHalf) {
  // Wavelet scales span more decades here, which is what a diagonal preconditioner fixes.
  Problem<double> p(load_config("elt-half"));
  const std::vector<double> ones(p.sys.n_coeffs, 1.0);
  // Measured scan (rel_tol 1e-3): CG 800; tau 0: 414, 1: 355, 10: 365, 100: 511, 1e5: 799.
  const int cg = pcg_iterations(p, ones, 1e-3);
  const int jacobi = pcg_iterations(p, JacobiPreconditioner(p.op, 0.0).inverse_diagonal(), 1e-3);
  std::printf("elt-half, rel_tol 1e-3: CG %d iterations, Jacobi PCG (tau 0) %d\n", cg, jacobi);
  EXPECT_LT(jacobi, 0.75 * cg) << "Jacobi " << jacobi << " iterations, CG " << cg;
}

TEST(JacobiPreconditioner, EltHalfSampledExactAndTimed) {
  Problem<double> p(load_config("elt-half"));
  JacobiPreconditioner jac(p.op, p.sys.config.reconstructor.tau);
  std::printf("elt-half (double): %zu coefficients, %d probe patterns, set-up %.3f s\n",
              p.sys.n_coeffs, jac.probe_patterns(), jac.setup_seconds());
  expect_exact(p, jac, sample_every_band(p.sys, 12), 1e-12, "elt-half sample");
  Problem<float> pf(load_config("elt-half"));
  JacobiPreconditioner jf(pf.op, pf.sys.config.reconstructor.tau);
  std::printf("elt-half (float):  set-up %.3f s\n", jf.setup_seconds());
}

TEST(JacobiPreconditioner, MaorySetupTime) {
  Problem<float> pf(load_config("maory"));
  JacobiPreconditioner jf(pf.op, pf.sys.config.reconstructor.tau);
  std::printf("MAORY (float operator): %zu coefficients, %zu WFSs, %d probe patterns, set-up %.3f s\n",
              pf.sys.n_coeffs, pf.sys.wfs.size(), jf.probe_patterns(), jf.setup_seconds());
  Problem<double> pd(load_config("maory"));
  JacobiPreconditioner jd(pd.op, pd.sys.config.reconstructor.tau);
  std::printf("MAORY (double operator): set-up %.3f s\n", jd.setup_seconds());
  for (double v : jf.inverse_diagonal()) ASSERT_TRUE(v > 0 && std::isfinite(v));
  // The float set-up agrees with the double one (float32 rounding only).
  double worst = 0;
  for (std::size_t k = 0; k < pd.sys.n_coeffs; ++k)
    worst = std::max(worst, std::abs(jf.inverse_diagonal()[k] / jd.inverse_diagonal()[k] - 1.0));
  std::printf("MAORY float vs double J^-1: worst relative difference %.2e\n", worst);
  EXPECT_LE(worst, 1e-3);
  // A few seconds in Release on this machine (generous bound for a shared 2-core box).
  EXPECT_LT(jf.setup_seconds(), 30.0);
}

}  // namespace
}  // namespace fewha
