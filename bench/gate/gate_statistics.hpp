// Robust statistics for the performance gate: medians of paired per-round ratios and a
// distribution-free confidence interval of the median from order statistics.
#pragma once

#include <vector>

namespace fewha::gate {

double median(std::vector<double> v);

struct MedianInterval {
  double median = 0;
  double lower = 0, upper = 0;  // confidence interval of the median
  double coverage = 0;          // its actual coverage (>= the requested one when n allows)
};

// Order-statistics interval for the median: with B ~ Binomial(n, 1/2), the interval
// [x_(k), x_(n+1-k)] covers the true median with probability 1 - 2 P(B <= k - 1). The largest k
// whose coverage is still >= `confidence` is used (no distributional assumption: the samples of a
// noisy machine are skewed, with outliers on the slow side). With too few samples for the
// requested confidence the interval is [min, max] and `coverage` says what it really is.
MedianInterval median_interval(std::vector<double> v, double confidence);

}  // namespace fewha::gate
