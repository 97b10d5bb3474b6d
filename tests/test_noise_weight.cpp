// Tests of the noise weighting C_g^-1 (kernels/noise_weight.hpp, docs/mathematics.md, Noise C_eta).
#include "kernels/noise_weight.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

using fewha::kernels::NoiseWeightPlan;
using fewha::kernels::noise_weight;

namespace {

struct Beta {
  double x, y;
};

// Sherman-Morrison inverse of I + k beta beta^T (the form the system builder stores).
void elongation_inverse(const Beta& b, double k, double& wxx, double& wxy, double& wyy) {
  const double q = k / (1.0 + k * (b.x * b.x + b.y * b.y));
  wxx = 1.0 - q * b.x * b.x;
  wxy = -q * b.x * b.y;
  wyy = 1.0 - q * b.y * b.y;
}

// An LGS-like plan: elongation vectors of up to ~12 arcsec against a 1.1 arcsec spot.
NoiseWeightPlan random_lgs_plan(int n, bool tip_tilt, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-6e-5, 6e-5);
  const double f = 5.333e-6, k = 0.04 / (f * f);
  NoiseWeightPlan p;
  p.n_active = n;
  p.inv_sigma2 = 49.4;
  p.remove_tip_tilt = tip_tilt;
  p.wxx.resize(n);
  p.wxy.resize(n);
  p.wyy.resize(n);
  for (int i = 0; i < n; ++i) elongation_inverse({u(rng), u(rng)}, k, p.wxx[i], p.wxy[i], p.wyy[i]);
  return p;
}

// C^-1 assembled from its definition: inv_sigma2 (I - T) W (I - T).
Eigen::MatrixXd dense_weight(const NoiseWeightPlan& p) {
  const int n = p.n_active;
  Eigen::MatrixXd w = Eigen::MatrixXd::Identity(2 * n, 2 * n);
  if (!p.wxx.empty())
    for (int i = 0; i < n; ++i) {
      w(i, i) = p.wxx[i];
      w(i, n + i) = w(n + i, i) = p.wxy[i];
      w(n + i, n + i) = p.wyy[i];
    }
  Eigen::MatrixXd proj = Eigen::MatrixXd::Identity(2 * n, 2 * n);
  if (p.remove_tip_tilt) {
    proj.topLeftCorner(n, n).array() -= 1.0 / n;
    proj.bottomRightCorner(n, n).array() -= 1.0 / n;
  }
  return p.inv_sigma2 * proj * w * proj;
}

std::vector<double> weighted(const NoiseWeightPlan& p, const std::vector<double>& x) {
  std::vector<double> y(x.size());
  noise_weight(p, x.data(), y.data());
  return y;
}

std::vector<double> random_vector(int size, std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> v(size);
  for (auto& e : v) e = g(rng);
  return v;
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double e : v) m = std::max(m, std::abs(e));
  return m;
}

}  // namespace

TEST(NoiseWeight, ShermanMorrisonInvertsTheElongatedCovariance) {
  // k up to 5e9 and |beta| up to 1.4e-4 rad: k |beta|^2 up to ~100 (MAORY reaches ~4).
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1e-4, 1e-4), uk(1e8, 5e9);
  double worst = 0;
  for (int t = 0; t < 1000; ++t) {
    const Beta b{u(rng), u(rng)};
    const double k = uk(rng);
    double wxx, wxy, wyy;
    elongation_inverse(b, k, wxx, wxy, wyy);
    const double cxx = 1 + k * b.x * b.x, cxy = k * b.x * b.y, cyy = 1 + k * b.y * b.y;
    worst = std::max({worst, std::abs(wxx * cxx + wxy * cxy - 1), std::abs(wxx * cxy + wxy * cyy),
                      std::abs(wxy * cxx + wyy * cxy), std::abs(wxy * cxy + wyy * cyy - 1)});
  }
  std::printf("Sherman-Morrison: max |W C - I| = %.3g over 1000 random beta, k\n", worst);
  EXPECT_LT(worst, 1e-13) << "max |W C - I| = " << worst;
}

TEST(NoiseWeight, MatchesTheDenseDefinition) {
  std::mt19937 rng(11);
  for (bool tt : {false, true}) {
    const NoiseWeightPlan p = random_lgs_plan(37, tt, rng);
    const Eigen::MatrixXd c = dense_weight(p);
    const std::vector<double> x = random_vector(2 * p.n_active, rng);
    const std::vector<double> y = weighted(p, x);
    const Eigen::VectorXd ref = c * Eigen::Map<const Eigen::VectorXd>(x.data(), x.size());
    double err = 0;
    for (int i = 0; i < 2 * p.n_active; ++i) err = std::max(err, std::abs(y[i] - ref[i]));
    EXPECT_LT(err, 1e-12 * ref.cwiseAbs().maxCoeff()) << "tip-tilt " << tt << ": max error " << err;
  }
}

TEST(NoiseWeight, SymmetricAndPositiveSemidefinite) {
  std::mt19937 rng(13);
  for (bool tt : {false, true}) {
    const NoiseWeightPlan p = random_lgs_plan(50, tt, rng);
    for (int t = 0; t < 20; ++t) {
      const auto x = random_vector(100, rng), y = random_vector(100, rng);
      const double a = dot(weighted(p, x), y), b = dot(x, weighted(p, y));
      EXPECT_NEAR(a, b, 1e-12 * (std::abs(a) + std::abs(b) + 1)) << "tip-tilt " << tt;
      EXPECT_GE(dot(x, weighted(p, x)), -1e-12 * p.inv_sigma2 * dot(x, x)) << "tip-tilt " << tt;
    }
    // The spectrum of the assembled operator: >= 0, and exactly two zero eigenvalues (tip, tilt)
    // with tip-tilt removal, none without.
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(dense_weight(p));
    const Eigen::VectorXd ev = eig.eigenvalues();
    const double tol = 1e-10 * ev.maxCoeff();
    EXPECT_GT(ev.minCoeff(), -tol) << "min eigenvalue " << ev.minCoeff();
    const int zeros = static_cast<int>((ev.array().abs() < tol).count());
    EXPECT_EQ(zeros, tt ? 2 : 0) << "near-zero eigenvalues; smallest " << ev[0] << ", " << ev[1]
                                 << ", " << ev[2];
  }
}

TEST(NoiseWeight, TipTiltIsInTheNullSpaceAndRemovedFromTheOutput) {
  std::mt19937 rng(17);
  const int n = 64;
  const NoiseWeightPlan p = random_lgs_plan(n, true, rng);
  std::vector<double> tx(2 * n, 0.0), ty(2 * n, 0.0);
  std::fill(tx.begin(), tx.begin() + n, 1.0);
  std::fill(ty.begin() + n, ty.end(), 1.0);
  EXPECT_LT(max_abs(weighted(p, tx)), 1e-13 * p.inv_sigma2) << "|C^-1 t^x|_max";
  EXPECT_LT(max_abs(weighted(p, ty)), 1e-13 * p.inv_sigma2) << "|C^-1 t^y|_max";
  // (I - T) out == out: both blocks of the output have zero mean.
  const auto out = weighted(p, random_vector(2 * n, rng));
  double mx = 0, my = 0;
  for (int i = 0; i < n; ++i) {
    mx += out[i] / n;
    my += out[n + i] / n;
  }
  EXPECT_LT(std::abs(mx), 1e-13 * max_abs(out)) << "mean of x block " << mx;
  EXPECT_LT(std::abs(my), 1e-13 * max_abs(out)) << "mean of y block " << my;
  // Adding tip and tilt to the input changes nothing.
  auto x = random_vector(2 * n, rng);
  const auto base = weighted(p, x);
  for (int i = 0; i < n; ++i) {
    x[i] += 3.0;
    x[n + i] -= 2.0;
  }
  const auto shifted = weighted(p, x);
  for (int i = 0; i < 2 * n; ++i) EXPECT_NEAR(shifted[i], base[i], 1e-12 * max_abs(base));
}

TEST(NoiseWeight, NgsPlanScalesByInverseSigmaSquared) {
  std::mt19937 rng(19);
  NoiseWeightPlan p;
  p.n_active = 4;
  p.inv_sigma2 = 1.0 / (0.00238 * 0.00238);
  const auto x = random_vector(8, rng);
  const auto y = weighted(p, x);
  for (int i = 0; i < 8; ++i) EXPECT_DOUBLE_EQ(y[i], p.inv_sigma2 * x[i]) << "entry " << i;
}

TEST(NoiseWeight, InPlaceEqualsOutOfPlace) {
  std::mt19937 rng(23);
  for (bool tt : {false, true}) {
    const NoiseWeightPlan p = random_lgs_plan(41, tt, rng);
    auto x = random_vector(82, rng);
    const auto y = weighted(p, x);
    noise_weight(p, x.data(), x.data());
    for (int i = 0; i < 82; ++i) EXPECT_EQ(x[i], y[i]) << "tip-tilt " << tt << " entry " << i;
  }
}

TEST(NoiseWeight, FloatAgreesWithDouble) {
  std::mt19937 rng(29);
  const NoiseWeightPlan p = random_lgs_plan(3836, true, rng);
  const auto x = random_vector(2 * 3836, rng);
  std::vector<float> xf(x.begin(), x.end()), yf(x.size());
  const auto y = weighted(p, std::vector<double>(xf.begin(), xf.end()));
  noise_weight(p, xf.data(), yf.data());
  double err = 0;
  for (std::size_t i = 0; i < y.size(); ++i) err = std::max(err, std::abs(double(yf[i]) - y[i]));
  const double rel = err / max_abs(y);
  std::printf("noise_weight float vs double: max error %.3g relative to max |out|\n", rel);
  EXPECT_LT(rel, 1e-6) << "float relative error " << rel;
}
