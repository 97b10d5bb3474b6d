// Every available variant's Shack-Hartmann Gamma, Gamma^T and NGS binning B, B^T
// (docs/mathematics.md, Shack-Hartmann Gamma) against the float64 reference: full, annular and
// random-mask sensors of 8, 16, 37 and 74 subapertures across (9, 17, 38, 75 corners: not multiples
// of 8) and of 5 across (6 corners: less than a vector), the MAORY sensor and its 2 x 2 NGS
// binning, a binning whose member lists are out of order and short runs, and plans without the
// runs of finalize_plan or finalize_ngs_binning.
// All four kernels overwrite, so outputs start as NaN. Results must not depend on the thread count,
// and the table must hold its own kernels exactly where the registry claims them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "kernels/shack_hartmann.hpp"
#include "tests/variant_test_support.hpp"

namespace {

using fewha::KernelTable;
using fewha::kernels::ActiveRun;
using fewha::kernels::NgsBinningPlan;
using fewha::kernels::ShackHartmannPlan;
namespace ft = fewha::testing;

constexpr double kTolerance = 1e-5;  // relative 2-norm, float32 against float64

struct NamedSensor {
  std::string name;
  ShackHartmannPlan sh;
  NgsBinningPlan binning;
};

std::vector<double> to_double(const std::vector<float>& v) { return {v.begin(), v.end()}; }

// B for big subapertures of width x width fine ones (row-major, non-empty ones only), as
// core/system.cpp builds it; with `drop_every` > 0 every drop_every-th fine subaperture is left
// out of all big ones (so B^T must zero it) and the first big subaperture keeps no member.
NgsBinningPlan binning(const ShackHartmannPlan& sh, int width, int drop_every) {
  const int n_big = (sh.n_sub + width - 1) / width;
  std::vector<std::vector<int>> per_big(static_cast<std::size_t>(n_big) * n_big);
  for (int a = 0; a < sh.n_active(); ++a) {
    if (drop_every > 0 && a % drop_every == 0) continue;
    const int i = sh.active[a] / sh.n_sub, j = sh.active[a] % sh.n_sub;
    per_big[static_cast<std::size_t>(i / width) * n_big + j / width].push_back(a);
  }
  NgsBinningPlan plan;
  plan.n_fine_active = sh.n_active();
  if (drop_every > 0) plan.members.push_back({});  // a big subaperture without members reads 0
  for (auto& m : per_big)
    if (!m.empty()) plan.members.push_back(std::move(m));
  fewha::kernels::finalize_ngs_binning(plan);
  return plan;
}

// Active where `keep(i, j)`; finalized.
template <class Keep>
ShackHartmannPlan sensor(int n_sub, Keep keep) {
  ShackHartmannPlan plan;
  plan.n_sub = n_sub;
  for (int i = 0; i < n_sub; ++i)
    for (int j = 0; j < n_sub; ++j)
      if (keep(i, j)) plan.active.push_back(i * n_sub + j);
  fewha::kernels::finalize_plan(plan);
  return plan;
}

std::vector<NamedSensor> synthetic_sensors() {
  std::vector<NamedSensor> sensors;
  std::mt19937 rng(3);
  for (int n_sub : {8, 16, 37, 74, 5}) {
    const double c = 0.5 * n_sub;
    auto annulus = [&](int i, int j) {
      const double r = std::hypot(i + 0.5 - c, j + 0.5 - c);
      return r <= c && r >= 0.33 * c;
    };
    std::bernoulli_distribution coin(0.6);
    std::vector<char> random_mask(static_cast<std::size_t>(n_sub) * n_sub);
    for (char& m : random_mask) m = coin(rng);
    const ShackHartmannPlan full = sensor(n_sub, [](int, int) { return true; });
    const ShackHartmannPlan ring = sensor(n_sub, annulus);
    const ShackHartmannPlan random =
        sensor(n_sub, [&](int i, int j) { return random_mask[i * n_sub + j] != 0; });
    const std::string n = std::to_string(n_sub);
    sensors.push_back({"full" + n, full, binning(full, std::max(1, n_sub / 2), 0)});
    sensors.push_back({"annulus" + n, ring, binning(ring, std::max(1, n_sub / 4), 0)});
    sensors.push_back({"random" + n, random, binning(random, 3, 5)});
  }
  return sensors;
}

NamedSensor maory_sensor() {
  fewha::System sys = fewha::build_system(fewha::Config{});
  fewha::kernels::finalize_plan(sys.sh);  // until build_system calls it
  return {"maory", sys.sh, sys.ngs_binning};
}

// The full 16 x 16 sensor with big subapertures whose members are no rows of consecutive fine
// ones: one descending (runs of 1), one of ascending triples in shuffled order with a fine
// subaperture twice (so not disjoint), one of pairs: blocks of 8 members cross many runs.
NamedSensor scrambled_binning_sensor() {
  NamedSensor s{"scrambled_binning16", sensor(16, [](int, int) { return true; }), {}};
  NgsBinningPlan& plan = s.binning;
  plan.n_fine_active = s.sh.n_active();
  std::vector<int> descending, triples, pairs;
  for (int a = 99; a >= 0; --a) descending.push_back(a);
  std::vector<int> starts;
  for (int a = 100; a + 3 <= 190; a += 3) starts.push_back(a);
  std::shuffle(starts.begin(), starts.end(), std::mt19937(5));
  for (int a : starts)
    for (int d = 0; d < 3; ++d) triples.push_back(a + d);
  triples.push_back(triples.front());
  for (int a = 190; a + 2 <= s.sh.n_active(); a += 3) pairs.insert(pairs.end(), {a, a + 1});
  plan.members = {descending, triples, pairs};
  fewha::kernels::finalize_ngs_binning(plan);
  return s;
}

std::vector<NamedSensor> all_sensors() {
  std::vector<NamedSensor> s = synthetic_sensors();
  s.push_back(maory_sensor());
  s.push_back(scrambled_binning_sensor());
  return s;
}

std::size_t phase_size(const ShackHartmannPlan& p) {
  return static_cast<std::size_t>(p.n_sub + 1) * (p.n_sub + 1);
}
std::size_t fine_size(const ShackHartmannPlan& p) { return 2 * static_cast<std::size_t>(p.n_active()); }
std::size_t coarse_size(const NgsBinningPlan& p) { return 2 * static_cast<std::size_t>(p.n_big_active()); }

struct Errors {
  double gamma = 0, gamma_t = 0, bin = 0, bin_t = 0;
};

// The four kernels on fresh random data (outputs poisoned with NaN) against the double reference.
Errors compare_with_reference(const KernelTable<float>& k, const NamedSensor& s, unsigned seed) {
  namespace ref = fewha::kernels;
  Errors e;
  const std::vector<float> phase = ft::random_values<float>(phase_size(s.sh), seed);
  std::vector<float> slopes = ft::poisoned(fine_size(s.sh));
  k.shack_hartmann(s.sh, phase.data(), slopes.data());
  std::vector<double> slopes_ref(fine_size(s.sh));
  ref::shack_hartmann<double>(s.sh, to_double(phase).data(), slopes_ref.data());
  e.gamma = ft::relative_error(slopes, slopes_ref);

  const std::vector<float> given = ft::random_values<float>(fine_size(s.sh), seed + 1);
  std::vector<float> back = ft::poisoned(phase_size(s.sh));
  k.shack_hartmann_adjoint(s.sh, given.data(), back.data());
  std::vector<double> back_ref(phase_size(s.sh));
  ref::shack_hartmann_adjoint<double>(s.sh, to_double(given).data(), back_ref.data());
  e.gamma_t = ft::relative_error(back, back_ref);

  std::vector<float> coarse = ft::poisoned(coarse_size(s.binning));
  k.ngs_bin(s.binning, given.data(), coarse.data());
  std::vector<double> coarse_ref(coarse_size(s.binning));
  ref::ngs_bin<double>(s.binning, to_double(given).data(), coarse_ref.data());
  e.bin = ft::relative_error(coarse, coarse_ref);

  const std::vector<float> big = ft::random_values<float>(coarse_size(s.binning), seed + 2);
  std::vector<float> fine = ft::poisoned(fine_size(s.sh));
  k.ngs_bin_adjoint(s.binning, big.data(), fine.data());
  std::vector<double> fine_ref(fine_size(s.sh));
  ref::ngs_bin_adjoint<double>(s.binning, to_double(big).data(), fine_ref.data());
  e.bin_t = ft::relative_error(fine, fine_ref);
  return e;
}

void expect_matches_reference(const KernelTable<float>& k, const std::vector<NamedSensor>& sensors,
                              const std::string& variant) {
  Errors worst;
  unsigned seed = 200;
  for (const NamedSensor& s : sensors) {
    const Errors e = compare_with_reference(k, s, seed += 10);
    const auto check = [&](double err, const char* what) {
      EXPECT_LT(err, kTolerance) << variant << " " << what << " on " << s.name << " ("
                                 << s.sh.n_active() << " active of " << s.sh.n_sub << "^2): "
                                 << "relative error " << err << " (limit " << kTolerance
                                 << "; infinite means an element left unwritten)";
    };
    check(e.gamma, "Gamma");
    check(e.gamma_t, "Gamma^T");
    check(e.bin, "NGS binning");
    check(e.bin_t, "NGS binning adjoint");
    worst.gamma = std::max(worst.gamma, e.gamma);
    worst.gamma_t = std::max(worst.gamma_t, e.gamma_t);
    worst.bin = std::max(worst.bin, e.bin);
    worst.bin_t = std::max(worst.bin_t, e.bin_t);
  }
  std::printf("[ measured ] %s: worst relative error Gamma %.3g, Gamma^T %.3g, B %.3g, B^T %.3g "
              "over %zu sensors\n",
              variant.c_str(), worst.gamma, worst.gamma_t, worst.bin, worst.bin_t, sensors.size());
}

class VariantShackHartmann : public fewha::testing::VariantTest {};

TEST_P(VariantShackHartmann, MatchesReferenceOnSyntheticSensors) {
  expect_matches_reference(k, synthetic_sensors(), GetParam());
}

TEST_P(VariantShackHartmann, MatchesReferenceOnMaory) {
  const NamedSensor maory = maory_sensor();
  ASSERT_GT(maory.sh.n_active(), 3700) << "MAORY should have about 3836 active subapertures";
  ASSERT_EQ(maory.binning.n_big_active(), 4) << "MAORY's NGS sensor is 2 x 2";
  expect_matches_reference(k, {maory}, GetParam());
}

TEST_P(VariantShackHartmann, MatchesReferenceOnScrambledBinning) {
  expect_matches_reference(k, {scrambled_binning_sensor()}, GetParam());
}

// Without (or with stale) runs the variants must still be right (the reference path).
TEST_P(VariantShackHartmann, PlanWithoutRunsStillCorrect) {
  std::vector<NamedSensor> sensors = all_sensors();
  for (NamedSensor& s : sensors) {
    s.sh.runs_for_n_active = -1;
    s.sh.row_runs.clear();
    s.binning.derived_for_n_fine = -1;
    s.binning.big_runs.clear();
  }
  expect_matches_reference(k, sensors, GetParam());
}

// Bitwise the same results for 1, 2 and 3 threads: no variant reduces across threads.
TEST_P(VariantShackHartmann, SameBitsForOneTwoThreeThreads) {
  for (const NamedSensor& s : all_sensors()) {
    const std::vector<float> phase = ft::random_values<float>(phase_size(s.sh), 11);
    const std::vector<float> fine_in = ft::random_values<float>(fine_size(s.sh), 12);
    const std::vector<float> coarse_in = ft::random_values<float>(coarse_size(s.binning), 13);
    std::vector<std::vector<float>> results[4];
    for (int threads : ft::determinism_thread_counts()) {
      fewha::set_threads(threads);
      std::vector<float> slopes = ft::poisoned(fine_size(s.sh));
      k.shack_hartmann(s.sh, phase.data(), slopes.data());
      std::vector<float> back = ft::poisoned(phase_size(s.sh));
      k.shack_hartmann_adjoint(s.sh, fine_in.data(), back.data());
      std::vector<float> coarse = ft::poisoned(coarse_size(s.binning));
      k.ngs_bin(s.binning, fine_in.data(), coarse.data());
      std::vector<float> fine = ft::poisoned(fine_size(s.sh));
      k.ngs_bin_adjoint(s.binning, coarse_in.data(), fine.data());
      results[0].push_back(slopes);
      results[1].push_back(back);
      results[2].push_back(coarse);
      results[3].push_back(fine);
    }
    const char* what[4] = {"Gamma", "Gamma^T", "NGS binning", "NGS binning adjoint"};
    for (int r = 0; r < 4; ++r)
      for (std::size_t t = 1; t < results[r].size(); ++t)
        EXPECT_EQ(0, std::memcmp(results[r][0].data(), results[r][t].data(),
                                 results[r][0].size() * sizeof(float)))
            << GetParam() << " " << what[r] << " on " << s.name << ": "
            << ft::determinism_thread_counts()[t] << " threads differ from 1 thread";
  }
}

// B^T with the plan's derived data writes each fine slope once; it must give bitwise what the
// zero pass and add give (the same plan with its derived data stale), -0 among the coarse slopes
// included, with every unbinned fine slope +0. A plan whose big subapertures share a fine one
// (not disjoint) must keep adding.
TEST_P(VariantShackHartmann, NgsBinAdjointWritesEachFineSlopeOnce) {
  std::vector<NamedSensor> sensors = all_sensors();
  NamedSensor shared = sensors.front();  // full8: one fine subaperture in two big ones
  shared.name += "_shared_member";
  shared.binning.members[1].push_back(shared.binning.members[0].front());
  fewha::kernels::finalize_ngs_binning(shared.binning);
  ASSERT_FALSE(shared.binning.disjoint);
  sensors.push_back(shared);
  for (const NamedSensor& s : sensors) {
    ASSERT_TRUE(s.binning.derived_ready()) << s.name;
    std::vector<float> coarse = ft::random_values<float>(coarse_size(s.binning), 21);
    for (std::size_t b = 0; b < coarse.size(); b += 3) coarse[b] = -0.0f;
    std::vector<float> got = ft::poisoned(fine_size(s.sh));
    k.ngs_bin_adjoint(s.binning, coarse.data(), got.data());
    NgsBinningPlan stale = s.binning;
    stale.derived_for_n_fine = -1;
    std::vector<float> want = ft::poisoned(fine_size(s.sh));
    k.ngs_bin_adjoint(stale, coarse.data(), want.data());
    EXPECT_EQ(0, std::memcmp(got.data(), want.data(), got.size() * sizeof(float)))
        << GetParam() << " NGS binning adjoint on " << s.name
        << ": writing once differs from zero + add";
    const int n_fine = s.binning.n_fine_active;
    for (int m : s.binning.unbinned)
      for (float v : {got[m], got[n_fine + m]})
        EXPECT_TRUE(v == 0.0f && !std::signbit(v))
            << GetParam() << " " << s.name << ": unbinned fine slope " << m << " is " << v;
  }
}

TEST(NgsBinningPlan, FinalizeListsUnbinnedAndSharedMembers) {
  NgsBinningPlan p;
  p.n_fine_active = 6;
  p.members = {{0, 1}, {3, 4}};
  fewha::kernels::finalize_ngs_binning(p);
  EXPECT_TRUE(p.disjoint);
  EXPECT_EQ(p.unbinned, (std::vector<int>{2, 5}));
  EXPECT_TRUE(p.derived_ready());
  EXPECT_EQ(p.big_runs, (std::vector<int>{0, 1, 2}));
  ASSERT_EQ(p.member_runs.size(), 2u);
  EXPECT_EQ(p.member_runs[1].first, 3);
  EXPECT_EQ(p.member_runs[1].length, 2);
  p.members[1].push_back(1);  // fine 1 now in both
  fewha::kernels::finalize_ngs_binning(p);
  EXPECT_FALSE(p.disjoint);
  p.members.push_back({7});
  EXPECT_FALSE(p.derived_ready());
  EXPECT_THROW(fewha::kernels::finalize_ngs_binning(p), std::invalid_argument);
}

// The member runs list every big subaperture's members in their order, each run maximal.
TEST(NgsBinningPlan, MemberRunsSpellTheMembers) {
  for (const NamedSensor& s : all_sensors()) {
    const NgsBinningPlan& p = s.binning;
    ASSERT_EQ(p.big_runs.size(), p.members.size() + 1) << s.name;
    for (int b = 0; b < p.n_big_active(); ++b) {
      std::vector<int> spelled;
      for (int r = p.big_runs[b]; r < p.big_runs[b + 1]; ++r) {
        const fewha::kernels::MemberRun run = p.member_runs[r];
        ASSERT_GT(run.length, 0) << s.name;
        if (r > p.big_runs[b]) {
          EXPECT_NE(run.first, p.member_runs[r - 1].first + p.member_runs[r - 1].length)
              << s.name << ": big subaperture " << b << " run " << r << " is not maximal";
        }
        for (int q = 0; q < run.length; ++q) spelled.push_back(run.first + q);
      }
      EXPECT_EQ(spelled, p.members[b]) << s.name << ": big subaperture " << b;
    }
  }
}

// A variant whose registration forgot Gamma, Gamma^T or the binning would silently test the
// reference above.
TEST_P(VariantShackHartmann, InstallsTheKernelsItClaims) {
  expect_claims_hold({fewha::KernelFamily::shack_hartmann, fewha::KernelFamily::ngs_binning});
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantShackHartmann);

// ---- finalize_plan ----

// The runs cover the active subapertures exactly, in order, each one maximal.
TEST(FinalizePlan, RunsCoverTheActiveSubaperturesExactly) {
  for (const NamedSensor& s : all_sensors()) {
    const ShackHartmannPlan& p = s.sh;
    ASSERT_EQ(p.runs_for_n_active, p.n_active()) << s.name;
    ASSERT_EQ(static_cast<int>(p.row_runs.size()), p.n_sub + 1) << s.name;
    EXPECT_EQ(p.row_runs[p.n_sub], static_cast<int>(p.runs.size())) << s.name;
    std::vector<int> covered;
    for (std::size_t r = 0; r < p.runs.size(); ++r) {
      const ActiveRun& run = p.runs[r];
      EXPECT_EQ(run.first, static_cast<int>(covered.size())) << s.name << " run " << r;
      EXPECT_LE(run.col + run.length, p.n_sub) << s.name << " run " << r;
      EXPECT_GE(static_cast<int>(r), p.row_runs[run.row]) << s.name << " run " << r;
      EXPECT_LT(static_cast<int>(r), p.row_runs[run.row + 1]) << s.name << " run " << r;
      if (r > 0 && p.runs[r - 1].row == run.row) {
        EXPECT_GT(run.col, p.runs[r - 1].col + p.runs[r - 1].length)
            << s.name << " run " << r << " is not maximal";
      }
      for (int q = 0; q < run.length; ++q) covered.push_back(run.row * p.n_sub + run.col + q);
    }
    EXPECT_EQ(covered, p.active) << s.name;
  }
}

TEST(FinalizePlan, RejectsUnsortedOrOutOfRangeActive) {
  ShackHartmannPlan p;
  p.n_sub = 4;
  p.active = {1, 3, 2};
  EXPECT_THROW(fewha::kernels::finalize_plan(p), std::invalid_argument);
  p.active = {0, 16};
  EXPECT_THROW(fewha::kernels::finalize_plan(p), std::invalid_argument);
}

}  // namespace
