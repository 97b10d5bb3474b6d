// Shared pieces of the per-family variant tests (tests/test_variants_*.cpp): every variant this
// CPU runs is checked against the float64 reference, with the same fixture (VariantTest) and
// helpers everywhere.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/threads.hpp"
#include "variants/kernel_families.hpp"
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

// Variants the CPU cannot run are reported, never silently dropped (once per test program).
inline void report_unavailable_variants() {
  static const bool reported = [] {
    for (const VariantInfo& v : variants())
      if (!v.available)
        std::printf("[ SKIPPED ] variant %s: this CPU lacks %s\n", v.name.c_str(),
                    v.missing_feature.c_str());
    return true;
  }();
  (void)reported;
}

// The registry entry of variant `name` (which exists: the names come from the registry).
inline const VariantInfo& variant_info(const std::string& name) {
  static const std::vector<VariantInfo> all = variants();
  for (const VariantInfo& v : all)
    if (v.name == name) return v;
  throw std::invalid_argument("no variant named '" + name + "'");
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

// The fixture of every tests/test_variants_*.cpp: one instance per variant this CPU runs (the
// parameter is its name), instantiated with FEWHA_INSTANTIATE_VARIANT_TESTS. Each file derives
// its suite, named Variant<Family>: class VariantDwt : public VariantTest {};
class VariantTest : public ::testing::TestWithParam<std::string> {
 protected:
  static void SetUpTestSuite() { report_unavailable_variants(); }

  const std::string& variant() const { return GetParam(); }

  // Fails the test where the variant's table contradicts its registry claim for these families
  // (variants/kernel_families.hpp): a family it claims but still runs the reference for, or a
  // family it claims to inherit but replaced.
  void expect_claims_hold(std::initializer_list<KernelFamily> families) const {
    const VariantInfo& info = variant_info(variant());
    for (KernelFamily f : families)
      for (const std::string& problem :
           claim_violations(variant(), info.claims, f, k, reference_kernels<float>()))
        ADD_FAILURE() << problem;
  }

  // The variant's kernel table.
  const KernelTable<float>& k = select_variant(GetParam());

 private:
  ThreadCountGuard thread_count_guard_;  // every test leaves the thread count as it found it
};

// Test names "<variant>" (gtest's default would be the index), '-' as '_' (hybrid_avx512).
struct VariantParamName {
  std::string operator()(const ::testing::TestParamInfo<std::string>& info) const {
    return test_name_of(info.param);
  }
};

}  // namespace fewha::testing

// Instantiates Suite (derived from fewha::testing::VariantTest) for every variant this CPU runs:
// tests are named AllAvailable/<Suite>.<Test>/<variant>.
#define FEWHA_INSTANTIATE_VARIANT_TESTS(Suite)                                         \
  INSTANTIATE_TEST_SUITE_P(AllAvailable, Suite,                                        \
                           ::testing::ValuesIn(::fewha::testing::available_variants()), \
                           ::fewha::testing::VariantParamName())
