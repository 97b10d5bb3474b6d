#include "sim/seed_statistics.hpp"

#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace fewha::sim {

double student_t_quantile(double confidence, int dof) {
  if (dof < 1)
    throw std::invalid_argument("Student t: " + std::to_string(dof) +
                                " degrees of freedom, need >= 1 (two or more seeds)");
  if (!(confidence > 0 && confidence < 1))
    throw std::invalid_argument("Student t: confidence " + std::to_string(confidence) +
                                ", must be in (0, 1)");
  const boost::math::students_t dist(static_cast<double>(dof));
  return boost::math::quantile(dist, 1 - (1 - confidence) / 2);
}

bool MeanInterval::excludes_zero() const {
  return n > 1 && std::isfinite(half_width) && (lower() > 0 || upper() < 0);
}

MeanInterval mean_interval(const std::vector<double>& samples, double confidence) {
  if (samples.empty()) throw std::invalid_argument("mean interval of no samples");
  MeanInterval m;
  m.n = static_cast<int>(samples.size());
  double sum = 0;
  for (double x : samples) {
    if (!std::isfinite(x)) throw std::invalid_argument("mean interval: a sample is not finite");
    sum += x;
  }
  m.mean = sum / m.n;
  if (m.n == 1) {
    m.half_width = std::numeric_limits<double>::quiet_NaN();
    return m;
  }
  double ss = 0;
  for (double x : samples) ss += (x - m.mean) * (x - m.mean);
  m.stddev = std::sqrt(ss / (m.n - 1));
  m.half_width = student_t_quantile(confidence, m.n - 1) * m.stddev / std::sqrt(m.n);
  return m;
}

MeanInterval paired_difference(const std::vector<double>& a, const std::vector<double>& b,
                               double confidence) {
  if (a.size() != b.size())
    throw std::invalid_argument("paired difference: " + std::to_string(a.size()) + " against " +
                                std::to_string(b.size()) + " samples (the same seeds are needed)");
  std::vector<double> d(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) d[i] = a[i] - b[i];
  return mean_interval(d, confidence);
}

}  // namespace fewha::sim
