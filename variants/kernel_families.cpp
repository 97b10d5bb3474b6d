#include "variants/kernel_families.hpp"

namespace fewha {

namespace {

using Table = KernelTable<float>;

template <class Fn>
KernelEntryMatch match(const char* entry, Fn a, Fn b) {
  return {entry, a == b};
}

}  // namespace

const char* to_string(KernelFamily f) {
  switch (f) {
    case KernelFamily::dwt: return "dwt";
    case KernelFamily::bilinear: return "bilinear";
    case KernelFamily::shack_hartmann: return "shack_hartmann";
    case KernelFamily::ngs_binning: return "ngs_binning";
    case KernelFamily::noise_weight: return "noise_weight";
    case KernelFamily::vector_ops: return "vector_ops";
    case KernelFamily::dwt_tiles: return "dwt_tiles";
    case KernelFamily::bilinear_tiles: return "bilinear_tiles";
    case KernelFamily::shack_hartmann_tiles: return "shack_hartmann_tiles";
  }
  return "unknown";
}

KernelClaims::KernelClaims(std::initializer_list<KernelFamily> own) {
  for (KernelFamily f : own) own_ |= 1u << static_cast<unsigned>(f);
}

KernelClaims KernelClaims::all() {
  KernelClaims c;
  for (KernelFamily f : kKernelFamilies) c.own_ |= 1u << static_cast<unsigned>(f);
  return c;
}

std::vector<KernelEntryMatch> compare_family(KernelFamily f, const Table& a, const Table& b) {
#define FEWHA_MATCH(entry) match(#entry, a.entry, b.entry)
  switch (f) {
    case KernelFamily::dwt: return {FEWHA_MATCH(dwt2_forward), FEWHA_MATCH(dwt2_inverse)};
    case KernelFamily::bilinear:
      return {FEWHA_MATCH(bilinear_apply_add), FEWHA_MATCH(bilinear_adjoint_add)};
    case KernelFamily::shack_hartmann:
      return {FEWHA_MATCH(shack_hartmann), FEWHA_MATCH(shack_hartmann_adjoint)};
    case KernelFamily::ngs_binning: return {FEWHA_MATCH(ngs_bin), FEWHA_MATCH(ngs_bin_adjoint)};
    case KernelFamily::noise_weight: return {FEWHA_MATCH(noise_weight)};
    case KernelFamily::vector_ops:
      return {FEWHA_MATCH(dot), FEWHA_MATCH(axpy), FEWHA_MATCH(xpay), FEWHA_MATCH(pointwise_mult),
              FEWHA_MATCH(copy), FEWHA_MATCH(block_dots),
              FEWHA_MATCH(axpys)};
    case KernelFamily::dwt_tiles:
      return {FEWHA_MATCH(dwt_analyse_rows), FEWHA_MATCH(dwt_analyse_columns),
              FEWHA_MATCH(dwt_synthesise_columns), FEWHA_MATCH(dwt_synthesise_rows)};
    case KernelFamily::bilinear_tiles:
      return {FEWHA_MATCH(bilinear_apply_add_rows), FEWHA_MATCH(bilinear_adjoint_add_rows),
              FEWHA_MATCH(bilinear_apply_rows), FEWHA_MATCH(bilinear_adjoint_rows)};
    case KernelFamily::shack_hartmann_tiles:
      return {FEWHA_MATCH(shack_hartmann_rows), FEWHA_MATCH(shack_hartmann_adjoint_rows)};
  }
#undef FEWHA_MATCH
  return {};
}

std::size_t kernel_entry_count() {
  const Table& t = reference_kernels<float>();
  std::size_t n = 0;
  for (KernelFamily f : kKernelFamilies) n += compare_family(f, t, t).size();
  return n;
}

std::vector<std::string> claim_violations(const std::string& variant, const KernelClaims& claims,
                                          KernelFamily f, const Table& table,
                                          const Table& reference) {
  std::vector<std::string> out;
  const bool own = claims.owns(f);
  for (const KernelEntryMatch& m : compare_family(f, table, reference)) {
    if (own && m.same)
      out.push_back(variant + " claims its own " + to_string(f) + " kernels, but its " + m.entry +
                    " is the reference one (a registration missing?)");
    if (!own && !m.same)
      out.push_back(variant + " claims to inherit the reference " + to_string(f) +
                    " kernels, but installs its own " + m.entry +
                    " (claim the family in variants/registry.cpp)");
  }
  return out;
}

std::vector<std::string> claim_violations(const std::string& variant, const KernelClaims& claims,
                                          const Table& table, const Table& reference) {
  std::vector<std::string> out;
  for (KernelFamily f : kKernelFamilies) {
    const std::vector<std::string> some = claim_violations(variant, claims, f, table, reference);
    out.insert(out.end(), some.begin(), some.end());
  }
  return out;
}

}  // namespace fewha
