// Augmented preconditioned conjugate gradients with warm restart (DESIGN.md 2.6; Erhel and
// Guyomarc'h 2000; Ramlau and Stadler 2021; line 7 of the paper's Algorithm 1).
//
// The search directions P = [p_1..p_m] of the previous frame and Q = M P are kept; they are
// M-conjugate, so P^T Q is diagonal. Each solve first projects the warm start onto span(P):
//   c += P (P^T Q)^-1 P^T r,   r -= Q (P^T Q)^-1 P^T r,
// then runs PCG with z = J^-1 r, M-orthogonalising every new direction against P:
//   p = z + beta p - P (P^T Q)^-1 Q^T z.
// One application of M per iteration. The directions of this solve replace the stored ones.
#pragma once

#include <cstddef>
#include <functional>
#include <vector>

#include "kernels/kernel_table.hpp"

namespace fewha {

struct PcgStats {
  int iterations = 0;
  double initial_residual = 0;    // |r| on entry, before the projection
  double projected_residual = 0;  // |r| after the projection onto the stored directions
  double final_residual = 0;      // |r| on exit (the recursively updated residual)
  bool breakdown = false;         // p^T M p <= 0 or not finite: stopped early
};

template <class T>
class AugmentedPcg {
 public:
  using Operator = std::function<void(const T* in, T* out)>;

  // n unknowns; up to `capacity` stored directions (the iterations per frame).
  AugmentedPcg(std::size_t n, int capacity, const KernelTable<T>& kernels);

  // Solves M c = b given the warm start c and its residual r = b - M c (both updated in place).
  // Stops after max_iterations or when |r| <= rel_tol |r_initial|. With `augment` the stored
  // directions are used and replaced by this solve's; without, they are left untouched.
  PcgStats solve(const Operator& apply_M, const T* inv_jacobi, T* c, T* r, int max_iterations,
                 double rel_tol = 0.0, bool augment = true);

  int stored_directions() const { return stored_; }
  void forget_directions() { stored_ = 0; }
  std::size_t bytes() const;

 private:
  // Projects x onto the M-complement of the first `count` stored directions:
  // x -= sum_i (q_i^T x / d_i) p_i.
  void orthogonalise_against_stored(T* x, int count) const;

  std::size_t n_;
  int capacity_;
  const KernelTable<T>& k_;
  int stored_ = 0;
  std::vector<T> P_, Q_;          // stored directions, column i at i * n
  std::vector<double> pq_;        // d_i = p_i^T q_i
  std::vector<T> newP_, newQ_;
  std::vector<double> new_pq_;
  std::vector<T> z_, p_, q_;
};

extern template class AugmentedPcg<float>;
extern template class AugmentedPcg<double>;

}  // namespace fewha
