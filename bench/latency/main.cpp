// bench_latency: latency and jitter from the last WFS packet to the DM commands, for the one-shot
// and the streaming frame side by side (docs/latency.md).
//
//   bench_latency                              # 100,000 MAORY frames per mode, avx2 (auto)
//   bench_latency --frames 200 --warmup 20 --out /tmp/lat
//
// A producer thread on its own CPU releases the WFS packets of each frame within --readout-us
// in --order (busy-waiting, or sleeping with --producer sleep); the reconstructor consumes them
// on the other threads: one-shot waits for the last packet, streaming hands each over with
// add_wfs as it comes. After each frame pair a noise probe times identical work (M on a fixed
// input), the machine's own jitter. Writes JSON, CSV and Markdown to
// fewha-results/<host>/ (or --out) and a histogram via bench/plot_latency.py. Exit status 0, or
// 2 on bad usage.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "bench/latency/latency_report.hpp"
#include "bench/latency/latency_run.hpp"
#include "core/atomic_file.hpp"
#include "core/external_program.hpp"
#include "core/finite_options.hpp"
#include "core/source_dir.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"
#include "variants/registry.hpp"

namespace {
constexpr const char* kFooter = R"(Output (in --out, default fewha-results/<short hostname>/):
  latency-<config>-<variant>-<threads>t.json   run record, statistics, every frame's latency
  latency-<config>-<variant>-<threads>t.csv    one row per frame and mode
  latency-<config>-<variant>-<threads>t.md     summary tables
  latency-<config>-<variant>-<threads>t.png    histogram (bench/plot_latency.py, matplotlib)
  (with --producer sleep the names end in -sleep)
Latency: last packet released -> commands written. Compute: time inside reconstructor calls.
Release error: a packet's release time minus its scheduled time.
Noise probe: the same work every sample (M applied to one fixed input), timed between the
frames; its jitter is the machine's own, the floor under any jitter measured here.
A sample is clean when no thread of the process waited for a CPU longer than 2 % of the frame
(schedstat run delay; involuntary context switches where /proc lacks it), as the perf gate.)";
}  // namespace

int main(int argc, char** argv) {
  using namespace fewha::latency;
  fewha::begin_run_record("bench_latency", argc, argv);
  LatencyOptions o;
  std::string out_dir, mode = "both", producer = "spin", python = "/usr/bin/python3";
  bool no_pin = false, no_plot = false, no_noise_probe = false;
  CLI::App app{"bench_latency: latency and jitter from the last WFS packet to the commands, "
               "one-shot against streaming frames"};
  app.add_option("--config", o.config, "shipped configuration name or TOML file")
      ->capture_default_str();
  app.add_option("--variant", o.variant,
                 "kernel variant (" + fewha::variant_names() + ", or auto: avx2 if available)")
      ->capture_default_str();
  app.add_option("--threads", o.threads,
                 "reconstructor threads (0: the allowed cores minus the producer's, at least 1)")
      ->capture_default_str();
  app.add_option("--iterations", o.iterations, "PCG iterations per frame")->capture_default_str();
  app.add_option("--frames", o.frames, "recorded frames per mode (the real run: >= 100000)")
      ->capture_default_str();
  app.add_option("--warmup", o.warmup, "frames per mode run before recording")
      ->capture_default_str();
  app.add_option("--recorded", o.recorded_frames,
                 "open-loop frames generated and played back and forth")
      ->capture_default_str();
  app.add_option("--readout-us", o.readout_us,
                 "every WFS packet of a frame is released within this time (us), evenly spaced "
                 "(packet k at (k+1)/n of it)")
      ->capture_default_str();
  app.add_option("--order", o.order,
                 "packet order: ascending, reversed, random (new each frame) or WFS indices "
                 "\"8,0,1,...\" (each once)")
      ->capture_default_str();
  app.add_option("--mode", mode, "both, one-shot or streaming (both: alternating frame by frame)")
      ->capture_default_str();
  app.add_option("--producer-cpu", o.producer_cpu,
                 "CPU the producer thread is pinned to (-1: the last allowed CPU)")
      ->capture_default_str();
  app.add_option("--producer", producer,
                 "how the producer waits for each release time: spin (busy-waits: exact, but "
                 "holds its CPU through the readout) or sleep (clock_nanosleep to the absolute "
                 "time: frees the CPU, so --threads may include the producer's core; late "
                 "wake-ups show in the release error)")
      ->capture_default_str();
  app.add_flag("--no-noise-probe", no_noise_probe,
               "skip the machine noise-floor probe (identical work, the operator M on a fixed "
               "input, timed after each frame pair: the jitter the machine alone causes)");
  app.add_option("--noise-probe-repeats", o.noise_probe_repeats,
                 "M applications per noise-probe sample (0: as many as last the streaming "
                 "end_frame's warm-up median)")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "model stream seed")->capture_default_str();
  app.add_flag("--no-pin", no_pin, "do not pin the reconstructor's threads");
  app.add_flag("--no-plot", no_plot, "do not run bench/plot_latency.py");
  app.add_option("--python", python, "Python with matplotlib for the plot")->capture_default_str();
  app.add_option("--out", out_dir,
                 "output folder (default fewha-results/<short hostname> in the current directory)");
  app.footer(kFooter);
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);

  fewha::install_interrupt_cleanup("bench_latency");
  try {
    o.modes = parse_modes(mode);
    o.producer = parse_producer_kind(producer);
    o.noise_probe = !no_noise_probe;
    fewha::set_pinning(!no_pin);
    const std::string dir = out_dir.empty() ? fewha::default_results_dir() : out_dir;
    fewha::check_output_directory(dir, "--out", true);  // before the long run
    const LatencyResult r = run_latency(o);
    const std::string stem = "latency-" + r.options.config + "-" + r.options.variant + "-" +
                             std::to_string(r.options.threads) + "t" +
                             (r.options.producer == ProducerKind::sleep ? "-sleep" : "");
    const std::vector<std::string> files = write_latency_report(r, dir, stem);
    for (const std::string& p : files) std::printf("wrote %s\n", p.c_str());
    std::printf("%s", latency_summary(r).c_str());
    const std::string script = std::string(fewha::source_dir()) + "/bench/plot_latency.py";
    const std::vector<std::string> plot = {python, script, files.front()};
    if (!no_plot) {
      const std::string why = fewha::plotting_unavailable(python, script);
      if (!why.empty())
        std::printf("no plot (%s); later: %s\n", why.c_str(),
                    fewha::printable_command(plot).c_str());
      else if (fewha::run_program(plot, false) != 0)
        std::printf("bench/plot_latency.py failed; the command: %s\n",
                    fewha::printable_command(plot).c_str());
    }
    return 0;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "bench_latency: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_latency: %s\n", e.what());
    return 2;
  }
}
