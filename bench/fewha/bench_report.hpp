// Everything a bench_fewha sweep produced, and its output files: CSV (one row per run), JSON
// (the same with the machine, build, configuration and memory) and Markdown (both tables).
#pragma once

#include "core/atomic_file.hpp"  // write_file_atomically for the outputs

#include <map>
#include <string>
#include <vector>

#include "bench/fewha/balance.hpp"
#include "bench/fewha/options.hpp"
#include "bench/fewha/run_result.hpp"
#include "bench/fewha/sweep_plan.hpp"
#include "core/config.hpp"
#include "core/reconstructor.hpp"

namespace fewha::bench {

struct BenchReport {
  ResolvedOptions options;
  SweepPlan plan;
  Config config;
  std::size_t n_coeffs = 0, n_slopes = 0, n_actuators = 0;
  MemoryReport memory;                 // Reconstructor::memory_report() of the config
  double system_setup_seconds = 0;     // build_system
  double preconditioner_setup_seconds = 0;
  double stream_seconds = 0;           // recording the open-loop slopes
  std::size_t stream_bytes = 0;
  std::map<int, std::vector<std::string>> bindings;  // thread count -> set_threads lines
  std::vector<RunResult> runs;
  std::vector<BalanceRow> balance;     // predicted partition balance per parallel variant
  std::string date_utc;                // ISO 8601, when the sweep started
  double wall_seconds = 0;             // the whole program up to the outputs
};

// The paper's memory figure for FEWHA on MAORY (section 6).
constexpr double kPaperMaoryMemoryMB = 16.0;

std::size_t memory_total_bytes(const MemoryReport& m);

std::string csv_text(const BenchReport& r);
std::string json_text(const BenchReport& r);
std::string markdown_text(const BenchReport& r);
std::string memory_text(const BenchReport& r);  // for stdout

// Output paths: <out>/bench_fewha_<config><suffix>.
std::string output_path(const BenchReport& r, const std::string& suffix);

// hwloc's CPU model without the padding some CPUs report ("unknown CPU" if empty).
std::string cpu_model_text();

}  // namespace fewha::bench
