// bench_fewha: the main job. Sweeps variants x threads x PCG iterations of the per-frame driver
// (Algorithm 1, closed loop) on a stream of slopes from frozen-flow von Karman layers measured
// through the model with noise, and reports the paper's two scalability tables (time per frame
// versus iterations and versus threads), the memory footprint and the preconditioner set-up.
// `bench_fewha --help` explains the options, what is timed and the outputs (docs/bench_fewha.md).
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/fewha/bench_report.hpp"
#include "bench/fewha/options.hpp"
#include "bench/fewha/plots.hpp"
#include "bench/fewha/progress.hpp"
#include "bench/fewha/ranges.hpp"
#include "bench/fewha/run_loop.hpp"
#include "bench/fewha/sweep_plan.hpp"
#include "bench/fewha/tables.hpp"
#include "core/atomic_file.hpp"
#include "core/config.hpp"
#include "core/finite_options.hpp"
#include "core/frame_health.hpp"
#include "core/markers.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"
#include "sim/model_stream.hpp"
#include "variants/registry.hpp"

namespace fewha::bench {

namespace {

namespace fs = std::filesystem;
using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point t) {
  return std::chrono::duration<double>(clock_type::now() - t).count();
}

// Creates the output directory and checks that files can be written there, before the sweep.
void prepare_out_dir(const std::string& dir) { check_output_directory(dir, "--out", true); }

// The recorded stream must fit in memory: refuse more than half of the physical memory.
void check_stream_size(std::size_t frames, std::size_t n_slopes) {
  const double bytes = static_cast<double>(frames) * n_slopes * sizeof(float);
  const double physical =
      static_cast<double>(sysconf(_SC_PHYS_PAGES)) * static_cast<double>(sysconf(_SC_PAGE_SIZE));
  if (physical > 0 && bytes > 0.5 * physical)
    throw std::invalid_argument(
        "--frames + --warmup = " + std::to_string(frames) + " frames of " +
        std::to_string(n_slopes) + " slopes need " + format_fixed(bytes / 1e9, 1) +
        " GB for the recorded input stream, more than half of the memory (" +
        format_fixed(physical / 1e9, 1) + " GB); use fewer frames");
}

std::string run_label(const RunSpec& s) {
  return s.variant + ", " + std::to_string(s.threads) + (s.threads == 1 ? " thread, " : " threads, ") +
         std::to_string(s.iterations) + (s.iterations == 1 ? " iteration" : " iterations");
}

int run(const ResolvedOptions& opt) {
  const auto program_start = clock_type::now();
  BenchReport report;
  report.options = opt;
  report.date_utc = utc_timestamp();
  const MachineTopology& machine = machine_topology();
  report.plan = make_sweep_plan(opt.variants, opt.threads, opt.iters, machine.allowed_cores);
  const SweepPlan& plan = report.plan;
  if (opt.threads.back() > machine.allowed_cores)  // sorted: the largest count is last
    std::fprintf(stderr,
                 "warning: %d threads on %d allowed cores: rows with more threads than cores are "
                 "oversubscribed\n",
                 opt.threads.back(), machine.allowed_cores);
  report.config = load_config(opt.given.config);
  prepare_out_dir(opt.out_dir);
  auto t = clock_type::now();
  const System sys = build_system(report.config);
  report.system_setup_seconds = seconds_since(t);
  report.n_coeffs = sys.n_coeffs;
  report.n_slopes = sys.n_slopes;
  report.n_actuators = sys.n_actuators;
  std::printf("bench_fewha: config %s: %zu unknowns, %zu slopes, %zu actuators (system %.2f s)\n",
              report.config.name.c_str(), sys.n_coeffs, sys.n_slopes, sys.n_actuators,
              report.system_setup_seconds);
  std::printf("machine: %s, %d physical cores, %d hardware threads\n", cpu_model_text().c_str(),
              machine.physical_cores, machine.hardware_threads);
  for (const auto& [name, feature] : opt.unavailable)
    std::printf("variant %s skipped: this CPU lacks %s\n", name.c_str(), feature.c_str());
  const int total_frames = opt.given.warmup + opt.given.frames;
  std::printf("sweep: variants %s; threads %s; iterations %s; %zu runs of %d frames (%d warm-up)\n",
              [&] {
                std::string s;
                for (const auto& v : plan.variants) s += (s.empty() ? "" : ",") + v;
                return s;
              }().c_str(),
              format_int_range(plan.threads).c_str(), format_int_range(plan.iterations).c_str(),
              plan.runs.size(), total_frames, opt.given.warmup);
  std::printf("iterations table at %d threads: %s\n", plan.iterations_table_threads,
              plan.iterations_table_threads_reason.c_str());
  std::fflush(stdout);

  t = clock_type::now();
  const JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
  report.preconditioner_setup_seconds = jacobi.setup_seconds();
  std::printf("preconditioner set-up: %.3f s (JacobiPreconditioner::setup_seconds; %.3f s with "
              "its operator)\n",
              jacobi.setup_seconds(), seconds_since(t));

  ReconstructorOptions base = ReconstructorOptions::from_config(report.config);
  base.loop = LoopMode::closed;
  {
    // The footprint for the configuration's own loop.iterations, first variant, one thread.
    set_threads(1);
    Reconstructor rec(sys, select_variant(plan.variants.front()), base, jacobi);
    report.memory = rec.memory_report();
  }

  check_stream_size(total_frames, sys.n_slopes);
  t = clock_type::now();
  ModelStreamOptions stream_opt;
  stream_opt.seed = opt.given.seed;
  RecordedSlopeStream stream(sys, stream_opt, total_frames, reference_kernels<float>());
  report.stream_seconds = seconds_since(t);
  report.stream_bytes = stream.bytes();
  std::printf("input stream: %d frames recorded in %.2f s (%.1f MB)\n\n", total_frames,
              report.stream_seconds, stream.bytes() / 1048576.0);
  std::fflush(stdout);

  std::vector<PlannedRun> planned;
  for (const RunSpec& s : plan.runs)
    planned.push_back({s.variant + "@" + std::to_string(s.threads), run_label(s), total_frames,
                       frame_work(s)});
  SweepProgress progress(planned);
  RunInputs inputs{sys, jacobi, stream, base, opt.given.warmup, opt.given.frames};
  int current_threads = 0;
  for (std::size_t i = 0; i < plan.runs.size(); ++i) {
    const RunSpec& spec = plan.runs[i];
    if (spec.threads != current_threads) {
      current_threads = spec.threads;
      std::vector<std::string> binding = set_threads(spec.threads);
      if (opt.given.show_binding) {
        progress.finish();
        std::printf("binding for %d threads:\n", spec.threads);
        for (const auto& line : binding) std::printf("  %s\n", line.c_str());
      }
      report.bindings[spec.threads] = std::move(binding);
    }
    progress.start_run(static_cast<int>(i));
    RunResult r = run_frames(inputs, spec, select_variant(spec.variant),
                             plan.oversubscribed(spec.threads), progress);
    progress.finish();
    std::printf("run %zu/%zu %-28s median %8.3f ms  p99 %8.3f ms  max %8.3f ms  |r|/|b| %.3g%s\n",
                i + 1, plan.runs.size(), run_label(spec).c_str(), 1e3 * r.time.median,
                1e3 * r.time.p99, 1e3 * r.time.max, r.mean_relative_residual,
                r.oversubscribed ? "  oversubscribed" : "");
    std::fflush(stdout);
    report.runs.push_back(std::move(r));
  }
  progress.complete();
  const double sweep_seconds = progress.elapsed_seconds();
  report.balance = partition_balances(sys, plan.variants, balance_thread_counts(plan.threads),
                                      plan.threads_table_iterations.front());
  for (RunResult& r : report.runs) {
    const std::vector<BalanceRow> own =
        r.iterations == plan.threads_table_iterations.front()
            ? report.balance
            : partition_balances(sys, {r.variant}, {r.threads}, r.iterations);
    r.partition_balance = r.threads == 1 ? 1.0 : frame_balance_of(own, r.variant, r.threads);
  }

  std::printf("\n%s\n%s\n%s\n%s", format_text_table(iterations_table(plan, report.runs)).c_str(),
              format_text_table(threads_table(plan, report.runs)).c_str(),
              format_text_table(balance_table(report.balance, plan.physical_cores)).c_str(),
              memory_text(report).c_str());
  std::printf("preconditioner set-up %.3f s; sweep %.1f s\n\n", report.preconditioner_setup_seconds,
              sweep_seconds);

  report.wall_seconds = seconds_since(program_start);
  const std::string csv = output_path(report, ".csv"), json = output_path(report, ".json"),
                    md = output_path(report, ".md");
  OutputGroup outputs;  // the three files from this run or none of them
  outputs.add(csv, csv_text(report));
  outputs.add(json, json_text(report));
  outputs.add(md, markdown_text(report));
  outputs.commit();
  std::printf("wrote %s\nwrote %s\nwrote %s\n", csv.c_str(), json.c_str(), md.c_str());
  if (opt.given.no_plots) {
    std::printf("plots skipped (--no-plots); draw them with:\n  %s\n",
                plot_command(opt.given.python, json).c_str());
  } else {
    std::fflush(stdout);
    std::string why;
    if (draw_plots(opt.given.python, json, why)) {
      std::printf("wrote %s\nwrote %s\n", output_path(report, "_iterations.png").c_str(),
                  output_path(report, "_threads.png").c_str());
    } else {
      std::printf("plots not drawn (%s); draw them later with:\n  %s\n", why.c_str(),
                  plot_command(opt.given.python, json).c_str());
    }
  }
  std::printf("total %.1f s\n", seconds_since(program_start));
  std::fflush(stdout);
  FrameHealth health;  // over every run of the sweep
  for (const RunResult& r : report.runs) health.add(r.health);
  return report_health("bench_fewha", health, opt.given.strict_health) ? 0 : 3;
}

}  // namespace

}  // namespace fewha::bench

int main(int argc, char** argv) {
  CLI::App app{
      "bench_fewha: scalability of the FEWHA per-frame reconstruction (Algorithm 1, closed loop)\n"
      "over kernel variants, thread counts and PCG iterations"};
  fewha::begin_run_record("bench_fewha", argc, argv);
  fewha::bench::BenchOptions options;
  fewha::bench::add_bench_options(app, options);
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);
  fewha::install_interrupt_cleanup("bench_fewha");
  try {
    fewha::set_pinning(!options.no_pin);
    const fewha::bench::ResolvedOptions resolved =
        fewha::bench::resolve_options(options, fewha::machine_topology());
    FEWHA_MARKER_INIT();  // likwid marker regions of the frame's phases (core/markers.hpp)
    const int rc = fewha::bench::run(resolved);
    FEWHA_MARKER_CLOSE();
    return rc;
  } catch (const fewha::ConfigError& e) {
    std::fprintf(stderr, "bench_fewha: configuration error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_fewha: error: %s\n", e.what());
    return 1;
  }
}
