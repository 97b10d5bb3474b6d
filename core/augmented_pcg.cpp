#include "core/augmented_pcg.hpp"

#include <cmath>
#include <utility>

namespace fewha {

template <class T>
AugmentedPcg<T>::AugmentedPcg(std::size_t n, int capacity, const KernelTable<T>& kernels)
    : n_(n), capacity_(capacity), k_(kernels) {
  const std::size_t m = static_cast<std::size_t>(capacity);
  P_.resize(m * n);
  Q_.resize(m * n);
  newP_.resize(m * n);
  newQ_.resize(m * n);
  pq_.resize(m);
  new_pq_.resize(m);
  z_.resize(n);
  p_.resize(n);
  q_.resize(n);
}

template <class T>
void AugmentedPcg<T>::orthogonalise_against_stored(T* x, int count) const {
  for (int i = 0; i < count; ++i) {
    const T* p_i = &P_[static_cast<std::size_t>(i) * n_];
    const T* q_i = &Q_[static_cast<std::size_t>(i) * n_];
    const double gamma = k_.dot(n_, q_i, x) / pq_[i];
    k_.axpy(n_, static_cast<T>(-gamma), p_i, x);
  }
}

template <class T>
PcgStats AugmentedPcg<T>::solve(const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                                int max_iterations, double rel_tol, bool augment) {
  PcgStats stats;
  const double r_initial = std::sqrt(k_.dot(n_, r, r));
  stats.initial_residual = r_initial;
  // Without augmentation this is plain PCG: the stored directions are neither used nor replaced.
  const int use = augment ? stored_ : 0;

  // Projection onto span(P): c += P (P^T Q)^-1 P^T r, r -= Q (P^T Q)^-1 P^T r.
  for (int i = 0; i < use; ++i) {
    const T* p_i = &P_[static_cast<std::size_t>(i) * n_];
    const T* q_i = &Q_[static_cast<std::size_t>(i) * n_];
    const double gamma = k_.dot(n_, p_i, r) / pq_[i];
    k_.axpy(n_, static_cast<T>(gamma), p_i, c);
    k_.axpy(n_, static_cast<T>(-gamma), q_i, r);
  }
  double r_norm = std::sqrt(k_.dot(n_, r, r));
  stats.projected_residual = r_norm;
  stats.final_residual = r_norm;

  int new_count = 0;
  const double target = rel_tol * r_initial;
  double rz = 0;
  for (int it = 0; it < max_iterations && r_norm > target; ++it) {
    k_.pointwise_mult(n_, inv_jacobi, r, z_.data());  // z = J^-1 r
    const double rz_new = k_.dot(n_, r, z_.data());
    if (it == 0) {
      k_.copy(n_, z_.data(), p_.data());              // p = z
    } else {
      k_.xpay(n_, z_.data(), static_cast<T>(rz_new / rz), p_.data());  // p = z + beta p
    }
    rz = rz_new;
    orthogonalise_against_stored(p_.data(), use);     // p -= P (P^T Q)^-1 Q^T p
    apply_M(p_.data(), q_.data());                    // q = M p
    const double pq = k_.dot(n_, p_.data(), q_.data());
    if (!(pq > 0) || !std::isfinite(pq)) {
      stats.breakdown = true;
      break;
    }
    const double alpha = rz / pq;
    k_.axpy(n_, static_cast<T>(alpha), p_.data(), c);   // c += alpha p
    k_.axpy(n_, static_cast<T>(-alpha), q_.data(), r);  // r -= alpha q
    r_norm = std::sqrt(k_.dot(n_, r, r));
    ++stats.iterations;
    if (new_count < capacity_) {
      k_.copy(n_, p_.data(), &newP_[static_cast<std::size_t>(new_count) * n_]);
      k_.copy(n_, q_.data(), &newQ_[static_cast<std::size_t>(new_count) * n_]);
      new_pq_[new_count] = pq;
      ++new_count;
    }
  }
  stats.final_residual = r_norm;
  if (augment && new_count > 0) {
    // This solve's directions replace the stored ones (Algorithm 1: P^(i+1), Q^(i+1)).
    std::swap(P_, newP_);
    std::swap(Q_, newQ_);
    std::swap(pq_, new_pq_);
    stored_ = new_count;
  }
  return stats;
}

template <class T>
std::size_t AugmentedPcg<T>::bytes() const {
  return sizeof(T) * (P_.size() + Q_.size() + newP_.size() + newQ_.size() + z_.size() +
                      p_.size() + q_.size()) +
         sizeof(double) * (pq_.size() + new_pq_.size());
}

template class AugmentedPcg<float>;
template class AugmentedPcg<double>;

}  // namespace fewha
