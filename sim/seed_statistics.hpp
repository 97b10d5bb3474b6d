// Statistics over independent realisations (seeds) of a simulation: the mean with a Student t
// confidence interval, and the paired difference of two controllers run in lockstep on the same
// seeds. Pairing removes the atmosphere's and the noise's common part from the comparison: the
// interval of the difference is far narrower than the difference of two intervals.
#pragma once

#include <vector>

namespace fewha::sim {

// The two-sided Student t quantile t_{1 - (1 - confidence) / 2, dof}, e.g. 2.365 for 7 degrees
// of freedom at 95 %. Throws std::invalid_argument for dof < 1 or confidence outside (0, 1).
double student_t_quantile(double confidence, int dof);

struct MeanInterval {
  int n = 0;            // samples
  double mean = 0;
  double stddev = 0;    // sample standard deviation (n - 1); 0 for n = 1
  double half_width = 0;  // t * stddev / sqrt(n); NaN for n = 1 (no interval from one sample)
  double lower() const { return mean - half_width; }
  double upper() const { return mean + half_width; }
  // True when the interval lies entirely above (or below) zero; never for n = 1.
  bool excludes_zero() const;
};

// Mean and confidence interval of the samples. Throws std::invalid_argument when empty or when
// a sample is not finite (a diverged run must not enter an average unnoticed).
MeanInterval mean_interval(const std::vector<double>& samples, double confidence = 0.95);

// The interval of the per-seed differences a[i] - b[i] (paired over seeds); a and b the same
// length, else std::invalid_argument.
MeanInterval paired_difference(const std::vector<double>& a, const std::vector<double>& b,
                               double confidence = 0.95);

}  // namespace fewha::sim
