// bench_kernels: Google Benchmark micro-benchmarks of every kernel family x variant x thread
// count on the MAORY sizes, with FLOP/s and bytes/s from roofline/kernel_costs.hpp
// (docs/benchmarks.md). Google Benchmark's own flags apply (--benchmark_filter,
// --benchmark_min_time, --benchmark_format=json, --benchmark_out=FILE, ...), and --no-pin.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "bench/kernels/maory_fixture.hpp"
#include "core/markers.hpp"
#include "bench/kernels/registration.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"

namespace {

// Seconds per benchmark unless --benchmark_min_time is given: keeps a full run at a few minutes
// on a 2-core machine (Google Benchmark's own default, 0.5 s, takes about twice as long).
constexpr const char* kDefaultMinTime = "--benchmark_min_time=0.2";

void describe_machine() {
  const fewha::MachineTopology& m = fewha::machine_topology();
  benchmark::AddCustomContext("fewha_commit", fewha::build_commit());
  benchmark::AddCustomContext("fewha_commit_dirty", fewha::build_commit_dirty() ? "yes" : "no");
  benchmark::AddCustomContext("fewha_cxx_flags", FEWHA_CXX_FLAGS);
  benchmark::AddCustomContext("cpu_model", m.cpu_model);
  benchmark::AddCustomContext("physical_cores", std::to_string(m.physical_cores));
  std::string available;
  for (const fewha::VariantInfo& v : fewha::variants())
    available += v.name + (v.available ? "" : " (unavailable: " + v.missing_feature + ")") + " ";
  benchmark::AddCustomContext("variants", available);
#ifdef FEWHA_LIKWID
  benchmark::AddCustomContext("likwid_markers", "on");
#endif
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> args = {argv[0]};
  bool min_time_given = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--no-pin") == 0) {  // ours: Google Benchmark would refuse it
      fewha::set_pinning(false);
      continue;
    }
    args.push_back(argv[i]);
    if (std::strncmp(argv[i], "--benchmark_min_time", 20) == 0) min_time_given = true;
    if (std::strcmp(argv[i], "--help") == 0)
      std::printf(
          "bench_kernels: every kernel family x variant x thread count on MAORY, with FLOP/s and\n"
          "bytes/s counters from roofline/kernel_costs.hpp. Names: family/size/variant/threads:t.\n"
          "Thread counts 1, 2 and the cores this process may use; threads are pinned to those\n"
          "cores unless --no-pin is given or OMP_PLACES / OMP_PROC_BIND is set (then the OpenMP\n"
          "runtime binds).\n"
          "Default --benchmark_min_time is 0.2 s here; see docs/benchmarks.md. Google Benchmark's "
          "flags:\n\n");
  }
  std::string min_time = kDefaultMinTime;
  if (!min_time_given) args.insert(args.begin() + 1, min_time.data());
  int n_args = static_cast<int>(args.size());
  benchmark::Initialize(&n_args, args.data());
  if (benchmark::ReportUnrecognizedArguments(n_args, args.data())) return 1;

  describe_machine();
  fewha::bench::register_kernel_benchmarks();
  fewha::bench::register_composite_benchmarks();

  FEWHA_MARKER_INIT();
  benchmark::RunSpecifiedBenchmarks();
  FEWHA_MARKER_CLOSE();
  benchmark::Shutdown();
  return 0;
}
