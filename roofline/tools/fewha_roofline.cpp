// fewha_roofline: this machine's ceilings (peak FLOP/s per ISA and thread count, bandwidth of
// L1/L2/L3/DRAM from a working-set sweep) as JSON keyed by host: <--out>/roofline.json, --out
// defaulting to fewha-results/<host> in the current directory.
// Conventions: roofline/ceilings.hpp and docs/roofline.md. A full run takes about a minute.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "core/atomic_file.hpp"
#include "core/finite_options.hpp"
#include "core/threads.hpp"
#include "roofline/ceilings.hpp"
#include "roofline/machine_info.hpp"

int main(int argc, char** argv) {
  fewha::roofline::CeilingOptions o;
  fewha::begin_run_record("fewha_roofline", argc, argv);
  std::string out_dir;
  bool no_pin = false;
  double dram_cap_mb = o.dram_cap_bytes / (1 << 20);
  CLI::App app{"Peak FLOP/s and memory-level bandwidths of this machine (docs/roofline.md)"};
  app.add_option("--threads", o.threads,
                 "thread counts, pinned to the cores this process may use (default 1, 2, 4, .. "
                 "those cores)")
      ->delimiter(',');
  app.add_flag("--no-pin", no_pin, "do not pin the threads (left to the OpenMP runtime anyway when OMP_PLACES or "
               "OMP_PROC_BIND is set)");
  app.add_option("--reps", o.repetitions, "repetitions per point (median)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--sample-seconds", o.seconds_per_sample, "target duration of one sample")
      ->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--dram-cap-mb", dram_cap_mb, "largest per-thread working set, MiB")
      ->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--out", out_dir,
                 "output directory for roofline.json (default fewha-results/<host> in the "
                 "current directory)");
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);
  fewha::install_interrupt_cleanup("fewha_roofline");
  try {
    fewha::set_pinning(!no_pin);
    o.dram_cap_bytes = dram_cap_mb * (1 << 20);
    if (out_dir.empty()) out_dir = fewha::default_results_dir();
    fewha::prepare_results_dir(out_dir);  // fail before a minute of measuring, not after it
    const std::string out = (std::filesystem::path(out_dir) / "roofline.json").string();
    fewha::check_output_file(out, "--out");
    const nlohmann::json doc = fewha::roofline::measure_ceilings(o);
    fewha::write_file_atomically(out, doc.dump(1) + "\n");
    const auto& entry = doc.begin().value();
    for (const auto& [threads, roofs] : entry.at("roofs").items()) {
      std::printf("%s thread(s):", threads.c_str());
      for (const auto& [isa, g] : roofs.at("peak_GFLOPs").items())
        std::printf("  %s %.1f", isa.c_str(), g.get<double>());
      std::printf(" GFLOP/s (float32)\n   ");
      for (const auto& [level, bw] : roofs.at("bandwidth_GBps").items())
        std::printf("  %s read %.1f triad %.1f", level.c_str(), bw.value("read", 0.0),
                    bw.value("triad", 0.0));
      std::printf(" GB/s\n");
    }
    std::printf("wrote %s (%.0f s)\n", out.c_str(), entry.at("seconds_total").get<double>());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fewha_roofline: %s\n", e.what());
    return 1;
  }
}
