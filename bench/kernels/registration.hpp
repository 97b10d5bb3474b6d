// How bench_kernels names, configures and registers its benchmarks (docs/benchmarks.md):
//   <family>/<size>/<variant>/threads:<t>     e.g. dwt2_forward/128/avx2/threads:1
// in microseconds, with the FLOP/s and bytes/s counters of roofline/kernel_costs.hpp; runs with
// more than one thread use real time (Google Benchmark appends /real_time to their names).
#pragma once

#include <benchmark/benchmark.h>

#include <functional>
#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"
#include "roofline/kernel_costs.hpp"
#include "variants/registry.hpp"

namespace fewha::bench {

// Runs one benchmark body: set-up, then the timed loop. `region` names its likwid region.
using Body = std::function<void(benchmark::State&, const KernelTable<float>&, const char* region)>;

struct BenchmarkSpec {
  std::string family;  // e.g. "dwt2_forward"
  std::string size;    // e.g. "128", "LGS1_layer0", "maory"
  KernelCost cost;     // per call
  Body body;
  // Identity of the kernel function in a table (for "same function as ..." labels); empty for
  // composites, which depend on the whole table.
  std::function<const void*(const KernelTable<float>&)> function_of;
};

// Thread counts worth running: 1, 2 and the cores this process may use, without repeats.
std::vector<int> thread_counts();

// Registers `spec` for every variant (the unavailable ones too: they skip with an error naming
// the missing CPU feature). Thread counts: openmp runs thread_counts() where its function is its
// own (threads:1 only where it reuses the scalar one); hybrid runs thread_counts() for the
// composites, where its parallelism is, and threads:1 for a single kernel (avx2's); scalar and
// avx2 run threads:1. A kernel that is the same function as an earlier variant's is labelled so.
void register_for_variants(const BenchmarkSpec& spec);

void register_kernel_benchmarks();     // the kernel families, MAORY plans
void register_composite_benchmarks();  // apply_M, rhs, the whole frame

}  // namespace fewha::bench
