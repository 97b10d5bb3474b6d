// The ceilings code of roofline/ceilings.hpp: FLOP counts of the peak kernels, the arithmetic of
// the bandwidth kernels, the cache bands, and the structure of the JSON document.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <vector>

#include "core/threads.hpp"
#include "roofline/ceilings.hpp"
#include "roofline/machine_info.hpp"

namespace fewha::roofline {
namespace {

TEST(RooflineCeilings, PeakKernelFlopCounts) {
  // iterations x chains x lanes x 2 (FMA or multiply + add)
  EXPECT_DOUBLE_EQ(peak_kernel_flops(PeakIsa::scalar, false, 1000), 1000.0 * 12 * 1 * 2);
  EXPECT_DOUBLE_EQ(peak_kernel_flops(PeakIsa::sse2, false, 1000), 1000.0 * 12 * 4 * 2);
  EXPECT_DOUBLE_EQ(peak_kernel_flops(PeakIsa::sse2, true, 1000), 1000.0 * 12 * 2 * 2);
  EXPECT_DOUBLE_EQ(peak_kernel_flops(PeakIsa::avx2_fma, false, 1000), 1000.0 * 12 * 8 * 2);
  EXPECT_DOUBLE_EQ(peak_kernel_flops(PeakIsa::avx512_fma, false, 1000), 1000.0 * 24 * 16 * 2);
  EXPECT_DOUBLE_EQ(peak_kernel_flops(PeakIsa::avx512_fma, true, 1000), 1000.0 * 24 * 8 * 2);
}

TEST(RooflineCeilings, PeakKernelsComputeTheirChains) {
  // Every chain starts near 1 and follows x -> 0.999999 x + 1e-6, whose fixed point is 1: after
  // any number of steps each lane stays in [1, 1.024], so the checksum is chains x lanes x ~1.
  for (PeakIsa isa : {PeakIsa::scalar, PeakIsa::sse2, PeakIsa::avx2_fma, PeakIsa::avx512_fma}) {
    if (!isa_available(isa)) continue;
    for (bool dp : {false, true}) {
      const double sum = peak_kernel(isa, dp, 5000);
      const double lanes = isa_chains(isa) * isa_lanes(isa, dp);
      EXPECT_GE(sum, lanes * 0.999) << isa_name(isa) << (dp ? " float64" : " float32");
      EXPECT_LE(sum, lanes * 1.025) << isa_name(isa) << (dp ? " float64" : " float32");
    }
  }
}

TEST(RooflineCeilings, BandwidthKernelsComputeReadAndTriad) {
  const long n = 640;
  std::vector<float> a(n, 0.f), b(n), c(n);
  for (long i = 0; i < n; ++i) b[i] = float(i % 10), c[i] = 2.f * float(i % 3);
  // The AVX2 path uses aligned loads; std::vector<float> is only 16-byte aligned, so copy into
  // 64-byte aligned buffers.
  float* pa = static_cast<float*>(std::aligned_alloc(64, n * sizeof(float)));
  float* pb = static_cast<float*>(std::aligned_alloc(64, n * sizeof(float)));
  float* pc = static_cast<float*>(std::aligned_alloc(64, n * sizeof(float)));
  std::copy(b.begin(), b.end(), pb);
  std::copy(c.begin(), c.end(), pc);
  double want = 0;
  for (float v : b) want += v;
  EXPECT_DOUBLE_EQ(bandwidth_pass(BandwidthKernel::read, pa, pb, pc, n), want);
  bandwidth_pass(BandwidthKernel::triad, pa, pb, pc, n);
  for (long i = 0; i < n; ++i) ASSERT_FLOAT_EQ(pa[i], b[i] + 0.5f * c[i]) << "element " << i;
  EXPECT_DOUBLE_EQ(bytes_per_element(BandwidthKernel::triad), 12.0);
  EXPECT_DOUBLE_EQ(bytes_per_element(BandwidthKernel::read), 4.0);
  EXPECT_THROW(bandwidth_pass(BandwidthKernel::read, pa, pb, pc, 100), std::invalid_argument);
  std::free(pa), std::free(pb), std::free(pc);
}

TEST(RooflineCeilings, EveryBandwidthIsaComputesTheSameKernels) {
  // Each ISA's read, triad and update, on 64-byte aligned buffers of a few unrolled blocks.
  const long n = 320;
  auto buffer = [n] { return static_cast<float*>(std::aligned_alloc(64, n * sizeof(float))); };
  float *a = buffer(), *b = buffer(), *c = buffer();
  for (long i = 0; i < n; ++i) b[i] = float(i % 10), c[i] = 2.f * float(i % 3);
  double want = 0;
  for (long i = 0; i < n; ++i) want += b[i];
  for (BandwidthIsa isa : {BandwidthIsa::plain, BandwidthIsa::avx2, BandwidthIsa::avx512}) {
    SCOPED_TRACE(bandwidth_isa_name(isa));
    if (!bandwidth_isa_available(isa)) {
      EXPECT_THROW(bandwidth_pass(isa, BandwidthKernel::read, a, b, c, n), std::invalid_argument);
      continue;
    }
    EXPECT_DOUBLE_EQ(bandwidth_pass(isa, BandwidthKernel::read, a, b, c, n), want);
    std::fill(a, a + n, 0.f);
    bandwidth_pass(isa, BandwidthKernel::triad, a, b, c, n);
    for (long i = 0; i < n; ++i) ASSERT_FLOAT_EQ(a[i], b[i] + 0.5f * c[i]) << "element " << i;
    for (long i = 0; i < n; ++i) a[i] = float(i);
    bandwidth_pass(isa, BandwidthKernel::update, a, c, nullptr, n);
    for (long i = 0; i < n; ++i) ASSERT_FLOAT_EQ(a[i], float(i) + 1e-7f * c[i]) << "element " << i;
  }
  EXPECT_STREQ(bandwidth_isa_name(BandwidthIsa::avx512), "avx512");
  EXPECT_EQ(bandwidth_isa_for_peak("avx512-fma"), "avx512");
  EXPECT_EQ(bandwidth_isa_for_peak("avx2-fma"), "avx2");
  EXPECT_EQ(bandwidth_isa_for_peak("sse2"), bandwidth_isa_name(default_bandwidth_isa()));
  EXPECT_EQ(measured_bandwidth_isas().front(), default_bandwidth_isa());
  std::free(a), std::free(b), std::free(c);
}

TEST(RooflineCeilings, SweepHasTwoPointsPerOctaveOverL1AndL2) {
  // 48 KiB L1, 1 MiB L2, 8 MiB cap: powers of 2 from 4 KiB, and 1.5 x 2^k up to 2 MiB.
  const std::vector<double> ws = sweep_working_sets(48 << 10, 1 << 20, 8 << 20);
  auto has = [&](double w) { return std::find(ws.begin(), ws.end(), w) != ws.end(); };
  for (double w = 4096; w <= (8 << 20); w *= 2) EXPECT_TRUE(has(w)) << w;
  EXPECT_TRUE(has(24576));   // L1 band end
  EXPECT_TRUE(has(49152));   // the L1/L2 boundary
  EXPECT_TRUE(has(98304));
  EXPECT_TRUE(has(1572864));
  EXPECT_FALSE(has(3145728));  // beyond twice the L2: powers of 2 only
  EXPECT_EQ(ws.size(), 12u + 9u);
}

TEST(RooflineCeilings, UpdateKernelIsInPlace) {
  const long n = 128;
  float* y = static_cast<float*>(std::aligned_alloc(64, n * sizeof(float)));
  float* x = static_cast<float*>(std::aligned_alloc(64, n * sizeof(float)));
  for (long i = 0; i < n; ++i) y[i] = float(i), x[i] = 1e6f;
  bandwidth_pass(BandwidthKernel::update, y, x, nullptr, n);
  for (long i = 0; i < n; ++i) ASSERT_NEAR(y[i], float(i) + 0.1f, 1e-4f) << i;
  EXPECT_EQ(streams(BandwidthKernel::update), 2);
  EXPECT_DOUBLE_EQ(bytes_per_element(BandwidthKernel::update), 12.0);
  EXPECT_STREQ(kernel_name(BandwidthKernel::update), "update");
  std::free(y), std::free(x);
}

TEST(RooflineCeilings, CacheSharesAndBands) {
  // A 16-core, 2-socket Haswell node: 32 KiB L1d and 256 KiB L2 per core, 20 MiB L3 per socket.
  const std::vector<CacheLevel> haswell = {
      {"L1d", 32 << 10, 16}, {"L2", 256 << 10, 16}, {"L3", 20 << 20, 2}};
  EXPECT_DOUBLE_EQ(per_thread_share(haswell[2], 1, 16), 20 << 20);       // one socket, alone
  EXPECT_DOUBLE_EQ(per_thread_share(haswell[2], 8, 16), (20 << 20) / 8.0);  // one socket shared
  EXPECT_DOUBLE_EQ(per_thread_share(haswell[2], 16, 16), (40 << 20) / 16.0);  // both sockets
  EXPECT_DOUBLE_EQ(per_thread_share(haswell[0], 16, 16), 32 << 10);
  const auto bands = level_bands(haswell, 1, 16, 1 << 30);
  ASSERT_EQ(bands.size(), 4u);
  EXPECT_EQ(bands[0].level, "L1");
  EXPECT_DOUBLE_EQ(bands[0].max_bytes, 16 << 10);
  EXPECT_DOUBLE_EQ(bands[1].min_bytes, 64 << 10);
  EXPECT_DOUBLE_EQ(bands[2].max_bytes, 10 << 20);
  EXPECT_EQ(bands[3].level, "DRAM");
  EXPECT_DOUBLE_EQ(bands[3].min_bytes, 0.9 * (80 << 20));
  EXPECT_EQ(level_of_working_set(haswell, 20e3, 1, 16), "L1");
  EXPECT_EQ(level_of_working_set(haswell, 200e3, 1, 16), "L2");
  EXPECT_EQ(level_of_working_set(haswell, 5e6, 1, 16), "L3");
  EXPECT_EQ(level_of_working_set(haswell, 5e6, 8, 16), "DRAM");  // 2.5 MiB share per thread
  EXPECT_EQ(level_of_working_set(haswell, 2e6, 8, 16), "L3");
}

TEST(RooflineCeilings, JsonDocumentKeyedByHost) {
  CeilingOptions o;
  o.threads = {1};
  o.repetitions = 1;
  o.seconds_per_sample = 0.001;
  o.dram_cap_bytes = 1 << 20;
  const nlohmann::json doc = measure_ceilings(o);
  ASSERT_EQ(doc.size(), 1u);
  ASSERT_TRUE(doc.contains(short_hostname()));
  const nlohmann::json& e = doc.at(short_hostname());
  for (const char* key : {"machine", "conventions", "caches", "peak", "sweep", "roofs"})
    EXPECT_TRUE(e.contains(key)) << key;
  EXPECT_TRUE(e.at("machine").contains("commit"));
  EXPECT_TRUE(e.at("conventions").at("triad").get<std::string>().find("write-allocate") !=
              std::string::npos);
  // Read, triad and update at the working sets of sweep_working_sets (4 KiB .. 1 MiB), once per
  // measured ISA, and each ISA's roofs.
  const auto caches = cache_levels();
  const int cores = fewha::machine_topology().physical_cores;
  const double share1 = caches.empty() ? 0 : per_thread_share(caches[0], 1, cores);
  const double share2 = caches.size() < 2 ? 0 : per_thread_share(caches[1], 1, cores);
  const auto isas = measured_bandwidth_isas();
  EXPECT_EQ(e.at("sweep").size(),
            isas.size() * 3u * sweep_working_sets(share1, share2, 1 << 20).size());
  for (BandwidthIsa isa : isas) {
    EXPECT_TRUE(e.at("roofs").at("1").at("bandwidth_GBps_by_isa").contains(bandwidth_isa_name(isa)))
        << bandwidth_isa_name(isa);
    int n = 0;
    for (const auto& p : e.at("sweep")) n += p.at("isa") == bandwidth_isa_name(isa);
    EXPECT_EQ(n, 3 * static_cast<int>(sweep_working_sets(share1, share2, 1 << 20).size()));
  }
  EXPECT_EQ(e.at("roofs").at("1").at("bandwidth_GBps"),
            e.at("roofs").at("1").at("bandwidth_GBps_by_isa").at(
                bandwidth_isa_name(default_bandwidth_isa())));
  for (const char* k : {"read", "triad", "update"}) {
    int n = 0;
    for (const auto& p : e.at("sweep")) n += p.at("kernel") == k;
    EXPECT_GE(n, 9) << k;
  }
  for (const auto& p : e.at("sweep")) EXPECT_GT(p.at("GBps").get<double>(), 0.0);
  const double l1 = roof_bandwidth_GBps(e, "L1", "triad", 1);
  EXPECT_GT(l1, 0.0);
  EXPECT_GT(roof_peak_GFLOPs(e, "scalar", 1), 0.0);
  EXPECT_THROW(roof_peak_GFLOPs(e, "scalar", 3), std::out_of_range);
}

}  // namespace
}  // namespace fewha::roofline
