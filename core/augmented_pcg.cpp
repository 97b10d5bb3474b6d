#include "core/augmented_pcg.hpp"

#include <cmath>
#include <utility>

namespace fewha {

template <class T>
AugmentedPcg<T>::AugmentedPcg(std::size_t n, int capacity, const KernelTable<T>& kernels)
    : n_(n), capacity_(capacity), k_(&kernels) {
  const std::size_t m = static_cast<std::size_t>(capacity);
  P_.resize(m * n);
  Q_.resize(m * n);
  newP_.resize(m * n);
  newQ_.resize(m * n);
  chol_.resize(m * m);
  z_.resize(n);
  p_.resize(n);
  q_.resize(n);
  w_.resize(m);
  y_.resize(m);
}

template <class T>
AugmentedPcg<T>::AugmentedPcg(const AugmentedPcg& state, const KernelTable<T>& kernels)
    : AugmentedPcg(state) {
  k_ = &kernels;
}

template <class T>
bool AugmentedPcg<T>::factor_gram() {
  const int m = stored_;
  // G_ij = (p_i^T q_j + p_j^T q_i) / 2: symmetric by construction.
  for (int i = 0; i < m; ++i)
    for (int j = 0; j <= i; ++j) {
      const T* pi = &P_[i * n_];
      const T* pj = &P_[j * n_];
      const T* qi = &Q_[i * n_];
      const T* qj = &Q_[j * n_];
      chol_[i * m + j] = 0.5 * (k_->dot(n_, pi, qj) + k_->dot(n_, pj, qi));
    }
  // In-place Cholesky G = L L^T (lower triangle).
  for (int j = 0; j < m; ++j) {
    double d = chol_[j * m + j];
    for (int k = 0; k < j; ++k) d -= chol_[j * m + k] * chol_[j * m + k];
    if (!(d > 0) || !std::isfinite(d)) return false;
    chol_[j * m + j] = std::sqrt(d);
    for (int i = j + 1; i < m; ++i) {
      double v = chol_[i * m + j];
      for (int k = 0; k < j; ++k) v -= chol_[i * m + k] * chol_[j * m + k];
      chol_[i * m + j] = v / chol_[j * m + j];
    }
  }
  return true;
}

template <class T>
void AugmentedPcg<T>::project_coefficients(const std::vector<T>& B, const T* x, double* y) const {
  const int m = stored_;
  for (int i = 0; i < m; ++i) w_[i] = k_->dot(n_, &B[i * n_], x);  // B^T x
  for (int i = 0; i < m; ++i) {                                     // L u = w
    double v = w_[i];
    for (int k = 0; k < i; ++k) v -= chol_[i * m + k] * w_[k];
    w_[i] = v / chol_[i * m + i];
  }
  for (int i = m - 1; i >= 0; --i) {                                // L^T y = u
    double v = w_[i];
    for (int k = i + 1; k < m; ++k) v -= chol_[k * m + i] * y[k];
    y[i] = v / chol_[i * m + i];
  }
}

template <class T>
PcgStats AugmentedPcg<T>::solve(const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                                int max_iterations, double rel_tol, bool augment) {
  PcgStats stats;
  const double r_initial = std::sqrt(k_->dot(n_, r, r));
  stats.initial_residual = r_initial;
  // Without augmentation this is plain PCG: the stored directions are neither used nor replaced.
  const int saved = stored_;
  if (!augment) stored_ = 0;

  // Projection onto span(P): c += P G^-1 P^T r, r -= Q G^-1 P^T r.
  if (stored_ > 0) {
    project_coefficients(P_, r, y_.data());
    for (int i = 0; i < stored_; ++i) {
      k_->axpy(n_, static_cast<T>(y_[i]), &P_[i * n_], c);
      k_->axpy(n_, static_cast<T>(-y_[i]), &Q_[i * n_], r);
    }
  }
  double r_norm = std::sqrt(k_->dot(n_, r, r));
  stats.projected_residual = r_norm;

  int new_count = 0;
  const double target = rel_tol * r_initial;
  double rz = 0;
  for (int it = 0; it < max_iterations && r_norm > target; ++it) {
    k_->pointwise_mult(n_, inv_jacobi, r, z_.data());  // z = J^-1 r
    const double rz_new = k_->dot(n_, r, z_.data());
    if (it == 0) {
      k_->copy(n_, z_.data(), p_.data());              // p = z
    } else {
      k_->xpay(n_, z_.data(), static_cast<T>(rz_new / rz), p_.data());  // p = z + beta p
    }
    rz = rz_new;
    if (stored_ > 0) {                                // p -= P G^-1 Q^T p
      project_coefficients(Q_, p_.data(), y_.data());
      for (int i = 0; i < stored_; ++i) k_->axpy(n_, static_cast<T>(-y_[i]), &P_[i * n_], p_.data());
    }
    apply_M(p_.data(), q_.data());                    // q = M p
    const double pq = k_->dot(n_, p_.data(), q_.data());
    if (!(pq > 0) || !std::isfinite(pq)) {
      stats.breakdown = true;
      break;
    }
    const double alpha = rz / pq;
    k_->axpy(n_, static_cast<T>(alpha), p_.data(), c);   // c += alpha p
    k_->axpy(n_, static_cast<T>(-alpha), q_.data(), r);  // r -= alpha q
    r_norm = std::sqrt(k_->dot(n_, r, r));
    ++stats.iterations;
    if (new_count < capacity_) {
      k_->copy(n_, p_.data(), &newP_[new_count * n_]);
      k_->copy(n_, q_.data(), &newQ_[new_count * n_]);
      ++new_count;
    }
  }
  stats.final_residual = r_norm;
  if (!augment) {
    stored_ = saved;
  } else if (new_count > 0) {
    // This solve's directions replace the stored ones (Algorithm 1: P^(i+1), Q^(i+1)).
    std::swap(P_, newP_);
    std::swap(Q_, newQ_);
    stored_ = new_count;
    if (!factor_gram()) {
      stored_ = 0;
      stats.directions_dropped = true;
    }
  }
  return stats;
}

template <class T>
std::size_t AugmentedPcg<T>::bytes() const {
  return sizeof(T) * (P_.size() + Q_.size() + newP_.size() + newQ_.size() + z_.size() +
                      p_.size() + q_.size()) +
         sizeof(double) * (chol_.size() + w_.size() + y_.size());
}

template class AugmentedPcg<float>;
template class AugmentedPcg<double>;

}  // namespace fewha
