#include "core/augmented_pcg.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "core/markers.hpp"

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
    : n_(n), capacity_(capacity), k_(&kernels), shared_(n) {
  const std::size_t m = static_cast<std::size_t>(capacity);
  P_.resize(m * n);
  Q_.resize(m * n);
  newP_.resize(m * n);
  newQ_.resize(m * n);
  chol_.resize(m * m);
  z_.resize(n);
  p_.resize(n);
  q_.resize(n);
  prepare(1);
}

template <class T>
AugmentedPcg<T>::AugmentedPcg(const AugmentedPcg& state, const KernelTable<T>& kernels)
    : AugmentedPcg(state) {
  k_ = &kernels;
}

template <class T>
void AugmentedPcg<T>::prepare(int threads) {
  const std::size_t m = static_cast<std::size_t>(capacity_);
  if (static_cast<int>(scratch_.size()) < threads)
    scratch_.resize(threads, std::vector<double>(m * m + 2 * m));
}

template <class T>
DirectionDrop AugmentedPcg<T>::factor_gram(Team& team, int m, const std::vector<T>& P,
                                           const std::vector<T>& Q, double* gram,
                                           double& coupling) const {
  // G_ij = (p_i^T q_j + p_j^T q_i) / 2: symmetric by construction.
  for (int i = 0; i < m; ++i)
    for (int j = 0; j <= i; ++j) {
      const T* pi = &P[i * n_];
      const T* pj = &P[j * n_];
      const T* qi = &Q[i * n_];
      const T* qj = &Q[j * n_];
      gram[i * m + j] = 0.5 * (team.dot(*k_, n_, pi, qj) + team.dot(*k_, n_, pj, qi));
    }
  // Loss of conjugacy, normalised: |G_ij| / sqrt(G_ii G_jj) is the cosine of the angle between
  // p_i and p_j in the M inner product (0 for exact conjugacy, 1 for parallel directions).
  coupling = 0;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < i; ++j) {
      const double dd = gram[i * m + i] * gram[j * m + j];
      const double cij = dd > 0 ? std::fabs(gram[i * m + j]) / std::sqrt(dd)
                                : std::numeric_limits<double>::infinity();
      coupling = std::max(coupling, cij);
    }
  // In-place Cholesky G = L L^T (lower triangle).
  for (int j = 0; j < m; ++j) {
    double d = gram[j * m + j];
    for (int k = 0; k < j; ++k) d -= gram[j * m + k] * gram[j * m + k];
    if (!(d > 0) || !std::isfinite(d)) return DirectionDrop::gram_not_spd;
    gram[j * m + j] = std::sqrt(d);
    for (int i = j + 1; i < m; ++i) {
      double v = gram[i * m + j];
      for (int k = 0; k < j; ++k) v -= gram[i * m + k] * gram[j * m + k];
      gram[i * m + j] = v / gram[j * m + j];
    }
  }
  if (!(coupling <= guards_.max_gram_coupling)) return DirectionDrop::gram_coupling;
  return DirectionDrop::none;
}

template <class T>
void AugmentedPcg<T>::project_coefficients(Team& team, int m, const std::vector<T>& B, const T* x,
                                           double* w, double* y) const {
  for (int i = 0; i < m; ++i) w[i] = team.dot(*k_, n_, &B[i * n_], x);  // B^T x
  for (int i = 0; i < m; ++i) {                                          // L u = w
    double v = w[i];
    for (int k = 0; k < i; ++k) v -= chol_[i * m + k] * w[k];
    w[i] = v / chol_[i * m + i];
  }
  for (int i = m - 1; i >= 0; --i) {                                     // L^T y = u
    double v = w[i];
    for (int k = i + 1; k < m; ++k) v -= chol_[k * m + i] * y[k];
    y[i] = v / chol_[i * m + i];
  }
}

template <class T>
PcgStats AugmentedPcg<T>::solve(const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                                int max_iterations, double rel_tol, bool augment) {
  // The vector operations on one thread; apply_M is not told of this team, so an operator that
  // runs threads of its own (Tomography) still does.
  Team team(0, 1, shared_);
  return solve(team, apply_M, inv_jacobi, c, r, max_iterations, rel_tol, augment);
}

template <class T>
PcgStats AugmentedPcg<T>::solve(Team& team, const Operator& apply_M, const T* inv_jacobi, T* c,
                                T* r, int max_iterations, double rel_tol, bool augment) {
  FEWHA_REGION(markers::kVectorOps);  // exclusive: M counts in its phase regions
  // Every thread runs this loop; the scalars (dots, alpha, beta, the stop rule) are the same on
  // all of them, so they take the same branches. Shared state (stored_, P_, Q_, chol_) is only
  // read until the leader updates it at the end, between barriers.
  const KernelTable<T>& k = *k_;
  double* w = scratch_[team.thread()].data();
  double* y = w + capacity_;
  double* gram = y + capacity_;
  // Without augmentation this is plain PCG: the stored directions are neither used nor replaced.
  int stored = augment ? stored_ : 0;
  PcgStats stats;
  const double r_initial = std::sqrt(team.dot(k, n_, r, r));
  stats.initial_residual = r_initial;
  stats.projected_residual = stats.final_residual = r_initial;
  // A non-finite residual cannot be repaired here (the solver has no b): leave c and r as they
  // are, forget the directions and let the caller restore a consistent state.
  if (!std::isfinite(r_initial)) {
    stats.non_finite_residual = true;
    if (augment) {
      drop(stats, DirectionDrop::non_finite_residual);
      if (team.leader()) stored_ = 0;
    }
    team.barrier();
    return stats;
  }

  // Projection onto span(P): c += P G^-1 P^T r, r -= Q G^-1 P^T r.
  double r_norm = r_initial;
  if (stored > 0) {
    project_coefficients(team, stored, P_, r, w, y);
    bool finite = true;
    for (int i = 0; i < stored; ++i) finite = finite && std::isfinite(y[i]);
    if (finite) {
      for (int i = 0; i < stored; ++i) {
        team.axpy(k, n_, static_cast<T>(y[i]), &P_[i * n_], c);
        team.axpy(k, n_, static_cast<T>(-y[i]), &Q_[i * n_], r);
      }
      r_norm = std::sqrt(team.dot(k, n_, r, r));
      stats.projection_growth = r_initial > 0 ? r_norm / r_initial : 0;
    }
    // The projection minimises the error in the M norm, which may raise |r| a little but never
    // by a large factor for directions that still are what they claim; if it does, undo it
    // (the same axpys with the opposite sign) and continue as plain PCG.
    if (!finite || !std::isfinite(r_norm) ||
        r_norm > guards_.max_projection_growth * r_initial) {
      if (finite) {
        for (int i = 0; i < stored; ++i) {
          team.axpy(k, n_, static_cast<T>(-y[i]), &P_[i * n_], c);
          team.axpy(k, n_, static_cast<T>(y[i]), &Q_[i * n_], r);
        }
      }
      if (!finite) stats.projection_growth = std::numeric_limits<double>::infinity();
      stats.projection_rejected = true;
      drop(stats, DirectionDrop::projection_rejected);
      stored = 0;
      r_norm = std::sqrt(team.dot(k, n_, r, r));
    }
  }
  stats.projected_residual = r_norm;

  int new_count = 0;
  const double target = rel_tol * r_initial;
  double rz = 0;
  for (int it = 0; it < max_iterations && r_norm > target; ++it) {
    const double rz_new = team.precondition_dot(k, n_, inv_jacobi, r, z_.data());  // z = J^-1 r
    if (it == 0) {
      team.copy(k, n_, z_.data(), p_.data());                                         // p = z
    } else {
      team.xpay(k, n_, z_.data(), static_cast<T>(rz_new / rz), p_.data());  // p = z + beta p
    }
    rz = rz_new;
    if (stored > 0) {                                   // p -= P G^-1 Q^T p
      project_coefficients(team, stored, Q_, p_.data(), w, y);
      for (int i = 0; i < stored; ++i)
        team.axpy(k, n_, static_cast<T>(-y[i]), &P_[i * n_], p_.data());
    }
    apply_M(p_.data(), q_.data());                      // q = M p (on the team)
    const double pq = team.dot(k, n_, p_.data(), q_.data());
    if (!(pq > 0) || !std::isfinite(pq) || !std::isfinite(rz)) {
      // Zero or negative curvature (M not SPD: a broken configuration or operator) or an
      // overflow: stop before the step, so c and r keep the last good iterate.
      stats.breakdown = true;
      stats.breakdown_iteration = it;
      stats.breakdown_curvature = pq;
      break;
    }
    const double alpha = rz / pq;
    team.axpy(k, n_, static_cast<T>(alpha), p_.data(), c);   // c += alpha p
    team.axpy(k, n_, static_cast<T>(-alpha), q_.data(), r);  // r -= alpha q
    r_norm = std::sqrt(team.dot(k, n_, r, r));
    ++stats.iterations;
    if (new_count < capacity_) {
      team.copy(k, n_, p_.data(), &newP_[new_count * n_]);
      team.copy(k, n_, q_.data(), &newQ_[new_count * n_]);
      ++new_count;
    }
  }
  stats.final_residual = r_norm;
  stats.residual_grew = !(r_norm <= guards_.max_residual_growth * r_initial);

  // The stored directions after this solve, decided alike on every thread, written by the leader.
  int keep = augment ? stored : stored_;
  bool replace = false;
  if (augment && stats.breakdown) {
    // Directions built next to a breakdown (or the stored ones that fed it) are not trusted.
    drop(stats, DirectionDrop::breakdown);
    keep = 0;
  } else if (augment && new_count > 0) {
    // This solve's directions replace the stored ones (Algorithm 1: P^(i+1), Q^(i+1)).
    replace = true;
    keep = new_count;
    const DirectionDrop why = factor_gram(team, new_count, newP_, newQ_, gram, stats.gram_coupling);
    if (why != DirectionDrop::none) {
      drop(stats, why);
      keep = 0;
    }
  }
  team.barrier();  // every thread is done reading P_, Q_, chol_ and writing newP_, newQ_
  if (team.leader()) {
    if (replace) {
      std::swap(P_, newP_);
      std::swap(Q_, newQ_);
      std::copy(gram, gram + static_cast<std::size_t>(new_count) * new_count, chol_.begin());
    }
    stored_ = keep;
  }
  team.barrier();
  return stats;
}

template <class T>
void AugmentedPcg<T>::drop(PcgStats& stats, DirectionDrop why) {
  stats.directions_dropped = true;
  if (stats.drop_reason == DirectionDrop::none) stats.drop_reason = why;
}

template <class T>
std::size_t AugmentedPcg<T>::bytes() const {
  std::size_t scratch = 0;
  for (const auto& s : scratch_) scratch += s.size();
  return sizeof(T) * (P_.size() + Q_.size() + newP_.size() + newQ_.size() + z_.size() +
                      p_.size() + q_.size()) +
         sizeof(double) * (chol_.size() + scratch);
}

template class AugmentedPcg<float>;
template class AugmentedPcg<double>;

}  // namespace fewha
