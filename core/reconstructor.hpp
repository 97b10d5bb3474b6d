// The per-frame driver of the paper, Algorithm 1 (augmented wavelet reconstructor):
//   closed loop:  s  = s + Gamma a^(i-1)                  (pseudo-open-loop slopes, line 4)
//                 b  = W^-T A^T C^-1 s                      (line 6)
//                 r0 = (b - b^(i)) + r^(i)                  (line 7: no extra M application)
//                 [c, r, P, Q] = augPCG(c^(i), r0, J, P, Q) (line 8)
//                 a~ = F W^-1 c                             (line 9)
//   closed loop:  a^(i+1) = a^(i) + gain (a~ - a^(i-1))     (line 11)
//   open loop:    a^(i+1) = (1 - gain) a^(i) + gain a~       (line 13)
// Everything on the frame path runs in float32 through one KernelTable (the variant).
// The paper's loop has a 2-frame delay: the slopes of frame i+1 saw a^(i-1). For a delay of d
// frames (loop.delay_frames) we use a^(i+1-d) in both places; d = 2 is the paper's algorithm
// and d = 1 is the textbook pseudo-open-loop integrator.
//
// Bad frames and solver trouble (docs/reliability.md): with BadFramePolicy::predict a WFS that
// is missing, non-finite, saturated or dead for a frame has its slopes replaced by the model's
// prediction from the current estimate, A_g W^-1 c^(i) (as pseudo-open-loop slopes), so it brings
// no new information while M, the preconditioner and the stored directions stay valid. After the
// solve, a residual that grew or a non-finite state is repaired from b (r = b - M c, or c = 0,
// r = b); an optional periodic refresh r = b - M c bounds the drift of the line-7 recursion.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/aligned_vector.hpp"
#include "core/augmented_pcg.hpp"
#include "core/frame_check.hpp"
#include "core/preconditioner.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"

namespace fewha {

enum class LoopMode { open, closed };
LoopMode parse_loop_mode(const std::string& text);  // "open" / "closed", else ConfigError

// What reconstruct_frame does with a bad WFS (core/frame_check.hpp).
enum class BadFramePolicy {
  strict,   // throw std::invalid_argument on a non-finite slope or a missing WFS (state unchanged);
            // saturated and all-zero slopes are used as delivered
  predict,  // replace the bad WFS's slopes for this frame by the prediction A_g W^-1 c^(i)
};

struct ReconstructorOptions {
  int iterations = 2;
  int delay_frames = 2;
  LoopMode loop = LoopMode::closed;
  double gain = 0.8;
  bool augment = true;  // reuse the previous frame's search directions
  // Stop the PCG early once |r| <= tolerance |b| (0: always run `iterations`). The simulator's
  // exact MAP reference uses this with many iterations and augment = false.
  double tolerance = 0.0;
  // Bad frames.
  BadFramePolicy bad_frames = BadFramePolicy::strict;
  // |slope| above which a WFS counts as saturated (rad of 500 nm phase difference across the
  // subaperture; 1 arcsec of tilt = 30.5 rad at d = 0.5 m); infinite = no check. predict only.
  double saturation_limit = std::numeric_limits<double>::infinity();
  bool detect_dead_wfs = true;  // all-zero slopes count as a dead WFS (predict only)
  // |command| bound (rad of phase at the reference wavelength: the DM stroke as wavefront);
  // a frame whose commands exceed it resets the solver and the commands to 0 (a flat DM).
  // Infinite = no bound.
  double stroke_limit = std::numeric_limits<double>::infinity();
  // Solver: every this many frames replace the recursive residual by r = b - M c (one extra M
  // application); 0 = never. The soak (docs/reliability.md) measured the drift it bounds.
  int residual_refresh_interval = 0;
  PcgSafeguards safeguards;  // bounds of the solver's safeguards (core/augmented_pcg.hpp)
  // Options from the configuration's [loop] and [reconstructor] tables.
  static ReconstructorOptions from_config(const Config& cfg);
};

struct FrameReport {
  // The frame's solve. Its Gram statistics (gram_coupling, directions_discarded, a
  // gram_not_spd / gram_coupling drop) are those of the directions this solve used, built by the
  // last frame's solve: the reconstructor factors them at the start of the next frame
  // (AugmentedPcg::set_deferred_factorisation, docs/latency.md).
  PcgStats pcg;
  double rhs_norm = 0;
  // Bad frames (BadFramePolicy::predict): bit g (wfs_bit(g)) set when WFS g was replaced by the
  // prediction this frame; the other masks say why (exactly one of them per replaced WFS).
  std::uint64_t replaced_wfs = 0;
  std::uint64_t missing_wfs = 0, non_finite_wfs = 0, saturated_wfs = 0, dead_wfs = 0;
  int bad_slopes = 0;  // non-finite or saturated slopes in the replaced WFSs
  // No usable data at all (every WFS bad, or b not finite: slopes that overflow float32): the
  // frame was skipped, c, r, b and P left as they were, the control law run on the last a~.
  bool frame_skipped = false;
  bool rhs_not_finite = false;
  // Solver recovery after the solve.
  bool residual_refreshed = false;   // r was recomputed as b - M c (growth, bad state or periodic)
  double recursive_residual = 0;     // |r| before that refresh (the PCG's final |r|)
  double true_residual = 0;          // |b - M c| after the refresh
  double residual_correction = 0;    // |r_recursive - (b - M c)|: the drift the refresh removed
  bool state_reset = false;          // c, r not usable: cold restart c = 0, r = b, P dropped
  bool commands_held = false;        // the new commands were not finite: the last ones repeated
  bool commands_reset = false;       // a command beyond the stroke limit: solver and DM reset
  bool replaced(int g) const { return (replaced_wfs & wfs_bit(g)) != 0; }
  bool recovered() const {
    return frame_skipped || residual_refreshed || state_reset || commands_held || commands_reset;
  }
};

// The solver's residual against the true one, without changing the state (for the soak).
struct ResidualCheck {
  double recursive = 0;   // |r| kept by the recursion (line 7 and the PCG updates)
  double true_norm = 0;   // |b - M c| for the b of the last frame
  double difference = 0;  // |r - (b - M c)|
  double rhs_norm = 0;    // |b|
};

// Bytes the reconstructor allocated, by component (for the memory report).
using MemoryReport = std::vector<std::pair<std::string, std::size_t>>;

class Reconstructor {
 public:
  // Sets up the prior, the operator and the preconditioner (computed once, in double).
  Reconstructor(const System& sys, const KernelTable<float>& kernels, ReconstructorOptions opt);
  // The same with a preconditioner set up before by make_reconstructor_preconditioner(sys)
  // (copied), so that many reconstructors of one system (benchmark sweeps) share the costly
  // set-up. Throws std::invalid_argument if its size does not match sys.n_coeffs.
  Reconstructor(const System& sys, const KernelTable<float>& kernels, ReconstructorOptions opt,
                const JacobiPreconditioner& jacobi);

  // One frame: slopes (sys.n_slopes, as measured: closed-loop residual slopes in closed loop)
  // -> commands (sys.n_actuators). `validity` (may be null: all delivered) says which WFSs sent
  // nothing; their slopes are not read. BadFramePolicy::strict throws std::invalid_argument
  // naming the first non-finite slope or the missing WFS, the state then unchanged;
  // BadFramePolicy::predict replaces bad WFSs and reports them. The commands are always finite.
  FrameReport reconstruct_frame(const float* slopes, float* commands,
                                const FrameValidity* validity = nullptr);

  // The same frame as the WFS data arrive (streaming; docs/latency.md): begin_frame(), then
  // add_wfs(g, slopes_g) once per WFS in any order as its slopes come in (slopes_g: its
  // sys.wfs[g].n_slopes values, as reconstruct_frame reads them), then end_frame(commands).
  // add_wfs does WFS g's share at once: the bad-data check, the pseudo-open-loop slopes (line 4)
  // and C_g^-1, Gamma_g^T of line 6, and P^T of line 6 for every WFS whose predecessors (lower
  // indices) have all arrived (the one-shot sums the WFSs in ascending order). end_frame does
  // the rest: P^T of the WFSs still waiting, W^-T, lines 7 to 14. A WFS not added by end_frame is missing (as FrameValidity says in
  // reconstruct_frame). Commands, report and state equal reconstruct_frame's bit for bit at the
  // same thread count, whatever the arrival order.
  // Errors: std::logic_error for calls out of sequence (add_wfs or end_frame without an open
  // frame; reconstruct_frame or check_residual with one open); std::invalid_argument for a bad
  // WFS index or a WFS added twice, and in strict mode for a non-finite slope (that WFS is then
  // not taken, the frame stays open) or a missing WFS at end_frame (the frame is dropped, the
  // state unchanged). begin_frame drops a frame still open; it does the frame's work that needs
  // no slope (the last solve's Gram factorisation, r_prev - b_prev of line 7, the DM slopes of
  // line 4), so call it as the
  // readout starts, before the first packet.
  void begin_frame();
  void add_wfs(int g, const float* slopes_g);
  FrameReport end_frame(float* commands);
  bool frame_open() const { return stream_open_; }

  // |r| against |b - M c| (one M application into a scratch buffer; the state is unchanged).
  ResidualCheck check_residual();

  void reset();  // back to the state before the first frame (drops a streamed frame)
  const ReconstructorOptions& options() const { return opt_; }
  void set_gain(double gain) { opt_.gain = gain; }
  // Sees every PCG iteration of every frame (core/augmented_pcg.hpp, PcgMonitor: called by the
  // leader thread inside reconstruct_frame); empty = none.
  void set_monitor(PcgMonitor monitor) { monitor_ = std::move(monitor); }
  const System& system() const { return sys_; }
  Tomography<float>& tomography() { return op_; }
  const JacobiPreconditioner& preconditioner() const { return jacobi_; }
  // Copies: the state itself lives in 64-byte aligned buffers (core/aligned_vector.hpp).
  std::vector<float> coefficients() const { return {c_.begin(), c_.end()}; }
  // The recursive r = b - M c.
  std::vector<float> residual() const { return {r_.begin(), r_.end()}; }
  std::vector<float> inverse_jacobi() const { return {inv_jacobi_.begin(), inv_jacobi_.end()}; }
  MemoryReport memory_report() const;

 private:
  const System& sys_;
  ReconstructorOptions opt_;
  Tomography<float> op_;
  JacobiPreconditioner jacobi_;
  // The frame's float buffers on 64-byte boundaries (core/aligned_vector.hpp).
  AlignedVector<float> inv_jacobi_;
  AugmentedPcg<float> pcg_;
  PcgMonitor monitor_;
  AlignedVector<float> c_, b_, b_prev_, r_;     // coefficients, rhs, previous rhs, residual
  AlignedVector<float> r_minus_b_prev_;         // r_prev - b_prev: line 7 before the slopes
  AlignedVector<float> s_pol_, dm_slopes_;      // pseudo-open-loop slopes
  AlignedVector<float> nodal_, a_fit_;          // W^-1 c and F W^-1 c
  long long frames_ = 0;                        // frames since construction or reset()
  TeamShared team_shared_;                      // the frame's team (dot partials)
  // The streamed frame: open, which WFSs arrived, and what add_wfs found about them.
  bool stream_open_ = false;
  std::uint64_t stream_arrived_ = 0;
  int stream_gathered_ = 0;  // WFSs 0 .. stream_gathered_ - 1 are on the layers (P^T)
  FrameReport stream_report_;
  std::uint64_t stream_missing_ = 0;  // WFSs end_frame found missing
  std::uint64_t every_wfs() const;    // the mask with a bit for every WFS
  void refuse_open_frame(const char* what) const;  // std::logic_error while a frame streams
  // Lines 4 to 14 of a checked frame; slopes == nullptr: the streamed frame, whose lines 4 and 6
  // add_wfs did up to what finish_streamed_rhs does on the team.
  FrameReport run_frame(const float* slopes, float* commands, FrameReport& report);
  // b_ = b on the team: from the slopes (lines 4 and 6), or from what add_wfs left (the missing
  // WFSs' predictions, P^T of the WFSs still waiting, W^-T).
  void one_shot_rhs(Team& team, const float* slopes, const FrameReport& report);
  void finish_streamed_rhs(Team& team);
  // The streamed frame's work that needs no slope (begin_frame): the deferred factorisation of
  // the last solve's directions, r_prev - b_prev of line 7 and, in closed loop, line 4's DM
  // slopes of every WFS (the one-shot frame factorises at its start, forms the bracket in place
  // at line 7 and the DM slopes at line 4).
  void prepare_frame(Team& team);
  // Which WFSs of this frame are bad (into report); throws in strict mode.
  void check_frame(const float* slopes, const FrameValidity* validity, FrameReport& report) const;
  // Whether line 9 may follow the solve directly: c finite and no residual check due.
  bool solve_needs_recovery(const PcgStats& st, bool c_finite) const;
  // Line 9 preconditions after the solve: repairs r or the whole state when needed.
  void recover_after_solve(FrameReport& report, bool c_finite);
  void refresh_residual(FrameReport& report);  // r = b - M c, b = b_prev_ (this frame's b)
  void cold_restart(FrameReport& report);      // c = 0, r = b, directions forgotten
  // Lines 10-14 (control law on a_fit_), the non-finite guard and the delay line.
  FrameReport finish_frame(float* commands, FrameReport& report);
  // a^(i), a^(i-1), ..., a^(i+1-d): history_[(newest_ + d - k) % d] is a^(i-k).
  std::vector<AlignedVector<float>> history_;
  std::size_t newest_ = 0;
  const AlignedVector<float>& newest() const { return history_[newest_]; }
  const AlignedVector<float>& oldest() const { return history_[(newest_ + 1) % history_.size()]; }
};

// The preconditioner the reconstructor of `sys` uses (eq. 12): set up in double precision with
// the configuration's prior, alpha and tau (about 0.5 s on MAORY).
JacobiPreconditioner make_reconstructor_preconditioner(const System& sys);

// Index of the first non-finite value of x[0..n), or n when all are finite.
std::size_t first_non_finite(const float* x, std::size_t n);

}  // namespace fewha
