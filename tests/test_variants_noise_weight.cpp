// Every available variant's noise weighting C_g^-1 (kernels/noise_weight.hpp, docs/mathematics.md,
// Noise C_eta) against the float64 reference, on the MAORY wavefront sensors of
// build_system(Config{}):
// the LGSs as built (elongated 2 x 2 weights, tip-tilt removed), the LGSs without tip-tilt
// removal, the NGSs (identity weights), LGS weights cut to odd subaperture counts (vector tails),
// and LGS weights tiled to 9001 subapertures, above the 16384 slopes from which the openmp variant
// starts threads (MAORY's own WFSs are below it).
//
// Bounds: |got - want|_2 / |want|_2 <= 1e-5 (the float result rounds a double computation once per
// pass, ~1e-7 expected); every output element written (outputs start as NaN); in == out gives
// bitwise the result of separate buffers; bitwise reproducible run to run and for 1, 2 and 3
// threads (the openmp means use a partition fixed by the subaperture count alone).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/system.hpp"
#include "kernels/kernel_table.hpp"
#include "kernels/noise_weight.hpp"
#include "tests/variant_test_support.hpp"

namespace {

using fewha::KernelTable;
using fewha::kernels::NoiseWeightPlan;
namespace testing_support = fewha::testing;

constexpr double kBound = 1e-5;

class ReportUnavailable : public ::testing::Environment {
 public:
  void SetUp() override { testing_support::report_unavailable_variants(); }
};
const auto* const kReportEnvironment =
    ::testing::AddGlobalTestEnvironment(new ReportUnavailable);

const fewha::System& maory() {
  static const fewha::System sys = fewha::build_system(fewha::Config{});
  return sys;
}

struct NamedPlan {
  std::string name;
  NoiseWeightPlan plan;
};

// The plans every variant is checked on.
const std::vector<NamedPlan>& test_plans() {
  static const std::vector<NamedPlan> plans = [] {
    std::vector<NamedPlan> p;
    const NoiseWeightPlan* lgs = nullptr;
    for (const fewha::WavefrontSensor& g : maory().wfs) {
      p.push_back({g.label, g.noise});
      if (g.is_lgs()) {
        NoiseWeightPlan no_tt = g.noise;
        no_tt.remove_tip_tilt = false;
        p.push_back({g.label + " without tip-tilt removal", no_tt});
        if (!lgs) lgs = &g.noise;
      }
    }
    if (lgs)
      for (int n : {1, 3, 5, 37, 2047, 2051}) {
        if (n > lgs->n_active) continue;
        for (bool tt : {true, false}) {
          NoiseWeightPlan cut = *lgs;
          cut.n_active = n;
          cut.wxx.resize(n);
          cut.wxy.resize(n);
          cut.wyy.resize(n);
          cut.remove_tip_tilt = tt;
          p.push_back({"LGS weights cut to " + std::to_string(n) + (tt ? " with" : " without") +
                           " tip-tilt removal",
                       cut});
        }
      }
    if (lgs) {
      const int n = 9001;
      NoiseWeightPlan tiled = *lgs;
      tiled.n_active = n;
      tiled.wxx.resize(n);
      tiled.wxy.resize(n);
      tiled.wyy.resize(n);
      for (int i = lgs->n_active; i < n; ++i) {
        tiled.wxx[i] = lgs->wxx[i % lgs->n_active];
        tiled.wxy[i] = lgs->wxy[i % lgs->n_active];
        tiled.wyy[i] = lgs->wyy[i % lgs->n_active];
      }
      NoiseWeightPlan identity = tiled;
      identity.wxx.clear();
      identity.wxy.clear();
      identity.wyy.clear();
      identity.remove_tip_tilt = false;
      p.push_back({"LGS weights tiled to 9001", tiled});
      tiled.remove_tip_tilt = !tiled.remove_tip_tilt;
      p.push_back({"LGS weights tiled to 9001, tip-tilt flag flipped", tiled});
      p.push_back({"identity weights on 9001", identity});
    }
    return p;
  }();
  return plans;
}

std::vector<float> weighted(const KernelTable<float>& k, const NoiseWeightPlan& plan,
                            const std::vector<float>& in) {
  std::vector<float> out = testing_support::poisoned(in.size());
  k.noise_weight(plan, in.data(), out.data());
  return out;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * 4) == 0);
}

class VariantNoiseWeight : public ::testing::TestWithParam<std::string> {
 protected:
  const KernelTable<float>& k = fewha::select_variant(GetParam());
};

TEST(VariantNoiseWeightSetup, MaoryHasLgsAndNgsPlans) {
  int lgs = 0, ngs = 0;
  for (const fewha::WavefrontSensor& g : maory().wfs) {
    (g.is_lgs() ? lgs : ngs) += 1;
    EXPECT_EQ(2 * g.noise.n_active, g.n_slopes) << g.label;
    EXPECT_EQ(g.noise.wxx.empty(), !g.is_lgs()) << g.label << ": weights only for an LGS";
    EXPECT_EQ(g.noise.remove_tip_tilt, g.is_lgs()) << g.label;
  }
  EXPECT_EQ(lgs, 6) << "MAORY has 6 LGSs";
  EXPECT_EQ(ngs, 3) << "MAORY has 3 NGSs";
}

TEST_P(VariantNoiseWeight, MatchesDoubleReferenceAndWritesEveryElement) {
  double worst = 0;
  unsigned seed = 1;
  for (const NamedPlan& np : test_plans()) {
    const std::size_t size = 2 * static_cast<std::size_t>(np.plan.n_active);
    const std::vector<float> in = testing_support::random_values<float>(size, seed++);
    const std::vector<double> in_d(in.begin(), in.end());
    std::vector<double> want(size);
    fewha::kernels::noise_weight<double>(np.plan, in_d.data(), want.data());
    const std::vector<float> got = weighted(k, np.plan, in);
    const double err = testing_support::relative_error(got, want);
    worst = std::max(worst, err);
    EXPECT_LE(err, kBound) << np.name << " (" << np.plan.n_active
                           << " subapertures): relative error (inf: an output not written)";
  }
  std::printf("[ %-7s ] noise_weight: worst relative error %.3g over %zu plans (bound %.0e)\n",
              GetParam().c_str(), worst, test_plans().size(), kBound);
}

TEST_P(VariantNoiseWeight, InPlaceEqualsSeparateBuffers) {
  unsigned seed = 100;
  for (const NamedPlan& np : test_plans()) {
    const std::size_t size = 2 * static_cast<std::size_t>(np.plan.n_active);
    const std::vector<float> in = testing_support::random_values<float>(size, seed++);
    const std::vector<float> separate = weighted(k, np.plan, in);
    std::vector<float> in_place = in;
    k.noise_weight(np.plan, in_place.data(), in_place.data());
    EXPECT_TRUE(bitwise_equal(in_place, separate)) << np.name << ": in == out differs";
  }
}

TEST_P(VariantNoiseWeight, BitwiseReproducibleAcrossRunsAndThreadCounts) {
  const int threads_before = fewha::thread_count();
  unsigned seed = 200;
  for (const NamedPlan& np : test_plans()) {
    const std::size_t size = 2 * static_cast<std::size_t>(np.plan.n_active);
    const std::vector<float> in = testing_support::random_values<float>(size, seed++);
    fewha::set_threads(1);
    const std::vector<float> first = weighted(k, np.plan, in);
    for (int t : testing_support::determinism_thread_counts()) {
      fewha::set_threads(t);
      for (int rep = 0; rep < 2; ++rep)
        EXPECT_TRUE(bitwise_equal(weighted(k, np.plan, in), first))
            << np.name << ": " << t << " threads, run " << rep + 1 << " differs from 1 thread";
    }
  }
  fewha::set_threads(threads_before);
}

INSTANTIATE_TEST_SUITE_P(AllAvailable, VariantNoiseWeight,
                         ::testing::ValuesIn(testing_support::available_variants()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           return testing_support::test_name_of(info.param);
                         });

// The openmp and avx2 tables carry their own noise weighting, and hybrid carries avx2's.
TEST(VariantNoiseWeightRegistry, OpenmpAndAvx2InstallTheirOwnFunction) {
  const KernelTable<float>& ref = fewha::reference_kernels<float>();
  int checked = 0;
  const fewha::KernelTable<float>* avx2 = nullptr;
  for (const fewha::VariantInfo& v : fewha::variants()) {
    if (!v.available) continue;
    if (v.name == "openmp" || v.name == "avx2") {
      EXPECT_NE(v.kernels->noise_weight, ref.noise_weight) << v.name << ": still the reference";
      ++checked;
    }
    if (v.name == "avx2") avx2 = v.kernels;
    if (v.name == "hybrid" && avx2) {
      EXPECT_EQ(v.kernels->noise_weight, avx2->noise_weight) << "hybrid does not use avx2's";
    }
  }
  EXPECT_GT(checked, 0) << "neither openmp nor avx2 is available";
}

}  // namespace
