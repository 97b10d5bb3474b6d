#include "variants/registry.hpp"

#include <stdexcept>

namespace fewha {

std::vector<VariantInfo> variants() {
  std::vector<VariantInfo> v;
  v.push_back({"scalar", "reference kernels, one thread, plain C++", true, "",
               &reference_kernels<float>()});
  return v;
}

const KernelTable<float>& select_variant(const std::string& name) {
  for (const VariantInfo& v : variants()) {
    if (v.name != name) continue;
    if (!v.available)
      throw std::invalid_argument("variant '" + name + "' cannot run on this CPU: it needs " +
                                  v.missing_feature);
    return *v.kernels;
  }
  throw std::invalid_argument("unknown variant '" + name + "' (known: " + variant_names() + ")");
}

std::string variant_names() {
  std::string names;
  for (const VariantInfo& v : variants()) names += (names.empty() ? "" : ", ") + v.name;
  return names;
}

}  // namespace fewha
