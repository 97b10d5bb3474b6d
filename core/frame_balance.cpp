#include "core/frame_balance.hpp"

#include <algorithm>

#include "core/execution.hpp"

namespace fewha {

namespace {

// Adds `calls` runs of p to the frame's list (merging with an entry of the same name).
void add(FrameBalance& f, const PhasePartition& p, int calls) {
  if (calls <= 0 || p.cost.empty()) return;
  for (PhaseLoad& l : f.phases)
    if (l.name == p.name) {
      l.calls += calls;
      return;
    }
  f.phases.push_back({p.name, calls, p.largest(), p.total() / p.cost.size()});
}

void add_inverse_dwt(FrameBalance& f, const OperatorSchedule& s, int calls) {
  add(f, s.inverse_coarse, calls);
  for (std::size_t i = 0; i < s.fine_levels.size(); ++i) {
    add(f, s.inverse_columns[i], calls);
    add(f, s.inverse_rows[i], calls);
  }
}

void add_forward_dwt(FrameBalance& f, const OperatorSchedule& s, int calls) {
  for (std::size_t i = 0; i < s.fine_levels.size(); ++i) {
    add(f, s.forward_rows[i], calls);
    add(f, s.forward_columns[i], calls);
  }
  add(f, s.forward_coarse, calls);
  add(f, s.coefficients, calls);
}

// The PCG's vector operations on Team::range's blocks: per iteration z = J^-1 r with r^T z (3),
// p = z + beta p (2), p^T q (2), the c and r updates (4), |r| (2) FLOPs per element, and the
// projection p -= P G^-1 Q^T p (4 per stored direction).
PhasePartition vector_phase(const OperatorSchedule& s, std::size_t n, int iterations, int stored) {
  PhasePartition p;
  p.name = "PCG vector operations";
  p.cost.assign(s.threads, 0.0);
  const double per_element = iterations * (13.0 + 4.0 * stored);
  TeamShared unused;
  for (int t = 0; t < s.threads; ++t) {
    const auto [b, e] = Team(t, s.threads, unused).range(n);
    p.cost[t] = per_element * static_cast<double>(e - b);
  }
  return p;
}

}  // namespace

double FrameBalance::frame() const {
  double worst = 0, mean = 0;
  for (const PhaseLoad& l : phases) {
    worst += l.calls * l.largest;
    mean += l.calls * l.mean;
  }
  return mean > 0 ? worst / mean : 0;
}

FrameBalance frame_balance(const OperatorSchedule& s, std::size_t n_coeffs, int iterations,
                           int stored, bool closed_loop) {
  FrameBalance f;
  f.threads = s.threads;
  if (closed_loop) {  // line 4: Gamma P_dm a
    add(f, s.dm_pupils, 1);
    add(f, s.slopes, 1);
    add(f, s.binning, 1);
  }
  // line 6: b = W^-T A^T C^-1 s
  add(f, s.weights, 1);
  add(f, s.pupil_adjoints, 1);
  add(f, s.layer_adjoints, 1);
  add_forward_dwt(f, s, 1);
  // line 8: one M per iteration
  add_inverse_dwt(f, s, iterations);
  if (s.fuse_data_term) {
    add(f, s.fused_wfs, iterations);
  } else {
    add(f, s.pupils, iterations);
    add(f, s.slopes, iterations);
    add(f, s.weights, iterations);
    add(f, s.pupil_adjoints, iterations);
  }
  add(f, s.layer_adjoints, iterations);
  add_forward_dwt(f, s, iterations);
  add(f, vector_phase(s, n_coeffs, iterations, stored), 1);
  // line 9: F W^-1 c
  add_inverse_dwt(f, s, 1);
  add(f, s.fitting, 1);
  return f;
}

}  // namespace fewha
