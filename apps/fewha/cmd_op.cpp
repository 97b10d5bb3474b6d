// `fewha op NAME`: applies one operator of the reconstructor (core/operators.hpp) to an array from
// a .npy or FITS file (by extension, core/array_file.hpp), so that each piece of the mathematics
// can be checked from Python (docs/cli.md).
//
// float32 input runs Tomography<float> / the kernels of the selected variant; float64 input runs
// the double reference kernels. The output has the input's dtype.
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/fewha/cli_common.hpp"
#include "apps/fewha/commands.hpp"
#include "core/array_file.hpp"
#include "core/config.hpp"
#include "core/npy.hpp"
#include "core/operators.hpp"
#include "core/system.hpp"
#include "variants/registry.hpp"

namespace fewha::cli {

namespace {

// The slopes a slope-valued input holds, for naming a bad value; null when not slopes.
std::function<std::string(std::size_t)> slope_describer(OpKind kind, const System& sys,
                                                        Selection sel) {
  const bool slopes_in = kind == OpKind::sh_adjoint || kind == OpKind::noise_weight ||
                         kind == OpKind::rhs || kind == OpKind::solve;
  if (!slopes_in) return {};
  const std::size_t offset = sel.wfs < 0 ? 0 : sys.wfs[sel.wfs].slope_offset;
  return [&sys, offset](std::size_t k) { return describe_slope(sys, offset + k); };
}

// ---------------------------------------------------------------------------------------------
// Help footer: every operator's shapes, symbolic and for one configuration.

std::string shape_text(const Shape& s) { return format_shape(std::vector<std::size_t>(s)); }

// The examples use the configuration given with --config (`fewha op --config tiny --help`), else
// maory; they come from the built system, so they cannot drift from the code.
std::string shapes_footer(std::string config) {
  if (config.empty()) config = "maory";
  std::unique_ptr<System> sys;
  std::string why;
  try {
    sys = std::make_unique<System>(build_system(load_config(config)));
  } catch (const std::exception& e) {
    why = e.what();
  }
  const std::string name = sys ? sys->config.name : config;
  std::string text = "Operators (input -> output shape; 'e.g.' gives the sizes for config " + name +
                     "; `fewha op --config C --help` shows those of C):\n";
  auto row = [&](const char* name, const char* symbolic, OpKind kind, Selection sel,
                 const char* note) {
    char buf[256];
    std::string example;
    if (sys) {
      const Shapes s = operator_shapes(kind, *sys, sel);
      example = "e.g. " + shape_text(s.in) + " -> " + shape_text(s.out);
    }
    std::snprintf(buf, sizeof buf, "  %-20s %-38s %s\n", name, symbolic, example.c_str());
    text += buf;
    if (note[0]) text += std::string("  ") + std::string(21, ' ') + note + "\n";
  };
  const Selection all{-1, -1}, layer0{-1, 0}, lgs{0, -1}, lgs_layer0{0, 0};
  Selection ngs = lgs;
  if (sys && sys->n_ngs() > 0) ngs.wfs = sys->n_lgs();
  row("dwt", "(n_coeffs,) -> (n_coeffs,)", OpKind::dwt, all,
      "nodal layers -> wavelet coefficients: orthonormal db3 W_l of each layer (Mallat layout),");
  text += std::string(23, ' ') + "no delta_l scaling (the tomography's W^-T is W_l / delta_l)\n";
  row("dwt --layer L", "(n_L, n_L) -> (n_L, n_L)", OpKind::dwt, layer0, "");
  row("idwt", "(n_coeffs,) -> (n_coeffs,)", OpKind::idwt, all,
      "W_l^T = W_l^-1 of each layer, no scaling");
  row("idwt --layer L", "(n_L, n_L) -> (n_L, n_L)", OpKind::idwt, layer0, "");
  row("propagate", "(n_coeffs,) -> (pupil_n, pupil_n)", OpKind::propagate, lgs,
      "nodal layers -> wavefront of guide star G: sum_l P_{G,l} f_l (--wfs, default 0)");
  row("propagate --layer L", "(n_L, n_L) -> (pupil_n, pupil_n)", OpKind::propagate, lgs_layer0,
      "P_{G,L} f_L only");
  row("propagate-adjoint", "(pupil_n, pupil_n) -> (n_coeffs,)", OpKind::propagate_adjoint, lgs,
      "P_{G,l}^T of every layer");
  row("  ... --layer L", "(pupil_n, pupil_n) -> (n_L, n_L)", OpKind::propagate_adjoint, lgs_layer0,
      "");
  row("sh (LGS)", "(pupil_n, pupil_n) -> (2 n_active,)", OpKind::sh, lgs,
      "Shack-Hartmann Gamma_G: [x of active subapertures; y] (--wfs, default 0)");
  row("sh (NGS)", "(pupil_n, pupil_n) -> (2 n_big,)", OpKind::sh, ngs,
      "fine slopes binned to the low-order sensor");
  row("sh-adjoint", "(n_slopes_G,) -> (pupil_n, pupil_n)", OpKind::sh_adjoint, lgs, "Gamma_G^T");
  row("noise-weight", "(n_slopes,) -> (n_slopes,)", OpKind::noise_weight, all,
      "C^-1 s of all WFSs (with --wfs G: that WFS's slopes, (n_slopes_G,) -> (n_slopes_G,))");
  row("apply-M", "(n_coeffs,) -> (n_coeffs,)", OpKind::apply_M, all,
      "M c = W^-T A^T C^-1 A W^-1 c + alpha D c (paper eq. 10)");
  row("rhs", "(n_slopes,) -> (n_coeffs,)", OpKind::rhs, all, "b = W^-T A^T C^-1 s");
  row("solve", "(n_slopes,) -> (n_coeffs,)", OpKind::solve, all,
      "c with M c = b(s): Jacobi PCG to --tol (relative); --nodal-out also writes W^-1 c");
  if (sys) {
    text +=
        "Sizes of config " + name + ": n_coeffs " + std::to_string(sys->n_coeffs) + ", layers n_L";
    for (const LayerGrid& l : sys->layers) text += " " + std::to_string(l.n);
    text += ", pupil_n " + std::to_string(sys->pupil_n) + ", n_slopes " +
            std::to_string(sys->n_slopes) + " (LGS " + std::to_string(sys->wfs.front().n_slopes) +
            " each";
    if (sys->n_ngs() > 0) text += ", NGS " + std::to_string(sys->wfs.back().n_slopes) + " each";
    text += ")\n";
  } else {
    text += "(config " + config + " could not be built for the examples: " + why + ")\n";
  }
  text +=
      "Layers are concatenated in order (layer l at offset sum of n_k^2, k < l), each [y][x]; "
      "slopes concatenate the WFSs (LGSs first), each [x; y] over active subapertures.\n"
      "float32 input uses the --variant kernels, float64 input the double reference kernels; "
      "the output has the input's dtype. Errors leave no output file.";
  return text;
}

}  // namespace

// A finite input whose result overflows (huge slopes through noise-weight, rhs or solve) is
// refused rather than written as Inf / NaN: the message names the input and its largest value.
[[noreturn]] void refuse_overflow(const NpyArray& in, const std::string& path, const char* op,
                                  const char* dtype, const std::string& what) {
  std::size_t largest = 0;
  for (std::size_t i = 1; i < in.data.size(); ++i)
    if (std::fabs(in.data[i]) > std::fabs(in.data[largest])) largest = i;
  char value[64];
  std::snprintf(value, sizeof value, "%.6g", in.data.empty() ? 0.0 : in.data[largest]);
  throw std::invalid_argument("--in " + path + ": " + op + " of this input is not finite in " +
                              dtype + " (" + what + "); the input is too large (largest |value| " +
                              value + " at index " + index_text(in.shape, largest) +
                              "); nothing was written");
}

template <class T>
void require_finite_result(const std::vector<T>& out, const NpyArray& in, const std::string& path,
                           const char* op, const char* dtype) {
  std::size_t bad = 0;
  while (bad < out.size() && std::isfinite(out[bad])) ++bad;
  if (bad == out.size()) return;
  refuse_overflow(in, path, op, dtype,
                  "output index " + std::to_string(bad) + " is " +
                      non_finite_name(static_cast<double>(out[bad])));
}

Runner register_op_command(CLI::App& app) {
  struct Args {
    ThreadOptions threads;
    std::string name, config, in, out, variant = "scalar", wfs, nodal_out;
    int layer = -1;
    SolveSettings solve;
    bool strict_health = false;
  };
  auto a = std::make_shared<Args>();
  app.add_option("NAME", a->name, "Operator: " + operator_names())->required();
  app.add_option("--config", a->config, "Shipped configuration name or TOML file")->required();
  app.add_option("--in", a->in, "Input .npy or FITS (.fits) file, float32 or float64")->required();
  app.add_option("--out", a->out,
                 "Output .npy or FITS (.fits) file, by extension (same dtype as the input)")
      ->required();
  app.add_option("--variant", a->variant,
                 "Kernel variant for float32 input (" + variant_names() + ")")
      ->capture_default_str();
  CLI::Option* wfs = app.add_option(
      "--wfs", a->wfs,
      "Wavefront sensor: 0-based index or label (LGS1, NGS2); propagate, propagate-adjoint, sh "
      "and sh-adjoint default to 0, noise-weight to all");
  CLI::Option* layer = app.add_option(
      "--layer", a->layer, "Only this layer (0-based): dwt, idwt, propagate, propagate-adjoint");
  CLI::Option* tol = app.add_option("--tol", a->solve.tol, "solve: relative residual target")
                         ->check(CLI::PositiveNumber)
                         ->capture_default_str();
  CLI::Option* max_iters =
      app.add_option("--max-iters", a->solve.max_iterations, "solve: iteration limit")
          ->check(CLI::Range(1, 1000000))
          ->capture_default_str();
  CLI::Option* nodal = app.add_option("--nodal-out", a->nodal_out,
                                      "solve: also write the nodal layers W^-1 c (n_coeffs,)");
  CLI::Option* monitor = app.add_flag(
      "--monitor", a->solve.monitor,
      "solve: print one line per PCG iteration to stderr (iteration, |r|, |r|/|b|; iteration 0 "
      "is the start)");
  app.footer([a] { return shapes_footer(a->config); });
  CLI::Option* strict = app.add_flag(
      "--strict-health", a->strict_health,
      "solve: exit with status 3 (after writing the outputs) when the PCG broke down or did not "
      "reach --tol (the health line on stderr says which)");
  a->threads.add_to(app);

  return [a, wfs, layer, tol, max_iters, nodal, strict, monitor]() -> int {
    const OperatorSpec& spec = find_operator(a->name);
    // Options that the operator would ignore are refused: ignoring them would hide a mistake.
    if (wfs->count() && !spec.uses_wfs)
      throw std::invalid_argument("--wfs is not used by operator " + std::string(spec.name));
    if (layer->count() && !spec.uses_layer)
      throw std::invalid_argument("--layer is not used by operator " + std::string(spec.name));
    if (spec.kind != OpKind::solve)
      for (CLI::Option* o : {tol, max_iters, nodal, strict, monitor})
        if (o->count())
          throw std::invalid_argument(o->get_name() + " is only used by operator solve");
    const KernelTable<float>& variant_kernels = select_variant(a->variant);
    a->threads.apply();
    require_writable_path(a->out, "--out");
    require_different_files(a->out, "--out", a->in, "--in");
    if (is_file(a->config)) require_different_files(a->out, "--out", a->config, "--config");
    if (nodal->count()) {
      require_writable_path(a->nodal_out, "--nodal-out");
      require_different_files(a->nodal_out, "--nodal-out", a->out, "--out");
      require_different_files(a->nodal_out, "--nodal-out", a->in, "--in");
      if (is_file(a->config))
        require_different_files(a->nodal_out, "--nodal-out", a->config, "--config");
    }

    NpyArray in;
    try {
      in = read_array(a->in);
    } catch (const NpyError& e) {
      throw NpyError(std::string("--in ") + e.what());
    }
    const System sys = build_system(load_config(a->config));
    Selection sel;
    if (spec.uses_wfs) {
      if (wfs->count())
        sel.wfs = parse_wfs(sys, a->wfs);
      else if (spec.kind != OpKind::noise_weight)
        sel.wfs = 0;
    }
    if (layer->count()) sel.layer = check_layer(sys, a->layer);

    const Shapes shapes = operator_shapes(spec.kind, sys, sel);
    std::vector<long> expected(shapes.in.begin(), shapes.in.end());
    require_shape(in, expected, "--in " + a->in,
                  std::string(spec.name) + " input of config " + sys.config.name);
    require_finite(in, "--in " + a->in, slope_describer(spec.kind, sys, sel));

    StagedOutputs outputs;
    std::string report, warning, health;
    bool unhealthy = false;
    const Shape nodal_shape = {sys.n_coeffs};
    if (in.dtype == "float32") {
      const std::vector<float> x(in.data.begin(), in.data.end());  // exact: values were float32
      OpResult<float> r;
      try {
        r = apply_operator<float>(spec.kind, sys, sel, variant_kernels, x, shapes, a->solve);
      } catch (const NonFiniteResult& e) {
        refuse_overflow(in, a->in, spec.name, "float32", e.what());
      }
      require_finite_result(r.out, in, a->in, spec.name, "float32");
      require_finite_result(r.nodal, in, a->in, spec.name, "float32");
      outputs.add_npy(a->out, shapes.out, r.out.data());
      if (nodal->count()) outputs.add_npy(a->nodal_out, nodal_shape, r.nodal.data());
      report = r.report;
      warning = r.warning;
      health = r.health;
      unhealthy = r.unhealthy;
    } else {
      if (a->variant != "scalar")
        std::fprintf(stderr,
                     "fewha op: note: float64 input runs the double reference kernels; "
                     "--variant %s applies to float32 input only\n",
                     a->variant.c_str());
      OpResult<double> r;
      try {
        r = apply_operator<double>(spec.kind, sys, sel, reference_kernels<double>(), in.data,
                                   shapes, a->solve);
      } catch (const NonFiniteResult& e) {
        refuse_overflow(in, a->in, spec.name, "float64", e.what());
      }
      require_finite_result(r.out, in, a->in, spec.name, "float64");
      require_finite_result(r.nodal, in, a->in, spec.name, "float64");
      outputs.add_npy(a->out, shapes.out, r.out.data());
      if (nodal->count()) outputs.add_npy(a->nodal_out, nodal_shape, r.nodal.data());
      report = r.report;
      warning = r.warning;
      health = r.health;
      unhealthy = r.unhealthy;
    }
    outputs.commit();
    std::fputs(report.c_str(), stdout);
    std::printf("%s: %s %s -> %s %s (%s)\n", spec.name, a->in.c_str(),
                format_shape(in.shape).c_str(), a->out.c_str(), format_shape(shapes.out).c_str(),
                in.dtype.c_str());
    std::fflush(stdout);  // the report before the warning when both go to one terminal
    std::fputs(warning.c_str(), stderr);
    std::fputs(health.c_str(), stderr);
    if (a->strict_health && unhealthy) {
      std::fputs("fewha op: --strict-health: the solve did not converge\n", stderr);
      return 3;
    }
    return 0;
  };
}

}  // namespace fewha::cli
