// Augmented preconditioned conjugate gradients with warm restart (docs/mathematics.md, "System, preconditioner and solver"; Erhel and
// Guyomarc'h 2000; Ramlau and Stadler 2021; line 7 of the paper's Algorithm 1).
//
// The search directions P = [p_1..p_m] of the previous frame and Q = M P are kept. Each solve
// first projects the warm start onto span(P):
//   c += P (P^T Q)^-1 P^T r,   r -= Q (P^T Q)^-1 P^T r,
// then runs PCG with z = J^-1 r, M-orthogonalising every new direction against P:
//   p = z + beta p - P (P^T Q)^-1 Q^T z.
// One application of M per iteration. The first `capacity` directions of this solve replace the
// stored ones. In exact arithmetic P is M-conjugate and P^T Q diagonal; in float32 conjugacy
// decays, and treating P^T Q as diagonal then makes the projection diverge. So the small m x m
// Gram matrix G = P^T Q is formed in full (m^2 dot products per frame, m = 2..4 in real time) and
// solved by Cholesky; if G is not positive definite the stored directions are dropped.
//
// Safeguards (docs/reliability.md), each reported in PcgStats with its numbers: a breakdown
// (p^T M p <= 0 or not finite) stops before the step and drops the directions; directions whose
// normalised Gram off-diagonal exceeds a bound are dropped like a non-SPD G; a projection that
// gives non-finite coefficients or grows |r| by more than a bound is undone; a non-finite
// residual on entry is left alone (the caller, which knows b, restores the state).
#pragma once

#include <cstddef>
#include <functional>
#include <vector>

#include "core/execution.hpp"
#include "kernels/kernel_table.hpp"

namespace fewha {

// Why the stored directions were dropped after (or during) a solve.
enum class DirectionDrop {
  none,
  gram_not_spd,         // G = P^T Q not positive definite (Cholesky pivot <= 0)
  gram_coupling,        // an off-diagonal |G_ij| / sqrt(G_ii G_jj) above the bound: P nearly dependent
  breakdown,            // p^T M p <= 0 or not finite during the solve
  projection_rejected,  // the projection onto span(P) gave non-finite coefficients or grew |r|
  non_finite_residual,  // r was not finite on entry: nothing was done
};
const char* to_string(DirectionDrop reason);

struct PcgStats {
  int iterations = 0;
  double initial_residual = 0;    // |r| on entry, before the projection
  double projected_residual = 0;  // |r| after the projection onto the stored directions
  double final_residual = 0;      // |r| on exit (the recursively updated residual)
  bool breakdown = false;         // p^T M p <= 0 or not finite: stopped early
  bool directions_dropped = false;  // the stored directions were dropped (drop_reason says why)
  // Safeguards (PcgSafeguards): what was detected, with the numbers.
  DirectionDrop drop_reason = DirectionDrop::none;
  int breakdown_iteration = -1;     // iteration (0-based) whose direction broke down
  double breakdown_curvature = 0;   // its p^T M p
  double gram_coupling = 0;         // max off-diagonal |G_ij| / sqrt(G_ii G_jj) of the new P
  bool projection_rejected = false;  // projection undone (non-finite or |r| grew by > bound)
  double projection_growth = 0;      // |r| after / before the projection (before any undo)
  bool residual_grew = false;        // final |r| > max_residual_growth x initial |r|
  bool non_finite_residual = false;  // r on entry was not finite: c, r left untouched
};

// Bounds of the solver's safeguards. Defaults are far outside what a healthy MAORY or elt-half
// run shows (docs/reliability.md: coupling below 0.1, projection growth below 1.1), so they
// only act on a broken state or configuration.
struct PcgSafeguards {
  double max_gram_coupling = 0.9;       // drop P when two stored directions are this M-parallel
  double max_projection_growth = 10.0;  // undo the projection if |r| grows by more than this
  double max_residual_growth = 10.0;    // flag residual_grew above this final / initial ratio
};

template <class T>
class AugmentedPcg {
 public:
  using Operator = std::function<void(const T* in, T* out)>;

  // n unknowns; up to `capacity` stored directions (the iterations per frame).
  AugmentedPcg(std::size_t n, int capacity, const KernelTable<T>& kernels);
  // The same solver state (stored directions) driven by another variant's kernels.
  AugmentedPcg(const AugmentedPcg& state, const KernelTable<T>& kernels);

  // Solves M c = b given the warm start c and its residual r = b - M c (both updated in place).
  // Stops after max_iterations or when |r| <= rel_tol |r_initial|. With `augment` the stored
  // directions are used and replaced by this solve's; without, they are left untouched.
  // c and r stay finite whenever they are finite on entry (a breakdown stops before its step).
  PcgStats solve(const Operator& apply_M, const T* inv_jacobi, T* c, T* r, int max_iterations,
                 double rel_tol = 0.0, bool augment = true);
  // (The vector operations run in the calling thread; apply_M may run threads of its own.)
  // The same on a team (core/execution.hpp): every thread of the team calls it with the same
  // arguments, apply_M runs on the same team, the vector operations on each thread's blocks.
  // Every thread returns the same stats; the result does not depend on the team size.
  // prepare(team.size()) must have been called outside the region.
  PcgStats solve(Team& team, const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                 int max_iterations, double rel_tol = 0.0, bool augment = true);
  // Per-thread scratch for teams of up to `threads` threads.
  void prepare(int threads);

  void set_safeguards(const PcgSafeguards& g) { guards_ = g; }
  const PcgSafeguards& safeguards() const { return guards_; }

  int stored_directions() const { return stored_; }
  void forget_directions() { stored_ = 0; }
  std::size_t bytes() const;

 private:
  // y = G^-1 (B^T x) for B = P or Q, m stored directions: the coefficients of the projections
  // above (w: m doubles of scratch).
  void project_coefficients(Team& team, int m, const std::vector<T>& B, const T* x, double* w,
                            double* y) const;
  // Forms G = P^T Q of m directions and its Cholesky factor into `gram` (m x m); `coupling`
  // gets the largest normalised off-diagonal. Returns none, gram_not_spd or gram_coupling.
  DirectionDrop factor_gram(Team& team, int m, const std::vector<T>& P, const std::vector<T>& Q,
                            double* gram, double& coupling) const;
  // Records that the stored directions are dropped (the caller sets its count to 0).
  static void drop(PcgStats& stats, DirectionDrop why);

  std::size_t n_;
  int capacity_;
  const KernelTable<T>* k_;
  int stored_ = 0;
  PcgSafeguards guards_;
  std::vector<T> P_, Q_;          // stored directions, column i at i * n
  std::vector<double> chol_;      // Cholesky factor L of G = P^T Q (row-major, m x m)
  std::vector<T> newP_, newQ_;
  std::vector<T> z_, p_, q_;
  std::vector<std::vector<double>> scratch_;  // per thread: w, y (m each) and a Gram (m x m)
  TeamShared shared_;                         // for the serial solve
};

extern template class AugmentedPcg<float>;
extern template class AugmentedPcg<double>;

}  // namespace fewha
