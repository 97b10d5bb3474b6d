#include "variants/registry.hpp"

#include <stdexcept>

#include "variants/avx2/avx2_kernels.hpp"
#include "variants/highway/highway_kernels.hpp"
#include "variants/openmp/openmp_kernels.hpp"

namespace fewha {

namespace {

bool cpu_has_avx2_fma() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

const KernelTable<float>& openmp_table() {
  static const KernelTable<float> table = [] {
    KernelTable<float> t = reference_kernels<float>();
    t.name = "openmp";
    t.strategy = ParallelStrategy::local;
    variant_openmp::register_dwt(t);
    variant_openmp::register_bilinear(t);
    variant_openmp::register_shack_hartmann(t);
    variant_openmp::register_noise_weight(t);
    variant_openmp::register_vector_ops(t);
    return t;
  }();
  return table;
}

// Built only after the CPU check: the avx2 functions may not even be looked at before.
const KernelTable<float>& avx2_table() {
  static const KernelTable<float> table = [] {
    KernelTable<float> t = reference_kernels<float>();
    t.name = "avx2";
    variant_avx2::register_dwt(t);
    variant_avx2::register_bilinear(t);
    variant_avx2::register_shack_hartmann(t);
    variant_avx2::register_noise_weight(t);
    variant_avx2::register_vector_ops(t);
    return t;
  }();
  return table;
}

// The paper's decomposition: threads over the WFSs and the layers (split by rows only where the
// load needs it, core/schedule.hpp), AVX2 kernels inside.
const KernelTable<float>& hybrid_table() {
  static const KernelTable<float> table = [] {
    KernelTable<float> t = avx2_table();
    t.name = "hybrid";
    t.strategy = ParallelStrategy::global;
    return t;
  }();
  return table;
}

// The Highway kernels of one target (variants/highway/), every family; built only after the CPU
// check, like avx2's.
KernelTable<float> highway_kernels(variant_highway::Target target, const char* name,
                                   ParallelStrategy strategy) {
  KernelTable<float> t = reference_kernels<float>();
  t.name = name;
  t.strategy = strategy;
  variant_highway::register_dwt(target, t);
  variant_highway::register_bilinear(target, t);
  variant_highway::register_shack_hartmann(target, t);
  variant_highway::register_noise_weight(target, t);
  variant_highway::register_vector_ops(target, t);
  return t;
}

// The same Highway source at its AVX2 target: portable SIMD against the hand-written avx2.
const KernelTable<float>& highway_avx2_table() {
  static const KernelTable<float> table =
      highway_kernels(variant_highway::Target::avx2, "highway-avx2", ParallelStrategy::serial);
  return table;
}

const KernelTable<float>& avx512_table() {
  static const KernelTable<float> table =
      highway_kernels(variant_highway::Target::avx512, "avx512", ParallelStrategy::serial);
  return table;
}

// hybrid's decomposition over WFSs and layers with the AVX-512 kernels inside.
const KernelTable<float>& hybrid_avx512_table() {
  static const KernelTable<float> table =
      highway_kernels(variant_highway::Target::avx512, "hybrid-avx512", ParallelStrategy::global);
  return table;
}

// Availability of a Highway target, with the reason when it is missing.
struct TargetCheck {
  bool available;
  std::string missing;
};
TargetCheck check_target(variant_highway::Target target) {
  if (!variant_highway::target_compiled(target))
    return {false, std::string("a build with Highway's code for ") +
                       variant_highway::target_features(target)};
  if (!variant_highway::target_supported(target))
    return {false, variant_highway::target_features(target)};
  return {true, ""};
}

}  // namespace

std::vector<VariantInfo> variants() {
  const bool avx2 = cpu_has_avx2_fma();
  std::vector<VariantInfo> v;
  v.push_back({"scalar", "reference kernels, one thread, plain C++", true, "",
               &reference_kernels<float>(), KernelClaims{}});
  v.push_back({"openmp", "OpenMP threads over plain loops inside each kernel", true, "",
               &openmp_table(), KernelClaims::all()});
  v.push_back({"avx2", "one thread, AVX2 + FMA intrinsics", avx2, avx2 ? "" : "avx2 and fma",
               avx2 ? &avx2_table() : nullptr, KernelClaims::all()});
  v.push_back({"hybrid", "OpenMP over WFSs and layers, AVX2 kernels inside", avx2,
               avx2 ? "" : "avx2 and fma", avx2 ? &hybrid_table() : nullptr,
               KernelClaims::all()});  // avx2's kernels
  const TargetCheck hwy2 = check_target(variant_highway::Target::avx2);
  v.push_back({"highway-avx2", "one thread, the Highway kernels at their AVX2 target",
               hwy2.available, hwy2.missing, hwy2.available ? &highway_avx2_table() : nullptr,
               KernelClaims::all()});
  const TargetCheck hwy3 = check_target(variant_highway::Target::avx512);
  v.push_back({"avx512", "one thread, the Highway kernels at their AVX-512 target", hwy3.available,
               hwy3.missing, hwy3.available ? &avx512_table() : nullptr, KernelClaims::all()});
  v.push_back({"hybrid-avx512", "OpenMP over WFSs and layers, the AVX-512 Highway kernels inside",
               hwy3.available, hwy3.missing, hwy3.available ? &hybrid_avx512_table() : nullptr,
               KernelClaims::all()});  // avx512's kernels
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
