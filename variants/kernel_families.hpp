// The kernel families of a KernelTable (kernels/kernel_table.hpp) and the claim a registry entry
// makes about them: which families the variant brings its own kernels for and which it inherits
// from the reference (scalar) table. Every table starts as a copy of the reference, so a variant
// that forgets a registration would silently run the reference; the claim makes that visible:
// tests/test_variants_claims.cpp fails when a table contradicts its claim in either direction.
#pragma once

#include <cstddef>
#include <initializer_list>
#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"

namespace fewha {

// Groups of table entries that a variant implements together.
enum class KernelFamily {
  dwt,                   // dwt2_forward, dwt2_inverse
  bilinear,              // bilinear_apply_add, bilinear_adjoint_add (P, P^T)
  shack_hartmann,        // shack_hartmann, shack_hartmann_adjoint (Gamma, Gamma^T)
  ngs_binning,           // ngs_bin, ngs_bin_adjoint
  noise_weight,          // noise_weight (C^-1)
  vector_ops,            // dot, axpy, xpay, pointwise_mult, copy
  dwt_tiles,             // dwt_analyse_rows, dwt_analyse_columns, dwt_synthesise_columns, _rows
  bilinear_tiles,        // bilinear_apply_add_rows, bilinear_adjoint_add_rows, bilinear_apply_rows,
                         // bilinear_adjoint_rows
  shack_hartmann_tiles,  // shack_hartmann_rows, shack_hartmann_adjoint_rows
};

inline constexpr KernelFamily kKernelFamilies[] = {
    KernelFamily::dwt,          KernelFamily::bilinear,       KernelFamily::shack_hartmann,
    KernelFamily::ngs_binning,  KernelFamily::noise_weight,   KernelFamily::vector_ops,
    KernelFamily::dwt_tiles,    KernelFamily::bilinear_tiles, KernelFamily::shack_hartmann_tiles};

const char* to_string(KernelFamily f);

// The families a variant brings its own kernels for; it inherits every other family from the
// reference table unchanged. A registry entry states it (variants/registry.cpp):
//   KernelClaims{}                                            inherits everything (scalar)
//   KernelClaims::all()                                       brings every family (openmp, avx2)
//   KernelClaims{KernelFamily::dwt, KernelFamily::dwt_tiles}  brings these, inherits the rest
class KernelClaims {
 public:
  KernelClaims() = default;
  KernelClaims(std::initializer_list<KernelFamily> own);
  static KernelClaims all();
  bool owns(KernelFamily f) const { return (own_ >> static_cast<unsigned>(f)) & 1u; }

 private:
  unsigned own_ = 0;
};

// One entry of a family in two tables: its name and whether both hold the same function.
struct KernelEntryMatch {
  const char* entry;
  bool same;
};
std::vector<KernelEntryMatch> compare_family(KernelFamily f, const KernelTable<float>& a,
                                             const KernelTable<float>& b);

// Entries over all families. Every kernel entry of KernelTable belongs to exactly one family;
// tests/test_variants_claims.cpp checks this count against the table's layout, so an entry added
// to the table without a family fails there.
std::size_t kernel_entry_count();

// Where `table` contradicts `claims` on family `f`, compared with `reference`: one message per
// entry (an owned family's entry that is still the reference function, an inherited family's
// entry that is not). Empty when the claim holds. `variant` names the table in the messages.
std::vector<std::string> claim_violations(const std::string& variant, const KernelClaims& claims,
                                          KernelFamily f, const KernelTable<float>& table,
                                          const KernelTable<float>& reference);
// The same over every family.
std::vector<std::string> claim_violations(const std::string& variant, const KernelClaims& claims,
                                          const KernelTable<float>& table,
                                          const KernelTable<float>& reference);

}  // namespace fewha
