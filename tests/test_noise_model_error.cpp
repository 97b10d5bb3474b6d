// The model-error slope variance of the reconstructor's noise model (reconstructor.model_error_lgs
// and _ngs; docs/mathematics.md, Noise C_eta): C_g = sigma^2 (I + k beta beta^T) + m I per LGS
// subaperture, (sigma^2 + m) I for an NGS, then the tip-tilt removal (I - T) C^-1 (I - T).
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/system.hpp"
#include "kernels/noise_weight.hpp"
#include "sim/wfs_model.hpp"

using namespace fewha;

namespace {

Config tiny_with_model_error(double m_lgs, double m_ngs) {
  Config c = load_config("tiny");
  c.reconstructor.alpha_eta = 0.5;  // a visible elongation term
  c.reconstructor.model_error_lgs = m_lgs;
  c.reconstructor.model_error_ngs = m_ngs;
  return c;
}

// The dense C_g^-1 of WFS w by hand: the 2 x 2 covariance of every subaperture from the
// geometry (sigma^2 (I + k beta beta^T) + m I), inverted, then (I - T) on both sides.
Eigen::MatrixXd hand_weight(const System& sys, const WavefrontSensor& w, double m) {
  const Config& c = sys.config;
  const int n = w.noise.n_active;
  Eigen::MatrixXd cinv = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  const double s2 = w.sigma * w.sigma;
  if (!w.is_lgs()) return Eigen::MatrixXd::Identity(2 * n, 2 * n) / (s2 + m);
  const double f = c.lgs.spot_fwhm_arcsec * kArcsec;
  const double k = c.reconstructor.alpha_eta * c.reconstructor.alpha_eta / (f * f);
  const double d = sys.subap_size;
  for (int a = 0; a < n; ++a) {
    const int i = sys.sh.active[a] / sys.n_sub, j = sys.sh.active[a] % sys.n_sub;
    const double bx = c.lgs.na_fwhm / (c.lgs.height * c.lgs.height) *
                      ((j + 0.5 - 0.5 * sys.n_sub) * d - w.launch_x);
    const double by = c.lgs.na_fwhm / (c.lgs.height * c.lgs.height) *
                      ((i + 0.5 - 0.5 * sys.n_sub) * d - w.launch_y);
    // isotropic: sigma^2 (I + k b b^T) + m I; elongated: (sigma^2 + m)(I + k b b^T).
    const double e2 = c.reconstructor.model_error_shape == "elongated" ? s2 + m : s2;
    Eigen::Matrix2d cov;
    cov << e2 * k * bx * bx + s2 + m, e2 * k * bx * by, e2 * k * bx * by, e2 * k * by * by + s2 + m;
    const Eigen::Matrix2d inv = cov.inverse();
    cinv(a, a) = inv(0, 0);
    cinv(a, n + a) = cinv(n + a, a) = inv(0, 1);
    cinv(n + a, n + a) = inv(1, 1);
  }
  if (!w.noise.remove_tip_tilt) return cinv;
  Eigen::MatrixXd p = Eigen::MatrixXd::Identity(2 * n, 2 * n);
  p.topLeftCorner(n, n).array() -= 1.0 / n;
  p.bottomRightCorner(n, n).array() -= 1.0 / n;
  return p * cinv * p;
}

// The dense matrix the noise-weight kernel applies for WFS w.
Eigen::MatrixXd kernel_weight(const WavefrontSensor& w) {
  const int n2 = 2 * w.noise.n_active;
  Eigen::MatrixXd out(n2, n2);
  std::vector<double> e(n2, 0.0), col(n2);
  for (int j = 0; j < n2; ++j) {
    e[j] = 1.0;
    kernels::noise_weight(w.noise, e.data(), col.data());
    e[j] = 0.0;
    for (int i = 0; i < n2; ++i) out(i, j) = col[i];
  }
  return out;
}

void expect_weights_match_hand(const System& sys, const std::string& what) {
  for (const WavefrontSensor& w : sys.wfs) {
    const Eigen::MatrixXd hand = hand_weight(sys, w, w.model_error);
    const double err = (kernel_weight(w) - hand).cwiseAbs().maxCoeff();
    EXPECT_LE(err, 1e-12 * hand.cwiseAbs().maxCoeff()) << what << " " << w.label;
  }
}

}  // namespace

TEST(NoiseModelError, WeightEqualsTheHandInverseWithTipTiltRemoval) {
  // m about the photon variance of the LGS (tiny at 10,000 photons: sigma^2 = 0.02): a weight
  // that differs visibly from the photon-only one, elongation and tip-tilt removal included.
  const System sys = build_system(tiny_with_model_error(0.03, 2e-5));
  ASSERT_TRUE(sys.wfs[0].noise.remove_tip_tilt);
  ASSERT_FALSE(sys.wfs[0].noise.wxx.empty());
  EXPECT_DOUBLE_EQ(sys.wfs[0].model_error, 0.03);
  EXPECT_DOUBLE_EQ(sys.wfs.back().model_error, 2e-5);
  expect_weights_match_hand(sys, "model error, tip-tilt removed");
  // The model error lowers every weight: the data count less.
  const System photon = build_system(tiny_with_model_error(0, 0));
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    EXPECT_LT(sys.wfs[g].noise.inv_sigma2, photon.wfs[g].noise.inv_sigma2) << sys.wfs[g].label;

  Config no_tt = tiny_with_model_error(0.03, 2e-5);
  no_tt.reconstructor.tip_tilt_removal = false;
  expect_weights_match_hand(build_system(no_tt), "model error, no tip-tilt removal");
}

TEST(NoiseModelError, ElongatedShapeScalesThePhotonCovariance) {
  Config c = tiny_with_model_error(0.03, 2e-5);
  c.reconstructor.model_error_shape = "elongated";
  const System sys = build_system(c);
  expect_weights_match_hand(sys, "elongated model error");
  // (sigma^2 + m)(I + k b b^T): the photon-only blocks, one smaller scale.
  const System photon = build_system(tiny_with_model_error(0, 0));
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    EXPECT_EQ(sys.wfs[g].noise.wxx, photon.wfs[g].noise.wxx) << sys.wfs[g].label;
    const double s2 = sys.wfs[g].sigma * sys.wfs[g].sigma;
    EXPECT_DOUBLE_EQ(sys.wfs[g].noise.inv_sigma2, 1.0 / (s2 + sys.wfs[g].model_error));
  }
  c.reconstructor.model_error_shape = "round";
  EXPECT_THROW(validate(c), ConfigError);
}

TEST(NoiseModelError, ZeroIsBitwiseThePhotonOnlyModel) {
  const System sys = build_system(tiny_with_model_error(0, 0));
  for (const WavefrontSensor& w : sys.wfs) {
    EXPECT_EQ(w.noise.inv_sigma2, 1.0 / (w.sigma * w.sigma)) << w.label;
    const kernels::NoiseWeightPlan p = noise_weight_plan(sys, w, 0.0);
    EXPECT_EQ(p.wxx, w.noise.wxx);
    EXPECT_EQ(p.wxy, w.noise.wxy);
    EXPECT_EQ(p.wyy, w.noise.wyy);
  }
  expect_weights_match_hand(sys, "photon only");
}

TEST(NoiseModelError, SetPhotonsRebuildsTheWeightAtTheNewFlux) {
  System sys = build_system(tiny_with_model_error(0.03, 2e-5));
  set_photons(sys, 500, 800);
  Config at_low = tiny_with_model_error(0.03, 2e-5);
  at_low.lgs.photons = 500;
  at_low.ngs.photons = 800;
  const System fresh = build_system(at_low);
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    EXPECT_EQ(sys.wfs[g].noise.inv_sigma2, fresh.wfs[g].noise.inv_sigma2) << sys.wfs[g].label;
    EXPECT_EQ(sys.wfs[g].noise.wxx, fresh.wfs[g].noise.wxx) << sys.wfs[g].label;
    EXPECT_EQ(sys.wfs[g].noise.wxy, fresh.wfs[g].noise.wxy) << sys.wfs[g].label;
  }
  expect_weights_match_hand(sys, "after set_photons");
}

TEST(NoiseModelError, SimulatedNoiseIsThePhotonNoiseAlone) {
  // The simulator draws its noise from the System's photon covariance: a model error in the
  // reconstructor's settings must not change it.
  const sim::NoiseCholesky with = sim::lgs_noise_cholesky(build_system(tiny_with_model_error(0.3, 1e-4)));
  const sim::NoiseCholesky without = sim::lgs_noise_cholesky(build_system(tiny_with_model_error(0, 0)));
  EXPECT_EQ(with.xx, without.xx);
  EXPECT_EQ(with.xy, without.xy);
  EXPECT_EQ(with.yy, without.yy);
}

TEST(NoiseModelError, NegativeAndNonFiniteValuesAreRejected) {
  struct Case {
    double lgs, ngs;
    const char* expected;
  };
  const Case cases[] = {
      {-0.1, 0, "reconstructor.model_error_lgs = -0.1: must be >= 0"},
      {0, -1e-6, "reconstructor.model_error_ngs = -1e-6: must be >= 0"},
      {std::nan(""), 0, "reconstructor.model_error_lgs = nan: must be a finite number"},
      {0, INFINITY, "reconstructor.model_error_ngs = inf: must be a finite number"},
      {2e4, 0, "reconstructor.model_error_lgs = 20000: must be in [0, 10000]: a slope variance"},
  };
  for (const Case& k : cases) {
    Config c;
    c.reconstructor.model_error_lgs = k.lgs;
    c.reconstructor.model_error_ngs = k.ngs;
    try {
      validate(c);
      ADD_FAILURE() << "accepted " << k.expected;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(k.expected), std::string::npos)
          << "expected \"" << k.expected << "\", got \"" << e.what() << "\"";
    }
  }
  Config ok;
  ok.reconstructor.model_error_lgs = 0.36;
  ok.reconstructor.model_error_ngs = 1e-4;
  EXPECT_NO_THROW(validate(ok));
}
