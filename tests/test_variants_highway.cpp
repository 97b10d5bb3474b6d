// The Highway variants in the registry: each installs its own kernel in every entry of the table
// (none left at the reference, none borrowed from avx2), hybrid-avx512 shares avx512's kernels
// with the global strategy, and availability follows the CPU's features (a node without
// AVX-512 reports avx512 unavailable, naming the features, instead of running it).
#include <cpuid.h>
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "tests/variant_test_support.hpp"
#include "variants/highway/highway_kernels.hpp"
#include "variants/registry.hpp"

namespace fewha {
namespace {

const VariantInfo& info(const std::string& name) {
  static const std::vector<VariantInfo> all = variants();
  for (const VariantInfo& v : all)
    if (v.name == name) return v;
  throw std::logic_error("no variant " + name);
}

// The entries of a table, as untyped addresses, in KernelTable order.
std::vector<const void*> entries(const KernelTable<float>& k) {
  return {reinterpret_cast<const void*>(k.dwt2_forward),
          reinterpret_cast<const void*>(k.dwt2_inverse),
          reinterpret_cast<const void*>(k.bilinear_apply_add),
          reinterpret_cast<const void*>(k.bilinear_adjoint_add),
          reinterpret_cast<const void*>(k.shack_hartmann),
          reinterpret_cast<const void*>(k.shack_hartmann_adjoint),
          reinterpret_cast<const void*>(k.ngs_bin),
          reinterpret_cast<const void*>(k.ngs_bin_adjoint),
          reinterpret_cast<const void*>(k.noise_weight),
          reinterpret_cast<const void*>(k.dot),
          reinterpret_cast<const void*>(k.axpy),
          reinterpret_cast<const void*>(k.xpay),
          reinterpret_cast<const void*>(k.pointwise_mult),
          reinterpret_cast<const void*>(k.copy),
          reinterpret_cast<const void*>(k.dwt_analyse_rows),
          reinterpret_cast<const void*>(k.dwt_analyse_columns),
          reinterpret_cast<const void*>(k.dwt_synthesise_columns),
          reinterpret_cast<const void*>(k.dwt_synthesise_rows),
          reinterpret_cast<const void*>(k.bilinear_apply_add_rows),
          reinterpret_cast<const void*>(k.bilinear_adjoint_add_rows),
          reinterpret_cast<const void*>(k.bilinear_apply_rows),
          reinterpret_cast<const void*>(k.bilinear_adjoint_rows),
          reinterpret_cast<const void*>(k.shack_hartmann_rows),
          reinterpret_cast<const void*>(k.shack_hartmann_adjoint_rows)};
}

// F16C from CPUID leaf 1 (ECX bit 29): clang 14's __builtin_cpu_supports does not know "f16c".
bool cpu_has_f16c() {
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  return __get_cpuid(1, &eax, &ebx, &ecx, &edx) != 0 && (ecx & (1u << 29)) != 0;
}

bool cpu_runs_avx512() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
         __builtin_cpu_supports("bmi2") && cpu_has_f16c() &&
         __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
         __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw");
}

TEST(HighwayVariants, EveryEntryIsTheVariantsOwn) {
  const std::vector<const void*> reference = entries(reference_kernels<float>());
  const VariantInfo& avx2 = info("avx2");
  int checked = 0;
  for (const char* name : {"highway-avx2", "avx512"}) {
    const VariantInfo& v = info(name);
    if (!v.available) continue;
    ++checked;
    EXPECT_EQ(v.kernels->strategy, ParallelStrategy::serial) << name;
    EXPECT_EQ(std::string(v.kernels->name), name);
    const std::vector<const void*> own = entries(*v.kernels);
    for (std::size_t i = 0; i < own.size(); ++i) {
      ASSERT_NE(own[i], nullptr) << name << " entry " << i;
      EXPECT_NE(own[i], reference[i]) << name << " entry " << i << " is the reference's";
      if (avx2.available) {
        EXPECT_NE(own[i], entries(*avx2.kernels)[i]) << name << " entry " << i << " is avx2's";
      }
    }
  }
  EXPECT_GT(checked, 0) << "no Highway variant runs on this CPU";
  const VariantInfo& h2 = info("highway-avx2");
  const VariantInfo& h3 = info("avx512");
  if (h2.available && h3.available) {  // two targets, two copies of the code
    const std::vector<const void*> a = entries(*h2.kernels), b = entries(*h3.kernels);
    for (std::size_t i = 0; i < a.size(); ++i) EXPECT_NE(a[i], b[i]) << "entry " << i;
  }
}

TEST(HighwayVariants, HybridAvx512IsAvx512sKernelsWithTheGlobalStrategy) {
  const VariantInfo& h = info("hybrid-avx512");
  const VariantInfo& a = info("avx512");
  ASSERT_EQ(h.available, a.available);
  if (!h.available) GTEST_SKIP() << "this CPU lacks " << h.missing_feature;
  EXPECT_EQ(h.kernels->strategy, ParallelStrategy::global);
  EXPECT_EQ(entries(*h.kernels), entries(*a.kernels));
}

TEST(HighwayVariants, Avx512AvailabilityFollowsTheCpu) {
  const bool compiled = variant_highway::target_compiled(variant_highway::Target::avx512);
  const bool expected = compiled && cpu_runs_avx512();
  for (const char* name : {"avx512", "hybrid-avx512"}) {
    const VariantInfo& v = info(name);
    EXPECT_EQ(v.available, expected) << name;
    if (v.available) {
      EXPECT_NE(v.kernels, nullptr);
      EXPECT_NO_THROW(select_variant(name));
    } else {
      EXPECT_EQ(v.kernels, nullptr) << name << ": an unavailable variant hands out no kernels";
      EXPECT_NE(v.missing_feature.find("avx512f"), std::string::npos) << v.missing_feature;
      try {
        select_variant(name);
        ADD_FAILURE() << name << " selected on a CPU that cannot run it";
      } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("avx512"), std::string::npos) << e.what();
      }
    }
  }
}

TEST(HighwayVariants, TestNamesAcceptTheVariantNames) {
  EXPECT_EQ(testing::test_name_of("hybrid-avx512"), "hybrid_avx512");
  EXPECT_EQ(testing::test_name_of("avx2"), "avx2");
}

}  // namespace
}  // namespace fewha
