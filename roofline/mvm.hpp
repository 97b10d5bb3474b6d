// The matrix-vector-multiply (MVM) reconstructor: the dense matrix of the same MAP estimate that
// FEWHA approximates iteratively (paper eqs. 9-11, a~ = F W^-1 c):
//   R = F W^-1 M^-1 W^-T A^T C^-1      (actuators x slopes, float32, row-major)
// built with the project's own operators in float64 (Tomography<double>, reference kernels):
//   1. M = W^-T A^T C^-1 A W^-1 + alpha D assembled column by column (n applications of M),
//   2. M = L L^T, a right-looking blocked Cholesky (Eigen blocks, OpenMP over the trailing update),
//   3. H = W^-T F^T (one column per actuator; F^T is the adjoint of sys.layer_to_dm),
//   4. Y = M^-1 H by two triangular solves (OpenMP over blocks of right-hand sides),
//   5. row k of R = (C^-1 A W^-1 y_k)^T   (M, W^-T symmetric structure: R^T = C^-1 A W^-1 M^-1 H).
// Applying it per frame is one GEMV, threaded over blocks of rows (Eigen's GEMV inside each).
// docs/mvm.md describes the costs and the comparison with FEWHA.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/system.hpp"

namespace fewha {

// Time spent in each build phase, seconds (wall clock).
struct MvmBuildTimings {
  double assemble_M = 0;   // step 1
  double cholesky = 0;     // step 2
  double rhs = 0;          // step 3
  double solve = 0;        // step 4
  double rows = 0;         // step 5
  double total() const { return assemble_M + cholesky + rhs + solve + rows; }
};

// Progress of a long phase: called with the phase name, work done and total (any unit).
using MvmProgressFn = std::function<void(const std::string& phase, double done, double total)>;

// A progress printer for the terminal/log: per phase, the common printer of core/progress.hpp
// (a rewritten line on a terminal, a line per 10 % in a log, rate and time left).
MvmProgressFn mvm_progress_printer();

// Identity of a configuration for the cache: FNV-1a 64 of its effective TOML (dump_toml).
std::uint64_t config_fingerprint(const Config& cfg);

// Right-looking blocked Cholesky, in place: on return the lower triangle of `a` is L with
// a = L L^T (the strict upper triangle is left as it was). Throws std::runtime_error if `a` is
// not positive definite. `block` columns per step; progress in FLOPs (n^3 / 3 in all).
void blocked_cholesky_lower(Eigen::MatrixXd& a, int block = 384,
                            const MvmProgressFn& progress = nullptr);

// rhs = (L L^T)^-1 rhs with L the lower triangle of `l`: two triangular solves per block of
// `chunk` right-hand sides, the blocks in parallel (Eigen serial inside each). The forward solve
// of a block starts at its first non-zero row.
void solve_cholesky_multiple_rhs(const Eigen::MatrixXd& l, Eigen::MatrixXd& rhs, int chunk = 64,
                                 const MvmProgressFn& progress = nullptr);

class MvmReconstructor {
 public:
  MvmReconstructor() = default;
  MvmReconstructor(MvmReconstructor&&) = default;
  MvmReconstructor& operator=(MvmReconstructor&&) = default;

  // Builds R for `sys` with its configuration's prior and alpha (steps 1-5 above).
  static MvmReconstructor build(const System& sys, const MvmProgressFn& progress = nullptr);

  // Cache file: a 512-byte header (magic, version, shape, config fingerprint and name, commit,
  // build flags and timings) followed by rows x cols float32, row-major.
  void save(const std::string& path) const;
  // Loads a cache made for `sys`: throws std::runtime_error (naming both values) if the file is
  // not an MVM cache, or its shape or configuration fingerprint differs from sys's.
  static MvmReconstructor load(const std::string& path, const System& sys);

  // commands = R slopes. Threads over row blocks with the current OpenMP thread count.
  void apply(const float* slopes, float* commands) const;

  std::size_t rows() const { return rows_; }  // actuators
  std::size_t cols() const { return cols_; }  // slopes
  std::size_t bytes() const { return rows_ * cols_ * sizeof(float); }
  const float* data() const { return matrix_.get(); }
  const MvmBuildTimings& build_timings() const { return timings_; }
  // Commit and compiler flags of the build that computed R (from the cache when loaded).
  const std::string& built_commit() const { return built_commit_; }
  const std::string& built_flags() const { return built_flags_; }
  int built_threads() const { return built_threads_; }

 private:
  void allocate_first_touch();  // rows_ x cols_, each thread zeroes the rows apply() gives it

  std::size_t rows_ = 0, cols_ = 0;
  std::uint64_t fingerprint_ = 0;
  std::string config_name_, built_commit_, built_flags_;
  int built_threads_ = 0;
  MvmBuildTimings timings_;
  std::unique_ptr<float[]> matrix_;
};

// FLOPs of the dense build steps 2 and 4 (for the up-front estimate): n^3/3 and 2 n^2 m.
double cholesky_flops(double n);
double triangular_solves_flops(double n, double rhs);

}  // namespace fewha
