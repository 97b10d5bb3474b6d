#include "roofline/ceilings.hpp"

#include <hwloc.h>
#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "core/threads.hpp"
#include "roofline/machine_info.hpp"
#include "roofline/timing.hpp"

namespace fewha::roofline {

namespace {

// Multiplier and addend of the chains: acc -> acc m + a converges to a / (1 - m), so the values
// stay finite and normal for any number of iterations.
constexpr double kChainMul = 0.999999, kChainAdd = 1e-6;

// Plain scalar chains in 12 named locals; the empty asm keeps each accumulator in its own
// register (an array would live on the stack) and stops the compiler from vectorising them.
template <class T>
inline void chain_step(T& x, T m, T a) {
  x = x * m + a;
  asm volatile("" : "+x"(x));
}

template <class T>
double scalar_chains(long iterations) {
  T a0 = 1.000, a1 = 1.001, a2 = 1.002, a3 = 1.003, a4 = 1.004, a5 = 1.005;
  T a6 = 1.006, a7 = 1.007, a8 = 1.008, a9 = 1.009, a10 = 1.010, a11 = 1.011;
  const T m = T(kChainMul), a = T(kChainAdd);
  for (long i = 0; i < iterations; ++i) {
    chain_step(a0, m, a), chain_step(a1, m, a), chain_step(a2, m, a), chain_step(a3, m, a);
    chain_step(a4, m, a), chain_step(a5, m, a), chain_step(a6, m, a), chain_step(a7, m, a);
    chain_step(a8, m, a), chain_step(a9, m, a), chain_step(a10, m, a), chain_step(a11, m, a);
  }
  return double(a0) + a1 + a2 + a3 + a4 + a5 + a6 + a7 + a8 + a9 + a10 + a11;
}

// SSE2 packed multiply then add (the x86-64 baseline that the default build auto-vectorises to).
double sse2_chains_f32(long iterations) {
  constexpr int chains = 12;
  __m128 acc[chains];
  for (int c = 0; c < chains; ++c) acc[c] = _mm_set1_ps(1.f + c * 1e-3f);
  const __m128 m = _mm_set1_ps(float(kChainMul)), a = _mm_set1_ps(float(kChainAdd));
  for (long i = 0; i < iterations; ++i) {
#pragma GCC unroll 12
    for (int c = 0; c < chains; ++c) acc[c] = _mm_add_ps(_mm_mul_ps(acc[c], m), a);
  }
  float out[4];
  double s = 0;
  for (int c = 0; c < chains; ++c) {
    _mm_storeu_ps(out, acc[c]);
    s += out[0] + out[1] + out[2] + out[3];
  }
  return s;
}
double sse2_chains_f64(long iterations) {
  constexpr int chains = 12;
  __m128d acc[chains];
  for (int c = 0; c < chains; ++c) acc[c] = _mm_set1_pd(1.0 + c * 1e-3);
  const __m128d m = _mm_set1_pd(kChainMul), a = _mm_set1_pd(kChainAdd);
  for (long i = 0; i < iterations; ++i) {
#pragma GCC unroll 12
    for (int c = 0; c < chains; ++c) acc[c] = _mm_add_pd(_mm_mul_pd(acc[c], m), a);
  }
  double out[2], s = 0;
  for (int c = 0; c < chains; ++c) {
    _mm_storeu_pd(out, acc[c]);
    s += out[0] + out[1];
  }
  return s;
}

// AVX2 + FMA: 12 accumulators leave registers for m and a (16 ymm registers).
__attribute__((target("avx2,fma"))) double avx2_chains_f32(long iterations) {
  constexpr int chains = 12;
  __m256 acc[chains];
  for (int c = 0; c < chains; ++c) acc[c] = _mm256_set1_ps(1.f + c * 1e-3f);
  const __m256 m = _mm256_set1_ps(float(kChainMul)), a = _mm256_set1_ps(float(kChainAdd));
  for (long i = 0; i < iterations; ++i) {
#pragma GCC unroll 12
    for (int c = 0; c < chains; ++c) acc[c] = _mm256_fmadd_ps(acc[c], m, a);
  }
  float out[8];
  double s = 0;
  for (int c = 0; c < chains; ++c) {
    _mm256_storeu_ps(out, acc[c]);
    for (float v : out) s += v;
  }
  return s;
}
__attribute__((target("avx2,fma"))) double avx2_chains_f64(long iterations) {
  constexpr int chains = 12;
  __m256d acc[chains];
  for (int c = 0; c < chains; ++c) acc[c] = _mm256_set1_pd(1.0 + c * 1e-3);
  const __m256d m = _mm256_set1_pd(kChainMul), a = _mm256_set1_pd(kChainAdd);
  for (long i = 0; i < iterations; ++i) {
#pragma GCC unroll 12
    for (int c = 0; c < chains; ++c) acc[c] = _mm256_fmadd_pd(acc[c], m, a);
  }
  double out[4], s = 0;
  for (int c = 0; c < chains; ++c) {
    _mm256_storeu_pd(out, acc[c]);
    for (double v : out) s += v;
  }
  return s;
}

// AVX-512: 24 of the 32 zmm registers as accumulators. (GCC 12's _mm512_set1 expands through
// _mm512_undefined and warns spuriously under -Wuninitialized.)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
__attribute__((target("avx512f"))) double avx512_chains_f32(long iterations) {
  constexpr int chains = 24;
  __m512 acc[chains];
  for (int c = 0; c < chains; ++c) acc[c] = _mm512_set1_ps(1.f + c * 1e-3f);
  const __m512 m = _mm512_set1_ps(float(kChainMul)), a = _mm512_set1_ps(float(kChainAdd));
  for (long i = 0; i < iterations; ++i) {
#pragma GCC unroll 24
    for (int c = 0; c < chains; ++c) acc[c] = _mm512_fmadd_ps(acc[c], m, a);
  }
  double s = 0;
  for (int c = 0; c < chains; ++c) s += _mm512_reduce_add_ps(acc[c]);
  return s;
}
__attribute__((target("avx512f"))) double avx512_chains_f64(long iterations) {
  constexpr int chains = 24;
  __m512d acc[chains];
  for (int c = 0; c < chains; ++c) acc[c] = _mm512_set1_pd(1.0 + c * 1e-3);
  const __m512d m = _mm512_set1_pd(kChainMul), a = _mm512_set1_pd(kChainAdd);
  for (long i = 0; i < iterations; ++i) {
#pragma GCC unroll 24
    for (int c = 0; c < chains; ++c) acc[c] = _mm512_fmadd_pd(acc[c], m, a);
  }
  double s = 0;
  for (int c = 0; c < chains; ++c) s += _mm512_reduce_add_pd(acc[c]);
  return s;
}

#pragma GCC diagnostic pop

// ---- bandwidth kernels: n is a multiple of 64 ----
// Four vectors per iteration: with one, the loop's own instructions (index, compare, branch)
// take issue slots from the loads and stores, and kernels that unroll beat the "roof" in L1.
__attribute__((target("avx2,fma"))) double read_avx2(const float* x, long n) {
  __m256 s[8];
  for (auto& v : s) v = _mm256_setzero_ps();
  for (long i = 0; i < n; i += 64) {
#pragma GCC unroll 8
    for (int k = 0; k < 8; ++k) s[k] = _mm256_add_ps(s[k], _mm256_load_ps(x + i + 8 * k));
  }
  float out[8];
  double t = 0;
  for (auto& v : s) {
    _mm256_storeu_ps(out, v);
    for (float f : out) t += f;
  }
  return t;
}
__attribute__((target("avx2,fma"))) double triad_avx2(float* a, const float* b, const float* c,
                                                       long n) {
  const __m256 q = _mm256_set1_ps(0.5f);
  for (long i = 0; i < n; i += 32) {
#pragma GCC unroll 4
    for (int k = 0; k < 32; k += 8)
      _mm256_store_ps(a + i + k,
                      _mm256_fmadd_ps(q, _mm256_load_ps(c + i + k), _mm256_load_ps(b + i + k)));
  }
  return a[n / 2];
}
// y = y + q x in place (the access pattern of axpy and xpay): the store goes to a line that was
// just read, so no write-allocate fill; q is tiny so that repeated passes keep y bounded.
__attribute__((target("avx2,fma"))) double update_avx2(float* y, const float* x, long n) {
  const __m256 q = _mm256_set1_ps(1e-7f);
  for (long i = 0; i < n; i += 32) {
#pragma GCC unroll 4
    for (int k = 0; k < 32; k += 8)
      _mm256_store_ps(y + i + k,
                      _mm256_fmadd_ps(q, _mm256_load_ps(x + i + k), _mm256_load_ps(y + i + k)));
  }
  return y[n / 2];
}
// The same with 512-bit loads and stores: a core with a full-width AVX-512 data path moves twice
// the bytes per cycle in L1 and L2, so the avx512 variants need their own roofs there.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
__attribute__((target("avx512f"))) double read_avx512(const float* x, long n) {
  __m512 s[4];
  for (auto& v : s) v = _mm512_setzero_ps();
  for (long i = 0; i < n; i += 64) {
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k) s[k] = _mm512_add_ps(s[k], _mm512_load_ps(x + i + 16 * k));
  }
  double t = 0;
  for (auto& v : s) t += _mm512_reduce_add_ps(v);
  return t;
}
__attribute__((target("avx512f"))) double triad_avx512(float* a, const float* b, const float* c,
                                                       long n) {
  const __m512 q = _mm512_set1_ps(0.5f);
  for (long i = 0; i < n; i += 64) {
#pragma GCC unroll 4
    for (int k = 0; k < 64; k += 16)
      _mm512_store_ps(a + i + k,
                      _mm512_fmadd_ps(q, _mm512_load_ps(c + i + k), _mm512_load_ps(b + i + k)));
  }
  return a[n / 2];
}
__attribute__((target("avx512f"))) double update_avx512(float* y, const float* x, long n) {
  const __m512 q = _mm512_set1_ps(1e-7f);
  for (long i = 0; i < n; i += 64) {
#pragma GCC unroll 4
    for (int k = 0; k < 64; k += 16)
      _mm512_store_ps(y + i + k,
                      _mm512_fmadd_ps(q, _mm512_load_ps(x + i + k), _mm512_load_ps(y + i + k)));
  }
  return y[n / 2];
}
#pragma GCC diagnostic pop
double read_plain(const float* x, long n) {
  float s[8] = {};
  for (long i = 0; i < n; i += 8)
    for (int k = 0; k < 8; ++k) s[k] += x[i + k];
  double t = 0;
  for (float v : s) t += v;
  return t;
}
double triad_plain(float* a, const float* b, const float* c, long n) {
  for (long i = 0; i < n; ++i) a[i] = b[i] + 0.5f * c[i];
  return a[n / 2];
}
double update_plain(float* y, const float* x, long n) {
  for (long i = 0; i < n; ++i) y[i] += 1e-7f * x[i];
  return y[n / 2];
}

bool have_avx2() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

const std::vector<PeakIsa>& all_isas() {
  static const std::vector<PeakIsa> v = {PeakIsa::scalar, PeakIsa::sse2, PeakIsa::avx2_fma,
                                         PeakIsa::avx512_fma};
  return v;
}

std::vector<int> default_threads(int cores) {
  std::vector<int> t;
  for (int n = 1; n < cores; n *= 2) t.push_back(n);
  t.push_back(cores);
  return t;
}

// Median over `reps` of a parallel region in which every thread runs work(thread, repeats);
// `repeats` is calibrated on a first timed call so that one sample takes about `target` seconds.
// Returns {median seconds per repeat, samples}.
template <class Setup, class Work>
std::pair<double, std::vector<double>> timed_parallel(int threads, int reps, double target,
                                                      Setup setup, Work work) {
  std::vector<double> samples;
  long repeats = 1;
#pragma omp parallel num_threads(threads)
  {
    const int t = omp_get_thread_num();
    setup(t);  // allocation and first touch by the thread that uses the buffers
    double t0 = 0;
    for (int r = -1; r < reps; ++r) {  // r = -1: calibration
#pragma omp barrier
#pragma omp master
      t0 = omp_get_wtime();
#pragma omp barrier
      work(t, repeats);
#pragma omp barrier
#pragma omp master
      {
        const double dt = omp_get_wtime() - t0;
        if (r < 0) {
          const double per = std::max(dt / repeats, 1e-9);
          repeats = std::max(1L, static_cast<long>(std::ceil(target / per)));
        } else {
          samples.push_back(dt / repeats);
        }
      }
#pragma omp barrier
    }
  }
  return {median(samples), samples};
}

}  // namespace

const char* isa_name(PeakIsa isa) {
  switch (isa) {
    case PeakIsa::scalar: return "scalar";
    case PeakIsa::sse2: return "sse2";
    case PeakIsa::avx2_fma: return "avx2-fma";
    case PeakIsa::avx512_fma: return "avx512-fma";
  }
  return "?";
}

bool isa_available(PeakIsa isa) {
  __builtin_cpu_init();
  switch (isa) {
    case PeakIsa::scalar:
    case PeakIsa::sse2: return true;
    case PeakIsa::avx2_fma: return have_avx2();
    case PeakIsa::avx512_fma: return __builtin_cpu_supports("avx512f");
  }
  return false;
}

int isa_lanes(PeakIsa isa, bool dp) {
  const int bytes = isa == PeakIsa::scalar ? (dp ? 8 : 4)
                    : isa == PeakIsa::sse2  ? 16
                    : isa == PeakIsa::avx2_fma ? 32
                                               : 64;
  return bytes / (dp ? 8 : 4);
}

int isa_chains(PeakIsa isa) { return isa == PeakIsa::avx512_fma ? 24 : 12; }

double peak_kernel_flops(PeakIsa isa, bool dp, long iterations) {
  return 2.0 * iterations * isa_chains(isa) * isa_lanes(isa, dp);
}

double peak_kernel(PeakIsa isa, bool dp, long iterations) {
  if (!isa_available(isa))
    throw std::invalid_argument(std::string("peak_kernel: this CPU lacks ") + isa_name(isa));
  switch (isa) {
    case PeakIsa::scalar: return dp ? scalar_chains<double>(iterations) : scalar_chains<float>(iterations);
    case PeakIsa::sse2: return dp ? sse2_chains_f64(iterations) : sse2_chains_f32(iterations);
    case PeakIsa::avx2_fma: return dp ? avx2_chains_f64(iterations) : avx2_chains_f32(iterations);
    case PeakIsa::avx512_fma:
      return dp ? avx512_chains_f64(iterations) : avx512_chains_f32(iterations);
  }
  return 0;
}

const char* kernel_name(BandwidthKernel k) {
  return k == BandwidthKernel::read ? "read" : k == BandwidthKernel::triad ? "triad" : "update";
}
double bytes_per_element(BandwidthKernel k) { return k == BandwidthKernel::read ? 4 : 12; }
int streams(BandwidthKernel k) {
  return k == BandwidthKernel::read ? 1 : k == BandwidthKernel::triad ? 3 : 2;
}

std::vector<double> sweep_working_sets(double l1_share, double l2_share, double cap) {
  // Powers of 2 from 4 KiB, plus the points 1.5 x 2^k up to twice the L2 share: the L1 and L2
  // bands and the boundary between them, where FEWHA's vector operations live, get two points
  // per octave.
  std::vector<double> ws;
  for (double w = 4096; w <= cap * 1.0001; w *= 2) {
    ws.push_back(w);
    if (1.5 * w <= cap * 1.0001 && 1.5 * w <= 2 * std::max(l1_share, l2_share)) ws.push_back(1.5 * w);
  }
  return ws;
}

const char* bandwidth_isa_name(BandwidthIsa isa) {
  switch (isa) {
    case BandwidthIsa::plain: return "sse2";
    case BandwidthIsa::avx2: return "avx2";
    case BandwidthIsa::avx512: return "avx512";
  }
  return "?";
}

bool bandwidth_isa_available(BandwidthIsa isa) {
  switch (isa) {
    case BandwidthIsa::plain: return true;
    case BandwidthIsa::avx2: return have_avx2();
    case BandwidthIsa::avx512: return isa_available(PeakIsa::avx512_fma);
  }
  return false;
}

BandwidthIsa default_bandwidth_isa() {
  return have_avx2() ? BandwidthIsa::avx2 : BandwidthIsa::plain;
}

std::vector<BandwidthIsa> measured_bandwidth_isas() {
  std::vector<BandwidthIsa> v = {default_bandwidth_isa()};
  if (bandwidth_isa_available(BandwidthIsa::avx512)) v.push_back(BandwidthIsa::avx512);
  return v;
}

std::string bandwidth_isa_for_peak(const std::string& peak_isa) {
  if (peak_isa == "avx512-fma") return bandwidth_isa_name(BandwidthIsa::avx512);
  if (peak_isa == "avx2-fma") return bandwidth_isa_name(BandwidthIsa::avx2);
  // Plain C++ (scalar, sse2): held against the default roofs, the avx2 ones where the CPU has
  // AVX2 -- higher than the plain loops reach, so the conservative choice.
  return bandwidth_isa_name(default_bandwidth_isa());
}

double bandwidth_pass(BandwidthIsa isa, BandwidthKernel k, float* a, const float* b,
                      const float* c, long n) {
  if (n % 64 != 0) throw std::invalid_argument("bandwidth_pass: n must be a multiple of 64");
  if (!bandwidth_isa_available(isa))
    throw std::invalid_argument(std::string("bandwidth_pass: this CPU cannot run ") +
                                bandwidth_isa_name(isa));
  switch (isa) {
    case BandwidthIsa::avx512:
      if (k == BandwidthKernel::read) return read_avx512(b, n);
      if (k == BandwidthKernel::update) return update_avx512(a, b, n);
      return triad_avx512(a, b, c, n);
    case BandwidthIsa::avx2:
      if (k == BandwidthKernel::read) return read_avx2(b, n);
      if (k == BandwidthKernel::update) return update_avx2(a, b, n);
      return triad_avx2(a, b, c, n);
    case BandwidthIsa::plain:
      break;
  }
  if (k == BandwidthKernel::read) return read_plain(b, n);
  if (k == BandwidthKernel::update) return update_plain(a, b, n);
  return triad_plain(a, b, c, n);
}

double bandwidth_pass(BandwidthKernel k, float* a, const float* b, const float* c, long n) {
  return bandwidth_pass(default_bandwidth_isa(), k, a, b, c, n);
}

std::vector<CacheLevel> cache_levels() {
  hwloc_topology_t topo;
  hwloc_topology_init(&topo);
  hwloc_topology_load(topo);
  const struct { hwloc_obj_type_t type; const char* name; } kinds[] = {
      {HWLOC_OBJ_L1CACHE, "L1d"}, {HWLOC_OBJ_L2CACHE, "L2"}, {HWLOC_OBJ_L3CACHE, "L3"}};
  std::vector<CacheLevel> levels;
  for (const auto& k : kinds) {
    const int count = hwloc_get_nbobjs_by_type(topo, k.type);
    if (hwloc_obj_t o = hwloc_get_obj_by_type(topo, k.type, 0))
      levels.push_back({k.name, static_cast<long long>(o->attr->cache.size), std::max(1, count)});
  }
  hwloc_topology_destroy(topo);
  return levels;
}

double per_thread_share(const CacheLevel& c, int threads, int cores) {
  const int cores_per_instance = std::max(1, cores / std::max(1, c.instances));
  const int occupied = std::min(c.instances, (threads + cores_per_instance - 1) / cores_per_instance);
  return static_cast<double>(c.bytes) * occupied / threads;
}

std::vector<LevelBand> level_bands(const std::vector<CacheLevel>& caches, int threads, int cores,
                                   double dram_cap_bytes) {
  std::vector<LevelBand> bands;
  double below = 0;  // share of the level below
  for (std::size_t i = 0; i < caches.size(); ++i) {
    const double share = per_thread_share(caches[i], threads, cores);
    const std::string name = i == 0 ? "L1" : caches[i].name;
    bands.push_back({name, 2 * below, share / 2});
    below = share;
  }
  // (0.9: the sweep's last point is the cap rounded down to whole vectors of every stream)
  bands.push_back({"DRAM", 0.9 * std::min(4 * below, dram_cap_bytes),
                   std::numeric_limits<double>::infinity()});
  return bands;
}

std::string level_of_working_set(const std::vector<CacheLevel>& caches, double bytes, int threads,
                                 int cores) {
  for (std::size_t i = 0; i < caches.size(); ++i)
    if (bytes <= per_thread_share(caches[i], threads, cores)) return i == 0 ? "L1" : caches[i].name;
  return "DRAM";
}

nlohmann::json measure_ceilings(const CeilingOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const int cores = machine_topology().physical_cores;  // the caches' sharing
  const std::vector<int> thread_counts = options.threads.empty()
                                             ? default_threads(machine_topology().allowed_cores)
                                             : options.threads;
  const std::vector<CacheLevel> caches = cache_levels();
  nlohmann::json entry;
  entry["conventions"] = {
      {"flop", "a fused multiply-add counts 2 FLOPs, as do a multiply and an add"},
      {"GB", "1e9 bytes"},
      {"read", "s += x[i]: 4 bytes per float32 element"},
      {"triad", "a[i] = b[i] + q c[i]: 12 bytes per element (3 streams x 4 B); the "
                "write-allocate read of a[i] is not counted (16 B move beyond the caches)"},
      {"update", "y[i] = y[i] + q x[i] in place (axpy's pattern): 12 bytes per element (two "
                 "loads, one store) on a working set of 8 B per element; no write-allocate"},
      {"working_set", "per thread, each thread sweeps its own buffers; threads pinned to the "
                      "first T cores this process may use (hwloc)"},
      {"level_roof", "per bandwidth kernel, the highest bandwidth at working sets inside the "
                     "level's band (level_bands in roofline/ceilings.hpp); a kernel is held "
                     "against the highest of them (roofline/roof_selection.hpp)"},
      {"bandwidth_isa", std::string("the sweep runs each bandwidth kernel, unrolled four "
                        "vectors deep, per ISA: ") + (have_avx2() ? "avx2 (256-bit loads and stores)"
                        : "plain loops (sse2)") + (bandwidth_isa_available(BandwidthIsa::avx512)
                        ? " and avx512 (512-bit)" : "") + "; bandwidth_GBps holds the " +
                        bandwidth_isa_name(default_bandwidth_isa()) + " roofs, "
                        "bandwidth_GBps_by_isa each ISA's; a variant is held against the roofs "
                        "of the ISA it was compiled for"},
      {"statistic", "median over repetitions (the roofs), wall clock (omp_get_wtime) around a "
                    "barrier; the best repetition is kept as *_best"}};
  nlohmann::json jc = nlohmann::json::array();
  for (const auto& c : caches)
    jc.push_back({{"name", c.name}, {"bytes", c.bytes}, {"instances", c.instances}});
  entry["caches"] = jc;

  // Peak FLOP/s.
  for (int threads : thread_counts) {
    set_threads(threads);
    for (PeakIsa isa : all_isas()) {
      if (!isa_available(isa)) continue;
      for (bool dp : {false, true}) {
        std::vector<double> sink(threads);
        auto [seconds, samples] = timed_parallel(
            threads, options.repetitions, options.seconds_per_sample, [](int) {},
            [&](int t, long repeats) { sink[t] += peak_kernel(isa, dp, 20000 * repeats); });
        const double gflops = threads * peak_kernel_flops(isa, dp, 20000) / seconds / 1e9;
        for (double& s : samples) s = threads * peak_kernel_flops(isa, dp, 20000) / s / 1e9;
        entry["peak"].push_back({{"isa", isa_name(isa)},
                                 {"precision", dp ? "float64" : "float32"},
                                 {"threads", threads},
                                 {"GFLOPs", gflops},
                                 {"GFLOPs_best", quantile(samples, 1.0)},
                                 {"samples_GFLOPs", samples},
                                 {"checksum", sink[0]}});
        std::fprintf(stderr, "[roofline] peak %-10s %s %d thread(s): %8.2f GFLOP/s\n",
                     isa_name(isa), dp ? "float64" : "float32", threads, gflops);
      }
    }
  }

  // Working-set sweep.
  for (int threads : thread_counts) {
    set_threads(threads);
    const double l1 = caches.empty() ? 0 : per_thread_share(caches[0], threads, cores);
    const double l2 = caches.size() < 2 ? 0 : per_thread_share(caches[1], threads, cores);
    for (BandwidthIsa isa : measured_bandwidth_isas())
    for (BandwidthKernel k : {BandwidthKernel::read, BandwidthKernel::triad, BandwidthKernel::update}) {
      for (double ws : sweep_working_sets(l1, l2, options.dram_cap_bytes)) {
        const long n = std::max(64L, static_cast<long>(ws / (4.0 * streams(k))) / 64 * 64);
        std::vector<float*> buf(3 * threads, nullptr);
        std::vector<double> sink(threads);
        auto setup = [&](int t) {
          for (int s = 0; s < 3; ++s) {
            float* p = static_cast<float*>(std::aligned_alloc(64, n * sizeof(float)));
            if (!p) throw std::bad_alloc();
            for (long i = 0; i < n; ++i) p[i] = 1.f + 1e-3f * (i % 7);
            buf[3 * t + s] = p;
          }
        };
        auto work = [&](int t, long repeats) {
          for (long r = 0; r < repeats; ++r)
            sink[t] += bandwidth_pass(isa, k, buf[3 * t], buf[3 * t + 1], buf[3 * t + 2], n);
        };
        const int reps = ws > 64e6 ? 3 : options.repetitions;
        auto [seconds, samples] =
            timed_parallel(threads, reps, options.seconds_per_sample, setup, work);
        for (float* p : buf) std::free(p);
        const double bytes = threads * bytes_per_element(k) * n;
        for (double& s : samples) s = bytes / s / 1e9;
        entry["sweep"].push_back({{"kernel", kernel_name(k)},
                                  {"isa", bandwidth_isa_name(isa)},
                                  {"threads", threads},
                                  {"working_set_bytes_per_thread", 4.0 * streams(k) * n},
                                  {"GBps", bytes / seconds / 1e9},
                                  {"GBps_best", quantile(samples, 1.0)},
                                  {"samples_GBps", samples}});
      }
      std::fprintf(stderr, "[roofline] sweep %-5s %-6s %d thread(s) done\n", kernel_name(k),
                   bandwidth_isa_name(isa), threads);
    }
  }

  // Roofs per thread count, from the medians ("roofs") and from the best repetitions
  // ("roofs_best", the STREAM / ERT convention; on a loaded machine the two differ).
  for (const auto& [set, bw_key, peak_key] :
       {std::tuple<const char*, const char*, const char*>{"roofs", "GBps", "GFLOPs"},
        {"roofs_best", "GBps_best", "GFLOPs_best"}}) {
    for (int threads : thread_counts) {
      nlohmann::json roofs;
      for (const auto& band : level_bands(caches, threads, cores, options.dram_cap_bytes)) {
        roofs["bands"].push_back(
            {{"level", band.level},
             {"min_bytes_per_thread", band.min_bytes},
             {"max_bytes_per_thread", std::isinf(band.max_bytes) ? -1.0 : band.max_bytes}});
        for (BandwidthIsa isa : measured_bandwidth_isas())
          for (const char* kn : {"read", "triad", "update"}) {
            double best = 0, at = 0;
            for (const auto& p : entry["sweep"]) {
              const double ws = p["working_set_bytes_per_thread"];
              if (p["threads"] == threads && p["kernel"] == kn && p["isa"] == bandwidth_isa_name(isa) &&
                  ws > band.min_bytes && ws <= band.max_bytes && p[bw_key].get<double>() > best) {
                best = p[bw_key];
                at = ws;
              }
            }
            if (best <= 0) continue;
            roofs["bandwidth_GBps_by_isa"][bandwidth_isa_name(isa)][band.level][kn] = best;
            if (isa == default_bandwidth_isa()) {
              roofs["bandwidth_GBps"][band.level][kn] = best;
              roofs["bandwidth_at_bytes_per_thread"][band.level][kn] = at;
            }
          }
      }
      for (const auto& p : entry["peak"])
        if (p["threads"] == threads)
          roofs[p["precision"] == "float64" ? "peak_GFLOPs_float64" : "peak_GFLOPs"]
               [p["isa"].get<std::string>()] = p[peak_key];
      if (4.0 * per_thread_share(caches.back(), threads, cores) > options.dram_cap_bytes)
        roofs["dram_note"] = "the sweep stops at " +
                             std::to_string(options.dram_cap_bytes / 1e9) +
                             " GB per thread, below 4 x the L3 share that hwloc reports; the "
                             "DRAM roof is measured at the cap";
      entry[set][std::to_string(threads)] = roofs;
    }
  }
  entry["machine"] = machine_json();  // with the load average at the start and at the end
  entry["seconds_total"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return {{short_hostname(), entry}};
}

namespace {
// host_entry.roofs[threads] or std::out_of_range naming what is missing.
const nlohmann::json& roofs_at(const nlohmann::json& host_entry, int threads,
                               const std::string& set) {
  const std::string key = std::to_string(threads);
  if (!host_entry.contains(set) || !host_entry[set].contains(key))
    throw std::out_of_range("the ceilings have no " + set + " for " + key + " thread(s)");
  return host_entry[set][key];
}
}  // namespace

double roof_bandwidth_GBps(const nlohmann::json& host_entry, const std::string& level,
                           const std::string& kernel, int threads, const std::string& set) {
  const nlohmann::json& r = roofs_at(host_entry, threads, set);
  if (!r.contains("bandwidth_GBps") || !r["bandwidth_GBps"].contains(level) ||
      !r["bandwidth_GBps"][level].contains(kernel))
    throw std::out_of_range("the ceilings have no " + kernel + " bandwidth for " + level +
                            " at " + std::to_string(threads) + " thread(s)");
  return r["bandwidth_GBps"][level][kernel];
}

double roof_peak_GFLOPs(const nlohmann::json& host_entry, const std::string& isa, int threads,
                        const std::string& set) {
  const nlohmann::json& r = roofs_at(host_entry, threads, set);
  if (!r.contains("peak_GFLOPs") || !r["peak_GFLOPs"].contains(isa))
    throw std::out_of_range("the ceilings have no " + isa + " peak at " +
                            std::to_string(threads) + " thread(s)");
  return r["peak_GFLOPs"][isa];
}

}  // namespace fewha::roofline
