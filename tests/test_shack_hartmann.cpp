// Shack-Hartmann Gamma, Gamma^T and the NGS binning B (docs/mathematics.md, Shack-Hartmann Gamma):
// exact slopes of tilts and of x*y, the active-subaperture ordering, adjoint identities, and float
// against double.
#include "kernels/shack_hartmann.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace {

using fewha::kernels::NgsBinningPlan;
using fewha::kernels::ShackHartmannPlan;
using fewha::kernels::ngs_bin;
using fewha::kernels::ngs_bin_adjoint;
using fewha::kernels::shack_hartmann;
using fewha::kernels::shack_hartmann_adjoint;

constexpr double kD = 0.5;  // subaperture size, m

double corner(int p, int n_sub) { return (p - 0.5 * n_sub) * kD; }  // core/system.hpp

ShackHartmannPlan full_plan(int n_sub) {
  ShackHartmannPlan plan;
  plan.n_sub = n_sub;
  for (int s = 0; s < n_sub * n_sub; ++s) plan.active.push_back(s);
  return plan;
}

// Stand-in annular mask: active when the subaperture centre radius is in [0.3 R, R].
ShackHartmannPlan annular_plan(int n_sub) {
  ShackHartmannPlan plan;
  plan.n_sub = n_sub;
  const double R = 0.5 * n_sub * kD;
  for (int i = 0; i < n_sub; ++i)
    for (int j = 0; j < n_sub; ++j) {
      const double xc = corner(j, n_sub) + 0.5 * kD, yc = corner(i, n_sub) + 0.5 * kD;
      const double r = std::hypot(xc, yc);
      if (r >= 0.3 * R && r <= R) plan.active.push_back(i * n_sub + j);
    }
  return plan;
}

template <class F>
std::vector<double> sample_phase(int n_sub, F f) {
  const int n = n_sub + 1;
  std::vector<double> phase(n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) phase[i * n + j] = f(corner(j, n_sub), corner(i, n_sub));
  return phase;
}

std::vector<double> random_vector(std::size_t n, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = u(rng);
  return v;
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

double abs_dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += std::abs(a[i] * b[i]);
  return s;
}

// ---- Gamma on known wavefronts ----

TEST(ShackHartmann, TiltGivesConstantSlopes) {
  const int n_sub = 10;
  const ShackHartmannPlan plan = annular_plan(n_sub);
  const double a = 0.37, b = -1.21, c = 2.5;
  const std::vector<double> phase =
      sample_phase(n_sub, [&](double x, double y) { return c + a * x + b * y; });
  std::vector<double> slopes(2 * plan.n_active());
  shack_hartmann(plan, phase.data(), slopes.data());
  for (int m = 0; m < plan.n_active(); ++m) {
    EXPECT_NEAR(slopes[m], a * kD, 1e-14) << "s^x of active " << m;
    EXPECT_NEAR(slopes[plan.n_active() + m], b * kD, 1e-14) << "s^y of active " << m;
  }
}

TEST(ShackHartmann, SaddleGivesCentreCoordinates) {
  // phi = x y: s^x = d * (y_i + y_{i+1}) / 2 = d * y_centre, s^y = d * x_centre.
  const int n_sub = 6;
  const ShackHartmannPlan plan = full_plan(n_sub);
  const std::vector<double> phase = sample_phase(n_sub, [](double x, double y) { return x * y; });
  std::vector<double> slopes(2 * plan.n_active());
  shack_hartmann(plan, phase.data(), slopes.data());
  for (int i = 0; i < n_sub; ++i)
    for (int j = 0; j < n_sub; ++j) {
      const int m = i * n_sub + j;
      const double xc = corner(j, n_sub) + 0.5 * kD, yc = corner(i, n_sub) + 0.5 * kD;
      EXPECT_NEAR(slopes[m], kD * yc, 1e-14) << "s^x of subaperture (" << i << ", " << j << ")";
      EXPECT_NEAR(slopes[plan.n_active() + m], kD * xc, 1e-14)
          << "s^y of subaperture (" << i << ", " << j << ")";
    }
}

TEST(ShackHartmann, MaskKeepsActiveInRowMajorOrder) {
  const int n_sub = 5;
  std::mt19937 rng(1);
  const std::vector<double> phase = random_vector((n_sub + 1) * (n_sub + 1), rng);
  ShackHartmannPlan plan;
  plan.n_sub = n_sub;
  plan.active = {1, 3, 7, 12, 13, 19, 24};
  std::vector<double> slopes(2 * plan.n_active());
  shack_hartmann(plan, phase.data(), slopes.data());

  const ShackHartmannPlan all = full_plan(n_sub);
  std::vector<double> all_slopes(2 * all.n_active());
  shack_hartmann(all, phase.data(), all_slopes.data());
  const int n = n_sub + 1;
  for (int m = 0; m < plan.n_active(); ++m) {
    const int s = plan.active[m], i = s / n_sub, j = s % n_sub;
    const double p00 = phase[i * n + j], p01 = phase[i * n + j + 1];
    const double p10 = phase[(i + 1) * n + j], p11 = phase[(i + 1) * n + j + 1];
    EXPECT_NEAR(slopes[m], 0.5 * ((p01 - p00) + (p11 - p10)), 1e-15) << "s^x, subap " << s;
    EXPECT_NEAR(slopes[plan.n_active() + m], 0.5 * ((p10 - p00) + (p11 - p01)), 1e-15)
        << "s^y, subap " << s;
    EXPECT_EQ(slopes[m], all_slopes[s]) << "s^x, subap " << s;
    EXPECT_EQ(slopes[plan.n_active() + m], all_slopes[all.n_active() + s]) << "s^y, subap " << s;
  }
}

TEST(ShackHartmann, AdjointIdentityAnnularMask) {
  std::mt19937 rng(2);
  for (int n_sub : {8, 20, 33}) {
    const ShackHartmannPlan plan = annular_plan(n_sub);
    ASSERT_LT(plan.n_active(), n_sub * n_sub) << "the mask must exclude subapertures";
    const std::size_t n_phase = (n_sub + 1) * (n_sub + 1), n_slopes = 2 * plan.n_active();
    for (int trial = 0; trial < 3; ++trial) {
      const std::vector<double> phi = random_vector(n_phase, rng);
      const std::vector<double> s = random_vector(n_slopes, rng);
      std::vector<double> g_phi(n_slopes);
      std::vector<double> gt_s(n_phase, 123.0);  // the adjoint overwrites
      shack_hartmann(plan, phi.data(), g_phi.data());
      shack_hartmann_adjoint(plan, s.data(), gt_s.data());
      const double lhs = dot(g_phi, s), rhs = dot(phi, gt_s);
      const double rel = std::abs(lhs - rhs) / std::max(abs_dot(g_phi, s), abs_dot(phi, gt_s));
      EXPECT_LT(rel, 1e-13) << "n_sub " << n_sub << ": <G phi, s> = " << lhs
                            << ", <phi, G^T s> = " << rhs << ", rel " << rel;
    }
  }
}

TEST(ShackHartmann, AdjointTouchesOnlyActiveCorners) {
  ShackHartmannPlan plan;
  plan.n_sub = 4;
  plan.active = {5};  // (1, 1): corners (1,1), (1,2), (2,1), (2,2)
  const std::vector<double> s = {2.0, 4.0};
  std::vector<double> phase(25, -7.0);
  shack_hartmann_adjoint(plan, s.data(), phase.data());
  for (int p = 0; p < 25; ++p) {
    double expected = 0;
    if (p == 6) expected = 0.5 * (-2.0 - 4.0);
    if (p == 7) expected = 0.5 * (2.0 - 4.0);
    if (p == 11) expected = 0.5 * (-2.0 + 4.0);
    if (p == 12) expected = 0.5 * (2.0 + 4.0);
    EXPECT_DOUBLE_EQ(phase[p], expected) << "corner " << p;
  }
}

// ---- NGS binning ----

// The 2 x 2 NGS sensor over an n_sub annular fine sensor: members are fine active indices whose
// subaperture lies inside the big one.
NgsBinningPlan ngs_plan(const ShackHartmannPlan& fine, int n_big) {
  const int ratio = fine.n_sub / n_big;
  std::vector<std::vector<int>> members(n_big * n_big);
  for (int m = 0; m < fine.n_active(); ++m) {
    const int i = fine.active[m] / fine.n_sub, j = fine.active[m] % fine.n_sub;
    members[(i / ratio) * n_big + j / ratio].push_back(m);
  }
  NgsBinningPlan plan;
  plan.n_fine_active = fine.n_active();
  for (auto& list : members)
    if (!list.empty()) plan.members.push_back(list);
  return plan;
}

TEST(NgsBinning, MeanOfMembers) {
  NgsBinningPlan plan;
  plan.n_fine_active = 6;
  plan.members = {{0, 2}, {1, 3, 4}, {5}};
  const std::vector<double> fine = {1, 2, 3, 4, 5, 6, 10, 20, 30, 40, 50, 60};
  std::vector<double> coarse(6);
  ngs_bin(plan, fine.data(), coarse.data());
  const double expected[] = {2, 11.0 / 3, 6, 20, 110.0 / 3, 60};
  for (int b = 0; b < 6; ++b) EXPECT_NEAR(coarse[b], expected[b], 1e-14) << "coarse " << b;

  std::vector<double> back(12, 99.0);
  ngs_bin_adjoint(plan, coarse.data(), back.data());
  const double expected_back[] = {1, 11.0 / 9, 1, 11.0 / 9, 11.0 / 9, 6,
                                  10, 110.0 / 9, 10, 110.0 / 9, 110.0 / 9, 60};
  for (int m = 0; m < 12; ++m) EXPECT_NEAR(back[m], expected_back[m], 1e-14) << "fine " << m;
}

TEST(NgsBinning, AdjointIdentity) {
  std::mt19937 rng(4);
  const ShackHartmannPlan fine = annular_plan(16);
  const NgsBinningPlan plan = ngs_plan(fine, 2);
  ASSERT_EQ(plan.n_big_active(), 4);
  for (int trial = 0; trial < 5; ++trial) {
    const std::vector<double> f = random_vector(2 * plan.n_fine_active, rng);
    const std::vector<double> c = random_vector(2 * plan.n_big_active(), rng);
    std::vector<double> bf(c.size()), btc(f.size());
    ngs_bin(plan, f.data(), bf.data());
    ngs_bin_adjoint(plan, c.data(), btc.data());
    const double lhs = dot(bf, c), rhs = dot(f, btc);
    const double rel = std::abs(lhs - rhs) / std::max(abs_dot(bf, c), abs_dot(f, btc));
    EXPECT_LT(rel, 1e-13) << "<B f, c> = " << lhs << ", <f, B^T c> = " << rhs << ", rel " << rel;
  }
}

TEST(NgsBinning, TiltSeenByNgsEqualsFineSlope) {
  const int n_sub = 16;
  const ShackHartmannPlan fine = annular_plan(n_sub);
  const NgsBinningPlan plan = ngs_plan(fine, 2);
  const double a = -0.8, b = 0.45;
  const std::vector<double> phase =
      sample_phase(n_sub, [&](double x, double y) { return a * x + b * y; });
  std::vector<double> fine_slopes(2 * fine.n_active()), coarse(2 * plan.n_big_active());
  shack_hartmann(fine, phase.data(), fine_slopes.data());
  ngs_bin(plan, fine_slopes.data(), coarse.data());
  for (int k = 0; k < plan.n_big_active(); ++k) {
    EXPECT_NEAR(coarse[k], a * kD, 1e-14) << "NGS s^x " << k;
    EXPECT_NEAR(coarse[plan.n_big_active() + k], b * kD, 1e-14) << "NGS s^y " << k;
  }
}

// ---- float against double ----

template <class T>
std::vector<T> cast(const std::vector<double>& v) {
  return std::vector<T>(v.begin(), v.end());
}

template <class A, class B>
double relative_error(const std::vector<A>& ref, const std::vector<B>& v) {
  double err = 0, norm = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    err += std::pow(double(ref[i]) - double(v[i]), 2);
    norm += double(ref[i]) * double(ref[i]);
  }
  return std::sqrt(err / norm);
}

TEST(ShackHartmann, FloatMatchesDouble) {
  std::mt19937 rng(6);
  const ShackHartmannPlan plan = annular_plan(24);
  const NgsBinningPlan bin = ngs_plan(plan, 2);
  const std::size_t n_phase = 25 * 25, n_slopes = 2 * plan.n_active(), n_coarse = 8;
  const std::vector<double> phi = random_vector(n_phase, rng);
  const std::vector<double> s = random_vector(n_slopes, rng);
  const std::vector<double> c = random_vector(n_coarse, rng);

  std::vector<double> gd(n_slopes), gtd(n_phase), bd(n_coarse), btd(n_slopes);
  std::vector<float> gf(n_slopes), gtf(n_phase), bf(n_coarse), btf(n_slopes);
  const std::vector<float> phif = cast<float>(phi), sf = cast<float>(s), cf = cast<float>(c);
  shack_hartmann(plan, phi.data(), gd.data());
  shack_hartmann(plan, phif.data(), gf.data());
  shack_hartmann_adjoint(plan, s.data(), gtd.data());
  shack_hartmann_adjoint(plan, sf.data(), gtf.data());
  ngs_bin(bin, s.data(), bd.data());
  ngs_bin(bin, sf.data(), bf.data());
  ngs_bin_adjoint(bin, c.data(), btd.data());
  ngs_bin_adjoint(bin, cf.data(), btf.data());
  EXPECT_LT(relative_error(gd, gf), 1e-6) << "Gamma: " << relative_error(gd, gf);
  EXPECT_LT(relative_error(gtd, gtf), 1e-6) << "Gamma^T: " << relative_error(gtd, gtf);
  EXPECT_LT(relative_error(bd, bf), 1e-6) << "B: " << relative_error(bd, bf);
  EXPECT_LT(relative_error(btd, btf), 1e-6) << "B^T: " << relative_error(btd, btf);
}

}  // namespace
