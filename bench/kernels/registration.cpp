#include "bench/kernels/registration.hpp"

#include <algorithm>

#include "core/threads.hpp"

namespace fewha::bench {

std::vector<int> thread_counts() {
  std::vector<int> t = {1, 2, machine_topology().allowed_cores};
  std::sort(t.begin(), t.end());
  t.erase(std::unique(t.begin(), t.end()), t.end());
  return t;
}

namespace {

// "same function as scalar" when an earlier available variant has this very kernel.
std::string shared_function_label(const BenchmarkSpec& spec, const std::vector<VariantInfo>& all,
                                  std::size_t index) {
  if (!spec.function_of || !all[index].available) return "";
  const void* mine = spec.function_of(*all[index].kernels);
  for (std::size_t j = 0; j < index; ++j)
    if (all[j].available && spec.function_of(*all[j].kernels) == mine)
      return "same function as " + all[j].name;
  return "";
}

void register_one(const BenchmarkSpec& spec, const VariantInfo& v, int threads,
                  const std::string& label) {
  const std::string name =
      spec.family + "/" + spec.size + "/" + v.name + "/threads:" + std::to_string(threads);
  // likwid region names: no '/' or ':' (they end up in likwid's tables and file names).
  std::string region = name;
  std::replace(region.begin(), region.end(), '/', '_');
  region.erase(std::remove(region.begin(), region.end(), ':'), region.end());
  auto* b = benchmark::RegisterBenchmark(name.c_str(), [spec, v, threads, label,
                                                     region](benchmark::State& state) {
    if (!v.available) {
      state.SkipWithError(("variant " + v.name + " is unavailable: this CPU lacks " +
                           v.missing_feature).c_str());
      return;
    }
    set_threads(threads);
    spec.body(state, *v.kernels, region.c_str());
    state.counters["FLOP/s"] =
        benchmark::Counter(spec.cost.flops, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["bytes/s"] =
        benchmark::Counter(spec.cost.bytes, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["FLOP/byte"] = spec.cost.intensity();
    if (!label.empty()) state.SetLabel(label);
  });
  b->Unit(benchmark::kMicrosecond);
  // A threaded run needs wall time (the CPU time is the main thread's alone); one thread is
  // timed by its CPU time, which the other jobs of a shared machine disturb far less.
  if (threads > 1) b->UseRealTime();
}

}  // namespace

void register_for_variants(const BenchmarkSpec& spec) {
  const std::vector<VariantInfo> all = variants();
  const bool composite = !spec.function_of;
  for (std::size_t i = 0; i < all.size(); ++i) {
    const VariantInfo& v = all[i];
    const std::string label = shared_function_label(spec, all, i);
    // The thread sweep where the strategy uses threads: local (openmp) splits every kernel call,
    // global (hybrid, hybrid-avx512) only the composite operators.
    const ParallelStrategy strategy = v.kernels ? v.kernels->strategy : ParallelStrategy::serial;
    const bool threaded = (strategy == ParallelStrategy::local && label.empty()) ||
                          (strategy == ParallelStrategy::global && composite);
    for (int t : threaded ? thread_counts() : std::vector<int>{1}) register_one(spec, v, t, label);
  }
}

}  // namespace fewha::bench
