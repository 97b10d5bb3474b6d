// fewha_soak: a long closed-loop run of the reconstructor (docs/reliability.md, "Soak").
//
//   fewha_soak                                  # 100,000 MAORY frames, avx2 (auto), 1 thread
//   fewha_soak --frames 2000 --out /tmp/soak    # the CI version (scripts/soak.sh)
//
// Reports resident-memory growth (first vs last quarter), the solver residual's level and the
// drift of the recursive residual from b - M c, and every frame slower than --slow-factor x the
// median; writes CSV, JSON and Markdown to fewha-results/<host>/ in the current
// directory (or --out); a health line (frames skipped, replaced, reset, held) on stderr. Exit
// status: 0 passed, 1 a threshold failed (memory growth, drift, residual growth, non-finite
// output), 2 bad usage, 3 (--strict-health) passed but a frame needed recovery.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "bench/soak/soak_report.hpp"
#include "bench/soak/soak_run.hpp"
#include "core/atomic_file.hpp"
#include "core/finite_options.hpp"
#include "core/frame_health.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"
#include "variants/registry.hpp"

int main(int argc, char** argv) {
  using namespace fewha::soak;
  fewha::begin_run_record("fewha_soak", argc, argv);
  SoakOptions o;
  std::string out_dir;
  bool no_pin = false, strict_health = false;
  CLI::App app{"fewha_soak: long closed-loop run; memory, residual drift and slow frames"};
  app.add_option("--config", o.config, "shipped configuration name or TOML file")
      ->capture_default_str();
  app.add_option("--variant", o.variant,
                 "kernel variant (" + fewha::variant_names() + ", or auto: avx2 if available)")
      ->capture_default_str();
  app.add_option("--threads", o.threads,
                 "OpenMP threads, pinned to the cores this process may use")
      ->capture_default_str();
  app.add_flag("--no-pin", no_pin,
               "do not pin the threads (left to the OpenMP runtime anyway when OMP_PLACES or "
               "OMP_PROC_BIND is set)");
  app.add_option("--frames", o.frames, "frames to run (CI: 2000)")->capture_default_str();
  app.add_option("--recorded", o.recorded_frames,
                 "open-loop frames generated and played back and forth")
      ->capture_default_str();
  app.add_option("--sample-every", o.sample_every, "frames between memory/residual samples")
      ->capture_default_str();
  app.add_option("--true-residual-every", o.true_residual_every,
                 "frames between checks of the recursive residual against b - M c")
      ->capture_default_str();
  app.add_option("--refresh-interval", o.refresh_interval,
                 "reconstructor's periodic residual refresh (0 = off)")
      ->capture_default_str();
  app.add_option("--slow-factor", o.slow_factor, "report frames slower than this x the median")
      ->capture_default_str();
  app.add_option("--fault-every", o.fault_every,
                 "inject a bad WFS (missing, NaN, dead, saturated in turn) every N frames")
      ->capture_default_str();
  app.add_flag("--streaming", o.streaming,
               "run each frame through the streaming API (begin_frame, add_wfs per WFS in an "
               "order changing every frame, end_frame) instead of reconstruct_frame");
  app.add_option("--saturation-limit", o.saturation_limit, "|slope| bound of a saturated WFS, rad")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "model stream seed")->capture_default_str();
  app.add_option("--max-rss-growth-kib", o.max_rss_growth_kib,
                 "fail above this growth of resident memory (last - first quarter)")
      ->capture_default_str();
  app.add_option("--max-drift", o.max_recursion_drift,
                 "fail above this |r - (b - Mc)| / |b|")
      ->capture_default_str();
  app.add_option("--max-residual-growth", o.max_residual_level_growth,
                 "fail if the last quarter's mean |r|/|b| exceeds this x the first quarter's")
      ->capture_default_str();
  app.add_option("--out", out_dir,
                 "output folder (default fewha-results/<short hostname> in the current directory)");
  app.add_flag("--strict-health", strict_health,
               "exit with status 3 when the thresholds pass but a frame was skipped, had a WFS "
               "replaced, or had the solver or commands reset or held (--fault-every makes such "
               "frames on purpose)");
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);

  fewha::install_interrupt_cleanup("fewha_soak");
  try {
    fewha::set_pinning(!no_pin);
    const std::string dir = out_dir.empty() ? fewha::default_results_dir() : out_dir;
    fewha::check_output_directory(dir, "--out", true);  // before the long run, not after it
    const SoakResult r = run_soak(o);
    const std::string stem = "soak-" + o.config + "-" + r.options.variant + "-" +
                             std::to_string(o.threads) + "t-" + std::to_string(o.frames) +
                             (o.refresh_interval ? "-refresh" + std::to_string(o.refresh_interval) : "") +
                             (o.fault_every ? "-faults" + std::to_string(o.fault_every) : "") +
                             (o.streaming ? "-streaming" : "");
    for (const std::string& p : write_soak_report(r, dir, stem)) std::printf("wrote %s\n", p.c_str());
    std::printf("%s", soak_summary(r).c_str());
    std::fflush(stdout);
    const bool healthy = fewha::report_health("fewha_soak", r.health, strict_health);
    if (!r.failures.empty()) return 1;
    return healthy ? 0 : 3;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "fewha_soak: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fewha_soak: %s\n", e.what());
    return 2;
  }
}
