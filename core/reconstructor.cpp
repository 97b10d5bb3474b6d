#include "core/reconstructor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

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
  return o;
}

std::size_t first_non_finite(const float* x, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return i;
  return n;
}

namespace {
// The preconditioner is set up once per configuration in double precision (exact diagonal).
JacobiPreconditioner make_jacobi(const System& sys, const std::vector<double>& prior) {
  Tomography<double> op(sys, prior, sys.config.reconstructor.alpha, reference_kernels<double>());
  return JacobiPreconditioner(op, sys.config.reconstructor.tau);
}
}  // namespace

Reconstructor::Reconstructor(const System& sys, const KernelTable<float>& kernels,
                             ReconstructorOptions opt)
    : sys_(sys),
      opt_(opt),
      op_(sys, make_prior(sys), sys.config.reconstructor.alpha, kernels),
      jacobi_(make_jacobi(sys, make_prior(sys))),
      pcg_(sys.n_coeffs, std::max(1, opt.iterations), kernels) {
  if (opt_.iterations < 1)
    throw ConfigError("loop.iterations = " + std::to_string(opt_.iterations) + ": must be >= 1");
  if (opt_.delay_frames < 1)
    throw ConfigError("loop.delay_frames = " + std::to_string(opt_.delay_frames) +
                      ": must be >= 1 for the reconstructor's control law");
  const auto& inv = jacobi_.inverse_diagonal();
  inv_jacobi_.assign(inv.begin(), inv.end());
  c_.assign(sys.n_coeffs, 0.f);
  b_ = b_prev_ = r_ = nodal_ = c_;
  s_pol_.assign(sys.n_slopes, 0.f);
  dm_slopes_ = s_pol_;
  a_fit_.assign(sys.n_actuators, 0.f);
  history_.assign(opt_.delay_frames, a_fit_);
}

void Reconstructor::reset() {
  std::fill(c_.begin(), c_.end(), 0.f);
  std::fill(b_prev_.begin(), b_prev_.end(), 0.f);
  std::fill(r_.begin(), r_.end(), 0.f);
  for (auto& a : history_) std::fill(a.begin(), a.end(), 0.f);
  pcg_.forget_directions();
}

FrameReport Reconstructor::reconstruct_frame(const float* slopes, float* commands) {
  const std::size_t n_s = sys_.n_slopes, n_c = sys_.n_coeffs, n_a = sys_.n_actuators;
  const std::size_t bad = first_non_finite(slopes, n_s);
  if (bad < n_s)
    throw std::invalid_argument("slope " + std::to_string(bad) + " is not finite (" +
                                std::to_string(slopes[bad]) + ")");
  const KernelTable<float>& k = op_.kernels();
  FrameReport report;

  // Line 4: pseudo-open-loop slopes with the DM shapes the measurement saw (two frames back).
  const float* s = slopes;
  if (opt_.loop == LoopMode::closed) {
    op_.dm_slopes(oldest().data(), dm_slopes_.data());
    k.copy(n_s, slopes, s_pol_.data());
    k.axpy(n_s, 1.f, dm_slopes_.data(), s_pol_.data());
    s = s_pol_.data();
  }
  // Line 6: b = W^-T A^T C^-1 s.
  op_.rhs(s, b_.data());
  report.rhs_norm = std::sqrt(k.dot(n_c, b_.data(), b_.data()));
  // Line 7: r0 = (b - b_prev) + r_prev.
  k.axpy(n_c, 1.f, b_.data(), r_.data());
  k.axpy(n_c, -1.f, b_prev_.data(), r_.data());
  std::swap(b_, b_prev_);
  // Line 8: augmented PCG from the warm start c.
  auto apply_M = [this](const float* in, float* out) { op_.apply_M(in, out); };
  report.pcg = pcg_.solve(apply_M, inv_jacobi_.data(), c_.data(), r_.data(), opt_.iterations,
                          0.0, opt_.augment);
  // Line 9: a~ = F W^-1 c.
  op_.wavelet_to_nodal(c_.data(), nodal_.data());
  op_.fit_dms(nodal_.data(), a_fit_.data());
  // Lines 10-14: control law.
  const float g = static_cast<float>(opt_.gain);
  const std::vector<float>& a_now = newest();
  if (opt_.loop == LoopMode::closed) {
    const std::vector<float>& a_seen = oldest();
    for (std::size_t i = 0; i < n_a; ++i) commands[i] = a_now[i] + g * (a_fit_[i] - a_seen[i]);
  } else {
    for (std::size_t i = 0; i < n_a; ++i) commands[i] = (1.f - g) * a_now[i] + g * a_fit_[i];
  }
  // The oldest entry becomes a^(i+1).
  newest_ = (newest_ + 1) % history_.size();
  k.copy(n_a, commands, history_[newest_].data());
  return report;
}

namespace {
std::size_t plan_bytes(const kernels::Interp1D& p) {
  return p.k.size() * sizeof(int) + (p.w0.size() + p.w1.size()) * sizeof(double);
}
std::size_t plan_bytes(const kernels::BilinearPlan& p) { return plan_bytes(p.x) + plan_bytes(p.y); }

// The geometry the frame path reads: interpolation plans, masks, noise weights.
std::size_t system_plan_bytes(const System& sys) {
  std::size_t bytes = sys.subap_active.size() + sys.sh.active.size() * sizeof(int);
  for (const auto& members : sys.ngs_binning.members) bytes += members.size() * sizeof(int);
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
  m.emplace_back("solver state (c, b, r, W^-1 c)",
                 f * (c_.size() + b_.size() + b_prev_.size() + r_.size() + nodal_.size()));
  m.emplace_back("slopes buffers", f * (s_pol_.size() + dm_slopes_.size()));
  m.emplace_back("DM commands (fit and the delay line)",
                 f * a_fit_.size() * (1 + history_.size()));
  return m;
}

}  // namespace fewha
