#include "bench/fewha/options.hpp"

#include <unistd.h>  // gethostname

#include <stdexcept>

#include "bench/fewha/ranges.hpp"
#include "roofline/machine_info.hpp"
#include "variants/registry.hpp"

namespace fewha::bench {

namespace {

constexpr int kMaxThreads = 256;
constexpr int kMaxIterations = 50;

const char* const kFooter = R"(What runs:
  The per-frame driver of the paper (Algorithm 1, closed loop, core/reconstructor.hpp) on a
  stream of slopes from frozen-flow von Karman layers measured through the model with noise
  (sim/model_stream.hpp), with the loop delay of the configuration (loop.delay_frames): the
  slopes of frame i see the commands of frame i - d. Warm restart and augmentation therefore
  act on slowly changing right-hand sides, as on a telescope. Each run starts from a fresh
  reconstructor (the preconditioner is set up once per configuration and shared) and replays
  the same frames: --warmup untimed frames, then --frames timed ones.

What is timed:
  Only Reconstructor::reconstruct_frame (pseudo-open-loop slopes, right-hand side, augmented
  PCG, fitting, control law), one steady-clock interval per frame. The open-loop slopes of all
  frames are computed once before the sweep, and the closed-loop slopes of each frame
  (s = s_ol - Gamma P_dm a_applied) between the timed intervals.

Ranges (--threads, --iters):
  A..B (inclusive), a list 1,2,4,8, a single value, or lists of both (1..4,8). Values are
  sorted and repeats dropped. Thread counts must be >= 1, iteration counts in 1..50.

Sweep and tables (per variant):
  1. time per frame versus PCG iterations (every --iters value) at one thread count: the
     largest --threads value that is not oversubscribed (the output says which);
  2. time per frame versus threads (every --threads value) at 2 and 4 PCG iterations, plus the
     --iters value when a single one is given.
  Each (variant, threads, iterations) is run once. Every row shows the median, p99 (nearest
  rank) and maximum time per frame, frames per second (1 / mean time) and the mean final
  relative PCG residual |r|/|b|. Rows with more threads than allowed cores are marked
  "oversubscribed" (a warning says so before the sweep).

Pinning:
  The allowed cores are those with a PU in the CPU set the process inherited (taskset,
  cgroups). Thread t is pinned with hwloc to one allowed PU of the t-th allowed core, wrapping
  around when there are more threads. --no-pin leaves the threads unbound; when OMP_PLACES or
  OMP_PROC_BIND is set, nothing is pinned and the OpenMP runtime's binding is kept.
  --show-binding prints the binding of every thread.

Outputs (in --out, default fewha-results/<short host name> in the current directory;
each file is written to a temporary name and renamed):
  bench_fewha_<config>.csv              one row per run with all statistics
  bench_fewha_<config>.json             the same plus the run record (machine, compiler, flags,
                                        commit, date, load average, command line), the raw
                                        per-frame times, memory footprint, preconditioner
                                        set-up time and the full effective configuration
  bench_fewha_<config>.md               both tables in Markdown
  bench_fewha_<config>_iterations.png   plots by bench/plot_scaling.py, when --python has
  bench_fewha_<config>_threads.png      matplotlib (else the command to run later is printed)
  Tables and the memory report go to stdout, progress to stderr.

Exit status: 0 on success, 2 for a configuration error, 1 for any other error.)";

std::vector<std::string> split_commas(const std::string& text) {
  std::vector<std::string> items;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = text.find(',', start);
    items.push_back(text.substr(start, comma == std::string::npos ? comma : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return items;
}

}  // namespace

void add_bench_options(CLI::App& app, BenchOptions& o) {
  app.add_option("--config", o.config, "Shipped configuration name or TOML file")
      ->capture_default_str();
  app.add_option("--variant", o.variant,
                 "Kernel variant, a comma-separated list, or 'all' (every one this CPU runs); "
                 "known: " + variant_names())
      ->capture_default_str();
  app.add_option("--threads", o.threads,
                 "Thread counts, a range (default: 1..<allowed cores>)");
  app.add_option("--iters", o.iters, "PCG iterations per frame, a range")->capture_default_str();
  app.add_option("--frames", o.frames, "Timed frames per run")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--warmup", o.warmup, "Untimed frames before them, per run")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  app.add_option("--out", o.out,
                 "Output directory (default: fewha-results/<short host name> in the current "
                 "directory)");
  app.add_option("--seed", o.seed, "Seed of the input stream's turbulence and noise")
      ->capture_default_str();
  app.add_flag("--show-binding", o.show_binding,
               "Print the hwloc thread binding used for each thread count");
  app.add_flag("--no-pin", o.no_pin,
               "Do not pin the threads (left to the OpenMP runtime anyway when OMP_PLACES or "
               "OMP_PROC_BIND is set)");
  app.add_flag("--no-plots", o.no_plots, "Do not run bench/plot_scaling.py");
  app.add_flag("--strict-health", o.strict_health,
               "Exit with status 3 (after writing the results) when any frame of any run was "
               "skipped, had a WFS replaced, or had the solver or commands reset or held (the "
               "health line on stderr counts them)");
  app.add_option("--python", o.python, "Python with matplotlib for the plots")
      ->capture_default_str();
  app.footer(kFooter);
}

ResolvedOptions resolve_options(const BenchOptions& o, const MachineTopology& machine) {
  ResolvedOptions r;
  r.given = o;
  const std::string default_threads = "1.." + std::to_string(machine.allowed_cores);
  r.threads = parse_int_range(o.threads.empty() ? default_threads : o.threads, "--threads",
                              "thread counts", 1, kMaxThreads);
  r.iters = parse_int_range(o.iters, "--iters", "iteration counts", 1, kMaxIterations);
  if (o.variant == "all") {
    for (const VariantInfo& v : variants()) {
      if (v.available)
        r.variants.push_back(v.name);
      else
        r.unavailable.emplace_back(v.name, v.missing_feature);
    }
  } else {
    for (const std::string& name : split_commas(o.variant)) {
      if (name.empty())
        throw std::invalid_argument("--variant " + o.variant + ": empty name in the list");
      try {
        select_variant(name);  // throws for unknown or unavailable, naming the CPU feature
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(std::string("--variant: ") + e.what());
      }
      bool seen = false;
      for (const auto& v : r.variants) seen |= v == name;
      if (!seen) r.variants.push_back(name);
    }
  }
  if (r.variants.empty())
    throw std::invalid_argument("--variant " + o.variant + ": no variant runs on this CPU");
  r.out_dir = o.out.empty() ? default_results_dir() : o.out;
  return r;
}

std::string short_host_name() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0 || buf[0] == '\0') return "unknown-host";
  std::string host(buf);
  const std::size_t dot = host.find('.');
  return dot == std::string::npos ? host : host.substr(0, dot);
}

}  // namespace fewha::bench
