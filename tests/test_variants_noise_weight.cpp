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
// threads (the openmp means use a partition fixed by the subaperture count alone). On inputs for
// which every sum is exact (below), bitwise the reference for every subaperture count 1..40 and
// beyond, so that a lane or tail of a vector pass summed twice, dropped or filled with garbage
// shows as a wrong bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <random>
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

class VariantNoiseWeight : public fewha::testing::VariantTest {};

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
}

// Integer slopes, each block an integer mean c plus pairs +-v (and a 0 for odd n; |c| <= 5,
// |v| <= 20), weights in eighths, inv_sigma2 = 1/2. Every intermediate is then a short dyadic
// number: the first means are exactly c; the products, W's sums and the float outputs are exact;
// the sums of the outputs are exact in double whatever their order. Only the second means and
// the final subtraction round, the same operations in every variant. So each variant, whatever
// its summation order, must give the float rounding of the double reference bit for bit (and a
// vector lane summed twice, dropped or not zeroed beyond a tail shows).
NoiseWeightPlan exact_plan(int n, bool with_weights, bool tip_tilt, std::mt19937& rng) {
  std::uniform_int_distribution<int> diagonal(4, 8), off_diagonal(-3, 3);
  NoiseWeightPlan p;
  p.n_active = n;
  p.inv_sigma2 = 0.5;
  p.remove_tip_tilt = tip_tilt;
  if (with_weights)
    for (int i = 0; i < n; ++i) {
      p.wxx.push_back(diagonal(rng) / 8.0);
      p.wxy.push_back(off_diagonal(rng) / 8.0);
      p.wyy.push_back(diagonal(rng) / 8.0);
    }
  return p;
}

std::vector<float> integer_mean_blocks(int n, std::mt19937& rng) {
  std::uniform_int_distribution<int> value(-20, 20), mean(-5, 5);
  std::vector<float> v;
  for (int block = 0; block < 2; ++block) {
    const int c = mean(rng);
    std::vector<float> b;
    for (int i = 0; i + 1 < n; i += 2) {
      const int x = value(rng);
      b.push_back(static_cast<float>(c + x));
      b.push_back(static_cast<float>(c - x));
    }
    if (n % 2) b.push_back(static_cast<float>(c));
    std::shuffle(b.begin(), b.end(), rng);
    v.insert(v.end(), b.begin(), b.end());
  }
  return v;
}

TEST_P(VariantNoiseWeight, ExactSumsGiveTheReferenceBitsForEveryVectorTail) {
  std::vector<int> sizes;
  for (int n = 1; n <= 40; ++n) sizes.push_back(n);
  for (int n : {127, 128, 129, 2047, 2051, 3836, 9001}) sizes.push_back(n);
  std::mt19937 rng(7);
  for (int n : sizes)
    for (bool with_weights : {true, false})
      for (bool tip_tilt : {true, false}) {
        const NoiseWeightPlan plan = exact_plan(n, with_weights, tip_tilt, rng);
        const std::vector<float> in = integer_mean_blocks(n, rng);
        const std::vector<double> in_d(in.begin(), in.end());
        std::vector<double> want_d(in.size());
        fewha::kernels::noise_weight<double>(plan, in_d.data(), want_d.data());
        const std::vector<float> want(want_d.begin(), want_d.end());
        EXPECT_TRUE(bitwise_equal(weighted(k, plan, in), want))
            << n << " subapertures, " << (with_weights ? "2 x 2 weights" : "identity")
            << (tip_tilt ? ", tip-tilt removed" : "");
      }
}

// openmp and avx2 carry their own noise weighting (hybrid avx2's), as their claims say.
TEST_P(VariantNoiseWeight, InstallsTheKernelsItClaims) {
  expect_claims_hold({fewha::KernelFamily::noise_weight});
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantNoiseWeight);

}  // namespace
