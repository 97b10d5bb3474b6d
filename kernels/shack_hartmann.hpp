// Shack-Hartmann operator Gamma and its adjoint (docs/mathematics.md, "Shack-Hartmann Gamma"), difference form without 1/d:
//   s^x_ij = ((phi_{i,j+1} - phi_{i,j}) + (phi_{i+1,j+1} - phi_{i+1,j})) / 2
//   s^y_ij = ((phi_{i+1,j} - phi_{i,j}) + (phi_{i+1,j+1} - phi_{i,j+1})) / 2
// on the (n_sub+1)^2 corner grid (row i = y, column j = x). The paper prints the second term of
// s^y as a diagonal difference; that is a typo. Slopes are ordered: all s^x of the active
// subapertures in row-major order, then all s^y.
#pragma once

#include <vector>

namespace fewha::kernels {

// A run of consecutive active subapertures in one row: columns col .. col + length - 1 of row
// `row`, active indices first .. first + length - 1.
struct ActiveRun {
  int row = 0, col = 0, length = 0, first = 0;
};

// A piece of one corner row i of Gamma^T (derived by finalize_plan): corners col .. col +
// length - 1, which read the columns c - 1 and c of subaperture rows i - 1 (up) and i (down).
// The pieces of a row cover it left to right, so that the SIMD variants stream each row straight
// from the slopes (no expanded rows, no per-corner tests):
//  kZero: no active subaperture touches the corners (they are +0); length >= 8.
//  kPlain: length >= 8; each of the two rows is read at both columns of every corner, from one
//    run (up_here / down_here = 1), or not at all (0).
//  kEdge: length <= 8, the rest: bit k of up_left / up_here is set when corner col + k reads
//    column col + k - 1 / col + k of the up row (inactive columns read as 0), likewise down.
// A piece reads at most one run of each row: column c's slope is up_at + c, down_at + c.
struct AdjointPiece {
  enum Kind : unsigned char { kZero, kPlain, kEdge };
  int col = 0, length = 0;
  int up_at = 0, down_at = 0;
  Kind kind = kZero;
  unsigned char up_left = 0, up_here = 0, down_left = 0, down_here = 0;
};

struct ShackHartmannPlan {
  int n_sub = 0;            // subapertures across; the phase grid is (n_sub+1)^2
  std::vector<int> active;  // row-major indices i * n_sub + j of active subapertures, ascending
  int n_active() const { return static_cast<int>(active.size()); }

  // Derived by finalize_plan for the SIMD and threaded variants (a variant given a plan without
  // it, runs_for_n_active != n_active(), falls back to the reference). Re-run after editing.
  std::vector<ActiveRun> runs;  // row-major
  std::vector<int> row_runs;    // n_sub + 1 entries: runs of row i are [row_runs[i], row_runs[i+1])
  // Gamma^T's pieces of corner row i: [row_pieces[i], row_pieces[i + 1]) (n_sub + 2 entries).
  std::vector<AdjointPiece> adjoint_pieces;
  std::vector<int> row_pieces;
  int runs_for_n_active = -1;
};

// Fills runs, row_runs, adjoint_pieces and row_pieces from n_sub and active; throws std::invalid_argument if `active` is not
// ascending or leaves [0, n_sub^2).
void finalize_plan(ShackHartmannPlan& plan);

// slopes[0 .. 2 n_active) = Gamma phase (overwritten)
template <class T>
void shack_hartmann(const ShackHartmannPlan& plan, const T* phase, T* slopes);

// phase[0 .. (n_sub+1)^2) = Gamma^T slopes (overwritten)
template <class T>
void shack_hartmann_adjoint(const ShackHartmannPlan& plan, const T* slopes, T* phase);

// The same on subaperture rows [r0, r1) (Gamma: the slopes of their active subapertures) and on
// corner rows [r0, r1) of the phase grid (Gamma^T, those rows overwritten): the tiles of the
// threaded schedules (kernels/kernel_table.hpp).
template <class T>
void shack_hartmann_rows(const ShackHartmannPlan& plan, const T* phase, T* slopes, int r0, int r1);
template <class T>
void shack_hartmann_adjoint_rows(const ShackHartmannPlan& plan, const T* slopes, T* phase, int r0,
                                 int r1);

// Members first .. first + length - 1 of a big subaperture (consecutive fine active indices).
struct MemberRun {
  int first = 0, length = 0;
};

// The low-order NGS sensor: each of its slopes is the mean of the fine slopes of the active fine
// subapertures inside its big subaperture. Fine slopes are [x of fine active; y of fine active];
// coarse slopes are [x of big active; y of big active].
struct NgsBinningPlan {
  int n_fine_active = 0;
  std::vector<std::vector<int>> members;  // per active big subaperture: fine active indices
  int n_big_active() const { return static_cast<int>(members.size()); }

  // Derived by finalize_ngs_binning for the variants: B and B^T over runs of members, B^T
  // writing each fine slope once instead of zeroing and adding (valid while derived_ready();
  // otherwise the variants take their general path). Re-run after editing.
  bool disjoint = false;     // no fine index in two big subapertures, none twice in one
  std::vector<int> unbinned; // fine active indices in no big subaperture, ascending
  // The members of big subaperture b, in their order, as maximal runs of consecutive fine
  // indices (one per fine row inside it): member_runs[big_runs[b] .. big_runs[b + 1]), so that
  // the variants read and write fine slopes contiguously, without index loads or gathers.
  std::vector<MemberRun> member_runs;
  std::vector<int> big_runs;  // n_big_active() + 1 entries
  int derived_for_n_fine = -1, derived_for_n_big = -1;
  bool derived_ready() const {
    return derived_for_n_fine == n_fine_active && derived_for_n_big == n_big_active() &&
           big_runs.size() == members.size() + 1;
  }
};

// Fills the derived fields of `plan`; throws std::invalid_argument for a member outside
// [0, n_fine_active).
void finalize_ngs_binning(NgsBinningPlan& plan);

// coarse = B fine (overwritten)
template <class T>
void ngs_bin(const NgsBinningPlan& plan, const T* fine, T* coarse);

// fine = B^T coarse (overwritten)
template <class T>
void ngs_bin_adjoint(const NgsBinningPlan& plan, const T* coarse, T* fine);

}  // namespace fewha::kernels
