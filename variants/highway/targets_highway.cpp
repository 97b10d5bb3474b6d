// Which Highway targets this build compiled and this CPU runs. The CPU check is the features
// each target's code is compiled for (Highway's target attributes), read from CPUID through the
// compiler's builtins: the project uses Highway header-only (CMakeLists.txt says why), so
// hwy::SupportedTargets() from libhwy is not linked.
#include "hwy/highway.h"
#include "variants/highway/highway_kernels.hpp"

#include <cpuid.h>

#include <cstdarg>
#include <cstdio>
#include <cstdlib>

// Highway's debug checks (HWY_DASSERT, active when NDEBUG is not defined and in sanitizer builds)
// report through hwy::Abort, which lives in libhwy. The project uses Highway header-only
// (CMakeLists.txt says why), so it defines the function itself: print where, then abort.
namespace hwy {
HWY_NORETURN void Abort(const char* file, int line, const char* format, ...) {
  std::fprintf(stderr, "Highway check failed at %s:%d: ", file, line);
  va_list args;
  va_start(args, format);
  std::vfprintf(stderr, format, args);
  va_end(args);
  std::fputc('\n', stderr);
  std::abort();
}
}  // namespace hwy

namespace fewha::variant_highway {

namespace {
int64_t bit_of(Target target) { return target == Target::avx2 ? HWY_AVX2 : HWY_AVX3; }

// F16C from CPUID leaf 1 (ECX bit 29): clang 14's __builtin_cpu_supports does not know "f16c".
bool has_f16c() {
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  return __get_cpuid(1, &eax, &ebx, &ecx, &edx) != 0 && (ecx & (1u << 29)) != 0;
}
}  // namespace

bool target_compiled(Target target) { return (HWY_TARGETS & bit_of(target)) != 0; }

bool target_supported(Target target) {
  if (!target_compiled(target)) return false;
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                    __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2") &&
                    has_f16c();
  if (target == Target::avx2) return avx2;
  return avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
         __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw");
}

const char* target_features(Target target) {
  return target == Target::avx2
             ? "avx2, fma, bmi, bmi2 and f16c (Highway's AVX2 target)"
             : "avx2, fma, bmi, bmi2, f16c, avx512f, avx512vl, avx512dq and avx512bw (Highway's "
               "AVX3 target)";
}

}  // namespace fewha::variant_highway
