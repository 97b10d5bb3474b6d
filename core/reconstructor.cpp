#include "core/reconstructor.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "core/markers.hpp"
#include "core/prior.hpp"

namespace fewha {

LoopMode parse_loop_mode(const std::string& text) {
  if (text == "open") return LoopMode::open;
  if (text == "closed") return LoopMode::closed;
  throw ConfigError("loop.mode = \"" + text + "\": must be \"open\" or \"closed\"");
}

ReconstructorOptions ReconstructorOptions::from_config(const Config& cfg) {
  ReconstructorOptions o;
  o.iterations = cfg.loop.iterations;
  o.delay_frames = cfg.loop.delay_frames;
  o.loop = parse_loop_mode(cfg.loop.mode);
  o.gain = cfg.loop.gain;
  const ReconstructorConfig& rc = cfg.reconstructor;
  o.bad_frames = rc.bad_frames == "predict" ? BadFramePolicy::predict : BadFramePolicy::strict;
  // A tilt of theta across the subaperture d is 2 pi d theta / lambda_ref of phase difference;
  // a Shack-Hartmann measures at most half its field of view (the spot then leaves it).
  const double d = cfg.telescope.diameter / cfg.telescope.n_sub;
  const double theta = rc.saturation_limit_arcsec > 0 ? rc.saturation_limit_arcsec
                                                      : 0.5 * rc.wfs_field_of_view_arcsec;
  o.saturation_limit = 2.0 * M_PI * d * theta * kArcsec / cfg.atmosphere.wavelength;
  // The commands are phase at lambda_ref: a wavefront stroke s is 2 pi s / lambda_ref of it.
  o.stroke_limit = 2.0 * M_PI * rc.dm_stroke_um * 1e-6 / cfg.atmosphere.wavelength;
  return o;
}

namespace {
// Whether some |a_i| > limit, for a without NaN (finish_frame has ruled them out). It runs on
// every frame's 9203 MAORY commands: a loop that exits early compares one value at a time in
// double (8 instructions per command). For a limit in [0, FLT_MAX), the floats above it are
// exactly those above `bound`, the largest float at or below it, and for a non-NaN float the
// magnitude bits grow with |a_i|; so chunks OR (magnitude + (2^31 - 1 - bits of bound)), which
// carries into bit 31 exactly when the magnitude exceeds bound's bits (the sum stays below 2^32):
// an and, an add and an or per value, vectorised at the baseline ISA, as in core/finite_scan.cpp.
bool beyond_stroke(const float* a, std::size_t n, double limit) {
  constexpr std::size_t kChunk = 64;
  std::size_t i = 0;
  if (limit >= 0 && limit < std::numeric_limits<float>::max()) {
    float bound = static_cast<float>(limit);
    if (static_cast<double>(bound) > limit) bound = std::nextafter(bound, 0.0f);
    std::uint32_t bound_bits;
    std::memcpy(&bound_bits, &bound, sizeof bound_bits);
    const std::uint32_t carry = 0x7fffffffu - bound_bits;
    for (; i + kChunk <= n; i += kChunk) {
      std::uint32_t any = 0;
      for (std::size_t j = 0; j < kChunk; ++j) {
        std::uint32_t bits;
        std::memcpy(&bits, a + i + j, sizeof bits);
        any |= (bits & 0x7fffffffu) + carry;
      }
      if (any & 0x80000000u) return true;
    }
  }
  for (; i < n; ++i)  // the tail, or every value for a limit outside float's range
    if (std::fabs(a[i]) > limit) return true;
  return false;
}
}  // namespace

// The preconditioner is set up once per configuration in double precision (exact diagonal).
JacobiPreconditioner make_reconstructor_preconditioner(const System& sys) {
  Tomography<double> op(sys, make_prior(sys), sys.config.reconstructor.alpha,
                        reference_kernels<double>());
  return JacobiPreconditioner(op, sys.config.reconstructor.tau);
}

Reconstructor::Reconstructor(const System& sys, const KernelTable<float>& kernels,
                             ReconstructorOptions opt)
    : Reconstructor(sys, kernels, opt, make_reconstructor_preconditioner(sys)) {}

Reconstructor::Reconstructor(const System& sys, const KernelTable<float>& kernels,
                             ReconstructorOptions opt, const JacobiPreconditioner& jacobi)
    : sys_(sys),
      opt_(opt),
      op_(sys, make_prior(sys), sys.config.reconstructor.alpha, kernels),
      jacobi_(jacobi),
      pcg_(sys.n_coeffs, std::max(1, opt.iterations), kernels) {
  if (jacobi_.inverse_diagonal().size() != sys.n_coeffs)
    throw std::invalid_argument("Reconstructor: the preconditioner has " +
                                std::to_string(jacobi_.inverse_diagonal().size()) +
                                " entries, the system " + std::to_string(sys.n_coeffs) +
                                " unknowns (set up for another configuration?)");
  if (opt_.iterations < 1)
    throw ConfigError("loop.iterations = " + std::to_string(opt_.iterations) + ": must be >= 1");
  if (opt_.delay_frames < 1)
    throw ConfigError("loop.delay_frames = " + std::to_string(opt_.delay_frames) +
                      ": must be >= 1 for the reconstructor's control law");
  if (!(opt_.saturation_limit > 0))
    throw ConfigError("saturation_limit = " + std::to_string(opt_.saturation_limit) +
                      ": must be > 0 (infinity for no check)");
  if (opt_.residual_refresh_interval < 0)
    throw ConfigError("residual_refresh_interval = " +
                      std::to_string(opt_.residual_refresh_interval) + ": must be >= 0 (0 = never)");
  if (sys.wfs.size() > static_cast<std::size_t>(kMaxWfsInMask))
    throw ConfigError(std::to_string(sys.wfs.size()) + " WFSs: the frame report holds at most " +
                      std::to_string(kMaxWfsInMask));
  pcg_.set_safeguards(opt_.safeguards);
  const auto& inv = jacobi_.inverse_diagonal();
  inv_jacobi_.assign(inv.begin(), inv.end());
  c_.assign(sys.n_coeffs, 0.f);
  b_ = b_prev_ = r_ = nodal_ = c_;
  s_pol_.assign(sys.n_slopes, 0.f);
  dm_slopes_ = s_pol_;
  a_fit_.assign(sys.n_actuators, 0.f);
  history_.assign(opt_.delay_frames, a_fit_);
  team_shared_.reserve(std::max(sys.n_coeffs, sys.n_slopes),
                       AugmentedPcg<float>::multi_dots(std::max(1, opt.iterations)));
  // The Gram factorisation of a frame's new directions waits for the next frame's
  // prepare_frame, off the path from the slopes to the commands (docs/latency.md).
  pcg_.set_deferred_factorisation(true);
  r_minus_b_prev_ = c_;
  // The operator's partitions (FLOP model, schedule) for the current thread count, here rather
  // than in the first frame; a frame at another thread count still builds its own, once.
  const int threads = team_threads(kernels.strategy);
  op_.prepare(threads);
  pcg_.prepare(threads);
}

void Reconstructor::reset() {
  std::fill(c_.begin(), c_.end(), 0.f);
  std::fill(b_prev_.begin(), b_prev_.end(), 0.f);
  std::fill(r_.begin(), r_.end(), 0.f);
  std::fill(nodal_.begin(), nodal_.end(), 0.f);
  for (auto& a : history_) std::fill(a.begin(), a.end(), 0.f);
  pcg_.forget_directions();
  frames_ = 0;
  stream_open_ = false;
}

void Reconstructor::check_frame(const float* slopes, const FrameValidity* validity,
                                FrameReport& report) const {
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  if (validity && !validity->delivered.empty() && validity->delivered.size() != sys_.wfs.size())
    throw std::invalid_argument("frame validity lists " +
                                std::to_string(validity->delivered.size()) +
                                " WFSs, the system has " + std::to_string(n_wfs));
  if (opt_.bad_frames == BadFramePolicy::strict) {
    for (int g = 0; g < n_wfs; ++g)
      if (validity && !validity->is_delivered(g))
        throw std::invalid_argument("WFS " + sys_.wfs[g].label +
                                    " delivered no slopes (bad-frame policy strict)");
    const std::size_t bad = first_non_finite(slopes, sys_.n_slopes);
    if (bad < sys_.n_slopes)
      throw std::invalid_argument("slope " + std::to_string(bad) + " is not finite (" +
                                  std::to_string(slopes[bad]) + ")");
    return;
  }
  const SlopeLimits limits{opt_.saturation_limit, opt_.detect_dead_wfs};
  for (int g = 0; g < n_wfs; ++g) {
    const WfsCheck check = check_wfs(sys_, g, slopes, validity, limits);
    const std::uint64_t bit = wfs_bit(g);
    switch (check.fault) {
      case WfsFault::none: continue;
      case WfsFault::missing: report.missing_wfs |= bit; break;
      case WfsFault::non_finite: report.non_finite_wfs |= bit; break;
      case WfsFault::saturated: report.saturated_wfs |= bit; break;
      case WfsFault::dead: report.dead_wfs |= bit; break;
    }
    report.replaced_wfs |= bit;
    if (check.fault == WfsFault::non_finite || check.fault == WfsFault::saturated)
      report.bad_slopes += check.bad_slopes;
  }
}

void Reconstructor::refresh_residual(FrameReport& report) {
  const KernelTable<float>& k = op_.kernels();  // for the norm
  const std::size_t n_c = sys_.n_coeffs;
  // b_ is free between the swap of line 7 and the next frame's rhs: use it for M c.
  op_.apply_M(c_.data(), b_.data());
  // r = b - M c, measuring on the way how far the recursive r had drifted from it.
  double correction = 0;
  for (std::size_t i = 0; i < n_c; ++i) {
    const float true_r = b_prev_[i] - b_[i];
    const double d = double(r_[i]) - true_r;
    correction += d * d;
    r_[i] = true_r;
  }
  report.residual_correction = std::sqrt(correction);
  report.residual_refreshed = true;
  report.recursive_residual = report.pcg.final_residual;
  report.true_residual = std::sqrt(k.dot(n_c, r_.data(), r_.data()));
}

void Reconstructor::cold_restart(FrameReport& report) {
  // c = 0 is always a consistent state: its residual is b itself, without an M application.
  // A b that is not finite itself (slopes large enough to overflow float32) is forgotten too:
  // b = 0, r = 0, so that the next frame's line 7 starts again from r0 = b_next.
  std::fill(c_.begin(), c_.end(), 0.f);
  std::fill(nodal_.begin(), nodal_.end(), 0.f);
  if (std::isfinite(report.rhs_norm)) {
    op_.kernels().copy(sys_.n_coeffs, b_prev_.data(), r_.data());
    report.true_residual = report.rhs_norm;
  } else {
    std::fill(b_prev_.begin(), b_prev_.end(), 0.f);
    std::fill(r_.begin(), r_.end(), 0.f);
    report.true_residual = 0;
  }
  pcg_.forget_directions();
  report.state_reset = true;
}

bool Reconstructor::solve_needs_recovery(const PcgStats& st, bool c_finite) const {
  const bool periodic = opt_.residual_refresh_interval > 0 &&
                        (frames_ + 1) % opt_.residual_refresh_interval == 0;
  return !c_finite || st.residual_grew ||
         st.termination == PcgTermination::non_finite_residual || periodic;
}

void Reconstructor::recover_after_solve(FrameReport& report, bool c_finite) {
  // A non-finite c cannot be repaired from b alone.
  if (!c_finite) {
    cold_restart(report);
    return;
  }
  if (!solve_needs_recovery(report.pcg, c_finite)) return;
  // The recursive residual may have drifted from (or been corrupted away from) b - M c: the true
  // one decides. A c whose residual is larger than that of c = 0 (|b|) is worse than nothing.
  refresh_residual(report);
  if (!(report.true_residual <= report.rhs_norm) || !std::isfinite(report.rhs_norm))
    cold_restart(report);
}

ResidualCheck Reconstructor::check_residual() {
  refuse_open_frame("check_residual");
  const std::size_t n_c = sys_.n_coeffs;
  op_.apply_M(c_.data(), b_.data());  // b_ is scratch between frames
  ResidualCheck rc;
  double rr = 0, tt = 0, dd = 0, bb = 0;
  for (std::size_t i = 0; i < n_c; ++i) {
    const double t = double(b_prev_[i]) - double(b_[i]);  // b_prev_ is the last frame's b
    const double d = double(r_[i]) - t;
    rr += double(r_[i]) * r_[i];
    tt += t * t;
    dd += d * d;
    bb += double(b_prev_[i]) * b_prev_[i];
  }
  rc.recursive = std::sqrt(rr);
  rc.true_norm = std::sqrt(tt);
  rc.difference = std::sqrt(dd);
  rc.rhs_norm = std::sqrt(bb);
  return rc;
}

std::uint64_t Reconstructor::every_wfs() const {
  return sys_.wfs.size() >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << sys_.wfs.size()) - 1;
}

FrameReport Reconstructor::reconstruct_frame(const float* slopes, float* commands,
                                             const FrameValidity* validity) {
  refuse_open_frame("reconstruct_frame");
  FrameReport report;
  check_frame(slopes, validity, report);  // throws in strict mode, before any state changes
  return run_frame(slopes, commands, report);
}

void Reconstructor::prepare_frame(Team& team) {
  const KernelTable<float>& k = op_.kernels();
  pcg_.factor_pending(team);
  const float* r = r_.data();
  const float* b_prev = b_prev_.data();
  float* d = r_minus_b_prev_.data();
  team.each_block(sys_.n_coeffs, [&](std::size_t i, std::size_t len) {  // r_prev - b_prev
    k.copy(len, r + i, d + i);
    k.axpy(len, -1.f, b_prev + i, d + i);
  });
  // Line 4's DM term Gamma P_DM a^(i+1-d) of every WFS: it reads only commands of past frames,
  // so add_wfs is left with the addition onto the arrived slopes. The same operator as the
  // one-shot frame's line 4, so the same bits.
  if (opt_.loop == LoopMode::closed) {
    FEWHA_REGION(markers::kPseudoOpenLoop);
    op_.dm_slopes(oldest().data(), dm_slopes_.data());
  }
}

void Reconstructor::one_shot_rhs(Team& team, const float* slopes, const FrameReport& report) {
  const std::size_t n_s = sys_.n_slopes;
  const KernelTable<float>& k = op_.kernels();
  // Line 4: pseudo-open-loop slopes with the DM shapes the measurement saw (two frames back).
  const float* s = slopes;
  if (opt_.loop == LoopMode::closed) {
    FEWHA_REGION(markers::kPseudoOpenLoop);
    // The DM term straight into s_pol, then + s: the sum s + DM term that the streamed frame
    // forms (an addition commutes), without a copy of the slopes.
    op_.dm_slopes(oldest().data(), s_pol_.data());
    team.axpy(k, n_s, 1.f, slopes, s_pol_.data());
    s = s_pol_.data();
  }
  // Bad WFSs: the pseudo-open-loop slopes the current estimate predicts, A_g W^-1 c^(i) (nodal_
  // holds W^-1 c^(i) from line 9 of the last frame). In closed loop this is the measurement
  // "prediction minus the DM contribution" with the DM added back by line 4. Rare: the leader
  // does it alone.
  if (report.replaced_wfs != 0) {
    if (opt_.loop == LoopMode::open) {
      team.copy(k, n_s, slopes, s_pol_.data());
      s = s_pol_.data();
    }
    team.barrier();
    if (team.leader())
      for (std::size_t g = 0; g < sys_.wfs.size(); ++g)
        if (report.replaced(static_cast<int>(g)))
          op_.tomography_wfs(static_cast<int>(g), nodal_.data(),
                             s_pol_.data() + sys_.wfs[g].slope_offset);
  }
  // Line 6: b = W^-T A^T C^-1 s.
  op_.rhs(s, b_.data());
}

FrameReport Reconstructor::run_frame(const float* slopes, float* commands, FrameReport& report) {
  const std::size_t n_c = sys_.n_coeffs;
  const KernelTable<float>& k = op_.kernels();

  // A frame in which no WFS delivered anything usable carries no information at all: skip it
  // (c, r, b and the stored directions untouched) and run only the control law on a~ of the
  // last frame. Replacing every WFS by the prediction instead would solve M c' = (M - alpha D) c
  // and shrink c towards 0 in the prior-dominated components for nothing.
  if (report.replaced_wfs == every_wfs()) {
    report.frame_skipped = true;
    return finish_frame(commands, report);
  }

  // Lines 4-9 run on one team of threads in one parallel region (core/execution.hpp): every
  // operator and vector operation below is split over the same threads, with barriers between
  // phases. Scalars (norms, the solver's coefficients) are the same on every thread, so all
  // threads take the same branches; the leader alone writes the report.
  const int threads = team_threads(k.strategy);
  op_.prepare(threads);
  pcg_.prepare(threads);
  bool rhs_finite = true, line9_done = false, c_finite = true;
  run_team(threads, team_shared_, [&](Team& team) {
    // Lines 4 and 6: b into b_ (free: b_prev_ holds the last frame's b).
    if (slopes) {
      pcg_.factor_pending(team);  // the streamed frame did it in begin_frame
      one_shot_rhs(team, slopes, report);
    } else {
      finish_streamed_rhs(team);  // the streamed frame: add_wfs did most of it
    }
    const double rhs_norm = std::sqrt(team.dot(k, n_c, b_.data(), b_.data()));
    if (team.leader()) report.rhs_norm = rhs_norm;
    if (!std::isfinite(rhs_norm)) {
      // Finite slopes too large for float32 overflowed b: nothing of this frame is usable.
      if (team.leader()) rhs_finite = false;
      return;
    }
    // Line 7: r0 = (b - b_prev) + r_prev, added as b + (r_prev - b_prev). The streamed frame
    // formed the bracket in begin_frame, before the first packet (prepare_frame); the one-shot
    // frame forms it here in place, with the same kernel calls on the same blocks (the same
    // bits), and without the two copies, since nothing reads r_prev after it.
    float* r = r_.data();
    const float* b = b_.data();
    const float* b_prev = b_prev_.data();
    const float* d = r_minus_b_prev_.data();
    const float line7_coefficients[2] = {-1.f, 1.f};
    const float* const line7_vectors[2] = {b_prev, b};
    team.each_block(n_c, [&](std::size_t i, std::size_t len) {
      if (slopes) {  // r -= b_prev, r += b: the two axpys in one pass over r (the same bits)
        k.axpys(i, i + len, 2, line7_coefficients, line7_vectors, r);
      } else {
        k.copy(len, d + i, r + i);
        k.axpy(len, 1.f, b + i, r + i);
      }
    });
    // Line 8: augmented PCG from the warm start c.
    auto apply_M = [this](const float* in, float* out) { op_.apply_M(in, out); };
    const StopRule stop = StopRule::relative_to_rhs(opt_.iterations, opt_.tolerance, rhs_norm);
    const PcgStats st =
        opt_.augment
            ? pcg_.solve_augmented(team, apply_M, inv_jacobi_.data(), c_.data(), r_.data(), stop,
                                   monitor_)
            : pcg_.solve_plain(team, apply_M, inv_jacobi_.data(), c_.data(), r_.data(), stop,
                               monitor_);
    const bool finite = std::isfinite(team.dot(k, n_c, c_.data(), c_.data()));
    if (team.leader()) {
      report.pcg = st;
      c_finite = finite;
    }
    if (solve_needs_recovery(st, finite)) return;
    // Line 9: a~ = F W^-1 c.
    op_.wavelet_to_nodal(c_.data(), nodal_.data());
    op_.fit_dms(nodal_.data(), a_fit_.data());
    if (team.leader()) line9_done = true;
  });
  if (!rhs_finite) {
    report.rhs_not_finite = true;
    report.frame_skipped = true;
    return finish_frame(commands, report);
  }
  std::swap(b_, b_prev_);
  if (!line9_done) {
    recover_after_solve(report, c_finite);
    op_.wavelet_to_nodal(c_.data(), nodal_.data());
    op_.fit_dms(nodal_.data(), a_fit_.data());
  }
  return finish_frame(commands, report);
}

FrameReport Reconstructor::finish_frame(float* commands, FrameReport& report) {
  const std::size_t n_a = sys_.n_actuators;
  const KernelTable<float>& k = op_.kernels();
  // Lines 10-14: control law.
  const float g = static_cast<float>(opt_.gain);
  const AlignedVector<float>& a_now = newest();
  if (opt_.loop == LoopMode::closed) {
    const AlignedVector<float>& a_seen = oldest();
    for (std::size_t i = 0; i < n_a; ++i) commands[i] = a_now[i] + g * (a_fit_[i] - a_seen[i]);
  } else {
    for (std::size_t i = 0; i < n_a; ++i) commands[i] = (1.f - g) * a_now[i] + g * a_fit_[i];
  }
  // Never emit a non-finite command: repeat the last ones and restart the solver from c = 0.
  if (first_non_finite(commands, n_a) < n_a) {
    k.copy(n_a, a_now.data(), commands);
    report.commands_held = true;
    cold_restart(report);
    std::fill(a_fit_.begin(), a_fit_.end(), 0.f);
  } else if (beyond_stroke(commands, n_a, opt_.stroke_limit)) {
    // Finite but beyond what the DM can do (a frame of huge slopes): the loop would carry it on
    // forever. Start again from a flat DM and c = 0.
    std::fill(commands, commands + n_a, 0.f);
    for (AlignedVector<float>& a : history_) std::fill(a.begin(), a.end(), 0.f);
    report.commands_reset = true;
    cold_restart(report);
    std::fill(a_fit_.begin(), a_fit_.end(), 0.f);
  }
  // The oldest entry becomes a^(i+1).
  newest_ = (newest_ + 1) % history_.size();
  k.copy(n_a, commands, history_[newest_].data());
  ++frames_;
  return report;
}

namespace {
std::size_t plan_bytes(const kernels::Interp1D& p) {
  return p.k.size() * sizeof(int) + (p.w0.size() + p.w1.size()) * sizeof(double);
}
std::size_t plan_bytes(const kernels::BilinearPlan& p) { return plan_bytes(p.x) + plan_bytes(p.y); }

// The geometry the frame path reads: interpolation plans, masks, noise weights.
std::size_t system_plan_bytes(const System& sys) {
  std::size_t bytes = sys.subap_active.size() + sys.sh.active.size() * sizeof(int) +
                      sys.sh.runs.size() * sizeof(kernels::ActiveRun) +
                      sys.sh.row_runs.size() * sizeof(int) +
                      sys.sh.adjoint_pieces.size() * sizeof(kernels::AdjointPiece) +
                      sys.sh.row_pieces.size() * sizeof(int);
  const kernels::NgsBinningPlan& ngs = sys.ngs_binning;
  for (const auto& members : ngs.members) bytes += members.size() * sizeof(int);
  bytes += ngs.member_runs.size() * sizeof(kernels::MemberRun) +
           (ngs.big_runs.size() + ngs.unbinned.size()) * sizeof(int);
  for (const auto& per_wfs : sys.layer_to_pupil)
    for (const auto& p : per_wfs) bytes += plan_bytes(p);
  for (const auto& per_wfs : sys.dm_to_pupil)
    for (const auto& p : per_wfs) bytes += plan_bytes(p);
  for (const auto& p : sys.layer_to_dm) bytes += plan_bytes(p);
  for (const auto& g : sys.wfs)
    bytes += (g.noise.wxx.size() + g.noise.wxy.size() + g.noise.wyy.size()) * sizeof(double);
  return bytes;
}
}  // namespace

MemoryReport Reconstructor::memory_report() const {
  const std::size_t f = sizeof(float);
  MemoryReport m;
  m.emplace_back("geometry plans (interpolation, masks, noise weights)", system_plan_bytes(sys_));
  m.emplace_back("operator workspace and prior", op_.workspace_bytes());
  std::size_t per_wfs = 0;
  for (const auto& d : jacobi_.data_diagonal_per_wfs()) per_wfs += d.size() * sizeof(double);
  m.emplace_back("Jacobi preconditioner (J^-1 and per-WFS diagonals)",
                 f * inv_jacobi_.size() + per_wfs);
  m.emplace_back("augmented PCG directions and vectors", pcg_.bytes());
  m.emplace_back("solver state (c, b, r, r - b_prev, W^-1 c)",
                 f * (c_.size() + b_.size() + b_prev_.size() + r_.size() +
                      r_minus_b_prev_.size() + nodal_.size()));
  m.emplace_back("slopes buffers", f * (s_pol_.size() + dm_slopes_.size()));
  m.emplace_back("DM commands (fit and the delay line)",
                 f * a_fit_.size() * (1 + history_.size()));
  return m;
}

}  // namespace fewha
