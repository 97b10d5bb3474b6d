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
// Gram matrix G = P^T Q is formed in full (its diagonal p_i^T q_i is each step's curvature, kept
// with the direction; m (m - 1) dot products per frame, m = 2..4 in real time) and
// solved by Cholesky; if G is not positive definite the stored directions are dropped. Of the
// new directions only those before the first whose Cholesky pivot falls below
// PcgSafeguards::min_relative_pivot x G_jj are stored: long solves (tens of iterations) lose
// conjugacy, and a nearly dependent P made them diverge.
//
// A StopRule says when a solve ends (iterations, |r| / |r_0| or |r| / |b|), a PcgMonitor sees
// every iteration, PcgStats::termination says why it ended; solve_augmented and solve_plain are
// the two strategies (with and without the stored directions).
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

#include "core/aligned_vector.hpp"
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

// Why the PCG loop ended.
enum class PcgTermination {
  iteration_limit,      // ran StopRule::max_iterations steps
  converged,            // |r| reached the stop rule's target
  breakdown,            // p^T M p <= 0 or not finite: stopped before the step
  non_finite_residual,  // r was not finite on entry: nothing was done
};
const char* to_string(PcgTermination reason);

struct PcgStats {
  PcgTermination termination = PcgTermination::iteration_limit;
  int iterations = 0;
  double initial_residual = 0;    // |r| on entry, before the projection
  double projected_residual = 0;  // |r| after the projection onto the stored directions
  double final_residual = 0;      // |r| on exit (the recursively updated residual)
  // Safeguards (PcgSafeguards): what was detected, with the numbers.
  DirectionDrop drop_reason = DirectionDrop::none;  // why the stored directions were dropped
  int breakdown_iteration = -1;     // iteration (0-based) whose direction broke down
  double breakdown_curvature = 0;   // its p^T M p
  double gram_coupling = 0;         // max off-diagonal |G_ij| / sqrt(G_ii G_jj) of the new P
  double projection_growth = 0;     // |r| after / before the projection (before any undo)
  bool residual_grew = false;       // final |r| > max_residual_growth x initial |r|
  int directions_discarded = 0;     // new directions not stored: nearly dependent on earlier ones
                                    // (PcgSafeguards::min_relative_pivot)

  bool broke_down() const { return termination == PcgTermination::breakdown; }
  bool directions_dropped() const { return drop_reason != DirectionDrop::none; }
};

// When a solve stops: after max_iterations steps, or once |r| <= tolerance x |r| on entry, or
// once |r| <= tolerance x |b| (Algorithm 1's warm start makes |r| on entry differ from |b|; the
// solver has no b, so the caller passes its norm here and the rule does the conversion).
class StopRule {
 public:
  static StopRule iterations(int max_iterations) { return StopRule(max_iterations, 0, -1); }
  static StopRule relative_to_entry(int max_iterations, double tolerance) {
    return StopRule(max_iterations, tolerance, -1);
  }
  // tolerance <= 0: no early stop, as iterations().
  static StopRule relative_to_rhs(int max_iterations, double tolerance, double rhs_norm) {
    return StopRule(max_iterations, tolerance, rhs_norm);
  }

  int max_iterations() const { return max_iterations_; }
  double tolerance() const { return tolerance_; }
  // The |r| at which the solve stops, given |r| on entry.
  double target(double entry_residual) const;
  // What |r| is divided by in PcgIteration::relative_residual: |b| if known, else |r| on entry.
  double reference(double entry_residual) const;

 private:
  StopRule(int k, double tol, double rhs) : max_iterations_(k), tolerance_(tol), rhs_norm_(rhs) {}
  int max_iterations_;
  double tolerance_;
  double rhs_norm_;  // < 0: the tolerance is relative to |r| on entry
};

// What a monitor sees once after the projection (iteration 0) and after every step.
struct PcgIteration {
  int iteration = 0;             // steps taken so far
  double residual = 0;           // |r| (the recursively updated residual)
  double relative_residual = 0;  // |r| / StopRule::reference: |r| / |b| or |r| / |r on entry|
  double target = 0;             // the stop rule's |r| target
  double alpha = 0;              // this step's length r^T z / p^T M p (0 at iteration 0)
  double beta = 0;               // this step's r^T z / previous r^T z (0 for the first step)
  double curvature = 0;          // this step's p^T M p
};
// Called by the team's leader thread only (the other threads go on to the next barrier), so it
// may write to unsynchronised state; it must not touch c or r.
using PcgMonitor = std::function<void(const PcgIteration&)>;

// Bounds of the solver's safeguards. Defaults are far outside what a healthy MAORY or elt-half
// run shows (docs/reliability.md: coupling below 0.1, projection growth below 1.1), so they
// only act on a broken state or configuration.
struct PcgSafeguards {
  double max_gram_coupling = 0.9;       // drop P when two stored directions are this M-parallel
  double max_projection_growth = 10.0;  // undo the projection if |r| grows by more than this
  double max_residual_growth = 10.0;    // flag residual_grew above this final / initial ratio
  // Keep only the leading new directions whose Cholesky pivot of G, relative to G_jj, is at least
  // this: the squared sine of the M-angle between p_j and the span of p_1..p_(j-1) (1 for exact
  // conjugacy). Long solves (tens of directions) lose conjugacy in float32, and a nearly
  // dependent P makes G^-1 amplify the rounding of P and Q = M P until c and r disagree.
  double min_relative_pivot = 0.5;
};

template <class T>
class AugmentedPcg {
 public:
  using Operator = std::function<void(const T* in, T* out)>;

  // n unknowns; up to `capacity` stored directions (the iterations per frame).
  AugmentedPcg(std::size_t n, int capacity, const KernelTable<T>& kernels);
  // The same solver state (stored directions) driven by another variant's kernels.
  AugmentedPcg(const AugmentedPcg& state, const KernelTable<T>& kernels);

  // Solves M c = b given the warm start c and its residual r = b - M c (both updated in place),
  // until `stop` says so. c and r stay finite whenever they are finite on entry (a breakdown
  // stops before its step). `monitor`, if set, sees every iteration (PcgMonitor).
  //
  // solve_augmented: projects onto the stored directions, M-orthogonalises against them, and
  // replaces them by this solve's (Algorithm 1, line 8).
  // solve_plain: Jacobi PCG from the warm start; the stored directions are neither used nor
  // changed (the simulator's exact MAP reference, the cold solves of `fewha op solve`).
  //
  // These run the vector operations in the calling thread; apply_M may run threads of its own.
  PcgStats solve_augmented(const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                           const StopRule& stop, const PcgMonitor& monitor = {});
  PcgStats solve_plain(const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                       const StopRule& stop, const PcgMonitor& monitor = {});
  // The same on a team (core/execution.hpp): every thread of the team calls it with the same
  // arguments, apply_M runs on the same team, the vector operations on each thread's blocks.
  // Every thread returns the same stats; the result does not depend on the team size.
  // prepare(team.size()) must have been called outside the region.
  PcgStats solve_augmented(Team& team, const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                           const StopRule& stop, const PcgMonitor& monitor = {});
  PcgStats solve_plain(Team& team, const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                       const StopRule& stop, const PcgMonitor& monitor = {});
  // Per-thread scratch for teams of up to `threads` threads.
  void prepare(int threads);

  void set_safeguards(const PcgSafeguards& g) { guards_ = g; }
  const PcgSafeguards& safeguards() const { return guards_; }

  // Deferred factorisation (the reconstructor, docs/latency.md): the Gram matrix of a solve's new
  // directions and its Cholesky factor only matter for the next solve, so with `on` a solve
  // stores them unfactored and factor_pending forms them later (between frames, off the path
  // from the slopes to the commands); the next augmented solve calls it itself if nobody did.
  // The results (c, r, the directions kept) are bitwise the same either way; the Gram
  // statistics (PcgStats::gram_coupling, directions_discarded, a gram_not_spd / gram_coupling
  // drop) move to the stats of the next augmented solve, the one that uses the directions.
  void set_deferred_factorisation(bool on) { defer_ = on; }
  // Factors the directions a deferred solve left (nothing if none): every thread of the team
  // calls it; prepare(team.size()) first.
  void factor_pending(Team& team);
  bool factorisation_pending() const { return pending_ > 0; }

  // The stored directions (while a factorisation is pending: the new ones, of which it may
  // keep fewer).
  int stored_directions() const { return pending_ > 0 ? pending_ : stored_; }
  void forget_directions();
  // How many dots of n elements a TeamShared should hold at once for a solver of `capacity`
  // directions (the Gram matrix's multi-dot).
  static int multi_dots(int capacity);
  std::size_t bytes() const;

 private:
  // y = G^-1 (B^T x) for B = P or Q, m stored directions: the coefficients of the projections
  // above (w: m doubles of scratch).
  // update(i, len) runs on each run of blocks just before its B^T x partials (Team::update_dots):
  // the element-wise step that forms x, fused with the dots.
  template <class Update>
  void project_coefficients(Team& team, int m, const AlignedVector<T>& B, const T* x, double* w,
                            double* y, Update&& update) const;
  // Forms G = P^T Q of m directions (`curvatures`: the diagonal p_i^T q_i, from the steps that
  // made them) and its Cholesky factor into `gram` (m x m); `coupling`
  // gets the largest normalised off-diagonal, `keep` the number of leading directions whose
  // relative pivots pass PcgSafeguards::min_relative_pivot (their factor is the leading block of
  // `gram`). Returns none, gram_not_spd or gram_coupling.
  DirectionDrop factor_gram(Team& team, int m, const AlignedVector<T>& P,
                            const AlignedVector<T>& Q, const double* curvatures, double* gram,
                            double& coupling, int& keep) const;
  enum class Strategy { augmented, plain };
  PcgStats run(Team& team, Strategy strategy, const Operator& apply_M, const T* inv_jacobi, T* c,
               T* r, const StopRule& stop, const PcgMonitor& monitor);
  // Records that the stored directions are dropped (the caller sets its count to 0).
  static void drop(PcgStats& stats, DirectionDrop why);
  // The leader: the leading keep x keep block of an m x m factor into chol_.
  void install_factor(const double* gram, int m, int keep);

  std::size_t n_;
  int capacity_;
  const KernelTable<T>* k_;
  int stored_ = 0;
  bool defer_ = false;
  int pending_ = 0;                 // new directions in P_, Q_ awaiting factor_pending
  PcgStats gram_stats_;             // factor_pending's Gram statistics, for the next solve
  bool gram_stats_ready_ = false;
  PcgSafeguards guards_;
  // The n-vectors on 64-byte boundaries (core/aligned_vector.hpp); so is column i of P and Q
  // when n is a multiple of 16, as it is when every layer has n >= 4.
  AlignedVector<T> P_, Q_;        // stored directions, column i at i * n
  std::vector<double> chol_;      // Cholesky factor L of G = P^T Q (row-major, m x m)
  std::vector<double> curvatures_;  // p_i^T q_i of the stored directions (G's diagonal)
  AlignedVector<T> newP_, newQ_;
  std::vector<double> new_curvatures_;
  AlignedVector<T> z_, p_, q_;      // p and q of the steps beyond `capacity` (not stored)
  std::vector<std::vector<double>> scratch_;  // per thread: w, y (m each), a Gram and its dots
                                              // (m x m each)
  // per thread: a multi-dot's operands (2 m^2; scratch, so written by const members)
  mutable std::vector<std::vector<const T*>> operands_;
  // per thread: the stored directions' columns p_1..p_m, q_1..q_m (2 m) and the coefficients of
  // one multi-axpy (2 m), for Team::axpys
  std::vector<std::vector<const T*>> columns_;
  std::vector<std::vector<T>> axpy_coefficients_;
  TeamShared shared_;                         // for the serial solve
};

extern template class AugmentedPcg<float>;
extern template class AugmentedPcg<double>;

}  // namespace fewha
