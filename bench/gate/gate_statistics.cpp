#include "bench/gate/gate_statistics.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fewha::gate {

double median(std::vector<double> v) {
  if (v.empty()) throw std::invalid_argument("median of no samples");
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

namespace {
// P(B <= k) for B ~ Binomial(n, 1/2), summed in log space (0.5^n underflows beyond n ~ 1000).
double binomial_half_cdf(int n, int k) {
  double sum = 0;
  for (int i = 0; i <= k; ++i)
    sum += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) -
                    n * std::log(2.0));
  return std::min(1.0, sum);
}
}  // namespace

MedianInterval median_interval(std::vector<double> v, double confidence) {
  if (v.empty()) throw std::invalid_argument("median interval of no samples");
  std::sort(v.begin(), v.end());
  const int n = static_cast<int>(v.size());
  MedianInterval m;
  m.median = median(v);
  // k = 1 is [min, max]; grow k while the interval still has the requested coverage.
  int k = 1;
  double coverage = 1 - 2 * binomial_half_cdf(n, 0);
  while (k + 1 <= (n + 1) / 2) {
    const double next = 1 - 2 * binomial_half_cdf(n, k);  // coverage of [x_(k+1), x_(n-k)]
    if (next < confidence) break;
    ++k;
    coverage = next;
  }
  m.lower = v[k - 1];
  m.upper = v[n - k];
  m.coverage = coverage;
  return m;
}

}  // namespace fewha::gate
