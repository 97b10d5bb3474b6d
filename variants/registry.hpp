// The registry of kernel variants: their names, whether this CPU can run them (checked at run
// time, never assumed from the build) and their kernel tables.
#pragma once

#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"
#include "variants/kernel_families.hpp"

namespace fewha {

struct VariantInfo {
  std::string name;
  std::string description;
  bool available = false;       // this CPU runs it
  std::string missing_feature;  // why not, when unavailable (e.g. "avx2")
  const KernelTable<float>* kernels = nullptr;
  // Which kernel families it brings itself; it inherits the others from the reference table
  // (variants/kernel_families.hpp; tests/test_variants_claims.cpp holds the table to it).
  KernelClaims claims;
};

// Every variant the build knows, available or not, in a fixed order (scalar first).
std::vector<VariantInfo> variants();

// The kernels of variant `name`. Throws std::invalid_argument for an unknown name (listing the
// known ones) or a variant this CPU cannot run (naming the missing CPU feature).
const KernelTable<float>& select_variant(const std::string& name);

// Comma-separated names, for --help texts.
std::string variant_names();

}  // namespace fewha
