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

const char* to_string(PcgTermination reason) {
  switch (reason) {
    case PcgTermination::iteration_limit: return "iteration limit";
    case PcgTermination::converged: return "converged";
    case PcgTermination::breakdown: return "PCG breakdown (p^T M p <= 0 or not finite)";
    case PcgTermination::non_finite_residual: return "residual not finite on entry";
  }
  return "unknown";
}

double StopRule::target(double entry_residual) const {
  if (!(tolerance_ > 0)) return 0.0;
  if (rhs_norm_ < 0) return tolerance_ * entry_residual;
  // tol |b| through the ratio to |r| on entry, as the callers converted it before the rule
  // existed: the stop decisions (and so the results) stay bitwise what they were.
  const double rel = entry_residual > 0 ? tolerance_ * rhs_norm_ / entry_residual : 1.0;
  return rel * entry_residual;
}

double StopRule::reference(double entry_residual) const {
  return rhs_norm_ < 0 ? entry_residual : rhs_norm_;
}

template <class T>
AugmentedPcg<T>::AugmentedPcg(std::size_t n, int capacity, const KernelTable<T>& kernels)
    : n_(n), capacity_(capacity), k_(&kernels), shared_(n, multi_dots(capacity)) {
  const std::size_t m = static_cast<std::size_t>(capacity);
  P_.resize(m * n);
  Q_.resize(m * n);
  newP_.resize(m * n);
  newQ_.resize(m * n);
  chol_.resize(m * m);
  curvatures_.resize(m);
  new_curvatures_.resize(m);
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
    scratch_.resize(threads, std::vector<double>(2 * m * m + 2 * m));
  if (static_cast<int>(operands_.size()) < threads)
    operands_.resize(threads, std::vector<const T*>(2 * m * m));
  if (static_cast<int>(columns_.size()) < threads)
    columns_.resize(threads, std::vector<const T*>(2 * m));
  if (static_cast<int>(axpy_coefficients_.size()) < threads)
    axpy_coefficients_.resize(threads, std::vector<T>(2 * m));
}

template <class T>
int AugmentedPcg<T>::multi_dots(int capacity) {
  // The Gram matrix's m^2 dots at once, up to a bound on the partials' memory (more dots take
  // more passes, with the same results).
  return std::min(capacity * capacity, 64);
}

template <class T>
DirectionDrop AugmentedPcg<T>::factor_gram(Team& team, int m, const AlignedVector<T>& P,
                                           const AlignedVector<T>& Q, const double* curvatures,
                                           double* gram, double& coupling, int& keep) const {
  // G_ij = (p_i^T q_j + p_j^T q_i) / 2: symmetric by construction. The diagonal G_ii = p_i^T q_i
  // is step i's curvature, kept with the direction (the same bits: team.dot's value). The
  // m (m - 1) products p_i^T q_j, i != j, in one multi-dot (each block of P and Q read once,
  // p_i widened once for its m - 1 dots), each the value team.dot would give.
  const T** x = operands_[team.thread()].data();
  const T** y = x + m * m;
  double* d = gram + m * m;  // scratch after the m x m Gram: p_i^T q_j at i (m - 1) + j - (j > i)
  int count = 0;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j)
      if (j != i) {
        x[count] = &P[i * n_];
        y[count] = &Q[j * n_];
        ++count;
      }
  team.dots(*k_, n_, count, x, y, d);
  auto pq = [&](int i, int j) { return d[i * (m - 1) + j - (j > i)]; };
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < i; ++j) gram[i * m + j] = 0.5 * (pq(i, j) + pq(j, i));
    gram[i * m + i] = curvatures[i];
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
  // In-place Cholesky G = L L^T (lower triangle). The pivot d_j / G_jj is the part of p_j's
  // M-norm that the earlier directions do not already span.
  keep = m;
  for (int j = 0; j < m; ++j) {
    const double g_jj = gram[j * m + j];
    double d = g_jj;
    for (int k = 0; k < j; ++k) d -= gram[j * m + k] * gram[j * m + k];
    if (!(d > 0) || !std::isfinite(d)) return DirectionDrop::gram_not_spd;
    if (keep == m && !(d >= guards_.min_relative_pivot * g_jj)) keep = j;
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
template <class Update>
void AugmentedPcg<T>::project_coefficients(Team& team, int m, const AlignedVector<T>& B, const T* x,
                                           double* w, double* y, Update&& update) const {
  // B^T x, after `update` (the element-wise step that forms x), block by block in one pass;
  // as x^T b_i (the products commute: the same bits), x shared by all m dots.
  const T** xs = operands_[team.thread()].data();
  const T** bs = xs + m;
  for (int i = 0; i < m; ++i) {
    xs[i] = x;
    bs[i] = &B[i * n_];
  }
  team.update_dots(*k_, n_, update, m, xs, bs, w);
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
PcgStats AugmentedPcg<T>::solve_augmented(const Operator& apply_M, const T* inv_jacobi, T* c,
                                          T* r, const StopRule& stop, const PcgMonitor& monitor) {
  // The vector operations on one thread; apply_M is not told of this team, so an operator that
  // runs threads of its own (Tomography) still does.
  Team team(0, 1, shared_);
  return run(team, Strategy::augmented, apply_M, inv_jacobi, c, r, stop, monitor);
}

template <class T>
PcgStats AugmentedPcg<T>::solve_plain(const Operator& apply_M, const T* inv_jacobi, T* c, T* r,
                                      const StopRule& stop, const PcgMonitor& monitor) {
  Team team(0, 1, shared_);
  return run(team, Strategy::plain, apply_M, inv_jacobi, c, r, stop, monitor);
}

template <class T>
PcgStats AugmentedPcg<T>::solve_augmented(Team& team, const Operator& apply_M,
                                          const T* inv_jacobi, T* c, T* r, const StopRule& stop,
                                          const PcgMonitor& monitor) {
  return run(team, Strategy::augmented, apply_M, inv_jacobi, c, r, stop, monitor);
}

template <class T>
PcgStats AugmentedPcg<T>::solve_plain(Team& team, const Operator& apply_M, const T* inv_jacobi,
                                      T* c, T* r, const StopRule& stop,
                                      const PcgMonitor& monitor) {
  return run(team, Strategy::plain, apply_M, inv_jacobi, c, r, stop, monitor);
}

template <class T>
PcgStats AugmentedPcg<T>::run(Team& team, Strategy strategy, const Operator& apply_M,
                              const T* inv_jacobi, T* c, T* r, const StopRule& stop,
                              const PcgMonitor& monitor) {
  FEWHA_REGION(markers::kVectorOps);  // exclusive: M counts in its phase regions
  // Every thread runs this loop; the scalars (dots, alpha, beta, the stop rule) are the same on
  // all of them, so they take the same branches. Shared state (stored_, P_, Q_, chol_) is only
  // read until the leader updates it at the end, between barriers.
  const KernelTable<T>& k = *k_;
  double* w = scratch_[team.thread()].data();
  double* y = w + capacity_;
  double* gram = y + capacity_;
  // The plain strategy neither uses nor replaces the stored directions.
  const bool augment = strategy == Strategy::augmented;
  if (augment) factor_pending(team);  // a deferred factorisation not yet done between frames
  int stored = augment ? stored_ : 0;
  PcgStats stats;
  if (augment && gram_stats_ready_) {  // the Gram statistics of the directions used here
    stats.gram_coupling = gram_stats_.gram_coupling;
    stats.directions_discarded = gram_stats_.directions_discarded;
    if (gram_stats_.drop_reason != DirectionDrop::none) drop(stats, gram_stats_.drop_reason);
  }
  const double r_initial = std::sqrt(team.dot(k, n_, r, r));
  stats.initial_residual = r_initial;
  stats.projected_residual = stats.final_residual = r_initial;
  // A non-finite residual cannot be repaired here (the solver has no b): leave c and r as they
  // are, forget the directions and let the caller restore a consistent state.
  if (!std::isfinite(r_initial)) {
    stats.termination = PcgTermination::non_finite_residual;
    if (augment) {
      drop(stats, DirectionDrop::non_finite_residual);
      team.barrier();  // every thread has read gram_stats_
      if (team.leader()) {
        stored_ = 0;
        gram_stats_ready_ = false;
      }
    }
    team.barrier();
    return stats;
  }

  // The stored columns, for the multi-axpys (P_ and Q_ do not move until the end of the solve).
  const T** P_cols = columns_[team.thread()].data();
  const T** Q_cols = P_cols + stored;
  for (int j = 0; j < stored; ++j) {
    P_cols[j] = &P_[j * n_];
    Q_cols[j] = &Q_[j * n_];
  }
  T* coef = axpy_coefficients_[team.thread()].data();

  // Projection onto span(P): c += P G^-1 P^T r, r -= Q G^-1 P^T r.
  double r_norm = r_initial;
  if (stored > 0) {
    project_coefficients(team, stored, P_, r, w, y, [](std::size_t, std::size_t) {});
    bool finite = true;
    for (int i = 0; i < stored; ++i) finite = finite && std::isfinite(y[i]);
    if (finite) {
      // c += P y, r -= Q y (the axpys of j = 1..m in turn, one pass over c and one over r) and
      // then |r|^2, block by block.
      for (int j = 0; j < stored; ++j) {
        coef[j] = static_cast<T>(y[j]);
        coef[stored + j] = static_cast<T>(-y[j]);
      }
      auto project = [&](std::size_t i, std::size_t len) {
        k.axpys(i, i + len, stored, coef, P_cols, c);
        k.axpys(i, i + len, stored, coef + stored, Q_cols, r);
      };
      r_norm = std::sqrt(team.update_dot(k, n_, project, r, r));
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
      drop(stats, DirectionDrop::projection_rejected);
      stored = 0;
      r_norm = std::sqrt(team.dot(k, n_, r, r));
    }
  }
  stats.projected_residual = r_norm;

  int new_count = 0;
  const double target = stop.target(r_initial);
  // The monitor's numbers, formed by the leader only (they do not feed back into the solve).
  const double reference = stop.reference(r_initial);
  PcgIteration seen;
  seen.target = target;
  auto report = [&](int iteration, double residual) {
    if (!monitor || !team.leader()) return;
    seen.iteration = iteration;
    seen.residual = residual;
    seen.relative_residual = reference > 0 ? residual / reference : 0.0;
    monitor(seen);
  };
  report(0, r_norm);
  double rz = 0;
  const int max_iterations = stop.max_iterations();
  // Each direction is formed where it is kept: p_k in its column of the new P and q_k = M p_k in
  // that of the new Q while this solve stores directions, else in p_ or z_ (alternately: p_k
  // reads p_(k-1)) and q_. z = J^-1 r is written into p_k's storage and p = z + beta p_(k-1)
  // updates it in place (the sum xpay would form: z + beta p_(k-1), one rounding), so nothing is
  // copied.
  const T* p_prev = nullptr;
  for (int it = 0; it < max_iterations && r_norm > target; ++it) {
    const bool store = new_count < capacity_;
    T* p = store ? &newP_[new_count * n_] : (it % 2 == 0 ? p_.data() : z_.data());
    T* q = store ? &newQ_[new_count * n_] : q_.data();
    const double rz_new = team.precondition_dot(k, n_, inv_jacobi, r, p);  // z = J^-1 r (in p)
    const double beta = it == 0 ? 0.0 : rz_new / rz;
    auto next_direction = [&](std::size_t i, std::size_t len) {  // p = z (it == 0: nothing to do)
      if (it > 0) k.axpy(len, static_cast<T>(beta), p_prev + i, p + i);  // p = z + beta p
    };
    rz = rz_new;
    if (stored > 0) {  // p -= P G^-1 Q^T p, with Q^T p in the pass that forms p
      project_coefficients(team, stored, Q_, p, w, y, next_direction);
      for (int i = 0; i < stored; ++i) coef[i] = static_cast<T>(-y[i]);
      team.axpys(k, n_, stored, coef, P_cols, p);
    } else {
      team.each_block(n_, next_direction);
    }
    apply_M(p, q);                                      // q = M p (on the team)
    const double pq = team.dot(k, n_, p, q);
    if (!(pq > 0) || !std::isfinite(pq) || !std::isfinite(rz)) {
      // Zero or negative curvature (M not SPD: a broken configuration or operator) or an
      // overflow: stop before the step, so c and r keep the last good iterate.
      stats.termination = PcgTermination::breakdown;
      stats.breakdown_iteration = it;
      stats.breakdown_curvature = pq;
      break;
    }
    const double alpha = rz / pq;
    // A stored direction's p^T q is its Gram diagonal (factor_gram). Written by the leader; the
    // barrier of the |r| below orders it before any thread reads it.
    if (store && team.leader()) new_curvatures_[new_count] = pq;
    // c += alpha p, r -= alpha q and |r|^2, block by block.
    auto step = [&](std::size_t i, std::size_t len) {
      k.axpy(len, static_cast<T>(alpha), p + i, c + i);
      k.axpy(len, static_cast<T>(-alpha), q + i, r + i);
    };
    r_norm = std::sqrt(team.update_dot(k, n_, step, r, r));
    if (store) ++new_count;  // P^(i+1), Q^(i+1) gained p and q
    p_prev = p;
    ++stats.iterations;
    if (monitor && team.leader()) {
      seen.alpha = alpha;
      seen.beta = beta;
      seen.curvature = pq;
    }
    report(stats.iterations, r_norm);
  }
  stats.final_residual = r_norm;
  if (stats.termination != PcgTermination::breakdown)
    stats.termination = r_norm > target ? PcgTermination::iteration_limit
                                        : PcgTermination::converged;
  stats.residual_grew = !(r_norm <= guards_.max_residual_growth * r_initial);

  // The stored directions after this solve, decided alike on every thread, written by the leader.
  int keep = augment ? stored : stored_;
  bool replace = false;
  if (augment && stats.broke_down()) {
    // Directions built next to a breakdown (or the stored ones that fed it) are not trusted.
    drop(stats, DirectionDrop::breakdown);
    keep = 0;
  } else if (augment && new_count > 0) {
    // This solve's directions replace the stored ones (Algorithm 1: P^(i+1), Q^(i+1)).
    replace = true;
  }
  if (replace && !defer_) {
    const DirectionDrop why =
        factor_gram(team, new_count, newP_, newQ_, new_curvatures_.data(), gram,
                    stats.gram_coupling, keep);
    if (why != DirectionDrop::none) {
      drop(stats, why);
      keep = 0;
    } else {
      stats.directions_discarded = new_count - keep;
    }
  }
  team.barrier();  // every thread is done reading P_, Q_, chol_ and writing newP_, newQ_
  if (team.leader()) {
    if (augment) gram_stats_ready_ = false;  // reported in this solve's stats
    if (replace) {
      std::swap(P_, newP_);
      std::swap(Q_, newQ_);
      std::swap(curvatures_, new_curvatures_);
      if (defer_) {
        pending_ = new_count;  // factor_pending decides how many are kept
        keep = 0;
      } else {
        install_factor(gram, new_count, keep);
      }
    }
    stored_ = keep;
  }
  team.barrier();
  return stats;
}

template <class T>
void AugmentedPcg<T>::install_factor(const double* gram, int m, int keep) {
  // The leading keep x keep block of the factor (row stride m) at stride keep.
  for (int i = 0; i < keep; ++i)
    for (int j = 0; j < keep; ++j) chol_[i * keep + j] = gram[i * m + j];
}

template <class T>
void AugmentedPcg<T>::factor_pending(Team& team) {
  const int m = pending_;  // read by every thread before the leader clears it (after the dots)
  if (m == 0) return;
  double* gram = scratch_[team.thread()].data() + 2 * capacity_;
  PcgStats g;
  int keep = 0;
  const DirectionDrop why =
      factor_gram(team, m, P_, Q_, curvatures_.data(), gram, g.gram_coupling, keep);
  if (why != DirectionDrop::none) {
    g.drop_reason = why;
    keep = 0;
  } else {
    g.directions_discarded = m - keep;
  }
  team.barrier();
  if (team.leader()) {
    install_factor(gram, m, keep);
    stored_ = keep;
    pending_ = 0;
    gram_stats_ = g;
    gram_stats_ready_ = true;
  }
  team.barrier();
}

template <class T>
void AugmentedPcg<T>::forget_directions() {
  stored_ = 0;
  pending_ = 0;
  gram_stats_ready_ = false;
}

template <class T>
void AugmentedPcg<T>::drop(PcgStats& stats, DirectionDrop why) {
  if (stats.drop_reason == DirectionDrop::none) stats.drop_reason = why;
}

template <class T>
std::size_t AugmentedPcg<T>::bytes() const {
  std::size_t scratch = 0;
  for (const auto& s : scratch_) scratch += s.size();
  return sizeof(T) * (P_.size() + Q_.size() + newP_.size() + newQ_.size() + z_.size() +
                      p_.size() + q_.size()) +
         sizeof(double) * (chol_.size() + curvatures_.size() + new_curvatures_.size() + scratch);
}

template class AugmentedPcg<float>;
template class AugmentedPcg<double>;

}  // namespace fewha
