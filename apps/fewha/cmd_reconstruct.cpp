// `fewha reconstruct`: runs the per-frame driver (paper Algorithm 1, core/reconstructor.hpp) over
// a recorded time series of slopes and writes the DM commands of every frame (docs/cli.md).

#include <chrono>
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
#include "core/frame_health.hpp"
#include "core/npy.hpp"
#include "core/progress.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/units.hpp"
#include "variants/registry.hpp"

namespace fewha::cli {

namespace {

using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point t) {
  return std::chrono::duration<double>(clock_type::now() - t).count();
}

// Reads the slopes and checks all of them before anything runs: (frames, n_slopes) or one
// frame (n_slopes,), every value finite (also after the conversion to float32). Slopes in
// arcsec (`rad_per_slope_unit` != 1) are converted to the reconstructor's radians first.
// With `allow_non_finite` (the predict policy) NaN / Inf slopes are passed on to the
// reconstructor, which replaces the WFS they belong to for that frame.
std::vector<float> read_slopes(const std::string& path, const System& sys, std::size_t& frames,
                               bool allow_non_finite, double saturation_limit,
                               double rad_per_slope_unit) {
  NpyArray s;
  try {
    s = read_array(path);
  } catch (const NpyError& e) {
    throw NpyError(std::string("--slopes ") + e.what());
  }
  const std::string what = "--slopes " + path;
  const std::string purpose = "reconstruct slopes of config " + sys.config.name;
  const long n_slopes = static_cast<long>(sys.n_slopes);
  if (s.shape.size() == 1) {
    require_shape(s, {n_slopes}, what, purpose);
    frames = 1;
  } else if (s.shape.size() == 2) {
    require_shape(s, {-1, n_slopes}, what, purpose);
    frames = s.shape[0];
  } else {
    throw NpyError(what + ": expected shape (frames, " + std::to_string(n_slopes) + ") or (" +
                   std::to_string(n_slopes) + ",) for " + purpose + ", got " +
                   format_shape(s.shape));
  }
  if (frames == 0)
    throw std::invalid_argument(what + ": holds no frames (shape " + format_shape(s.shape) + ")");
  if (rad_per_slope_unit != 1.0)
    for (double& v : s.data) v *= rad_per_slope_unit;
  std::vector<float> slopes(s.data.size());
  for (std::size_t i = 0; i < s.data.size(); ++i) {
    slopes[i] = static_cast<float>(s.data[i]);
    if (std::isfinite(slopes[i]) || allow_non_finite) continue;
    const std::size_t f = i / sys.n_slopes, k = i % sys.n_slopes;
    const std::string kind =
        std::isfinite(s.data[i])
            ? "finite in float64 (" + std::to_string(s.data[i]) + ") but beyond the float32 range"
            : non_finite_name(s.data[i]);
    throw std::invalid_argument(what + ": frame " + std::to_string(f) + ", slope index " +
                                std::to_string(k) + " (" + describe_slope(sys, k) + ") is " + kind +
                                "; no frame was reconstructed (--bad-frames predict replaces "
                                "such a WFS by the model's prediction instead)");
  }
  // A slope beyond the saturation limit is more tilt than a subaperture can measure: under
  // strict it is refused, as it would drive the loop far away (predict replaces the WFS).
  for (std::size_t i = 0; i < slopes.size() && !allow_non_finite; ++i) {
    if (!(std::fabs(slopes[i]) > saturation_limit)) continue;
    const std::size_t f = i / sys.n_slopes, k = i % sys.n_slopes;
    char value[96];
    std::snprintf(value, sizeof value, "%.6g beyond the saturation limit %.4g", slopes[i],
                  saturation_limit);
    throw std::invalid_argument(
        what + ": frame " + std::to_string(f) + ", slope index " + std::to_string(k) + " (" +
        describe_slope(sys, k) + ") is " + value +
        " (half the field of view, reconstructor.wfs_field_of_view_arcsec, or "
        "reconstructor.saturation_limit_arcsec; slope units, docs/configuration.md); no frame "
        "was reconstructed (--bad-frames predict replaces such a WFS instead)");
  }
  return slopes;
}

}  // namespace

Runner register_reconstruct_command(CLI::App& app) {
  struct Args {
    ThreadOptions threads;
    std::string config, slopes, out, variant = "scalar", loop, residuals, bad_frames;
    std::string slope_units = "rad";
    int iterations = 0;
    double gain = 0;
    bool strict_health = false;
  };
  auto a = std::make_shared<Args>();
  app.add_option("--config", a->config, "Shipped configuration name or TOML file")->required();
  app.add_option("--slopes", a->slopes,
                 "Measured slopes, .npy or FITS (.fits), (frames, n_slopes) or (n_slopes,); "
                 "closed-loop residual slopes in closed loop")
      ->required();
  app.add_option("--out", a->out,
                 "DM commands, .npy or FITS (.fits) by extension, float32 (frames, n_actuators), "
                 "rad of phase at the reference wavelength")
      ->required();
  app.add_option("--slope-units", a->slope_units,
                 "Units of --slopes: rad (phase difference at atmosphere.wavelength across a "
                 "subaperture, the reconstructor's own) or arcsec (tilt across a subaperture, as "
                 "COMPASS writes; converted with 2 pi d / lambda_ref per arcsec)")
      ->check(CLI::IsMember({"rad", "arcsec"}))
      ->capture_default_str();
  CLI::Option* iters = app.add_option("--iters", a->iterations,
                                      "PCG iterations per frame (default: loop.iterations)")
                           ->check(CLI::Range(1, 50));
  CLI::Option* loop = app.add_option("--loop", a->loop, "open or closed (default: loop.mode)")
                          ->check(CLI::IsMember({"open", "closed"}));
  CLI::Option* gain = app.add_option("--gain", a->gain, "Loop gain in [0, 1] (default: loop.gain)")
                          ->check(CLI::Range(0.0, 1.0));
  app.add_option("--variant", a->variant, "Kernel variant (" + variant_names() + ")")
      ->capture_default_str();
  app.add_option("--residuals", a->residuals, "Also write per-frame PCG statistics as CSV");
  CLI::Option* bad_frames =
      app.add_option("--bad-frames", a->bad_frames,
                     "strict: refuse NaN/Inf slopes; predict: replace a WFS with NaN/Inf, "
                     "saturated (reconstructor.saturation_limit_arcsec) or all-zero slopes by the "
                     "model's prediction for that frame (default: reconstructor.bad_frames)")
          ->check(CLI::IsMember({"strict", "predict"}));
  app.add_flag("--strict-health", a->strict_health,
               "Exit with status 3 when any frame was skipped, had a WFS replaced, or had its "
               "solver or commands reset or held (the health summary on stderr counts them)");
  a->threads.add_to(app);
  app.footer(
      "The slopes may be float32 or float64 (converted to float32: the frame path is float32). "
      "Every value is checked before the first frame; on any error no output file is written. "
      "Units and signs of slopes and commands: docs/library.md (Units). "
      "Progress goes to stderr for runs longer than about 1 s, the summary to stdout.");

  return [a, iters, loop, gain, bad_frames]() -> int {
    const KernelTable<float>& kernels = select_variant(a->variant);
    a->threads.apply();
    require_writable_path(a->out, "--out");
    require_different_files(a->out, "--out", a->slopes, "--slopes");
    if (is_file(a->config)) require_different_files(a->out, "--out", a->config, "--config");
    if (!a->residuals.empty()) {
      require_writable_path(a->residuals, "--residuals");
      require_different_files(a->residuals, "--residuals", a->out, "--out");
      require_different_files(a->residuals, "--residuals", a->slopes, "--slopes");
      if (is_file(a->config))
        require_different_files(a->residuals, "--residuals", a->config, "--config");
    }

    Config cfg = load_config(a->config);
    // Command-line options override the configuration's [loop] table.
    if (iters->count()) cfg.loop.iterations = a->iterations;
    if (loop->count()) cfg.loop.mode = a->loop;
    if (gain->count()) cfg.loop.gain = a->gain;
    if (bad_frames->count()) cfg.reconstructor.bad_frames = a->bad_frames;
    const System sys = build_system(cfg);
    const bool predict = cfg.reconstructor.bad_frames == "predict";

    const ReconstructorOptions options = ReconstructorOptions::from_config(cfg);
    std::size_t frames = 0;
    const std::vector<float> slopes =
        read_slopes(a->slopes, sys, frames, predict, options.saturation_limit,
                    a->slope_units == "arcsec" ? slope_rad_per_arcsec(cfg) : 1.0);

    const auto setup_start = clock_type::now();
    Reconstructor rec(sys, kernels, options);
    const double setup = seconds_since(setup_start);

    const std::size_t n_s = sys.n_slopes, n_a = sys.n_actuators;
    std::vector<float> commands(frames * n_a);
    std::vector<double> frame_ms(frames);
    std::string csv =
        "frame,iterations,rhs_norm,initial_residual,projected_residual,final_residual,"
        "relative_final_residual,breakdown,replaced_wfs,frame_skipped,recovered,time_ms\n";
    double residual_sum = 0, relative_sum = 0;
    int breakdowns = 0, frames_with_replacements = 0, replaced_wfs_frames = 0, skipped = 0;
    FrameHealth health;
    // Quiet for runs shorter than a second (core/progress.hpp has the rules).
    Progress progress("fewha reconstruct", static_cast<long>(frames));
    progress.silent_for(1.0).unit("frames");
    for (std::size_t f = 0; f < frames; ++f) {
      const auto t = clock_type::now();
      const FrameReport r = rec.reconstruct_frame(&slopes[f * n_s], &commands[f * n_a]);
      frame_ms[f] = 1e3 * seconds_since(t);
      const double rel = r.rhs_norm > 0 ? r.pcg.final_residual / r.rhs_norm : 0.0;
      residual_sum += r.pcg.final_residual;
      relative_sum += rel;
      breakdowns += r.pcg.broke_down() ? 1 : 0;
      const int replaced = __builtin_popcountll(r.replaced_wfs);
      frames_with_replacements += replaced > 0 ? 1 : 0;
      replaced_wfs_frames += replaced;
      skipped += r.frame_skipped ? 1 : 0;
      health.add(r);
      char line[320];
      std::snprintf(line, sizeof line, "%zu,%d,%.9g,%.9g,%.9g,%.9g,%.9g,%d,%d,%d,%d,%.6f\n", f,
                    r.pcg.iterations, r.rhs_norm, r.pcg.initial_residual, r.pcg.projected_residual,
                    r.pcg.final_residual, rel, r.pcg.broke_down() ? 1 : 0, replaced,
                    r.frame_skipped ? 1 : 0, r.recovered() ? 1 : 0, frame_ms[f]);
      csv += line;
      progress.update(static_cast<long>(f + 1));
    }
    progress.finish();

    StagedOutputs outputs;
    outputs.add_npy(a->out, {frames, n_a}, commands.data());
    if (!a->residuals.empty()) outputs.add_text(a->residuals, csv);
    outputs.commit();

    const double n = static_cast<double>(frames);
    std::printf(
        "reconstruct: %zu frames, median %.3f ms per frame, mean final residual %.4g "
        "(mean relative to |b|: %.4g)\n",
        frames, median(frame_ms), residual_sum / n, relative_sum / n);
    std::printf(
        "  config %s, variant %s, %s loop, %d PCG iterations, gain %g; set-up %.2f s "
        "(preconditioner %.2f s); wrote %s (%zu, %zu) float32%s%s\n",
        sys.config.name.c_str(), a->variant.c_str(), cfg.loop.mode.c_str(), cfg.loop.iterations,
        cfg.loop.gain, setup, rec.preconditioner().setup_seconds(), a->out.c_str(), frames, n_a,
        a->residuals.empty() ? "" : " and ", a->residuals.c_str());
    // A diverging loop (e.g. open-loop slopes given to the closed loop) must not go unnoticed.
    const std::size_t bad = first_non_finite(commands.data(), commands.size());
    if (bad < commands.size())
      std::fprintf(stderr,
                   "fewha reconstruct: warning: the commands of frame %zu onwards are not finite "
                   "(first: actuator %zu); the loop diverged\n",
                   bad / n_a, bad % n_a);
    if (predict && (frames_with_replacements > 0 || skipped > 0))
      std::printf("  bad frames (predict): %d frames had WFSs replaced by the prediction (%d "
                  "WFS-frames), %d frames skipped (no usable WFS)\n",
                  frames_with_replacements, replaced_wfs_frames, skipped);
    if (breakdowns > 0)
      std::fprintf(stderr, "fewha reconstruct: warning: PCG breakdown in %d of %zu frames\n",
                   breakdowns, frames);
    if (!report_health("fewha reconstruct", health, a->strict_health)) return 3;
    return 0;
  };
}

}  // namespace fewha::cli
