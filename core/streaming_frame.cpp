// The reconstructor's streaming frame (core/reconstructor.hpp, docs/latency.md): each WFS's share
// of lines 4 and 6 of Algorithm 1 as its slopes arrive, the rest at end_frame.
//
// Bitwise equality with reconstruct_frame: line 6's A^T = P^T Gamma^T adds every WFS onto each
// layer row in ascending WFS order with no reduction (core/tomography.hpp), so adding P_g^T in
// arrival order would round differently. An arrival therefore runs up to the input of P^T
// (Gamma_g^T C_g^-1 s_g, WFS g's pupil buffer), and P^T follows for the longest prefix
// 0, 1, ..., k of WFSs that have all arrived: the same additions in the same order, only
// earlier. In ascending arrival order the whole gather is off the critical path; in reversed
// order all of it waits for end_frame. Every arrival runs on the frame's team with the same
// tiles as the whole-vector operators, restricted to its WFS, so each value is computed exactly
// as there.
#include <algorithm>
#include <stdexcept>
#include <string>

#include "core/markers.hpp"
#include "core/reconstructor.hpp"

namespace fewha {

void Reconstructor::refuse_open_frame(const char* what) const {
  if (stream_open_)
    throw std::logic_error(std::string(what) +
                           ": a streamed frame is open (end_frame or begin_frame first)");
}

void Reconstructor::begin_frame() {
  stream_open_ = true;
  stream_arrived_ = 0;
  stream_gathered_ = 0;
  stream_report_ = FrameReport{};
  // What the frame needs from the last one before any slope (reconstruct_frame does the same at
  // its start): off the critical path when begin_frame comes before the first packet.
  const int threads = team_threads(op_.kernels().strategy);
  op_.prepare(threads);
  pcg_.prepare(threads);
  run_team(threads, team_shared_, [&](Team& team) { prepare_frame(team); });
}

void Reconstructor::add_wfs(int g, const float* slopes_g) {
  if (!stream_open_) throw std::logic_error("add_wfs: no frame open (begin_frame first)");
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  if (g < 0 || g >= n_wfs)
    throw std::invalid_argument("add_wfs: WFS index " + std::to_string(g) + " outside [0, " +
                                std::to_string(n_wfs) + ")");
  const WavefrontSensor& wfs = sys_.wfs[g];
  const std::uint64_t bit = wfs_bit(g);
  if (stream_arrived_ & bit)
    throw std::invalid_argument("add_wfs: WFS " + wfs.label + " added twice in one frame");
  const std::size_t n_g = static_cast<std::size_t>(wfs.n_slopes), off = wfs.slope_offset;
  FrameReport& report = stream_report_;

  // The bad-data check of check_frame, on this WFS alone.
  if (opt_.bad_frames == BadFramePolicy::strict) {
    const std::size_t bad = first_non_finite(slopes_g, n_g);
    if (bad < n_g)
      throw std::invalid_argument("slope " + std::to_string(off + bad) + " is not finite (" +
                                  std::to_string(slopes_g[bad]) + "; WFS " + wfs.label +
                                  ", its slope " + std::to_string(bad) + ")");
  }
  // The raw slopes go where line 4 puts the pseudo-open-loop ones (a copy is exact).
  float* s_g = s_pol_.data() + off;
  std::copy(slopes_g, slopes_g + n_g, s_g);
  stream_arrived_ |= bit;
  bool replaced = false;
  if (opt_.bad_frames == BadFramePolicy::predict) {
    const SlopeLimits limits{opt_.saturation_limit, opt_.detect_dead_wfs};
    const WfsCheck check = check_wfs(sys_, g, s_pol_.data(), nullptr, limits);
    replaced = check.fault != WfsFault::none;
    switch (check.fault) {
      case WfsFault::none: case WfsFault::missing: break;
      case WfsFault::non_finite: report.non_finite_wfs |= bit; break;
      case WfsFault::saturated: report.saturated_wfs |= bit; break;
      case WfsFault::dead: report.dead_wfs |= bit; break;
    }
    if (replaced) {
      report.replaced_wfs |= bit;
      if (check.fault == WfsFault::non_finite || check.fault == WfsFault::saturated)
        report.bad_slopes += check.bad_slopes;
    }
  }

  // The WFSs whose P^T may follow now (decided here: every thread runs the same gathers).
  const int gather_from = stream_gathered_;
  while (stream_gathered_ < n_wfs && (stream_arrived_ & wfs_bit(stream_gathered_)))
    ++stream_gathered_;
  const int gather_to = stream_gathered_;

  const KernelTable<float>& k = op_.kernels();
  const int threads = team_threads(k.strategy);
  op_.prepare(threads);
  run_team(threads, team_shared_, [&](Team& team) {
    if (replaced) {
      // The prediction A_g W^-1 c^(i) instead (reconstruct_frame's leader does the same).
      team.barrier();
      if (team.leader()) op_.tomography_wfs(g, nodal_.data(), s_g);
    } else if (opt_.loop == LoopMode::closed) {
      // Line 4 for WFS g: s_g += Gamma_g sum_m P_{g,m} a^(i+1-d)_m, the DM term formed in
      // begin_frame (prepare_frame).
      FEWHA_REGION(markers::kPseudoOpenLoop);
      team.axpy(k, n_g, 1.f, dm_slopes_.data() + off, s_g);
    }
    op_.rhs_wfs(g, s_pol_.data());  // line 6 up to the input of P^T
    for (int h = gather_from; h < gather_to; ++h) op_.rhs_gather_wfs(h);
  });
}

FrameReport Reconstructor::end_frame(float* commands) {
  if (!stream_open_) throw std::logic_error("end_frame: no frame open (begin_frame first)");
  stream_open_ = false;
  FrameReport report = stream_report_;
  const std::uint64_t missing = every_wfs() & ~stream_arrived_;
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  if (missing != 0 && opt_.bad_frames == BadFramePolicy::strict)
    for (int g = 0; g < n_wfs; ++g)
      if (missing & wfs_bit(g))
        throw std::invalid_argument("WFS " + sys_.wfs[g].label +
                                    " delivered no slopes (bad-frame policy strict)");
  report.missing_wfs |= missing;
  report.replaced_wfs |= missing;
  stream_missing_ = missing;
  return run_frame(nullptr, commands, report);
}

void Reconstructor::finish_streamed_rhs(Team& team) {
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  if (stream_missing_ != 0) {  // the missing WFSs' predictions and their share of line 6
    team.barrier();
    if (team.leader())
      for (int g = 0; g < n_wfs; ++g)
        if (stream_missing_ & wfs_bit(g))
          op_.tomography_wfs(g, nodal_.data(), s_pol_.data() + sys_.wfs[g].slope_offset);
    for (int g = 0; g < n_wfs; ++g)
      if (stream_missing_ & wfs_bit(g)) op_.rhs_wfs(g, s_pol_.data());
  }
  for (int g = stream_gathered_; g < n_wfs; ++g) op_.rhs_gather_wfs(g);  // P^T still waiting
  op_.rhs_from_layers(b_.data());                                        // W^-T
}

}  // namespace fewha
