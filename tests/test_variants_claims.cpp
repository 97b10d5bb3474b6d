// The registry's claims (variants/kernel_families.hpp): every variant states, per kernel family,
// whether it brings its own kernels or inherits the reference ones, and its table must match
// that claim in both directions. Also: the checker itself catches a doctored table, every table
// entry belongs to a family, and the shipped variants claim what variants/README.md says.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstddef>
#include <set>
#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"
#include "tests/variant_test_support.hpp"
#include "variants/kernel_families.hpp"
#include "variants/registry.hpp"

namespace fewha {
namespace {

class VariantClaims : public testing::VariantTest {};

TEST_P(VariantClaims, EveryFamilyIsOwnedOrInheritedAsClaimed) {
  for (KernelFamily f : kKernelFamilies) expect_claims_hold({f});
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantClaims);

// A variant that forgets a registration keeps the reference entry: a claim of its own fails.
TEST(KernelClaimCheck, FailsWhenAClaimedFamilyIsStillTheReference) {
  const KernelTable<float>& ref = reference_kernels<float>();
  KernelTable<float> forgot = ref;
  const std::vector<std::string> v =
      claim_violations("forgetful", KernelClaims{KernelFamily::noise_weight}, forgot, ref);
  ASSERT_EQ(v.size(), 1u);
  EXPECT_NE(v[0].find("noise_weight"), std::string::npos) << v[0];
  EXPECT_NE(v[0].find("forgetful"), std::string::npos) << v[0];
}

// A kernel installed without a claim fails too (the claim would be out of date).
TEST(KernelClaimCheck, FailsWhenAnInheritedFamilyWasReplaced) {
  const KernelTable<float>& ref = reference_kernels<float>();
  KernelTable<float> replaced = ref;
  replaced.dwt_analyse_rows = select_variant("openmp").dwt_analyse_rows;  // always available
  const std::vector<std::string> v = claim_violations("unclaimed", KernelClaims{}, replaced, ref);
  ASSERT_EQ(v.size(), 1u);
  EXPECT_NE(v[0].find("dwt_tiles"), std::string::npos) << v[0];
  EXPECT_NE(v[0].find("dwt_analyse_rows"), std::string::npos) << v[0];
}

// A family owned only in part (one entry forgotten) is reported entry by entry.
TEST(KernelClaimCheck, ReportsEachForgottenEntryOfAnOwnedFamily) {
  const KernelTable<float>& ref = reference_kernels<float>();
  KernelTable<float> partial = ref;
  partial.dot = nullptr;  // "own" dot; axpy, xpay, pointwise_mult, copy, block_dots, axpys
                          // still the reference
  const std::vector<std::string> v =
      claim_violations("partial", KernelClaims{KernelFamily::vector_ops}, partial, ref);
  EXPECT_EQ(v.size(), 6u);
  EXPECT_TRUE(claim_violations("partial", KernelClaims{}, ref, ref).empty());
  EXPECT_EQ(claim_violations("partial", KernelClaims::all(), ref, ref).size(), kernel_entry_count());
}

TEST(KernelClaims, ListsWhatItWasGiven) {
  const KernelClaims some{KernelFamily::dwt, KernelFamily::shack_hartmann_tiles};
  for (KernelFamily f : kKernelFamilies) {
    EXPECT_EQ(some.owns(f), f == KernelFamily::dwt || f == KernelFamily::shack_hartmann_tiles)
        << to_string(f);
    EXPECT_TRUE(KernelClaims::all().owns(f)) << to_string(f);
    EXPECT_FALSE(KernelClaims{}.owns(f)) << to_string(f);
  }
}

// Every function pointer of KernelTable is in exactly one family: the families' entry count equals
// the number of pointers in the table (all after `strategy`), and the names are distinct. A new
// table entry without a family fails here.
TEST(KernelFamilies, CoverEveryTableEntryOnce) {
  using Table = KernelTable<float>;
  using AnyFunction = void (*)();
  const std::size_t pointers = (sizeof(Table) - offsetof(Table, dwt2_forward)) / sizeof(AnyFunction);
  EXPECT_EQ(kernel_entry_count(), pointers);
  const Table& t = reference_kernels<float>();
  std::set<std::string> names;
  std::set<std::string> family_names;
  for (KernelFamily f : kKernelFamilies) {
    EXPECT_TRUE(family_names.insert(to_string(f)).second) << to_string(f);
    for (const KernelEntryMatch& m : compare_family(f, t, t)) {
      EXPECT_TRUE(names.insert(m.entry).second) << m.entry << " is in two families";
      EXPECT_TRUE(m.same);
    }
  }
  EXPECT_EQ(names.size(), pointers);
}

// The shipped claims (variants/README.md): scalar is the reference; openmp and avx2 bring every
// family; hybrid is avx2's kernels under the global strategy.
TEST(ShippedVariants, ClaimWhatTheReadmeSays) {
  int available = 0;
  const KernelTable<float>* avx2 = nullptr;
  for (const VariantInfo& v : variants()) {
    for (KernelFamily f : kKernelFamilies) {
      if (v.name == "scalar") {
        EXPECT_FALSE(v.claims.owns(f)) << "scalar claims its own " << to_string(f);
      } else if (v.name == "openmp" || v.name == "avx2" || v.name == "hybrid") {
        EXPECT_TRUE(v.claims.owns(f)) << v.name << " inherits " << to_string(f);
      }
    }
    if (!v.available) continue;
    ++available;
    if (v.name == "avx2") avx2 = v.kernels;
    if (v.name != "hybrid" || avx2 == nullptr) continue;
    for (KernelFamily f : kKernelFamilies) {
      for (const KernelEntryMatch& m : compare_family(f, *v.kernels, *avx2)) {
        EXPECT_TRUE(m.same) << "hybrid's " << m.entry << " is not avx2's";
      }
    }
  }
  const std::vector<std::string> names = testing::available_variants();
  EXPECT_NE(std::find(names.begin(), names.end(), "openmp"), names.end())
      << "openmp needs no CPU feature and must always be available";
  EXPECT_EQ(static_cast<std::size_t>(available), names.size());
}

}  // namespace
}  // namespace fewha
