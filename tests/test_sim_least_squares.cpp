// The least-squares reconstructor model (sim/least_squares.hpp) on tiny and elt-half: the
// windowed pokes against the full-surface WFS model, the LGS tip-tilt removal, the
// eigen-decomposition, R D = projector onto the kept modes, modes_kept, and the cache (round
// trip, a changed configuration, a truncated or corrupted file, an unwritable directory).
// DISABLED_MaoryMeasurement times the MAORY build (run with --gtest_also_run_disabled_tests).
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/npy.hpp"
#include "core/system.hpp"
#include "sim/least_squares.hpp"
#include "sim/wfs_model.hpp"

namespace fewha::sim {
namespace {

constexpr int kSamples = 4;  // the simulator's default grid (sim.samples_per_subap)

const System& system_for(const std::string& name) {
  static std::map<std::string, std::unique_ptr<System>> systems;
  auto& s = systems[name];
  if (!s) s = std::make_unique<System>(build_system(load_config(name)));
  return *s;
}

// One model per configuration for the whole executable (elt-half takes a few seconds).
const LeastSquaresModel& model_for(const std::string& name) {
  static std::map<std::string, std::unique_ptr<LeastSquaresModel>> models;
  auto& m = models[name];
  if (!m) m = std::make_unique<LeastSquaresModel>(system_for(name), kSamples, false);
  return *m;
}

// The slopes of actuator `a` through the full model: the whole DM surface along each WFS's line
// of sight, FineShackHartmann on the full grid, then each LGS's mean x / mean y removed.
std::vector<double> full_model_column(const System& sys, int a, bool remove_tip_tilt) {
  const PhaseGrid grid = make_phase_grid(sys, kSamples);
  FineShackHartmann sh(sys, grid);
  MirrorSurfaces dm(sys, grid);
  std::vector<double> command(sys.n_actuators, 0.0), phase(grid.size()), col(sys.n_slopes);
  command[a] = 1.0;
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    const int k = dm.add_line_of_sight(line_of_sight(sys.wfs[g]));
    dm.phase(k, command.data(), phase.data());
    double* s = col.data() + sys.wfs[g].slope_offset;
    sh.slopes(static_cast<int>(g), phase.data(), s);
    if (!sys.wfs[g].is_lgs() || !remove_tip_tilt) continue;
    const int n = sys.wfs[g].n_slopes / 2;
    for (int axis = 0; axis < 2; ++axis) {
      double mean = 0;
      for (int i = 0; i < n; ++i) mean += s[axis * n + i];
      mean /= n;
      for (int i = 0; i < n; ++i) s[axis * n + i] -= mean;
    }
  }
  return col;
}

Eigen::VectorXd weights_of(const LeastSquaresModel& ls) {
  const std::vector<double>& w = ls.noise_weights();
  return Eigen::Map<const Eigen::VectorXd>(w.data(), static_cast<Eigen::Index>(w.size()));
}

std::vector<double> dense_column(const Eigen::SparseMatrix<double>& d, int j) {
  std::vector<double> col(static_cast<std::size_t>(d.rows()), 0.0);
  for (Eigen::SparseMatrix<double>::InnerIterator e(d, j); e; ++e) col[e.index()] = e.value();
  return col;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

class LeastSquaresOnConfig : public ::testing::TestWithParam<std::string> {};

// A few actuators of every DM (first valid, middle, last valid, one near the pupil edge) give
// the same D column as the full-surface model with the tip-tilt removed.
TEST_P(LeastSquaresOnConfig, WindowedPokeEqualsFullSurfaceModel) {
  const System& sys = system_for(GetParam());
  const LeastSquaresModel& ls = model_for(GetParam());
  const std::vector<int>& valid = ls.valid_actuators();
  ASSERT_EQ(ls.n_slopes(), sys.n_slopes);
  ASSERT_EQ(ls.n_actuators(), sys.n_actuators);
  ASSERT_EQ(static_cast<std::size_t>(ls.interaction().rows()), sys.n_slopes);
  ASSERT_EQ(static_cast<std::size_t>(ls.interaction().cols()), valid.size());
  std::vector<int> picks;
  for (const DmGrid& d : sys.dms) {
    const int begin = static_cast<int>(d.offset), end = static_cast<int>(d.offset + d.size());
    auto first = std::lower_bound(valid.begin(), valid.end(), begin);
    auto last = std::lower_bound(valid.begin(), valid.end(), end);
    ASSERT_NE(first, last) << "no valid actuator on DM at " << d.altitude;
    picks.push_back(static_cast<int>(first - valid.begin()));
    picks.push_back(static_cast<int>(last - valid.begin()) - 1);
    picks.push_back(static_cast<int>((first - valid.begin() + (last - valid.begin())) / 2));
    picks.push_back(std::min(static_cast<int>(first - valid.begin()) + d.n_act,
                             static_cast<int>(last - valid.begin()) - 1));  // near the edge
  }
  int ngs_exact = 0, ngs_compared = 0;
  double worst = 0;
  for (int j : picks) {
    const std::vector<double> expected = full_model_column(sys, valid[j], true);
    const std::vector<double> got = dense_column(ls.interaction(), j);
    const double scale = max_abs(expected);
    ASSERT_GT(scale, 0) << "valid actuator " << valid[j] << " has an all-zero full-model column";
    double diff = 0;
    for (std::size_t r = 0; r < got.size(); ++r) diff = std::max(diff, std::abs(got[r] - expected[r]));
    worst = std::max(worst, diff / scale);
    EXPECT_LE(diff, 1e-12 * scale) << "actuator " << valid[j] << ": max |D - full model| " << diff
                                   << ", column max " << scale;
    // NGS rows keep their tip-tilt: the same arithmetic, so bit-identical where not cut.
    for (const WavefrontSensor& w : sys.wfs) {
      if (w.is_lgs()) continue;
      for (int k = 0; k < w.n_slopes; ++k) {
        const double e = expected[w.slope_offset + k];
        if (std::abs(e) <= 1e-12 * scale) continue;
        ++ngs_compared;
        ngs_exact += got[w.slope_offset + k] == e;
      }
    }
  }
  EXPECT_EQ(ngs_exact, ngs_compared) << "NGS slopes not bit-identical to FineShackHartmann";
  // An LGS block whose mean is below the cut (an actuator inside the pupil: the slopes of a
  // local bump telescope to zero) is stored as poked: bit-identical to FineShackHartmann.
  int lgs_blocks_exact = 0, lgs_blocks = 0;
  for (int j : picks) {
    const std::vector<double> raw = full_model_column(sys, valid[j], false);
    const std::vector<double> got = dense_column(ls.interaction(), j);
    const double scale = max_abs(raw);
    for (const WavefrontSensor& w : sys.wfs) {
      if (!w.is_lgs()) continue;
      ++lgs_blocks;
      bool exact = true;
      for (int k = 0; k < w.n_slopes; ++k) {
        const double e = raw[w.slope_offset + k];
        exact = exact && (std::abs(e) <= 1e-12 * scale ? got[w.slope_offset + k] == 0.0
                                                       : got[w.slope_offset + k] == e);
      }
      lgs_blocks_exact += exact;
    }
  }
  EXPECT_GT(lgs_blocks_exact, 0) << "no LGS block bit-identical to FineShackHartmann";
  std::printf("[ %s ] %zu columns vs full model: worst |diff| / column max = %.3g; "
              "%d/%d NGS slopes and %d/%d (column, LGS) blocks bit-identical\n",
              GetParam().c_str(), picks.size(), worst, ngs_exact, ngs_compared, lgs_blocks_exact,
              lgs_blocks);
}

// An actuator left out of D is seen by no WFS in the full model either.
TEST_P(LeastSquaresOnConfig, InvalidActuatorsAreUnseen) {
  const System& sys = system_for(GetParam());
  const LeastSquaresModel& ls = model_for(GetParam());
  const std::vector<int>& valid = ls.valid_actuators();
  ASSERT_TRUE(std::is_sorted(valid.begin(), valid.end()));
  int checked = 0;
  for (int a = 0; a < static_cast<int>(sys.n_actuators) && checked < 4; ++a) {
    if (std::binary_search(valid.begin(), valid.end(), a)) continue;
    const std::vector<double> col = full_model_column(sys, a, false);
    EXPECT_EQ(max_abs(col), 0.0) << "actuator " << a << " is not valid but is seen";
    ++checked;
  }
  std::printf("[ %s ] %zu of %zu actuators valid; %d invalid ones checked unseen\n",
              GetParam().c_str(), valid.size(), sys.n_actuators, checked);
}

TEST_P(LeastSquaresOnConfig, LgsRowsHaveNoTipTilt) {
  const System& sys = system_for(GetParam());
  const Eigen::SparseMatrix<double>& d = model_for(GetParam()).interaction();
  double worst = 0;
  int columns_with_ngs_tilt = 0;
  for (Eigen::Index j = 0; j < d.cols(); ++j) {
    const std::vector<double> col = dense_column(d, static_cast<int>(j));
    const double scale = max_abs(col);
    for (const WavefrontSensor& w : sys.wfs) {
      const int n = w.n_slopes / 2;
      for (int axis = 0; axis < 2; ++axis) {
        double sum = 0;
        for (int i = 0; i < n; ++i) sum += col[w.slope_offset + axis * n + i];
        if (w.is_lgs()) {
          worst = std::max(worst, std::abs(sum / n) / scale);
          ASSERT_LE(std::abs(sum / n), 1e-11 * scale)
              << "column " << j << " " << w.label << " axis " << axis << " mean " << sum / n;
        } else if (std::abs(sum / n) > 1e-6 * scale) {
          ++columns_with_ngs_tilt;
        }
      }
    }
  }
  EXPECT_GT(columns_with_ngs_tilt, 0) << "the NGS rows lost their tip-tilt";
  std::printf("[ %s ] worst LGS mean / column max = %.3g; %d NGS (column, axis) with tilt\n",
              GetParam().c_str(), worst, columns_with_ngs_tilt);
}

TEST_P(LeastSquaresOnConfig, EigenDecompositionOfNormalMatrix) {
  const LeastSquaresModel& ls = model_for(GetParam());
  const Eigen::VectorXd& lambda = ls.eigenvalues();
  const Eigen::MatrixXd& V = ls.eigenvectors();
  const Eigen::Index n = lambda.size();
  ASSERT_EQ(n, static_cast<Eigen::Index>(ls.valid_actuators().size()));
  ASSERT_EQ(V.rows(), n);
  ASSERT_EQ(V.cols(), n);
  const double lambda_max = lambda(n - 1);
  ASSERT_GT(lambda_max, 0);
  for (Eigen::Index i = 1; i < n; ++i) ASSERT_LE(lambda(i - 1), lambda(i)) << "at " << i;
  EXPECT_GE(lambda(0), -1e-9 * lambda_max) << "lambda_min " << lambda(0) << ", max " << lambda_max;
  const double orthonormality =
      (V.transpose() * V - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff();
  EXPECT_LT(orthonormality, 1e-10) << "max |V^T V - I|";
  // V diag(lambda) V^T = D^T W D, on random vectors (D^T D itself is dense at elt-half).
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  const Eigen::SparseMatrix<double>& d = ls.interaction();
  double worst = 0;
  for (int trial = 0; trial < 3; ++trial) {
    Eigen::VectorXd x(n);
    for (Eigen::Index i = 0; i < n; ++i) x(i) = normal(rng);
    const Eigen::VectorXd direct = d.transpose() * (weights_of(ls).asDiagonal() * (d * x));
    const Eigen::VectorXd spectral = V * (lambda.asDiagonal() * (V.transpose() * x));
    worst = std::max(worst, (direct - spectral).norm() / direct.norm());
  }
  EXPECT_LT(worst, 1e-10) << "|D^T W D x - V L V^T x| / |D^T W D x|";
  std::printf("[ %s ] n = %ld, lambda in [%.3g, %.3g], |V^T V - I| = %.2g, |D^T D - V L V^T| = "
              "%.2g (relative)\n",
              GetParam().c_str(), static_cast<long>(n), lambda(0), lambda_max, orthonormality,
              worst);
}

// R = G D^T W is the (weighted) pseudo-inverse of D on the kept modes: R D a = a for a in their span and
// R D a = 0 for a in the span of the cut ones.
TEST_P(LeastSquaresOnConfig, ReconstructsKeptModes) {
  const LeastSquaresModel& ls = model_for(GetParam());
  const Eigen::SparseMatrix<double>& d = ls.interaction();
  const Eigen::MatrixXd& V = ls.eigenvectors();
  const Eigen::Index n = V.cols();
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  for (double condition : {10.0, 1000.0}) {
    const int kept = ls.modes_kept(condition);
    ASSERT_GT(kept, 0);
    const Eigen::MatrixXd g = ls.command_gram(condition).cast<double>();
    ASSERT_EQ(g.rows(), n);
    Eigen::VectorXd c(kept);
    for (int i = 0; i < kept; ++i) c(i) = normal(rng);
    const Eigen::VectorXd a = V.rightCols(kept) * c;
    const Eigen::VectorXd rec = g * (d.transpose() * (weights_of(ls).asDiagonal() * (d * a)));
    const double error = (rec - a).norm() / a.norm();
    // G is float: its rounding (6e-8 relative) is amplified by up to the kept condition number.
    const double tolerance = condition <= 10 ? 1e-6 : 6e-8 * condition;
    EXPECT_LT(error, tolerance) << "condition " << condition << ", " << kept << " modes kept";
    double cut_error = 0;
    if (kept < n) {
      Eigen::VectorXd cc(n - kept);
      for (Eigen::Index i = 0; i < n - kept; ++i) cc(i) = normal(rng);
      const Eigen::VectorXd b = V.leftCols(n - kept) * cc;
      const Eigen::VectorXd rb = g * (d.transpose() * (weights_of(ls).asDiagonal() * (d * b)));
      cut_error = rb.norm() / b.norm();
      EXPECT_LT(cut_error, 1e-5) << "cut modes leak through R D at condition " << condition;
    }
    std::printf("[ %s ] condition %g: %d of %ld modes kept, |R D a - a| / |a| = %.3g, "
                "|R D b| / |b| (cut) = %.3g\n",
                GetParam().c_str(), condition, kept, static_cast<long>(n), error, cut_error);
  }
}

TEST_P(LeastSquaresOnConfig, ModesKeptMonotoneInCondition) {
  const LeastSquaresModel& ls = model_for(GetParam());
  int previous = 0;
  for (double condition : {1.0, 3.0, 10.0, 100.0, 1e3, 1e4, 1e6, 1e9, 1e15}) {
    const int kept = ls.modes_kept(condition);
    EXPECT_GE(kept, previous) << "condition " << condition;
    previous = kept;
  }
  EXPECT_GE(ls.modes_kept(1.0), 1);
  EXPECT_LE(previous, static_cast<int>(ls.eigenvalues().size()));
  EXPECT_THROW(ls.modes_kept(0.0), std::invalid_argument);
  EXPECT_THROW(ls.modes_kept(std::nan("")), std::invalid_argument);
}

TEST_P(LeastSquaresOnConfig, RemoveLgsTipTiltOnMeasurements) {
  const System& sys = system_for(GetParam());
  const LeastSquaresModel& ls = model_for(GetParam());
  std::mt19937 rng(3);
  std::normal_distribution<float> normal(0.5f, 1.0f);  // with a mean, so there is tilt to remove
  std::vector<float> s(sys.n_slopes);
  for (float& v : s) v = normal(rng);
  const std::vector<float> before = s;
  ls.remove_lgs_tip_tilt(s.data());
  for (const WavefrontSensor& w : sys.wfs) {
    const int n = w.n_slopes / 2;
    for (int axis = 0; axis < 2; ++axis) {
      double mean = 0, mean_before = 0;
      for (int i = 0; i < n; ++i) {
        mean += s[w.slope_offset + axis * n + i];
        mean_before += before[w.slope_offset + axis * n + i];
      }
      mean /= n;
      mean_before /= n;
      if (w.is_lgs()) {
        EXPECT_LT(std::abs(mean), 1e-5) << w.label << " axis " << axis;
        for (int i = 0; i < n; ++i)
          ASSERT_NEAR(before[w.slope_offset + axis * n + i] - s[w.slope_offset + axis * n + i],
                      mean_before, 1e-5);
      } else {
        for (int i = 0; i < n; ++i)
          ASSERT_EQ(s[w.slope_offset + axis * n + i], before[w.slope_offset + axis * n + i]);
      }
    }
  }
}

// The controller applies D0^T to tip-tilt-free slopes instead of D^T: the same vector, since
// D = (I - T) D0 with (I - T) an orthogonal projector; and D0 is much sparser than D.
TEST_P(LeastSquaresOnConfig, RawInteractionOnTipTiltFreeSlopesEqualsInteraction) {
  const System& sys = system_for(GetParam());
  const LeastSquaresModel& ls = model_for(GetParam());
  ASSERT_EQ(ls.raw_interaction().rows(), ls.interaction().rows());
  ASSERT_EQ(ls.raw_interaction().cols(), ls.interaction().cols());
  EXPECT_LE(ls.raw_interaction().nonZeros(), ls.interaction().nonZeros());
  std::mt19937 rng(5);
  std::normal_distribution<float> normal(0.3f, 1.0f);
  std::vector<float> s(sys.n_slopes);
  for (float& v : s) v = normal(rng);
  ls.remove_lgs_tip_tilt(s.data());
  Eigen::VectorXd sv(sys.n_slopes);
  for (std::size_t i = 0; i < s.size(); ++i) sv[i] = s[i];
  const Eigen::VectorXd full = ls.interaction().transpose() * sv;
  const Eigen::VectorXd raw = ls.raw_interaction().transpose() * sv;
  // The float tip-tilt removal leaves a mean of ~1e-7 of the slopes, which D0 still sees
  // (measured 3e-9 and 6e-9 relative on tiny and elt-half).
  EXPECT_LT((full - raw).norm(), 1e-7 * full.norm())
      << "|D^T s - D0^T s| = " << (full - raw).norm() << " of " << full.norm();
}

// The normal matrix weights every WFS's rows by its inverse noise variance, relative to the first
// WFS: 1 on the LGSs (equal flux and spot), much more on the NGSs (diffraction-limited spots).
TEST_P(LeastSquaresOnConfig, NoiseWeightsAreRelativeInverseVariances) {
  const System& sys = system_for(GetParam());
  const LeastSquaresModel& ls = model_for(GetParam());
  ASSERT_EQ(ls.noise_weights().size(), sys.n_slopes);
  const double ref = sys.wfs[0].sigma;
  for (const WavefrontSensor& w : sys.wfs) {
    const double expected = (ref / w.sigma) * (ref / w.sigma);
    for (int k = 0; k < w.n_slopes; ++k)
      ASSERT_DOUBLE_EQ(ls.noise_weights()[w.slope_offset + k], expected) << w.label;
    if (!w.is_lgs()) {
      EXPECT_GT(expected, 10.0) << w.label << ": an NGS spot is much smaller";
    }
  }
  std::vector<float> s(sys.n_slopes, 2.0f);
  ls.apply_noise_weights(s.data());
  for (std::size_t i = 0; i < s.size(); ++i)
    ASSERT_FLOAT_EQ(s[i], static_cast<float>(2.0 * ls.noise_weights()[i]));
}

INSTANTIATE_TEST_SUITE_P(Configs, LeastSquaresOnConfig, ::testing::Values("tiny", "elt-half"),
                         [](const auto& info) {
                           std::string s = info.param;
                           std::replace(s.begin(), s.end(), '-', '_');
                           return s;
                         });

// ---------------------------------------------------------------------------------------------
// Cache

std::string temp_dir() {
  char pattern[] = "/tmp/fewha-ls-test-XXXXXX";
  const char* dir = mkdtemp(pattern);
  if (!dir) throw std::runtime_error("mkdtemp failed");
  return dir;
}

struct TempDir {
  std::string path = temp_dir();
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

std::vector<std::string> files_in(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

void expect_same_model(const LeastSquaresModel& a, const LeastSquaresModel& b) {
  EXPECT_EQ(a.valid_actuators(), b.valid_actuators());
  ASSERT_EQ(a.eigenvalues().size(), b.eigenvalues().size());
  EXPECT_TRUE(a.eigenvalues() == b.eigenvalues());
  EXPECT_TRUE(a.eigenvectors() == b.eigenvectors());
  const Eigen::SparseMatrix<double> diff = a.interaction() - b.interaction();
  EXPECT_EQ(diff.norm(), 0.0);
  EXPECT_EQ(a.interaction().nonZeros(), b.interaction().nonZeros());
}

TEST(LeastSquaresCache, KeyCoversGeometryAndSamples) {
  const System& sys = system_for("tiny");
  const std::string key = LeastSquaresModel::cache_key(sys, kSamples);
  EXPECT_EQ(key.size(), 16u);
  EXPECT_EQ(key, LeastSquaresModel::cache_key(sys, kSamples));
  EXPECT_NE(key, LeastSquaresModel::cache_key(sys, kSamples + 1));
  Config cfg = load_config("tiny");
  cfg.dms[1].pitch = 0.9;
  EXPECT_NE(key, LeastSquaresModel::cache_key(build_system(cfg), kSamples));
  cfg = load_config("tiny");
  cfg.lgs.asterism_diameter_arcsec = 31.0;
  EXPECT_NE(key, LeastSquaresModel::cache_key(build_system(cfg), kSamples));
  cfg = load_config("tiny");
  cfg.reconstructor.alpha = 7.0;  // not geometry: same model
  EXPECT_EQ(key, LeastSquaresModel::cache_key(build_system(cfg), kSamples));
}

TEST(LeastSquaresCache, RoundTripStaleAndDamagedFiles) {
  TempDir tmp;
  const std::string dir = tmp.path + "/cache/sub";  // created by load_or_build
  const System& sys = system_for("tiny");
  bool from_cache = true;
  const LeastSquaresModel built = LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_FALSE(from_cache);
  const std::string stem = "ls-" + LeastSquaresModel::cache_key(sys, kSamples);
  const std::vector<std::string> expected_files = {stem + "-eigenvalues.npy", stem + "-valid.npy",
                                                   stem + ".json", stem + ".npy"};
  EXPECT_EQ(files_in(dir), expected_files);

  const LeastSquaresModel loaded = LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_TRUE(from_cache);
  expect_same_model(built, loaded);
  expect_same_model(built, model_for("tiny"));  // the cache is the direct build
  // The documented layout (for Python): row k of the eigenvector file is eigenvector k.
  const NpyArray vectors_file = read_npy(dir + "/" + stem + ".npy");
  const Eigen::Index n = built.eigenvectors().rows();
  ASSERT_EQ(vectors_file.shape, (std::vector<std::size_t>{std::size_t(n), std::size_t(n)}));
  EXPECT_EQ(vectors_file.data[3 * n + 5], built.eigenvectors()(5, 3));

  // Another geometry: another key, another file set; the first stays.
  Config cfg = load_config("tiny");
  cfg.dms[1].pitch = 0.9;
  const System other = build_system(cfg);
  const LeastSquaresModel rebuilt = LeastSquaresModel::load_or_build(other, kSamples, dir, false, &from_cache);
  EXPECT_FALSE(from_cache);
  EXPECT_EQ(files_in(dir).size(), 8u);
  EXPECT_FALSE(rebuilt.eigenvalues().size() == built.eigenvalues().size() &&
               rebuilt.eigenvalues() == built.eigenvalues());

  // A truncated eigenvector file: rebuilt (and rewritten), then found again.
  const std::string vectors = dir + "/" + stem + ".npy";
  std::filesystem::resize_file(vectors, std::filesystem::file_size(vectors) / 2);
  const LeastSquaresModel after_truncation = LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_FALSE(from_cache);
  expect_same_model(built, after_truncation);
  LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_TRUE(from_cache);

  // A corrupted description, then one naming another key.
  const std::string json = dir + "/" + stem + ".json";
  { std::ofstream(json) << "{ not json"; }
  LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_FALSE(from_cache);
  {
    std::ifstream in(json);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string key = LeastSquaresModel::cache_key(sys, kSamples);
    const std::size_t at = text.find("\"key\": \"" + key + "\"");
    ASSERT_NE(at, std::string::npos) << text;
    text.replace(at + 8, key.size(), std::string(key.size(), '0'));
    std::ofstream(json) << text;
  }
  LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_FALSE(from_cache);

  // A missing eigenvalue file.
  std::filesystem::remove(dir + "/" + stem + "-eigenvalues.npy");
  const LeastSquaresModel after_removal = LeastSquaresModel::load_or_build(sys, kSamples, dir, false, &from_cache);
  EXPECT_FALSE(from_cache);
  expect_same_model(built, after_removal);
}

TEST(LeastSquaresCache, UnwritableDirectoryBuildsWithoutCache) {
  TempDir tmp;
  const std::string blocker = tmp.path + "/a-file";
  { std::ofstream(blocker) << "x"; }
  bool from_cache = true;
  const LeastSquaresModel m =
      LeastSquaresModel::load_or_build(system_for("tiny"), kSamples, blocker + "/cache", false, &from_cache);
  EXPECT_FALSE(from_cache);
  expect_same_model(m, model_for("tiny"));
}

// ---------------------------------------------------------------------------------------------
// MAORY measurement (not part of the suite: minutes and a few GB).

long peak_rss_kb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

TEST(LeastSquaresMaory, DISABLED_MaoryMeasurement) {
  const char* env = std::getenv("FEWHA_LS_CACHE");
  const std::string dir = env ? env : "/tmp/fewha-ls-maory-cache";
  const System sys = build_system(load_config("maory"));
  std::printf("MAORY: n_slopes %zu, n_actuators %zu, cache %s\n", sys.n_slopes, sys.n_actuators,
              dir.c_str());
  using Clock = std::chrono::steady_clock;
  auto t0 = Clock::now();
  bool from_cache = false;
  const LeastSquaresModel m = LeastSquaresModel::load_or_build(sys, kSamples, dir, true, &from_cache);
  const double first = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf("MAORY: first load_or_build %.1f s (from cache %d), n_valid %zu, nnz %ld, peak RSS "
              "%.2f GB\n",
              first, from_cache, m.valid_actuators().size(),
              static_cast<long>(m.interaction().nonZeros()), peak_rss_kb() / 1048576.0);
  t0 = Clock::now();
  const LeastSquaresModel again = LeastSquaresModel::load_or_build(sys, kSamples, dir, true, &from_cache);
  const double second = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_TRUE(from_cache);
  std::printf("MAORY: second load_or_build %.1f s (from cache %d), peak RSS %.2f GB\n", second,
              from_cache, peak_rss_kb() / 1048576.0);
  for (const auto& e : std::filesystem::directory_iterator(dir))
    std::printf("MAORY: cache file %s %.1f MB\n", e.path().filename().c_str(),
                std::filesystem::file_size(e.path()) / 1e6);
  t0 = Clock::now();
  const Eigen::MatrixXf g = m.command_gram(sys.config.sim.ls_condition);
  std::printf("MAORY: command_gram(%g) %.1f s, %d modes kept; peak RSS %.2f GB\n",
              sys.config.sim.ls_condition,
              std::chrono::duration<double>(Clock::now() - t0).count(),
              m.modes_kept(sys.config.sim.ls_condition), peak_rss_kb() / 1048576.0);
  // One LS frame as the controller computes it: D^T s (float, sparse) and G (D^T s).
  const Eigen::SparseMatrix<float> dt = m.interaction().transpose().cast<float>();
  const Eigen::VectorXf s = Eigen::VectorXf::Random(static_cast<Eigen::Index>(sys.n_slopes));
  Eigen::VectorXf y, u;
  const int reps = 20;
  t0 = Clock::now();
  for (int r = 0; r < reps; ++r) y = dt * s;
  const double t_dt = std::chrono::duration<double>(Clock::now() - t0).count() / reps;
  t0 = Clock::now();
  for (int r = 0; r < reps; ++r) u = g * y;
  const double t_g = std::chrono::duration<double>(Clock::now() - t0).count() / reps;
  std::printf("MAORY: per frame D^T s %.1f ms (%ld non-zeros), G y %.1f ms (%ld x %ld)\n",
              1e3 * t_dt, static_cast<long>(dt.nonZeros()), 1e3 * t_g,
              static_cast<long>(g.rows()), static_cast<long>(g.cols()));
}

}  // namespace
}  // namespace fewha::sim
