// Every available variant's bilinear P and P^T (docs/mathematics.md, Geometric propagation P)
// against the float64 reference:
// layer-to-pupil plans of several sizes (not multiples of 8, and fewer than 8), cone scales 1 and
// 0.86, DM-like plans with zero weights (must_fit = false), sample steps longer than the node
// spacing, many samples per node (P^T with up to 11 taps), pure unit shifts (the ground layer),
// plans without the derived data of finalize_interp_1d, and every plan of the MAORY system. Both
// kernels accumulate, so they start from random non-zero outputs. Results must not depend on the
// thread count, and the table must hold its own P and P^T exactly where the registry claims them.
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "kernels/bilinear.hpp"
#include "tests/variant_test_support.hpp"

namespace {

using fewha::KernelTable;
using fewha::kernels::BilinearPlan;
using fewha::kernels::Interp1D;
using fewha::kernels::make_interp_1d;
namespace ft = fewha::testing;

constexpr double kTolerance = 1e-5;  // relative 2-norm, float32 against float64

struct NamedPlan {
  std::string name;
  BilinearPlan plan;
};

std::vector<double> to_double(const std::vector<float>& v) { return {v.begin(), v.end()}; }

// Pupil of n_corner corners (step 0.5 m, centred) seen through cone scale `scale` and shift on a
// layer of n_layer nodes of `spacing`, as core/system.cpp builds P_{g,l}.
BilinearPlan layer_to_pupil(int n_corner, int n_layer, double spacing, double scale, double shift_x,
                            double shift_y) {
  const double d = 0.5;
  const double x0 = -0.5 * (n_corner - 1) * d;
  const double origin = -0.5 * n_layer * spacing;
  BilinearPlan plan;
  plan.in_n = n_layer;
  plan.out_n = n_corner;
  plan.x = make_interp_1d(n_corner, scale * x0 + shift_x, scale * d, n_layer, origin, spacing, true);
  plan.y = make_interp_1d(n_corner, scale * x0 + shift_y, scale * d, n_layer, origin, spacing, true);
  return plan;
}

std::vector<NamedPlan> synthetic_plans() {
  std::vector<NamedPlan> plans;
  for (int n_corner : {9, 17, 38, 75})
    for (int n_layer : {16, 64, 128})
      for (double spacing : {0.5, 1.0})
        for (double scale : {1.0, 0.86}) {
          // Off-axis shift of 30 % of the free margin, different in x and y.
          const double margin = 0.5 * (n_layer - 2) * spacing - 0.5 * scale * (n_corner - 1) * 0.5;
          if (margin < 0) continue;  // the footprint does not fit this layer
          const std::string name = "pupil" + std::to_string(n_corner) + "_layer" +
                                   std::to_string(n_layer) + "x" + std::to_string(spacing) +
                                   "_scale" + std::to_string(scale);
          plans.push_back({name, layer_to_pupil(n_corner, n_layer, spacing, scale, 0.3 * margin,
                                                -0.17 * margin)});
        }
  // DM-like: 38 pupil corners over 13 actuators of 1 m, partly outside (zero weights).
  BilinearPlan dm;
  dm.in_n = 13;
  dm.out_n = 38;
  dm.x = make_interp_1d(38, -9.25 * 0.86 + 1.3, 0.5 * 0.86, 13, -6.0, 1.0, false);
  dm.y = make_interp_1d(38, -9.25 * 0.86 - 2.2, 0.5 * 0.86, 13, -6.0, 1.0, false);
  plans.push_back({"dm38_on_13_zero_weights", dm});
  // DM-like with the pupil sticking out on one side only, and rows entirely outside.
  BilinearPlan edge;
  edge.in_n = 10;
  edge.out_n = 17;
  edge.x = make_interp_1d(17, -1.0, 0.5, 10, 0.0, 0.6, false);
  edge.y = make_interp_1d(17, 3.5, 0.5, 10, 0.0, 0.6, false);
  plans.push_back({"edge17_on_10_zero_rows", edge});
  // Samples further apart than the nodes: 8 samples span more than 8 nodes (no window8).
  BilinearPlan coarse;
  coarse.in_n = 64;
  coarse.out_n = 21;
  coarse.x = make_interp_1d(21, -15.0, 1.45, 64, -16.0, 0.5, true);
  coarse.y = make_interp_1d(21, -14.5, 1.4, 64, -16.0, 0.5, true);
  plans.push_back({"coarse21_on_64_wide_steps", coarse});
  // Fewer than 8 samples per row (masked blocks only).
  BilinearPlan tiny;
  tiny.in_n = 6;
  tiny.out_n = 5;
  tiny.x = make_interp_1d(5, 0.3, 0.9, 6, 0.0, 1.0, true);
  tiny.y = make_interp_1d(5, 0.1, 1.2, 6, 0.0, 1.0, true);
  plans.push_back({"tiny5_on_6", tiny});
  // Rows wider than the avx2 kernels' scratch (1024 samples): their general paths.
  BilinearPlan wide;
  wide.in_n = 700;
  wide.out_n = 1030;
  wide.x = make_interp_1d(1030, -300.0, 0.58, 700, -349.0, 1.0, true);
  wide.y = make_interp_1d(1030, -301.3, 0.581, 700, -349.0, 1.0, true);
  plans.push_back({"wide1030_on_700", wide});
  // Many samples per node (P^T's taps: up to 6, held in registers, and 11, looped).
  for (double step : {0.34, 0.19}) {
    BilinearPlan dense;
    dense.in_n = 20;
    dense.out_n = 45;
    dense.x = make_interp_1d(45, 0.2, step, 20, 0.0, 1.0, true);
    dense.y = make_interp_1d(45, 0.45, step * 1.03, 20, 0.0, 1.0, true);
    plans.push_back({"dense45_on_20_step" + std::to_string(step), dense});
  }
  // Ground-layer-like unit shifts (w0 = 1, w1 = 0), and one with only x a unit shift.
  plans.push_back({"unit_shift_pupil39_on_64", layer_to_pupil(39, 64, 0.5, 1.0, 2.0, -3.5)});
  BilinearPlan half = layer_to_pupil(39, 64, 0.5, 1.0, 2.0, -3.5);
  half.y = make_interp_1d(39, -9.0, 0.5, 64, -16.0, 0.5, true);
  half.y.w0[5] = 0.75;  // no longer a unit shift along y
  half.y.w1[5] = 0.25;
  fewha::kernels::finalize_interp_1d(half.y, 64);
  plans.push_back({"unit_shift_x_only", half});
  return plans;
}

// Every plan of the MAORY system (the default Config).
std::vector<NamedPlan> maory_plans() {
  const fewha::System sys = fewha::build_system(fewha::Config{});
  std::vector<NamedPlan> plans;
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    for (std::size_t l = 0; l < sys.layers.size(); ++l)
      plans.push_back({"maory_" + sys.wfs[g].label + "_layer" + std::to_string(l),
                       sys.layer_to_pupil[g][l]});
    for (std::size_t m = 0; m < sys.dms.size(); ++m)
      plans.push_back({"maory_" + sys.wfs[g].label + "_dm" + std::to_string(m),
                       sys.dm_to_pupil[g][m]});
  }
  for (std::size_t l = 0; l < sys.layer_to_dm.size(); ++l)
    plans.push_back({"maory_fit_layer" + std::to_string(l), sys.layer_to_dm[l]});
  return plans;
}

std::size_t in_size(const BilinearPlan& p) { return static_cast<std::size_t>(p.in_n) * p.in_n; }
std::size_t out_size(const BilinearPlan& p) { return static_cast<std::size_t>(p.out_n) * p.out_n; }

struct Errors {
  double forward = 0, adjoint = 0;
};

// P and P^T of `kernels` on fresh random data against the double reference; both start from a
// random non-zero result, so a kernel that overwrites or misses an accumulation fails.
Errors compare_with_reference(const KernelTable<float>& kernels, const BilinearPlan& plan,
                              unsigned seed) {
  Errors e;
  const std::vector<float> in = ft::random_values<float>(in_size(plan), seed);
  const std::vector<float> out_start = ft::random_values<float>(out_size(plan), seed + 1);
  std::vector<float> out = out_start;
  kernels.bilinear_apply_add(plan, in.data(), out.data());
  std::vector<double> out_ref = to_double(out_start);
  const std::vector<double> in_d = to_double(in);
  fewha::kernels::bilinear_apply_add<double>(plan, in_d.data(), out_ref.data());
  e.forward = ft::relative_error(out, out_ref);

  const std::vector<float> pupil = ft::random_values<float>(out_size(plan), seed + 2);
  const std::vector<float> in_start = ft::random_values<float>(in_size(plan), seed + 3);
  std::vector<float> back = in_start;
  kernels.bilinear_adjoint_add(plan, pupil.data(), back.data());
  std::vector<double> back_ref = to_double(in_start);
  const std::vector<double> pupil_d = to_double(pupil);
  fewha::kernels::bilinear_adjoint_add<double>(plan, pupil_d.data(), back_ref.data());
  e.adjoint = ft::relative_error(back, back_ref);
  return e;
}

class VariantBilinear : public fewha::testing::VariantTest {};

void expect_matches_reference(const KernelTable<float>& kernels, const std::vector<NamedPlan>& plans,
                              const std::string& variant) {
  double worst_forward = 0, worst_adjoint = 0;
  unsigned seed = 100;
  for (const NamedPlan& p : plans) {
    const Errors e = compare_with_reference(kernels, p.plan, seed += 10);
    EXPECT_LT(e.forward, kTolerance) << variant << " P on " << p.name << ": relative error "
                                     << e.forward << " (limit " << kTolerance << ")";
    EXPECT_LT(e.adjoint, kTolerance) << variant << " P^T on " << p.name << ": relative error "
                                     << e.adjoint << " (limit " << kTolerance << ")";
    worst_forward = std::max(worst_forward, e.forward);
    worst_adjoint = std::max(worst_adjoint, e.adjoint);
  }
  std::printf("[ measured ] %s: worst relative error P %.3g, P^T %.3g over %zu plans\n",
              variant.c_str(), worst_forward, worst_adjoint, plans.size());
}

TEST_P(VariantBilinear, MatchesReferenceOnSyntheticPlans) {
  expect_matches_reference(k, synthetic_plans(), GetParam());
}

TEST_P(VariantBilinear, MatchesReferenceOnMaoryPlans) {
  expect_matches_reference(k, maory_plans(), GetParam());
}

// A plan whose derived data is missing or stale is served correctly (by the reference path).
TEST_P(VariantBilinear, PlanWithoutDerivedDataStillCorrect) {
  std::vector<NamedPlan> plans = synthetic_plans();
  for (NamedPlan& p : plans) {
    p.plan.x.derived_for_size = -1;
    p.plan.y.w0f.clear();
    p.plan.y.derived_for_size = -1;
  }
  expect_matches_reference(k, plans, GetParam());
}

// One result per input, whatever the thread count: bitwise, since no variant's P or P^T reduces
// across threads (each element is computed by one thread in a fixed order).
TEST_P(VariantBilinear, SameBitsForOneTwoThreeThreads) {
  std::vector<NamedPlan> plans = synthetic_plans();
  const std::vector<NamedPlan> maory = maory_plans();
  plans.insert(plans.end(), maory.begin(), maory.begin() + 3);  // LGS1 on the three layers
  for (const NamedPlan& p : plans) {
    const std::vector<float> in = ft::random_values<float>(in_size(p.plan), 5);
    const std::vector<float> pupil = ft::random_values<float>(out_size(p.plan), 6);
    std::vector<std::vector<float>> forward, adjoint;
    for (int threads : ft::determinism_thread_counts()) {
      fewha::set_threads(threads);
      std::vector<float> out = ft::random_values<float>(out_size(p.plan), 7);
      k.bilinear_apply_add(p.plan, in.data(), out.data());
      std::vector<float> back = ft::random_values<float>(in_size(p.plan), 8);
      k.bilinear_adjoint_add(p.plan, pupil.data(), back.data());
      forward.push_back(out);
      adjoint.push_back(back);
    }
    for (std::size_t t = 1; t < forward.size(); ++t) {
      EXPECT_EQ(0, std::memcmp(forward[0].data(), forward[t].data(), forward[0].size() * 4))
          << GetParam() << " P on " << p.name << ": result with "
          << ft::determinism_thread_counts()[t] << " threads differs from 1 thread";
      EXPECT_EQ(0, std::memcmp(adjoint[0].data(), adjoint[t].data(), adjoint[0].size() * 4))
          << GetParam() << " P^T on " << p.name << ": result with "
          << ft::determinism_thread_counts()[t] << " threads differs from 1 thread";
    }
  }
}

// Nodes of one axis that some sample reads with a non-zero float weight (P^T reaches them).
std::vector<bool> reached_nodes(const Interp1D& a, int in_n) {
  std::vector<bool> reached(in_n, false);
  for (int i = 0; i < a.size(); ++i) {
    if (static_cast<float>(a.w0[i]) != 0.0f) reached[a.k[i]] = true;
    if (static_cast<float>(a.w1[i]) != 0.0f) reached[a.k[i] + 1] = true;
  }
  return reached;
}

// The overwriting P^T row tile (bilinear_adjoint_rows), in three uneven tiles from a NaN start,
// with -0 among the pupil values: close to the float64 reference; bitwise the variant's own
// zero + P^T added (what the frame needs); and every element no sample reaches (rows and columns
// off the pupil's footprint) written as +0, sign bit clear.
void expect_overwriting_adjoint(const KernelTable<float>& kernels,
                                const std::vector<NamedPlan>& plans, const std::string& variant) {
  unsigned seed = 300;
  for (const NamedPlan& p : plans) {
    const BilinearPlan& plan = p.plan;
    std::vector<float> pupil = ft::random_values<float>(out_size(plan), seed += 10);
    for (std::size_t i = 0; i < pupil.size(); i += 7) pupil[i] = -0.0f;
    const int n = plan.in_n;
    const int cuts[] = {0, n / 3, n / 3 + (n > 2 ? 1 : 0), n};
    std::vector<float> got = ft::poisoned(in_size(plan));
    for (int t = 0; t < 3; ++t) kernels.bilinear_adjoint_rows(plan, pupil.data(), got.data(), cuts[t], cuts[t + 1]);
    std::vector<float> want(in_size(plan), 0.0f);
    for (int t = 0; t < 3; ++t)
      kernels.bilinear_adjoint_add_rows(plan, pupil.data(), want.data(), cuts[t], cuts[t + 1]);
    EXPECT_EQ(0, std::memcmp(got.data(), want.data(), got.size() * sizeof(float)))
        << variant << " overwriting P^T on " << p.name << " differs from zero + P^T added";
    std::vector<double> ref(in_size(plan), 0.0);
    const std::vector<double> pupil_d = to_double(pupil);
    fewha::kernels::bilinear_adjoint_add<double>(plan, pupil_d.data(), ref.data());
    const double e = ft::relative_error(got, ref);
    EXPECT_LT(e, kTolerance) << variant << " overwriting P^T on " << p.name << ": relative error "
                             << e;
    const std::vector<bool> rows = reached_nodes(plan.y, n), columns = reached_nodes(plan.x, n);
    int untouched = 0, not_zero = 0;
    for (int r = 0; r < n; ++r)
      for (int c = 0; c < n; ++c) {
        if (rows[r] && columns[c]) continue;
        ++untouched;
        std::uint32_t bits;
        std::memcpy(&bits, &got[static_cast<std::size_t>(r) * n + c], sizeof bits);
        if (bits != 0u) ++not_zero;
      }
    EXPECT_EQ(not_zero, 0) << variant << " overwriting P^T on " << p.name << ": " << not_zero
                           << " of the " << untouched << " elements no sample reaches are not +0";
  }
}

TEST_P(VariantBilinear, OverwritingAdjointRowsOnSyntheticPlans) {
  expect_overwriting_adjoint(k, synthetic_plans(), GetParam());
}

TEST_P(VariantBilinear, OverwritingAdjointRowsOnMaoryPlans) {
  expect_overwriting_adjoint(k, maory_plans(), GetParam());
}

TEST_P(VariantBilinear, OverwritingAdjointRowsWithoutDerivedData) {
  std::vector<NamedPlan> plans = synthetic_plans();
  for (NamedPlan& p : plans) {
    p.plan.x.derived_for_size = -1;
    p.plan.y.derived_for_size = -1;
  }
  expect_overwriting_adjoint(k, plans, GetParam());
}

// The test above can fail: a tile that leaves the rows as they were (an add, not a set) is
// caught, by the check of the elements no sample reaches among others.
TEST(OverwritingAdjoint, CheckCatchesUnwrittenRows) {
  KernelTable<float> broken = fewha::reference_kernels<float>();
  broken.bilinear_adjoint_rows = &fewha::kernels::bilinear_adjoint_add_rows<float>;
  const std::vector<NamedPlan> plans = {synthetic_plans().front()};
  testing::TestPartResultArray failures;
  {
    testing::ScopedFakeTestPartResultReporter catcher(
        testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
    expect_overwriting_adjoint(broken, plans, "broken");
  }
  bool unreached_caught = false;
  for (int i = 0; i < failures.size(); ++i)
    unreached_caught = unreached_caught ||
                       std::string(failures.GetTestPartResult(i).message()).find("no sample reaches") !=
                           std::string::npos;
  EXPECT_TRUE(unreached_caught) << failures.size() << " failures, none about unreached elements";
}

// A variant whose registration forgot P or P^T would silently test the reference above.
TEST_P(VariantBilinear, InstallsTheKernelsItClaims) {
  expect_claims_hold({fewha::KernelFamily::bilinear});
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantBilinear);

// ---- the derived data of finalize_interp_1d ----

// The transposed taps list exactly the non-zero (float) weights of the plan, in sample order.
TEST(FinalizeInterp1D, TransposeListsEveryNonZeroWeight) {
  for (const NamedPlan& p : synthetic_plans()) {
    const Interp1D& a = p.plan.x;
    const int n_in = p.plan.in_n;
    std::vector<std::vector<std::pair<int, float>>> want(n_in);
    for (int i = 0; i < a.size(); ++i) {
      if (static_cast<float>(a.w0[i]) != 0) want[a.k[i]].push_back({i, static_cast<float>(a.w0[i])});
      if (static_cast<float>(a.w1[i]) != 0)
        want[a.k[i] + 1].push_back({i, static_cast<float>(a.w1[i])});
    }
    int first = -1, last = -1;
    for (int c = 0; c < n_in; ++c) {
      ASSERT_EQ(a.adj_count[c], static_cast<int>(want[c].size())) << p.name << " node " << c;
      ASSERT_LE(a.adj_count[c], a.adj_taps) << p.name << " node " << c;
      for (int t = 0; t < a.adj_taps; ++t) {
        const std::size_t at = static_cast<std::size_t>(t) * a.adj_stride + c;
        const bool used = t < a.adj_count[c];
        EXPECT_EQ(a.adj_sample[at], used ? want[c][t].first : 0) << p.name << " node " << c;
        EXPECT_EQ(a.adj_weight[at], used ? want[c][t].second : 0.0f) << p.name << " node " << c;
      }
      if (!want[c].empty()) {
        if (first < 0) first = c;
        last = c;
      }
    }
    EXPECT_EQ(a.adj_begin, std::max(first, 0)) << p.name;
    EXPECT_EQ(a.adj_end, last + 1) << p.name;
    EXPECT_EQ(a.derived_for_size, a.size()) << p.name;
    EXPECT_EQ(a.k_min, *std::min_element(a.k.begin(), a.k.end())) << p.name;
    EXPECT_EQ(a.k_max, *std::max_element(a.k.begin(), a.k.end())) << p.name;
  }
}

// The synthetic plans reach every tap count the variants' P^T kernels unroll (1 to 6) and one
// beyond, on both axes.
TEST(FinalizeInterp1D, SyntheticPlansCoverTheTapCounts) {
  std::vector<bool> seen_x(8, false), seen_y(8, false);
  for (const NamedPlan& p : synthetic_plans())
    for (int c = 0; c < p.plan.in_n; ++c) {
      seen_x[std::min(p.plan.x.adj_count[c], 7)] = true;
      seen_y[std::min(p.plan.y.adj_count[c], 7)] = true;
    }
  for (int taps = 1; taps <= 7; ++taps) {
    EXPECT_TRUE(seen_x[taps]) << "no x node with " << taps << (taps == 7 ? "+" : "") << " taps";
    EXPECT_TRUE(seen_y[taps]) << "no y node with " << taps << (taps == 7 ? "+" : "") << " taps";
  }
}

TEST(FinalizeInterp1D, Window8OnlyForSamplesNoFurtherApartThanNodes) {
  EXPECT_TRUE(make_interp_1d(75, -15.9, 0.43, 64, -32.0, 1.0, true).window8);
  EXPECT_TRUE(make_interp_1d(75, -18.5, 0.5, 128, -32.0, 0.5, true).window8);
  EXPECT_FALSE(make_interp_1d(21, -15.0, 1.45, 64, -16.0, 0.5, true).window8);
}

TEST(FinalizeInterp1D, UnitShiftOnlyForPureNodeCopies) {
  EXPECT_TRUE(make_interp_1d(75, -18.5, 0.5, 128, -32.0, 0.5, true).unit_shift);
  EXPECT_FALSE(make_interp_1d(75, -18.4, 0.5, 128, -32.0, 0.5, true).unit_shift);
  EXPECT_FALSE(make_interp_1d(75, -18.5, 0.5 * 0.86, 128, -32.0, 0.5, true).unit_shift);
  // The synthetic unit-shift plans above are what their names say.
  const BilinearPlan both = layer_to_pupil(39, 64, 0.5, 1.0, 2.0, -3.5);
  EXPECT_TRUE(both.x.unit_shift && both.y.unit_shift);
  bool found_x_only = false;
  for (const NamedPlan& p : synthetic_plans())
    if (p.name == "unit_shift_x_only") {
      found_x_only = true;
      EXPECT_TRUE(p.plan.x.unit_shift);
      EXPECT_FALSE(p.plan.y.unit_shift);
    }
  EXPECT_TRUE(found_x_only);
}

TEST(FinalizeInterp1D, RejectsIndicesOffTheGrid) {
  Interp1D a = make_interp_1d(5, 0.0, 0.5, 4, 0.0, 1.0, true);
  a.k[2] = 3;  // k + 1 = 4 is not a node of a 4-node grid
  EXPECT_THROW(fewha::kernels::finalize_interp_1d(a, 4), std::invalid_argument);
}

}  // namespace
