// The bench_fewha command line: options as given, and resolved against this machine (variants
// available on this CPU, default thread range from the allowed cores, the output directory).
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/threads.hpp"

namespace fewha::bench {

struct BenchOptions {
  std::string config = "maory";
  std::string variant = "all";
  std::string threads;         // empty: 1..<allowed cores>
  std::string iters = "1..6";
  int frames = 200;
  int warmup = 20;
  std::string out;             // empty: fewha-results/<short host name> (default_results_dir)
  std::uint64_t seed = 1;      // turbulence and noise of the input stream
  bool show_binding = false;
  bool no_pin = false;
  bool no_plots = false;
  bool strict_health = false;  // exit 3 when any frame needed recovery
  std::string python = "/usr/bin/python3";
};

struct ResolvedOptions {
  BenchOptions given;
  std::vector<std::string> variants;  // to run: as listed, or in registry order for `all`
  std::vector<std::pair<std::string, std::string>> unavailable; // with `all`: name, missing feature
  std::vector<int> threads, iters;
  std::string out_dir;
};

// Registers every option (and the --help footer) on `app`, writing into `o`.
void add_bench_options(CLI::App& app, BenchOptions& o);

// Checks and expands the options. Throws std::invalid_argument (RangeError for the ranges) with
// a message naming the option and the value.
ResolvedOptions resolve_options(const BenchOptions& o, const MachineTopology& machine);

// The host name up to its first '.', "unknown-host" if there is none.
std::string short_host_name();

}  // namespace fewha::bench
