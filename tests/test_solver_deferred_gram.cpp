// The augmented PCG's deferred factorisation (core/augmented_pcg.hpp,
// set_deferred_factorisation; the reconstructor uses it to keep the Gram matrix of a frame's new
// directions off the path from the slopes to the commands): a sequence of warm-restarted solves
// gives bitwise the same c and r with and without it, on teams of 1 and 2 threads, whether the
// factorisation runs between solves (factor_pending) or inside the next solve; the Gram
// statistics move to the next solve's stats.
#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "tests/variant_test_support.hpp"

namespace fewha {
namespace {

using testing::random_values;

constexpr std::size_t kN = 1001;  // not a multiple of a block
constexpr int kCapacity = 3;

// An SPD operator, split over the team: (M x)_i = (3 + i / n) x_i - x_(i-1) - x_(i+1).
void apply_on_team(Team& team, const float* in, float* out) {
  team.barrier();  // `in` was written by other threads' blocks
  const auto [b, e] = team.range(kN);
  for (std::size_t i = b; i < e; ++i) {
    float v = (3.f + float(i) / kN) * in[i];
    if (i > 0) v -= in[i - 1];
    if (i + 1 < kN) v -= in[i + 1];
    out[i] = v;
  }
  team.barrier();
}

struct SolveSequence {
  std::vector<std::vector<float>> c, r;
  std::vector<PcgStats> stats;
};

enum class Factor { immediate, inside_next_solve, between_solves };

SolveSequence run_solves(Factor how, int threads, const PcgSafeguards& guards, int forget_after = -1) {
  const KernelTable<float>& k = reference_kernels<float>();
  AugmentedPcg<float> pcg(kN, kCapacity, k);
  pcg.set_safeguards(guards);
  pcg.set_deferred_factorisation(how != Factor::immediate);
  pcg.prepare(threads);
  TeamShared shared(kN, AugmentedPcg<float>::multi_dots(kCapacity));
  const std::vector<float> inv_j(kN, 0.3f);
  std::vector<float> c(kN, 0.f), r(kN, 0.f), b_prev(kN, 0.f);
  SolveSequence run;
  for (int s = 0; s < 6; ++s) {
    // Line 7 of Algorithm 1 with a slowly changing right-hand side.
    std::vector<float> b = random_values<float>(kN, 100);
    const std::vector<float> drift = random_values<float>(kN, 200 + s);
    for (std::size_t i = 0; i < kN; ++i) b[i] += 0.1f * drift[i];
    for (std::size_t i = 0; i < kN; ++i) r[i] += b[i] - b_prev[i];
    b_prev = b;
    PcgStats st;
    run_team(threads, shared, [&](Team& team) {
      if (how == Factor::between_solves) pcg.factor_pending(team);
      auto apply = [&](const float* in, float* out) { apply_on_team(team, in, out); };
      const PcgStats mine = pcg.solve_augmented(team, apply, inv_j.data(), c.data(), r.data(),
                                                StopRule::iterations(kCapacity));
      if (team.leader()) st = mine;
    });
    if (s == forget_after) pcg.forget_directions();
    run.c.push_back(c);
    run.r.push_back(r);
    run.stats.push_back(st);
  }
  return run;
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

void expect_same_solves(const SolveSequence& now, const SolveSequence& later, const char* what) {
  for (std::size_t s = 0; s < now.c.size(); ++s) {
    EXPECT_TRUE(same_bits(now.c[s], later.c[s]) && same_bits(now.r[s], later.r[s]))
        << what << ", solve " << s;
    EXPECT_EQ(now.stats[s].iterations, later.stats[s].iterations) << what << ", solve " << s;
    EXPECT_EQ(now.stats[s].projected_residual, later.stats[s].projected_residual)
        << what << ", solve " << s;
    EXPECT_EQ(now.stats[s].final_residual, later.stats[s].final_residual) << what;
  }
}

TEST(SolverDeferredGram, SameSolvesWithTheGramStatisticsOneSolveLater) {
  for (int threads : {1, 2}) {
    const SolveSequence now = run_solves(Factor::immediate, threads, PcgSafeguards{});
    const SolveSequence inside = run_solves(Factor::inside_next_solve, threads, PcgSafeguards{});
    const SolveSequence between = run_solves(Factor::between_solves, threads, PcgSafeguards{});
    expect_same_solves(now, inside, "factored inside the next solve");
    expect_same_solves(now, between, "factored between solves");
    EXPECT_GT(now.stats[0].gram_coupling, 0) << "the test must see a Gram matrix";
    EXPECT_EQ(inside.stats[0].gram_coupling, 0) << "nothing factored before the first solve";
    for (std::size_t s = 1; s < now.stats.size(); ++s) {
      EXPECT_EQ(inside.stats[s].gram_coupling, now.stats[s - 1].gram_coupling) << "solve " << s;
      EXPECT_EQ(between.stats[s].gram_coupling, now.stats[s - 1].gram_coupling) << "solve " << s;
      EXPECT_EQ(inside.stats[s].directions_discarded, now.stats[s - 1].directions_discarded);
    }
  }
}

// A Gram matrix the safeguards reject (any coupling above 0): the same dropped directions, the
// drop reported by the solve after the one that built them.
TEST(SolverDeferredGram, RejectedGramIsReportedByTheNextSolve) {
  PcgSafeguards strict;
  strict.max_gram_coupling = 0;
  const SolveSequence now = run_solves(Factor::immediate, 2, strict);
  const SolveSequence later = run_solves(Factor::inside_next_solve, 2, strict);
  expect_same_solves(now, later, "rejected Gram");
  ASSERT_EQ(now.stats[0].drop_reason, DirectionDrop::gram_coupling);
  EXPECT_EQ(later.stats[0].drop_reason, DirectionDrop::none);
  for (std::size_t s = 1; s < now.stats.size(); ++s)
    EXPECT_EQ(later.stats[s].drop_reason, now.stats[s - 1].drop_reason) << "solve " << s;
}

// forget_directions also forgets a pending factorisation and its statistics.
TEST(SolverDeferredGram, ForgetDropsThePendingDirections) {
  const SolveSequence now = run_solves(Factor::immediate, 1, PcgSafeguards{}, 2);
  const SolveSequence later = run_solves(Factor::between_solves, 1, PcgSafeguards{}, 2);
  expect_same_solves(now, later, "forgotten after solve 2");
  EXPECT_EQ(later.stats[3].gram_coupling, 0) << "the forgotten directions' statistics";
  EXPECT_EQ(later.stats[3].projected_residual, later.stats[3].initial_residual)
      << "no projection after forgetting";
}

}  // namespace
}  // namespace fewha
