// The least-squares reconstructor as COMPASS builds it, for the comparison with FEWHA and MAP:
//   1. interaction matrix D: each valid actuator is poked (unit command) and its slopes are
//      measured through the simulator's own WFS model (sim/wfs_model.hpp: fine grid, mean
//      gradient), in every WFS direction with the LGS cone; LGS rows have their tip-tilt removed
//      (the LGS tip-tilt is unknown; the NGSs measure it). An actuator is valid when its column
//      is non-zero (it is seen by some subaperture).
//   2. the eigen-decomposition D^T W D = V diag(lambda) V^T (LAPACK dsyevd), W the per-WFS noise
//      weights (sigma_ref / sigma_g)^2: unlike COMPASS's unweighted LS, so that the NGSs' few
//      tip-tilt rows are not cut with the noise (docs/simulation.md);
//   3. the command matrix R = V diag(1/lambda, cut) V^T D^T W, where eigenvalues below
//      lambda_max / condition are cut (set to zero), R applied as G (D^T W s), G = V diag V^T;
//   4. an integrator a += gain R s on the closed-loop slopes.
// Steps 1 and 2 depend only on the geometry and the WFS model; they are cached on disk (the
// eigenvectors as .npy with a JSON description keyed by a hash of what they depend on) and
// rebuilt, with progress shown, when the cache is missing or stale.
#pragma once

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/system.hpp"

namespace fewha::sim {

class LeastSquaresModel {
 public:
  // Builds D and its eigen-decomposition for `sys` with the simulator's grid of
  // `samples_per_subap` samples per subaperture (progress on stderr when `progress`).
  LeastSquaresModel(const System& sys, int samples_per_subap, bool progress);

  // Loads the cached model from cache_dir if it matches `sys` and samples_per_subap, else builds
  // it and writes the cache (atomically: a crash leaves no partial cache). `from_cache` says which.
  static LeastSquaresModel load_or_build(const System& sys, int samples_per_subap,
                                         const std::string& cache_dir, bool progress,
                                         bool* from_cache = nullptr);

  // What the cache key covers (geometry, WFS model, format version) as a hex hash.
  static std::string cache_key(const System& sys, int samples_per_subap);

  // G = V diag(1/lambda_i for lambda_i >= lambda_max / condition, else 0) V^T (float), the
  // pseudo-inverse of D^T W D on the kept modes.
  Eigen::MatrixXf command_gram(double condition) const;
  // Number of modes kept at a condition number.
  int modes_kept(double condition) const;

  const Eigen::SparseMatrix<double>& interaction() const { return D_; }  // n_slopes x n_valid
  // D0, the interaction matrix before the LGS tip-tilt removal (~60 x sparser at MAORY: the
  // removal fills the LGS blocks of edge actuators). For slopes s with their LGS tip-tilt removed,
  // D0^T s = D^T s, since D = (I - T) D0 and (I - T) is an orthogonal projector.
  const Eigen::SparseMatrix<double>& raw_interaction() const { return raw_; }
  const std::vector<int>& valid_actuators() const { return valid_; }      // into sys.n_actuators
  const Eigen::VectorXd& eigenvalues() const { return lambda_; }          // ascending
  const Eigen::MatrixXd& eigenvectors() const { return V_; }              // n_valid x n_valid
  std::size_t n_slopes() const { return n_slopes_; }
  std::size_t n_actuators() const { return n_actuators_; }
  // The per-slope weights W of the normal matrix, and s *= W (in place, sys.n_slopes values).
  const std::vector<double>& noise_weights() const { return weights_; }
  void apply_noise_weights(float* slopes) const;
  // Removes each LGS's mean x and mean y slope (in place; sys.n_slopes values): the (I - T)
  // applied to the measurements as to D's rows.
  void remove_lgs_tip_tilt(float* slopes) const;

 private:
  LeastSquaresModel() = default;
  std::size_t n_slopes_ = 0, n_actuators_ = 0;
  std::vector<std::pair<std::size_t, int>> lgs_blocks_;  // (slope offset, n_active) per LGS
  std::vector<int> valid_;
  std::vector<double> weights_;
  Eigen::SparseMatrix<double> D_, raw_;
  Eigen::VectorXd lambda_;
  Eigen::MatrixXd V_;
};

}  // namespace fewha::sim
