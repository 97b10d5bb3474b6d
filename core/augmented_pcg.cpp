#include "core/augmented_pcg.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace fewha {

const char* to_string(DirectionDrop reason) {
  switch (reason) {
    case DirectionDrop::none: return "none";
    case DirectionDrop::gram_not_spd: return "Gram matrix P^T Q not positive definite";
    case DirectionDrop::gram_coupling: return "stored directions coupled (lost conjugacy)";
    case DirectionDrop::breakdown: return "PCG breakdown (p^T M p <= 0 or not finite)";
    case DirectionDrop::projection_rejected: return "projection onto the stored directions rejected";
    case DirectionDrop::non_finite_residual: return "residual not finite on entry";
  }
  return "unknown";
}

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
DirectionDrop AugmentedPcg<T>::factor_gram(double& coupling) {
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
  // Loss of conjugacy, normalised: |G_ij| / sqrt(G_ii G_jj) is the cosine of the angle between
  // p_i and p_j in the M inner product (0 for exact conjugacy, 1 for parallel directions).
  coupling = 0;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < i; ++j) {
      const double dd = chol_[i * m + i] * chol_[j * m + j];
      const double cij = dd > 0 ? std::fabs(chol_[i * m + j]) / std::sqrt(dd)
                                : std::numeric_limits<double>::infinity();
      coupling = std::max(coupling, cij);
    }
  // In-place Cholesky G = L L^T (lower triangle).
  for (int j = 0; j < m; ++j) {
    double d = chol_[j * m + j];
    for (int k = 0; k < j; ++k) d -= chol_[j * m + k] * chol_[j * m + k];
    if (!(d > 0) || !std::isfinite(d)) return DirectionDrop::gram_not_spd;
    chol_[j * m + j] = std::sqrt(d);
    for (int i = j + 1; i < m; ++i) {
      double v = chol_[i * m + j];
      for (int k = 0; k < j; ++k) v -= chol_[i * m + k] * chol_[j * m + k];
      chol_[i * m + j] = v / chol_[j * m + j];
    }
  }
  if (!(coupling <= guards_.max_gram_coupling)) return DirectionDrop::gram_coupling;
  return DirectionDrop::none;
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
  stats.projected_residual = stats.final_residual = r_initial;
  // A non-finite residual cannot be repaired here (the solver has no b): leave c and r as they
  // are, forget the directions and let the caller restore a consistent state.
  if (!std::isfinite(r_initial)) {
    stats.non_finite_residual = true;
    if (augment) drop(stats, DirectionDrop::non_finite_residual);
    return stats;
  }
  // Without augmentation this is plain PCG: the stored directions are neither used nor replaced.
  const int saved = stored_;
  if (!augment) stored_ = 0;

  // Projection onto span(P): c += P G^-1 P^T r, r -= Q G^-1 P^T r.
  double r_norm = r_initial;
  if (stored_ > 0) {
    project_coefficients(P_, r, y_.data());
    bool finite = true;
    for (int i = 0; i < stored_; ++i) finite = finite && std::isfinite(y_[i]);
    if (finite) {
      for (int i = 0; i < stored_; ++i) {
        k_->axpy(n_, static_cast<T>(y_[i]), &P_[i * n_], c);
        k_->axpy(n_, static_cast<T>(-y_[i]), &Q_[i * n_], r);
      }
      r_norm = std::sqrt(k_->dot(n_, r, r));
      stats.projection_growth = r_initial > 0 ? r_norm / r_initial : 0;
    }
    // The projection minimises the error in the M norm, which may raise |r| a little but never
    // by a large factor for directions that still are what they claim; if it does, undo it
    // (the same axpys with the opposite sign) and continue as plain PCG.
    if (!finite || !std::isfinite(r_norm) ||
        r_norm > guards_.max_projection_growth * r_initial) {
      if (finite) {
        for (int i = 0; i < stored_; ++i) {
          k_->axpy(n_, static_cast<T>(-y_[i]), &P_[i * n_], c);
          k_->axpy(n_, static_cast<T>(y_[i]), &Q_[i * n_], r);
        }
      }
      if (!finite) stats.projection_growth = std::numeric_limits<double>::infinity();
      stats.projection_rejected = true;
      drop(stats, DirectionDrop::projection_rejected);
      r_norm = std::sqrt(k_->dot(n_, r, r));
    }
  }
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
    if (!(pq > 0) || !std::isfinite(pq) || !std::isfinite(rz)) {
      // Zero or negative curvature (M not SPD: a broken configuration or operator) or an
      // overflow: stop before the step, so c and r keep the last good iterate.
      stats.breakdown = true;
      stats.breakdown_iteration = it;
      stats.breakdown_curvature = pq;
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
  stats.residual_grew = !(r_norm <= guards_.max_residual_growth * r_initial);
  if (!augment) {
    stored_ = saved;
  } else if (stats.breakdown) {
    // Directions built next to a breakdown (or the stored ones that fed it) are not trusted.
    drop(stats, DirectionDrop::breakdown);
  } else if (new_count > 0) {
    // This solve's directions replace the stored ones (Algorithm 1: P^(i+1), Q^(i+1)).
    std::swap(P_, newP_);
    std::swap(Q_, newQ_);
    stored_ = new_count;
    const DirectionDrop why = factor_gram(stats.gram_coupling);
    if (why != DirectionDrop::none) drop(stats, why);
  }
  return stats;
}

template <class T>
void AugmentedPcg<T>::drop(PcgStats& stats, DirectionDrop why) {
  stored_ = 0;
  stats.directions_dropped = true;
  if (stats.drop_reason == DirectionDrop::none) stats.drop_reason = why;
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
