// Shack-Hartmann operator Gamma and its adjoint (DESIGN.md 2.3), difference form without 1/d:
//   s^x_ij = ((phi_{i,j+1} - phi_{i,j}) + (phi_{i+1,j+1} - phi_{i+1,j})) / 2
//   s^y_ij = ((phi_{i+1,j} - phi_{i,j}) + (phi_{i+1,j+1} - phi_{i,j+1})) / 2
// on the (n_sub+1)^2 corner grid (row i = y, column j = x). The paper prints the second term of
// s^y as a diagonal difference; that is a typo. Slopes are ordered: all s^x of the active
// subapertures in row-major order, then all s^y.
#pragma once

#include <vector>

namespace fewha::kernels {

struct ShackHartmannPlan {
  int n_sub = 0;            // subapertures across; the phase grid is (n_sub+1)^2
  std::vector<int> active;  // row-major indices i * n_sub + j of active subapertures, ascending
  int n_active() const { return static_cast<int>(active.size()); }
};

// slopes[0 .. 2 n_active) = Gamma phase (overwritten)
template <class T>
void shack_hartmann(const ShackHartmannPlan& plan, const T* phase, T* slopes);

// phase[0 .. (n_sub+1)^2) = Gamma^T slopes (overwritten)
template <class T>
void shack_hartmann_adjoint(const ShackHartmannPlan& plan, const T* slopes, T* phase);

// The low-order NGS sensor: each of its slopes is the mean of the fine slopes of the active fine
// subapertures inside its big subaperture. Fine slopes are [x of fine active; y of fine active];
// coarse slopes are [x of big active; y of big active].
struct NgsBinningPlan {
  int n_fine_active = 0;
  std::vector<std::vector<int>> members;  // per active big subaperture: fine active indices
  int n_big_active() const { return static_cast<int>(members.size()); }
};

// coarse = B fine (overwritten)
template <class T>
void ngs_bin(const NgsBinningPlan& plan, const T* fine, T* coarse);

// fine = B^T coarse (overwritten)
template <class T>
void ngs_bin_adjoint(const NgsBinningPlan& plan, const T* coarse, T* fine);

}  // namespace fewha::kernels
