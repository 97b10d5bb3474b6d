// Statistics of the per-frame times of one run. A real-time controller cares about the worst
// frames, so every run reports the median with the 99th percentile and the maximum beside it.
// Header-only so that tests/test_bench_fewha.cpp checks the same code.
#pragma once

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace fewha::bench {

struct TimeStatistics {
  std::size_t count = 0;
  double min = 0, median = 0, p99 = 0, max = 0, mean = 0, stddev = 0;  // seconds
};

// Median: the middle value, the mean of the two middle values for an even count.
inline double median_of_sorted(const std::vector<double>& sorted) {
  if (sorted.empty()) throw std::invalid_argument("median of no values");
  const std::size_t n = sorted.size();
  return n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
}

// Nearest-rank percentile: the smallest value such that at least q percent of the values are at
// most it, i.e. the ceil(q n / 100)-th smallest (so p99 of 200 frames is the 3rd largest, and of
// fewer than 100 frames the maximum). A value that was measured, never interpolated.
inline double percentile_of_sorted(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) throw std::invalid_argument("percentile of no values");
  if (!(q > 0 && q <= 100)) throw std::invalid_argument("percentile q must be in (0, 100]");
  const double n = static_cast<double>(sorted.size());
  // The small tolerance keeps q n / 100 = 198 from becoming 198.00000000000003 -> 199.
  const std::size_t rank = static_cast<std::size_t>(std::ceil(q * n / 100.0 - 1e-9));
  return sorted[std::min(sorted.size(), std::max<std::size_t>(rank, 1)) - 1];
}

inline TimeStatistics summarize_times(std::vector<double> seconds) {
  if (seconds.empty()) throw std::invalid_argument("no frame times to summarize");
  std::sort(seconds.begin(), seconds.end());
  TimeStatistics s;
  s.count = seconds.size();
  s.min = seconds.front();
  s.max = seconds.back();
  s.median = median_of_sorted(seconds);
  s.p99 = percentile_of_sorted(seconds, 99.0);
  s.mean = std::accumulate(seconds.begin(), seconds.end(), 0.0) / static_cast<double>(s.count);
  double sq = 0;
  for (double t : seconds) sq += (t - s.mean) * (t - s.mean);
  s.stddev = s.count > 1 ? std::sqrt(sq / static_cast<double>(s.count - 1)) : 0.0;
  return s;
}

}  // namespace fewha::bench
