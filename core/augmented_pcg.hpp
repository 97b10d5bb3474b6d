// Augmented preconditioned conjugate gradients with warm restart (DESIGN.md 2.6; Erhel and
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
  bool directions_dropped = false;  // the stored directions had lost conjugacy (G not SPD)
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
  PcgStats solve(const Operator& apply_M, const T* inv_jacobi, T* c, T* r, int max_iterations,
                 double rel_tol = 0.0, bool augment = true);

  int stored_directions() const { return stored_; }
  void forget_directions() { stored_ = 0; }
  std::size_t bytes() const;

 private:
  // y = G^-1 (B^T x) for B = P or Q: the coefficients of the projections above.
  void project_coefficients(const std::vector<T>& B, const T* x, double* y) const;
  // Forms G = P^T Q of the stored directions and its Cholesky factor; false if not SPD.
  bool factor_gram();

  std::size_t n_;
  int capacity_;
  const KernelTable<T>* k_;
  int stored_ = 0;
  std::vector<T> P_, Q_;          // stored directions, column i at i * n
  std::vector<double> chol_;      // Cholesky factor L of G = P^T Q (row-major, m x m)
  std::vector<T> newP_, newQ_;
  std::vector<T> z_, p_, q_;
  mutable std::vector<double> w_, y_;
};

extern template class AugmentedPcg<float>;
extern template class AugmentedPcg<double>;

}  // namespace fewha
