// Which runs a bench_fewha sweep makes. The two tables of the paper's scalability figure
// (section 6, "Scalability of FEWHA with number of PCG iterations and number of threads"):
//   1. time per frame versus PCG iterations (every --iters value) at one thread count: the
//      largest --threads value that is not oversubscribed;
//   2. time per frame versus threads (every --threads value) at 2 and 4 iterations (the paper's
//      choices), plus the --iters value when a single one was given.
// Every (variant, threads, iterations) run is made once, even when both tables use it.
// Header-only so that tests/test_bench_fewha.cpp checks the same code.
#pragma once

#include <algorithm>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace fewha::bench {

struct RunSpec {
  std::string variant;
  int threads = 1;
  int iterations = 2;
  bool operator==(const RunSpec& o) const {
    return variant == o.variant && threads == o.threads && iterations == o.iterations;
  }
};

struct SweepPlan {
  std::vector<std::string> variants;
  std::vector<int> threads, iterations;  // --threads, --iters (sorted)
  int physical_cores = 1;
  int iterations_table_threads = 1;  // table 1's thread count
  std::string iterations_table_threads_reason;
  std::vector<int> threads_table_iterations;  // table 2's iteration counts
  std::vector<RunSpec> runs;  // ordered by variant (as given), threads, iterations
  bool oversubscribed(int threads_) const { return threads_ > physical_cores; }
};

// The thread count of the iterations table: the largest value that is not oversubscribed, else
// the smallest one. `reason` says which and why.
inline int iterations_table_thread_count(const std::vector<int>& threads, int physical_cores,
                                         std::string& reason) {
  if (threads.empty()) throw std::invalid_argument("no thread counts");
  if (threads.size() == 1) {
    reason = "the --threads value";
    if (threads[0] > physical_cores) reason += " (oversubscribed)";
    return threads[0];
  }
  int best = 0;
  for (int t : threads)
    if (t <= physical_cores) best = std::max(best, t);
  if (best > 0) {
    reason = "the largest --threads value that is not oversubscribed on " +
             std::to_string(physical_cores) + " physical cores";
    return best;
  }
  reason = "the smallest --threads value: all are oversubscribed on " +
           std::to_string(physical_cores) + " physical cores";
  return *std::min_element(threads.begin(), threads.end());
}

inline SweepPlan make_sweep_plan(const std::vector<std::string>& variants,
                                 const std::vector<int>& threads,
                                 const std::vector<int>& iterations, int physical_cores) {
  if (variants.empty()) throw std::invalid_argument("no variant to run");
  if (iterations.empty()) throw std::invalid_argument("no iteration counts");
  SweepPlan p;
  p.variants = variants;
  p.threads = threads;
  p.iterations = iterations;
  p.physical_cores = std::max(1, physical_cores);
  p.iterations_table_threads =
      iterations_table_thread_count(threads, p.physical_cores, p.iterations_table_threads_reason);
  p.threads_table_iterations = {2, 4};
  if (iterations.size() == 1) p.threads_table_iterations.push_back(iterations[0]);
  std::sort(p.threads_table_iterations.begin(), p.threads_table_iterations.end());
  p.threads_table_iterations.erase(
      std::unique(p.threads_table_iterations.begin(), p.threads_table_iterations.end()),
      p.threads_table_iterations.end());
  for (const std::string& v : variants) {
    std::vector<std::pair<int, int>> runs;  // (threads, iterations)
    for (int k : iterations) runs.emplace_back(p.iterations_table_threads, k);
    for (int t : threads)
      for (int k : p.threads_table_iterations) runs.emplace_back(t, k);
    std::sort(runs.begin(), runs.end());
    runs.erase(std::unique(runs.begin(), runs.end()), runs.end());
    for (const auto& [t, k] : runs) p.runs.push_back({v, t, k});
  }
  return p;
}

}  // namespace fewha::bench
