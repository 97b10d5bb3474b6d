// Shared pieces of the per-family variant tests (tests/test_variants_*.cpp): every variant this
// CPU runs is checked against the float64 reference, with the same helpers everywhere.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/threads.hpp"
#include "variants/registry.hpp"

namespace fewha::testing {

// Names of the variants this CPU can run (scalar included), for INSTANTIATE_TEST_SUITE_P.
inline std::vector<std::string> available_variants() {
  std::vector<std::string> names;
  for (const VariantInfo& v : variants())
    if (v.available) names.push_back(v.name);
  return names;
}

// A variant name as a GoogleTest parameter name, which allows only letters, digits and '_'
// (highway-avx2 -> highway_avx2).
inline std::string test_name_of(std::string variant) {
  for (char& c : variant)
    if (c == '-') c = '_';
  return variant;
}

// Variants the CPU cannot run are reported, never silently dropped.
inline void report_unavailable_variants() {
  for (const VariantInfo& v : variants())
    if (!v.available)
      std::printf("[ SKIPPED ] variant %s: this CPU lacks %s\n", v.name.c_str(),
                  v.missing_feature.c_str());
}

template <class T>
std::vector<T> random_values(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<T> v(n);
  for (T& x : v) x = static_cast<T>(normal(rng));
  return v;
}

// NaN everywhere, so that an output element a kernel forgets to write is caught.
inline std::vector<float> poisoned(std::size_t n) {
  return std::vector<float>(n, std::numeric_limits<float>::quiet_NaN());
}

// |got - want|_2 / |want|_2 (infinite if got has a non-finite element).
inline double relative_error(const std::vector<float>& got, const std::vector<double>& want) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < want.size(); ++i) {
    if (!std::isfinite(got[i])) return std::numeric_limits<double>::infinity();
    num += (got[i] - want[i]) * (got[i] - want[i]);
    den += want[i] * want[i];
  }
  return std::sqrt(num / std::max(den, 1e-300));
}

// Thread counts the determinism checks run with (1, 2, 3, 5 on any machine: 3 and 5 oversubscribe
// a 2-core node and cut the partitions unevenly, which is the point: results must not depend on
// it).
inline std::vector<int> determinism_thread_counts() { return {1, 2, 3, 5}; }

// Restores the OpenMP thread count on scope exit.
class ThreadCountGuard {
 public:
  ThreadCountGuard() : saved_(thread_count()) {}
  ~ThreadCountGuard() { set_threads(saved_); }
  ThreadCountGuard(const ThreadCountGuard&) = delete;
  ThreadCountGuard& operator=(const ThreadCountGuard&) = delete;

 private:
  int saved_;
};

}  // namespace fewha::testing
