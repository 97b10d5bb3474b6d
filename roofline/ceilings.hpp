// Machine ceilings for the roofline (in the spirit of the Empirical Roofline Toolkit and
// likwid-bench): peak FLOP/s from independent multiply-add chains per ISA, and the bandwidth of
// each memory level from a working-set sweep with read-only and triad kernels, per thread count.
//
// Counting conventions (also written into the JSON):
// - A fused multiply-add counts 2 FLOPs, as do a multiply and an add.
// - read kernel  s += x[i]            : 4 bytes per element (one float32 load).
// - triad kernel a[i] = b[i] + q c[i] : 12 bytes per element (two loads, one store); the
//   write-allocate read of a[i] that a cache line fill costs on a store miss is NOT counted, so
//   beyond the caches the memory system moves 16 bytes per element for 12 counted.
// - update kernel y[i] += q x[i]     : 12 bytes per element (two loads, one store) on a working
//   set of 8 bytes per element: the pattern of axpy and xpay, which a triad understates in the
//   caches (the triad's store misses and fills a line; the update's store hits the line it read).
// - The working set is per thread (each thread sweeps its own buffers); a level's roof is the
//   highest median bandwidth at working sets that fit the level's per-thread share but not the
//   share of the level below (see level_bands).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace fewha::roofline {

// ---- Peak FLOP/s --------------------------------------------------------------------------
enum class PeakIsa { scalar, sse2, avx2_fma, avx512_fma };
const char* isa_name(PeakIsa isa);       // "scalar", "sse2", "avx2-fma", "avx512-fma"
bool isa_available(PeakIsa isa);         // __builtin_cpu_supports at run time
int isa_lanes(PeakIsa isa, bool double_precision);  // elements per register
int isa_chains(PeakIsa isa);             // independent accumulator registers

// FLOPs that one call of peak_kernel(isa, dp, iterations) performs:
//   iterations x chains x lanes x 2.
double peak_kernel_flops(PeakIsa isa, bool double_precision, long iterations);
// Runs the chains (acc = acc * m + a) `iterations` times; returns a checksum (keeps the work).
double peak_kernel(PeakIsa isa, bool double_precision, long iterations);

// ---- Bandwidth ------------------------------------------------------------------------------
enum class BandwidthKernel { read, triad, update };
const char* kernel_name(BandwidthKernel k);  // "read", "triad", "update"
double bytes_per_element(BandwidthKernel k);  // 4, 12, 12 (convention above)
int streams(BandwidthKernel k);               // arrays of the working set: 1, 3, 2
// The per-thread working sets of the sweep: powers of 2 from 4 KiB to `cap`, and 1.5 x 2^k up
// to twice the larger of the L1 and L2 shares (two points per octave over L1, the L1/L2 boundary
// and L2).
std::vector<double> sweep_working_sets(double l1_share, double l2_share, double cap);
// The loads and stores a bandwidth kernel issues: plain loops (what the compiler makes of them,
// SSE2 in the default build), AVX2 (256-bit) or AVX-512 (512-bit). Where the core's data path
// is as wide as AVX-512, 512-bit accesses move twice the bytes per cycle in L1 and L2, so each
// variant is held against the roofs of its own ISA, as it is against its own FLOP peak.
enum class BandwidthIsa { plain, avx2, avx512 };
const char* bandwidth_isa_name(BandwidthIsa isa);  // "sse2", "avx2", "avx512"
bool bandwidth_isa_available(BandwidthIsa isa);
BandwidthIsa default_bandwidth_isa();               // avx2 where the CPU has it, else plain
std::vector<BandwidthIsa> measured_bandwidth_isas();  // the default, and avx512 if available
// The bandwidth ISA of a variant compiled for the peak ISA `peak_isa` ("avx2-fma" -> "avx2",
// "avx512-fma" -> "avx512"; plain C++ -> the default ISA's name, the higher roof).
std::string bandwidth_isa_for_peak(const std::string& peak_isa);
// One pass over n float32 elements of the buffers (triad: a = b + q c, update: a += q b), four
// vectors per loop iteration; returns a checksum. Throws std::invalid_argument when n is not a
// multiple of 64 or the CPU lacks `isa`. The overload without an ISA uses the default one.
double bandwidth_pass(BandwidthIsa isa, BandwidthKernel k, float* a, const float* b,
                      const float* c, long n);
double bandwidth_pass(BandwidthKernel k, float* a, const float* b, const float* c, long n);

// ---- Memory levels ----------------------------------------------------------------------------
struct CacheLevel {
  std::string name;       // "L1d", "L2", "L3"
  long long bytes = 0;    // one instance
  int instances = 1;      // on the machine
};
// The caches from hwloc (machine_topology plus instance counts).
std::vector<CacheLevel> cache_levels();

struct LevelBand {
  std::string level;     // "L1", "L2", "L3", "DRAM"
  double min_bytes = 0;  // per-thread working set: exclusive lower bound
  double max_bytes = 0;  // inclusive upper bound (DRAM: +inf)
};
// The per-thread share of a cache at `threads` threads pinned compactly (thread t on core t):
// bytes x (instances the threads occupy) / threads, with cores / instances cores per instance.
double per_thread_share(const CacheLevel& c, int threads, int cores);
// Working-set bands: L1 (0, share_L1 / 2], L2 (2 share_L1, share_L2 / 2],
// L3 (2 share_L2, share_L3 / 2], DRAM (0.9 min(4 share_L3, dram_cap), inf). A working set between
// two bands belongs to neither (mixed residency).
std::vector<LevelBand> level_bands(const std::vector<CacheLevel>& caches, int threads, int cores,
                                   double dram_cap_bytes);
// The level whose capacity holds a per-thread working set of `bytes` (the roof a kernel of that
// footprint is held against): the first level with bytes <= its per-thread share, else DRAM.
std::string level_of_working_set(const std::vector<CacheLevel>& caches, double bytes, int threads,
                                 int cores);

// ---- The measurement --------------------------------------------------------------------------
struct CeilingOptions {
  std::vector<int> threads;          // default: 1, 2, 4, ... up to and including the allowed cores
  int repetitions = 21;               // median over these
  double seconds_per_sample = 0.002;  // target duration of one timed sample (short samples
                                      // dodge the time slices of other processes)
  double dram_cap_bytes = 512 << 20;  // largest per-thread working set of the sweep
};

// Runs everything and returns the JSON document {host: {...}} (machine, conventions, peaks,
// sweep, roofs and roofs_best per thread count). Progress lines go to stderr.
nlohmann::json measure_ceilings(const CeilingOptions& options);

// Reads roofs back: the roof of `level` ("L1".."DRAM") for `kernel` at `threads` from a ceilings
// document (the host's entry), and the peak GFLOP/s of `isa` (float32) at `threads`; `set` is
// "roofs" (from the medians) or "roofs_best" (from the best repetitions). Throws
// std::out_of_range if the document lacks them.
double roof_bandwidth_GBps(const nlohmann::json& host_entry, const std::string& level,
                           const std::string& kernel, int threads,
                           const std::string& set = "roofs");
double roof_peak_GFLOPs(const nlohmann::json& host_entry, const std::string& isa, int threads,
                        const std::string& set = "roofs");

}  // namespace fewha::roofline
