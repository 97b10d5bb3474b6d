// The tomography operators of the paper, matrix-free (eqs. 9 to 11):
//   A = Gamma P (all WFSs),  W = diag(delta_l W_l),  W^-1 c = W^T c / delta_l,
//   M = W^-T A^T C^-1 A W^-1 + alpha D,   b = W^-T A^T C^-1 s.
// Vectors: coefficients and nodal layer values concatenate the layers (LayerGrid::offset);
// slopes concatenate the WFSs (WavefrontSensor::slope_offset); actuators concatenate the DMs.
//
// Every operator is a fixed sequence of phases separated by barriers, each phase split over the
// threads by a static partition (core/schedule.hpp) of row tiles of the kernel table's kernels:
//   W^-1:  copy c, coarse DWT levels per layer, then per fine level the column and row passes
//          (the 1 / delta_l scaling folded into the last row pass);
//   A:     pupil rows of every WFS (sum over the layers of P_{g,l}), then Gamma by subaperture
//          rows;
//   C^-1:  one WFS per unit (the tip-tilt removal needs the whole WFS; an NGS also bins here);
//   A^T:   Gamma^T by corner rows of every WFS, then P^T by layer rows: a thread owns rows of a
//          layer and gathers into them from every WFS, so there is no reduction at all;
//   W^-T:  per fine level the row and column passes, the coarse levels, then the scaling and the
//          prior term alpha D c over the coefficient vector.
// In M the four WFS phases P, Gamma, C^-1, Gamma^T are fused by default where whole WFSs per
// thread balance (DataTermPass): one WFS runs all four kernels on all its rows while its pupil
// and slopes are in L1/L2, then the P^T gather; a team of one thread also applies P_g^T at once,
// so one scratch pupil and slope set serves every WFS (docs/parallel-execution.md).
// Each output element is computed by one thread in an order that does not depend on the split,
// so the operators give bitwise the same result for every thread count and strategy that use
// the same kernels.
//
// Called from inside a team region (run_team, as the reconstructor does for a whole solve), an
// operator runs on that team; called from outside, it opens a region of its own.
#pragma once

#include <cstddef>
#include <deque>
#include <vector>

#include "core/aligned_vector.hpp"
#include "core/execution.hpp"
#include "core/schedule.hpp"
#include "core/system.hpp"
#include "kernels/kernel_table.hpp"

namespace fewha {

// The static partitions of every phase of the operators for one thread count.
struct OperatorSchedule {
  int threads = 0;
  PhasePartition inverse_coarse;           // W^-1: levels below kSplitFrom, one unit per layer
  std::vector<PhasePartition> inverse_columns, inverse_rows;  // [fine level index]
  std::vector<PhasePartition> forward_rows, forward_columns;  // [fine level index]
  PhasePartition forward_coarse;           // W^-T: levels below kSplitFrom
  PhasePartition coefficients;             // element blocks of the coefficient vector
  PhasePartition pupils;                   // A: pupil rows of every WFS (from the layers)
  PhasePartition dm_pupils;                // the same from the DM shapes
  PhasePartition slopes;                   // Gamma: subaperture rows of every WFS
  PhasePartition weights;                  // C^-1 (and NGS binning): one unit per WFS
  PhasePartition binning;                  // B alone (dm_slopes, tomography): one unit per NGS
  PhasePartition pupil_adjoints;           // Gamma^T: corner rows of every WFS
  PhasePartition layer_adjoints;           // P^T: layer rows, gathered from every WFS
  // apply_M's fused pass: P, Gamma, C^-1 (with B, B^T) and Gamma^T of one WFS back to back, a
  // whole WFS per unit (cost: the four phases' FLOPs of that WFS).
  PhasePartition fused_wfs;
  bool fuse_data_term = true;              // DataTermPass::automatic's choice at this count
  PhasePartition fitting;                  // F: actuator rows of every DM
  std::vector<int> fine_levels;            // level sizes m >= kSplitFrom, ascending
};

// How apply_M and apply_data_term run Gamma^T C^-1 Gamma P: the fused pass (one WFS at a time,
// whole WFSs per thread: OperatorSchedule::fused_wfs), the four phases over all WFSs with
// barriers between them (pupils, slopes, weights, pupil_adjoints), or the schedule's choice for
// the team size (OperatorSchedule::fuse_data_term). Both give bitwise the same result.
enum class DataTermPass { automatic, fused, phased };

template <class T>
class Tomography {
 public:
  // DWT levels from this size up are split by rows; smaller ones run whole, one thread a layer.
  static constexpr int kSplitFrom = 16;
  // DataTermPass::automatic fuses while the whole-WFS split costs at most this much more load
  // on the busiest thread than the phases' row tiles: a judgement, of the order of the fewer
  // barriers and cache misses it buys (measurements: docs/parallel-execution.md).
  static constexpr double kFusedLoadMargin = 0.05;

  // `sys` must outlive the operator. `prior` holds D (one value per coefficient).
  Tomography(const System& sys, std::vector<double> prior, double alpha,
             const KernelTable<T>& kernels);

  const System& system() const { return sys_; }
  const KernelTable<T>& kernels() const { return k_; }
  std::size_t n_coeffs() const { return sys_.n_coeffs; }
  std::size_t n_slopes() const { return sys_.n_slopes; }
  double alpha() const { return alpha_; }
  const AlignedVector<T>& prior() const { return prior_; }

  // The partitions for `threads` threads (built once per thread count and kept).
  const OperatorSchedule& schedule(int threads);
  // Builds the schedule for the next team (outside a region, before run_team).
  void prepare(int threads) { schedule(threads); }
  // True once the partitions for `threads` threads are built (a frame then builds nothing).
  bool has_schedule(int threads) const {
    for (const OperatorSchedule& s : schedules_)
      if (s.threads == threads) return true;
    return false;
  }

  // The data term's pass in apply_M / apply_data_term (automatic unless set; outside a region).
  void set_data_term_pass(DataTermPass pass) { data_term_pass_ = pass; }
  DataTermPass data_term_pass() const { return data_term_pass_; }
  // Whether apply_M fuses with this schedule (its team size) under the current setting.
  bool fuses_data_term(const OperatorSchedule& s) const {
    return data_term_pass_ == DataTermPass::automatic ? s.fuse_data_term
                                                      : data_term_pass_ == DataTermPass::fused;
  }

  // f = W^-1 c and c = W^-T f, layer by layer.
  void wavelet_to_nodal(const T* c, T* f);
  void nodal_to_wavelet(const T* f, T* c);

  // Slopes of WFS g (its n_slopes entries) from nodal layer values: s_g = Gamma_g P_g f.
  // One WFS, in the calling thread.
  void tomography_wfs(int g, const T* f, T* slopes_g);
  // f += P_g^T Gamma_g^T s_g, in the calling thread.
  void tomography_wfs_adjoint_add(int g, const T* slopes_g, T* f);
  // All WFSs: s = A f, and f = A^T s (overwritten).
  void tomography(const T* f, T* s);
  void tomography_adjoint(const T* s, T* f);
  // w = C^-1 s over all WFSs (in and out may alias).
  void noise_weight(const T* s, T* w);

  // Slopes that the DM shapes a produce in every WFS: s = Gamma sum_m P_{g,m} a_m (overwritten).
  void dm_slopes(const T* a, T* s);
  // Fitting F: actuator commands from nodal layer values, a_l = F_l f_l (overwritten).
  void fit_dms(const T* f, T* a);

  // out = M c.
  void apply_M(const T* c, T* out);
  // out = (M - alpha D) c: the data term alone (used by the preconditioner set-up).
  void apply_data_term(const T* c, T* out);
  // b = W^-T A^T C^-1 s.
  void rhs(const T* s, T* b);

  // The right-hand side one WFS at a time (the reconstructor's streaming frame). Each runs the
  // same tiles of the same phases as the whole-vector operators above, restricted to WFS g, so
  // every value is bitwise the one rhs gives:
  //   rhs_wfs:         C_g^-1 s_g then Gamma_g^T into WFS g's pupil buffer (the input of P^T);
  //   rhs_gather_wfs:  the layers += P_g^T of that pupil (g = 0 overwrites them). rhs adds
  //                    the WFSs onto each layer row in ascending order, so this must be called
  //                    for g = 0, 1, ..., n-1 in turn (each after rhs_wfs(g)) to give its bits;
  //   rhs_from_layers: W^-T of the gathered layers: b.
  // No other operator may run between rhs_gather_wfs(0) and rhs_from_layers (they share the
  // operator's buffers); rhs_wfs and tomography_wfs may.
  void rhs_wfs(int g, const T* s);
  void rhs_gather_wfs(int g);
  void rhs_from_layers(T* b);

  // Bytes of the operator's own buffers (for the memory report).
  std::size_t workspace_bytes() const;

 private:
  // Runs body(team, schedule) on the enclosing team, or on a team of its own.
  template <class Body>
  void run(Body&& body);

  // The phases (every thread of the team calls them in the same order; each ends in a barrier).
  void inverse_dwt(const Team& t, const OperatorSchedule& s, const T* c, T* f);
  void forward_dwt(const Team& t, const OperatorSchedule& s, const T* f, T* out);
  // out = out / delta_l (+ alpha D c when c is given), on this thread's coefficient blocks.
  void finish_coefficients(const Team& t, const OperatorSchedule& s, const T* c, T* out);
  // The WFS phases take `only_wfs` >= 0 to run just that WFS's tiles (the streaming rhs).
  void pupils_from(const Team& t, const PhasePartition& p, const T* x, bool from_dms,
                   int only_wfs = -1);
  void slopes_from_pupils(const Team& t, const OperatorSchedule& s, T* slopes, int only_wfs = -1);
  void bin_ngs(const Team& t, const OperatorSchedule& s, T* slopes, int only_wfs = -1);
  // w_g = C_g^-1 s_g (in place when s == w); an NGS also bins first (with_binning) and spreads
  // w_g back onto its fine slopes (B^T) for Gamma^T.
  void weight_slopes(const Team& t, const OperatorSchedule& s, const T* in, T* w,
                     bool with_binning, int only_wfs = -1);
  void pupils_adjoint(const Team& t, const OperatorSchedule& s, const T* w, int only_wfs = -1);
  void layers_adjoint(const Team& t, const OperatorSchedule& s, T* f);
  // Gamma^T C^-1 Gamma P f into the pupils, this thread's whole WFSs of s.fused_wfs one by one.
  // With `gathered` (one thread only), also P_g^T of each pupil into it right after Gamma_g^T.
  void data_term_fused(const Team& t, const OperatorSchedule& s, const T* f, T* slopes,
                       T* gathered);
  // Where the kernels of one WFS read and write: its pupil, its (binned) slopes and, for an
  // NGS, its fine slopes. buffers() gives WFS g's own, the fully fused pass one scratch set.
  struct WfsBuffers {
    T* pupil;
    T* slopes;
    T* fine;
  };
  WfsBuffers buffers(int g, T* slopes);
  // The kernels of WFS g on its pupil rows / subaperture rows / corner rows [begin, end), and its
  // whole noise weight (in_g: its input slopes unless an NGS bins them): the phases run them on
  // their tiles, the fused pass on all rows.
  void wfs_pupil_rows(int g, const T* x, bool from_dms, T* pupil, int begin, int end);
  void wfs_slope_rows(int g, const WfsBuffers& b, int begin, int end);
  void wfs_weight(int g, const T* in_g, const WfsBuffers& b, bool with_binning);
  void wfs_pupil_adjoint_rows(int g, const WfsBuffers& b, int begin, int end);
  // f_l rows [begin, end) of layer l += P_{g,l}^T pupil, zeroed first when g == 0.
  void add_wfs_to_layer_rows(int g, int l, const T* pupil, T* f_l, int begin, int end);
  void apply_operator(const T* c, T* out, bool with_prior);
  // s = Gamma P x of all WFSs, x the layers' nodal values or (from_dms) the DM shapes.
  void slopes_from(const T* x, T* s, bool from_dms);

  // One WFS in the calling thread (tomography_wfs, and the serial helpers above).
  void wfs_forward_serial(int g, const T* f, T* slopes_g);

  OperatorSchedule build_schedule(int threads) const;
  const OperatorSchedule& schedule_in_team(const Team& team);

  const System& sys_;
  const KernelTable<T>& k_;
  AlignedVector<T> prior_;
  double alpha_;
  DataTermPass data_term_pass_ = DataTermPass::automatic;
  // Every buffer on a 64-byte boundary (core/aligned_vector.hpp); the DWT's level loop then
  // finds its scratch aligned (kernels/dwt_levels.hpp).
  AlignedVector<T> nodal_, slopes_;
  // The fully fused pass (a team of one thread): its P^T output and its one WFS's slopes.
  AlignedVector<T> gathered_, scratch_slopes_, scratch_fine_;
  std::vector<AlignedVector<T>> pupil_, fine_slopes_;  // per WFS
  std::vector<AlignedVector<T>> dwt_work_;             // per layer
  std::vector<AlignedVector<T>> lines_;                // per thread: a DWT row pass's line
  std::deque<OperatorSchedule> schedules_;  // one per thread count used (stable references)
  TeamShared shared_;                                // for operators that open their own team
};

extern template class Tomography<float>;
extern template class Tomography<double>;

}  // namespace fewha
