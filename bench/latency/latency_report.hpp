// bench_latency's statistics and output files (JSON with every frame's latency, CSV per frame,
// Markdown summary), docs/latency.md.
#pragma once

#include <string>
#include <vector>

#include "bench/latency/latency_run.hpp"

namespace fewha::latency {

// Median, p99, p99.9, max, mean and RMS jitter (standard deviation about the mean) in us.
struct Stats {
  std::size_t n = 0;
  double median = 0, p99 = 0, p999 = 0, max = 0, mean = 0, rms_jitter = 0;
};
Stats stats_of(std::vector<double> v);

// Writes <stem>.json, <stem>.csv, <stem>.md into dir; returns the paths.
std::vector<std::string> write_latency_report(const LatencyResult& r, const std::string& dir,
                                              const std::string& stem);
std::string latency_summary(const LatencyResult& r);  // a few lines for the terminal
// The noise-floor probe's verdict: the machine's own jitter for identical work against the
// targets and each mode's clean jitter (empty without the probe). One line per statement.
std::string noise_floor_verdict(const LatencyResult& r);

}  // namespace fewha::latency
