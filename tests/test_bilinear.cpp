// Bilinear plans and the kernel P / P^T (docs/mathematics.md, Geometric propagation P): hand cases
// for the 1-D plans, exact reproduction of (bi)linear functions on NGS- and LGS-like geometries,
// the adjoint identity and the accumulate semantics.
#include "kernels/bilinear.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using fewha::kernels::BilinearPlan;
using fewha::kernels::Interp1D;
using fewha::kernels::bilinear_adjoint_add;
using fewha::kernels::bilinear_apply_add;
using fewha::kernels::make_interp_1d;

constexpr double kArcsec = 3.141592653589793238462643 / (180.0 * 3600.0);

// ---- make_interp_1d hand cases ----

TEST(MakeInterp1D, NodeHitsAndMidpoints) {
  // Output 0, 0.5, ..., 2 on input nodes 0, 1, 2.
  const Interp1D p = make_interp_1d(5, 0.0, 0.5, 3, 0.0, 1.0, true);
  ASSERT_EQ(p.size(), 5);
  const int k[] = {0, 0, 1, 1, 1};
  const double w1[] = {0.0, 0.5, 0.0, 0.5, 1.0};  // the last sample is the right edge, k = in_n-2
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(p.k[i], k[i]) << "sample " << i;
    EXPECT_DOUBLE_EQ(p.w1[i], w1[i]) << "sample " << i;
    EXPECT_DOUBLE_EQ(p.w0[i], 1.0 - w1[i]) << "sample " << i;
  }
}

TEST(MakeInterp1D, ShiftedAndScaledGrids) {
  // Input nodes at -1, -0.5, 0, 0.5; outputs at -0.875 + 0.4 i.
  const Interp1D p = make_interp_1d(4, -0.875, 0.4, 4, -1.0, 0.5, true);
  for (int i = 0; i < 4; ++i) {
    const double u = (-0.875 + 0.4 * i + 1.0) / 0.5;
    const int k = std::min(static_cast<int>(std::floor(u)), 2);
    EXPECT_EQ(p.k[i], k) << "sample " << i;
    EXPECT_NEAR(p.w1[i], u - k, 1e-15) << "sample " << i;
    EXPECT_NEAR(p.w0[i] + p.w1[i], 1.0, 1e-15) << "sample " << i;
  }
}

TEST(MakeInterp1D, EdgeFuzzCountsAsInside) {
  // 1e-12 grid units beyond either edge is rounding, not outside.
  const Interp1D left = make_interp_1d(1, -1e-12, 1.0, 3, 0.0, 1.0, true);
  EXPECT_EQ(left.k[0], 0);
  EXPECT_DOUBLE_EQ(left.w0[0], 1.0);
  EXPECT_DOUBLE_EQ(left.w1[0], 0.0);
  const Interp1D right = make_interp_1d(1, 2.0 + 1e-12, 1.0, 3, 0.0, 1.0, true);
  EXPECT_EQ(right.k[0], 1);
  EXPECT_DOUBLE_EQ(right.w0[0], 0.0);
  EXPECT_DOUBLE_EQ(right.w1[0], 1.0);
  // A grid whose end is not exactly representable: 0.1 * 30 vs 3.0.
  const Interp1D tenth = make_interp_1d(31, 0.0, 0.1, 4, 0.0, 1.0, true);
  EXPECT_EQ(tenth.k[30], 2);
  EXPECT_NEAR(tenth.w1[30], 1.0, 1e-12);
}

TEST(MakeInterp1D, OutsideThrowsWithCoordinateAndRange) {
  try {
    make_interp_1d(6, 0.0, 0.5, 3, 0.0, 1.0, true);  // last sample at 2.5 on [0, 2]
    FAIL() << "expected std::out_of_range for coordinate 2.5 on [0, 2]";
  } catch (const std::out_of_range& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("2.5"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[0, 2]"), std::string::npos) << msg;
  }
  EXPECT_THROW(make_interp_1d(1, -1e-6, 1.0, 3, 0.0, 1.0, true), std::out_of_range);
  EXPECT_THROW(make_interp_1d(3, 0.0, 1.0, 1, 0.0, 1.0, false), std::invalid_argument);
}

TEST(MakeInterp1D, OutsideWithoutMustFitIsZero) {
  // Outputs -1, -0.5, ..., 3 on nodes 0, 1, 2: beyond the outer nodes (also within the half
  // cell next to them) the value is 0, not an extrapolation.
  const Interp1D p = make_interp_1d(9, -1.0, 0.5, 3, 0.0, 1.0, false);
  for (int i = 0; i < 9; ++i) {
    const double x = -1.0 + 0.5 * i;
    EXPECT_GE(p.k[i], 0) << "x = " << x;
    EXPECT_LT(p.k[i] + 1, 3) << "x = " << x;
    if (x < 0 || x > 2) {
      EXPECT_EQ(p.w0[i], 0.0) << "x = " << x;
      EXPECT_EQ(p.w1[i], 0.0) << "x = " << x;
    } else {
      EXPECT_NEAR(p.w0[i] + p.w1[i], 1.0, 1e-15) << "x = " << x;
      EXPECT_NEAR(p.k[i] + p.w1[i], x, 1e-15) << "x = " << x;
    }
  }
}

// ---- geometry of core/system.hpp ----

struct Geometry {
  int n_sub;
  double d;        // subaperture size; pupil corner p at (p - n_sub/2) d
  int layer_n;
  double delta;    // layer node k at (k - n/2) delta
  double h;        // layer altitude
  double H;        // guide star height (infinity for an NGS)
  double theta_x, theta_y;
  double scale() const { return std::isinf(H) ? 1.0 : 1.0 - h / H; }
  double shift_x() const { return h * theta_x; }
  double shift_y() const { return h * theta_y; }
  double pupil(int p) const { return (p - 0.5 * n_sub) * d; }
  double node(int k) const { return (k - 0.5 * layer_n) * delta; }
};

Interp1D axis_plan(const Geometry& g, double shift, bool must_fit) {
  const double s = g.scale();
  return make_interp_1d(g.n_sub + 1, s * g.pupil(0) + shift, s * g.d, g.layer_n, g.node(0),
                        g.delta, must_fit);
}

BilinearPlan layer_to_pupil(const Geometry& g, bool must_fit = true) {
  BilinearPlan plan;
  plan.in_n = g.layer_n;
  plan.out_n = g.n_sub + 1;
  plan.x = axis_plan(g, g.shift_x(), must_fit);
  plan.y = axis_plan(g, g.shift_y(), must_fit);
  return plan;
}

const double kInf = std::numeric_limits<double>::infinity();

std::vector<Geometry> test_geometries() {
  return {
      {8, 0.5, 16, 0.5, 4000.0, kInf, 60 * kArcsec, -40 * kArcsec},      // NGS, 0.5 m layer
      {8, 0.5, 16, 0.5, 4000.0, 90000.0, 50 * kArcsec, 30 * kArcsec},    // LGS, 0.5 m layer
      {8, 0.5, 8, 1.0, 4000.0, kInf, -45 * kArcsec, 20 * kArcsec},       // NGS, 1.0 m layer
      {8, 0.5, 8, 1.0, 4000.0, 90000.0, 30 * kArcsec, -30 * kArcsec},    // LGS, 1.0 m layer
      {8, 0.5, 16, 0.5, 0.0, 90000.0, 30 * kArcsec, -30 * kArcsec},      // ground layer
  };
}

// Samples f on the layer nodes, propagates to the pupil and compares with f at the mapped
// coordinates (1 - h/H) x + h theta.
template <class F>
double max_reproduction_error(const Geometry& g, F f) {
  const BilinearPlan plan = layer_to_pupil(g);
  std::vector<double> layer(g.layer_n * g.layer_n);
  for (int r = 0; r < g.layer_n; ++r)
    for (int c = 0; c < g.layer_n; ++c) layer[r * g.layer_n + c] = f(g.node(c), g.node(r));
  std::vector<double> pupil(plan.out_n * plan.out_n, 0.0);
  bilinear_apply_add(plan, layer.data(), pupil.data());
  double err = 0;
  for (int i = 0; i < plan.out_n; ++i)
    for (int j = 0; j < plan.out_n; ++j) {
      const double x = g.scale() * g.pupil(j) + g.shift_x();
      const double y = g.scale() * g.pupil(i) + g.shift_y();
      err = std::max(err, std::abs(pupil[i * plan.out_n + j] - f(x, y)));
    }
  return err;
}

TEST(Bilinear, ReproducesLinearFunctions) {
  for (const Geometry& g : test_geometries()) {
    const double err =
        max_reproduction_error(g, [](double x, double y) { return 0.7 - 1.3 * x + 2.1 * y; });
    EXPECT_LT(err, 1e-12) << "linear function, layer n " << g.layer_n << " at h " << g.h
                          << ", H " << g.H << ": max error " << err;
  }
}

TEST(Bilinear, ReproducesBilinearFunction) {
  for (const Geometry& g : test_geometries()) {
    const double err = max_reproduction_error(g, [](double x, double y) { return x * y; });
    EXPECT_LT(err, 1e-12) << "x*y, layer n " << g.layer_n << " at h " << g.h << ", H " << g.H
                          << ": max error " << err;
  }
}

TEST(Bilinear, FootprintOutsideLayerThrowsWhenMustFit) {
  Geometry g{8, 0.5, 8, 1.0, 10000.0, kInf, 60 * kArcsec, 0.0};  // shift 2.9 m: leaves [-4, 3]
  EXPECT_THROW(layer_to_pupil(g), std::out_of_range);
}

// ---- against the header formula, adjoint, accumulation ----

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

// Relative 2-norm error of a float result against the double reference.
double relative_error(const std::vector<double>& ref, const std::vector<float>& v) {
  double err = 0, norm = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    err += (ref[i] - v[i]) * (ref[i] - v[i]);
    norm += ref[i] * ref[i];
  }
  return std::sqrt(err / norm);
}

// Plans with samples outside the input grid (zero weights), as for a DM seen off axis.
std::vector<BilinearPlan> random_plans() {
  std::vector<BilinearPlan> plans;
  for (const Geometry& g : test_geometries()) plans.push_back(layer_to_pupil(g));
  BilinearPlan dm;  // 12 x 12 pupil samples over a 7 x 7 actuator grid, partly outside
  dm.in_n = 7;
  dm.out_n = 12;
  dm.x = make_interp_1d(12, -3.3, 0.55, 7, -2.5, 0.8, false);
  dm.y = make_interp_1d(12, -2.1, 0.5, 7, -2.5, 0.8, false);
  plans.push_back(dm);
  return plans;
}

int count_zero_weights(const Interp1D& p) {
  int n = 0;
  for (int i = 0; i < p.size(); ++i) n += (p.w0[i] == 0 && p.w1[i] == 0);
  return n;
}

TEST(Bilinear, MatchesHeaderFormula) {
  std::mt19937 rng(11);
  for (const BilinearPlan& plan : random_plans()) {
    const std::vector<double> in = random_vector(plan.in_n * plan.in_n, rng);
    std::vector<double> out(plan.out_n * plan.out_n, 0.0);
    bilinear_apply_add(plan, in.data(), out.data());
    double err = 0;
    for (int i = 0; i < plan.out_n; ++i)
      for (int j = 0; j < plan.out_n; ++j) {
        const double wy[2] = {plan.y.w0[i], plan.y.w1[i]};
        const double wx[2] = {plan.x.w0[j], plan.x.w1[j]};
        double ref = 0;
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b)
            ref += wy[a] * wx[b] * in[(plan.y.k[i] + a) * plan.in_n + plan.x.k[j] + b];
        err = std::max(err, std::abs(out[i * plan.out_n + j] - ref));
      }
    EXPECT_LT(err, 1e-14) << "in_n " << plan.in_n << " out_n " << plan.out_n << ": " << err;
  }
}

TEST(Bilinear, AdjointIdentity) {
  std::mt19937 rng(7);
  const std::vector<BilinearPlan> plans = random_plans();
  const BilinearPlan& dm = plans.back();
  ASSERT_GT(count_zero_weights(dm.x), 0) << "the DM plan must have samples outside";
  ASSERT_GT(count_zero_weights(dm.y), 0) << "the DM plan must have samples outside";
  for (const BilinearPlan& plan : plans) {
    const std::size_t n_in = plan.in_n * plan.in_n, n_out = plan.out_n * plan.out_n;
    for (int trial = 0; trial < 5; ++trial) {
      const std::vector<double> x = random_vector(n_in, rng);
      const std::vector<double> y = random_vector(n_out, rng);
      std::vector<double> px(n_out, 0.0), pty(n_in, 0.0);
      bilinear_apply_add(plan, x.data(), px.data());
      bilinear_adjoint_add(plan, y.data(), pty.data());
      const double lhs = dot(px, y), rhs = dot(x, pty);
      const double rel = std::abs(lhs - rhs) / std::max(abs_dot(px, y), abs_dot(x, pty));
      EXPECT_LT(rel, 1e-13) << "<Px,y> = " << lhs << ", <x,P^T y> = " << rhs << ", rel " << rel;
    }
  }
}

TEST(Bilinear, ApplyAndAdjointAccumulate) {
  std::mt19937 rng(3);
  const BilinearPlan plan = random_plans().back();
  const std::size_t n_in = plan.in_n * plan.in_n, n_out = plan.out_n * plan.out_n;
  const std::vector<double> x = random_vector(n_in, rng);
  const std::vector<double> y = random_vector(n_out, rng);
  const std::vector<double> out0 = random_vector(n_out, rng);
  const std::vector<double> in0 = random_vector(n_in, rng);

  std::vector<double> px(n_out, 0.0), acc = out0;
  bilinear_apply_add(plan, x.data(), px.data());
  bilinear_apply_add(plan, x.data(), acc.data());
  for (std::size_t i = 0; i < n_out; ++i)
    EXPECT_NEAR(acc[i], out0[i] + px[i], 1e-15) << "apply, sample " << i;

  std::vector<double> pty(n_in, 0.0), acc_in = in0;
  bilinear_adjoint_add(plan, y.data(), pty.data());
  bilinear_adjoint_add(plan, y.data(), acc_in.data());
  for (std::size_t i = 0; i < n_in; ++i)
    EXPECT_NEAR(acc_in[i], in0[i] + pty[i], 1e-15) << "adjoint, node " << i;
}

TEST(Bilinear, FloatMatchesDouble) {
  std::mt19937 rng(5);
  for (const BilinearPlan& plan : random_plans()) {
    const std::size_t n_in = plan.in_n * plan.in_n, n_out = plan.out_n * plan.out_n;
    const std::vector<double> x = random_vector(n_in, rng);
    const std::vector<double> y = random_vector(n_out, rng);
    std::vector<float> xf(x.begin(), x.end()), yf(y.begin(), y.end());
    std::vector<double> px(n_out, 0.0), pty(n_in, 0.0);
    std::vector<float> pxf(n_out, 0.0f), ptyf(n_in, 0.0f);
    bilinear_apply_add(plan, x.data(), px.data());
    bilinear_apply_add(plan, xf.data(), pxf.data());
    bilinear_adjoint_add(plan, y.data(), pty.data());
    bilinear_adjoint_add(plan, yf.data(), ptyf.data());
    EXPECT_LT(relative_error(px, pxf), 1e-6) << "apply: " << relative_error(px, pxf);
    EXPECT_LT(relative_error(pty, ptyf), 1e-6) << "adjoint: " << relative_error(pty, ptyf);
  }
}

}  // namespace
