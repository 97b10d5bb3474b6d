#include "core/operators.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/augmented_pcg.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/tomography.hpp"
#include "variants/registry.hpp"

namespace fewha {

const std::vector<OperatorSpec>& operator_specs() {
  static const std::vector<OperatorSpec> specs = {
      {"dwt", OpKind::dwt, false, true},
      {"idwt", OpKind::idwt, false, true},
      {"propagate", OpKind::propagate, true, true},
      {"propagate-adjoint", OpKind::propagate_adjoint, true, true},
      {"sh", OpKind::sh, true, false},
      {"sh-adjoint", OpKind::sh_adjoint, true, false},
      {"noise-weight", OpKind::noise_weight, true, false},
      {"apply-M", OpKind::apply_M, false, false},
      {"rhs", OpKind::rhs, false, false},
      {"solve", OpKind::solve, false, false},
  };
  return specs;
}

std::string operator_names() {
  std::string names;
  for (const OperatorSpec& s : operator_specs())
    names += (names.empty() ? "" : ", ") + std::string(s.name);
  return names;
}

const OperatorSpec& find_operator(const std::string& name) {
  for (const OperatorSpec& s : operator_specs())
    if (name == s.name) return s;
  throw std::invalid_argument("unknown operator '" + name + "' (operators: " + operator_names() +
                              ")");
}

Shapes operator_shapes(OpKind kind, const System& sys, Selection sel) {
  const Shape coeffs = {sys.n_coeffs};
  const Shape pupil = {static_cast<std::size_t>(sys.pupil_n),
                       static_cast<std::size_t>(sys.pupil_n)};
  const Shape layers = sel.layer < 0 ? coeffs
                                     : Shape{static_cast<std::size_t>(sys.layers[sel.layer].n),
                                             static_cast<std::size_t>(sys.layers[sel.layer].n)};
  const Shape wfs_slopes = sel.wfs < 0 ? Shape{sys.n_slopes}
                                       : Shape{static_cast<std::size_t>(sys.wfs[sel.wfs].n_slopes)};
  switch (kind) {
    case OpKind::dwt:
    case OpKind::idwt: return {layers, layers};
    case OpKind::propagate: return {layers, pupil};
    case OpKind::propagate_adjoint: return {pupil, layers};
    case OpKind::sh: return {pupil, wfs_slopes};
    case OpKind::sh_adjoint: return {wfs_slopes, pupil};
    case OpKind::noise_weight: return {wfs_slopes, wfs_slopes};
    case OpKind::apply_M: return {coeffs, coeffs};
    case OpKind::rhs:
    case OpKind::solve: return {Shape{sys.n_slopes}, coeffs};
  }
  return {};
}


namespace {

template <class T>
void transform_layers(OpKind kind, const System& sys, Selection sel, const KernelTable<T>& k,
                      const T* in, T* out) {
  // Plain orthonormal db3 of each layer (kernels/dwt.hpp), no delta_l scaling.
  for (int l = 0; l < static_cast<int>(sys.layers.size()); ++l) {
    if (sel.layer >= 0 && l != sel.layer) continue;
    const LayerGrid& g = sys.layers[l];
    const std::size_t off = sel.layer >= 0 ? 0 : g.offset;
    std::vector<T> work(kernels::dwt2_work_size(g.n));
    if (kind == OpKind::dwt)
      k.dwt2_forward(g.n, g.levels, in + off, out + off, work.data());
    else
      k.dwt2_inverse(g.n, g.levels, in + off, out + off, work.data());
  }
}

template <class T>
OpResult<T> solve_tomography(const System& sys, const KernelTable<T>& k, const T* slopes,
                             const SolveSettings& settings) {
  using clock = std::chrono::steady_clock;
  const std::vector<double> prior = make_prior(sys);
  const double alpha = sys.config.reconstructor.alpha;
  Tomography<T> op(sys, prior, alpha, k);
  // The preconditioner is set up in double with the reference kernels, as the Reconstructor does.
  const auto t0 = clock::now();
  Tomography<double> reference(sys, prior, alpha, reference_kernels<double>());
  const JacobiPreconditioner jacobi(reference, sys.config.reconstructor.tau);
  const double setup = std::chrono::duration<double>(clock::now() - t0).count();
  const std::vector<T> inv_jacobi(jacobi.inverse_diagonal().begin(),
                                  jacobi.inverse_diagonal().end());

  const std::size_t n = sys.n_coeffs;
  OpResult<T> res;
  std::vector<T> b(n), r(n);
  res.out.assign(n, T(0));
  op.rhs(slopes, b.data());
  // A b that overflowed would make the solver return c = 0 as if converged: silent zeros.
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(b[i]))
      throw NonFiniteResult("its right-hand side b (index " + std::to_string(i) + ") is " +
                            (std::isnan(b[i]) ? "NaN" : "Inf"));
  r = b;  // residual of the zero start
  AugmentedPcg<T> pcg(n, 1, k);
  // The start is c = 0, so |r| on entry is |b| and the stop rule's relative residual |r| / |b|.
  const PcgMonitor print_iteration = [](const PcgIteration& it) {
    std::fprintf(stderr, "fewha op solve: iteration %d |r| %.6e |r|/|b| %.6e\n", it.iteration,
                 it.residual, it.relative_residual);
  };
  const auto t1 = clock::now();
  const PcgStats stats =
      pcg.solve_plain([&op](const T* x, T* y) { op.apply_M(x, y); }, inv_jacobi.data(),
                      res.out.data(), r.data(),
                      StopRule::relative_to_entry(settings.max_iterations, settings.tol),
                      settings.monitor ? print_iteration : PcgMonitor{});
  const double solve_s = std::chrono::duration<double>(clock::now() - t1).count();

  // The recursively updated residual can drift from b - M c; report the true one too.
  std::vector<T> mc(n);
  op.apply_M(res.out.data(), mc.data());
  double true_r2 = 0, b2 = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = static_cast<double>(b[i]) - static_cast<double>(mc[i]);
    true_r2 += d * d;
    b2 += static_cast<double>(b[i]) * b[i];
  }
  const double b_norm = std::sqrt(b2);
  const double rel = b_norm > 0 ? stats.final_residual / b_norm : 0.0;
  const double true_rel = b_norm > 0 ? std::sqrt(true_r2) / b_norm : 0.0;
  char line[512];
  std::snprintf(line, sizeof line,
                "solve: %d PCG iterations (Jacobi), relative residual %.3e (recursive), "
                "|b - M c| / |b| = %.3e, tol %.1e, |b| = %.6g; preconditioner set-up %.3f s, "
                "solve %.3f s\n",
                stats.iterations, rel, true_rel, settings.tol, b_norm, setup, solve_s);
  res.report = line;
  // Not converging is reported, not an error: the last iterate is still written.
  if (stats.broke_down()) {
    res.warning = "fewha op: warning: PCG breakdown (p^T M p <= 0 or not finite) after " +
                  std::to_string(stats.iterations) + " iterations; the last iterate is written\n";
  } else if (rel > settings.tol) {
    std::snprintf(line, sizeof line,
                  "fewha op: warning: not converged: relative residual %.3e > tol %.1e after "
                  "%d iterations (raise --max-iters)\n",
                  rel, settings.tol, stats.iterations);
    res.warning = line;
  }
  res.unhealthy = stats.broke_down() || rel > settings.tol;
  res.health = std::string("fewha op: health: 1 solve, ") +
               (stats.broke_down() ? "PCG breakdown" : rel > settings.tol ? "not converged"
                                                                        : "converged") +
               " after " + std::to_string(stats.iterations) + " iterations\n";
  res.nodal.resize(n);
  op.wavelet_to_nodal(res.out.data(), res.nodal.data());
  return res;
}

}  // namespace

template <class T>
OpResult<T> apply_operator(OpKind kind, const System& sys, Selection sel, const KernelTable<T>& k,
                           const std::vector<T>& in, const Shapes& shapes,
                           const SolveSettings& settings) {
  OpResult<T> res;
  std::size_t out_size = 1;
  for (std::size_t e : shapes.out) out_size *= e;
  res.out.assign(out_size, T(0));
  T* out = res.out.data();
  const T* x = in.data();
  const int g = sel.wfs;
  switch (kind) {
    case OpKind::dwt:
    case OpKind::idwt: transform_layers(kind, sys, sel, k, x, out); break;
    case OpKind::propagate:  // sum over layers of P_{g,l} f_l (docs/mathematics.md, Geometric
                             // propagation P)
      for (int l = 0; l < static_cast<int>(sys.layers.size()); ++l) {
        if (sel.layer >= 0 && l != sel.layer) continue;
        const std::size_t off = sel.layer >= 0 ? 0 : sys.layers[l].offset;
        k.bilinear_apply_add(sys.layer_to_pupil[g][l], x + off, out);
      }
      break;
    case OpKind::propagate_adjoint:  // f_l = P_{g,l}^T phi
      for (int l = 0; l < static_cast<int>(sys.layers.size()); ++l) {
        if (sel.layer >= 0 && l != sel.layer) continue;
        const std::size_t off = sel.layer >= 0 ? 0 : sys.layers[l].offset;
        k.bilinear_adjoint_add(sys.layer_to_pupil[g][l], x, out + off);
      }
      break;
    case OpKind::sh:  // Gamma_g: fine slopes, binned for the NGS (docs/mathematics.md,
                      // Shack-Hartmann Gamma)
      if (sys.wfs[g].is_lgs()) {
        k.shack_hartmann(sys.sh, x, out);
      } else {
        std::vector<T> fine(2 * static_cast<std::size_t>(sys.sh.n_active()));
        k.shack_hartmann(sys.sh, x, fine.data());
        k.ngs_bin(sys.ngs_binning, fine.data(), out);
      }
      break;
    case OpKind::sh_adjoint:
      if (sys.wfs[g].is_lgs()) {
        k.shack_hartmann_adjoint(sys.sh, x, out);
      } else {
        std::vector<T> fine(2 * static_cast<std::size_t>(sys.sh.n_active()));
        k.ngs_bin_adjoint(sys.ngs_binning, x, fine.data());
        k.shack_hartmann_adjoint(sys.sh, fine.data(), out);
      }
      break;
    case OpKind::noise_weight:  // C^-1 (docs/mathematics.md, Noise C_eta)
      if (g >= 0) {
        k.noise_weight(sys.wfs[g].noise, x, out);
      } else {
        for (const WavefrontSensor& w : sys.wfs)
          k.noise_weight(w.noise, x + w.slope_offset, out + w.slope_offset);
      }
      break;
    case OpKind::apply_M:
    case OpKind::rhs: {
      Tomography<T> op(sys, make_prior(sys), sys.config.reconstructor.alpha, k);
      if (kind == OpKind::apply_M)
        op.apply_M(x, out);
      else
        op.rhs(x, out);
      break;
    }
    case OpKind::solve: return solve_tomography(sys, k, x, settings);
  }
  return res;
}

template OpResult<float> apply_operator<float>(OpKind, const System&, Selection,
                                               const KernelTable<float>&, const std::vector<float>&,
                                               const Shapes&, const SolveSettings&);
template OpResult<double> apply_operator<double>(OpKind, const System&, Selection,
                                                 const KernelTable<double>&,
                                                 const std::vector<double>&, const Shapes&,
                                                 const SolveSettings&);

}  // namespace fewha
