// The team's fused vector operations (core/execution.hpp: update_dot, update_dots, dots,
// each_block) against the unfused sequence of team operations they replace: bit for bit, for
// every available variant's kernels, teams of 1 and 2 threads and lengths that end inside a
// block, a SIMD register or exactly on a block boundary.
#include <gtest/gtest.h>

#include <cstddef>
#include <cstring>
#include <string>
#include <vector>

#include "core/execution.hpp"
#include "tests/variant_test_support.hpp"

namespace fewha {
namespace {

using testing::random_values;
using testing::available_variants;
using testing::test_name_of;
using testing::variant_info;

const std::size_t kLengths[] = {1, 7, 255, 256, 257, 1001, 24577};
const int kTeams[] = {1, 2};

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

class TeamFusedOps : public ::testing::TestWithParam<std::string> {
 protected:
  const KernelTable<float>& k() const { return *variant_info(GetParam()).kernels; }
};

// The PCG step: c += a p, r -= a q, copies of p and q, then |r|^2.
TEST_P(TeamFusedOps, UpdateDotEqualsAxpysCopiesAndDot) {
  for (std::size_t n : kLengths)
    for (int threads : kTeams) {
      const std::vector<float> p = random_values<float>(n, 1), q = random_values<float>(n, 2);
      const std::vector<float> c0 = random_values<float>(n, 3), r0 = random_values<float>(n, 4);
      const float a = 0.37f;
      std::vector<float> c1 = c0, r1 = r0, p1(n), q1(n), c2 = c0, r2 = r0, p2(n), q2(n);
      double dot1 = 0, dot2 = 0;
      TeamShared shared(n);
      run_team(threads, shared, [&](Team& team) {
        team.axpy(k(), n, a, p.data(), c1.data());
        team.axpy(k(), n, -a, q.data(), r1.data());
        team.copy(k(), n, p.data(), p1.data());
        team.copy(k(), n, q.data(), q1.data());
        const double d1 = team.dot(k(), n, r1.data(), r1.data());
        const double d2 = team.update_dot(
            k(), n,
            [&](std::size_t i, std::size_t len) {
              k().axpy(len, a, p.data() + i, c2.data() + i);
              k().axpy(len, -a, q.data() + i, r2.data() + i);
              k().copy(len, p.data() + i, p2.data() + i);
              k().copy(len, q.data() + i, q2.data() + i);
            },
            r2.data(), r2.data());
        if (team.leader()) dot1 = d1, dot2 = d2;
      });
      const std::string at = "n " + std::to_string(n) + ", " + std::to_string(threads) + " threads";
      EXPECT_TRUE(same_bits(dot1, dot2)) << at << ": " << dot1 << " vs " << dot2;
      EXPECT_TRUE(same_bits(c1, c2) && same_bits(r1, r2)) << at;
      EXPECT_TRUE(same_bits(p1, p2) && same_bits(q1, q2)) << at;
    }
}

// The Gram matrix's multi-dot: every p_i^T q_j, with room for all dots at once and with room
// for one (one pass per dot), against team.dot one at a time.
TEST_P(TeamFusedOps, MultiDotEqualsSingleDots) {
  const int m = 3;
  for (std::size_t n : kLengths)
    for (int threads : kTeams) {
      std::vector<std::vector<float>> P, Q;
      for (int i = 0; i < m; ++i) {
        P.push_back(random_values<float>(n, 10 + i));
        Q.push_back(random_values<float>(n, 20 + i));
      }
      std::vector<const float*> x, y;
      for (int i = 0; i < m; ++i)
        for (int j = 0; j < m; ++j) {
          x.push_back(P[i].data());
          y.push_back(Q[j].data());
        }
      const int count = m * m;
      std::vector<double> single(count), wide(count), narrow(count);
      TeamShared room_for_all(n, count), room_for_one(n, 1);
      run_team(threads, room_for_all, [&](Team& team) {
        std::vector<double> mine(count);
        for (int d = 0; d < count; ++d) mine[d] = team.dot(k(), n, x[d], y[d]);
        std::vector<double> fused(count);
        team.dots(k(), n, count, x.data(), y.data(), fused.data());
        if (team.leader()) single = mine, wide = fused;
      });
      run_team(threads, room_for_one, [&](Team& team) {
        std::vector<double> fused(count);
        team.dots(k(), n, count, x.data(), y.data(), fused.data());
        if (team.leader()) narrow = fused;
      });
      for (int d = 0; d < count; ++d) {
        EXPECT_TRUE(same_bits(single[d], wide[d])) << "n " << n << ", dot " << d;
        EXPECT_TRUE(same_bits(single[d], narrow[d])) << "n " << n << ", dot " << d << " (1/pass)";
      }
    }
}

// The PCG's p = z + beta p fused with Q^T p, and the update alone (each_block).
TEST_P(TeamFusedOps, UpdateDotsAndEachBlockEqualTheUnfusedSequence) {
  const int m = 2;
  for (std::size_t n : kLengths)
    for (int threads : kTeams) {
      const std::vector<float> z = random_values<float>(n, 5), p0 = random_values<float>(n, 6);
      std::vector<std::vector<float>> Q;
      for (int i = 0; i < m; ++i) Q.push_back(random_values<float>(n, 30 + i));
      const float beta = -1.7f;
      std::vector<float> p1 = p0, p2 = p0, p3 = p0;
      std::vector<double> w1(m), w2(m);
      TeamShared shared(n, 1);  // room for one dot at a time: two passes, the update in the first
      run_team(threads, shared, [&](Team& team) {
        team.xpay(k(), n, z.data(), beta, p1.data());
        std::vector<double> mine(m), fused(m);
        for (int i = 0; i < m; ++i) mine[i] = team.dot(k(), n, Q[i].data(), p1.data());
        const float* qs[m] = {Q[0].data(), Q[1].data()};
        const float* ps[m] = {p2.data(), p2.data()};
        auto xpay = [&](std::size_t i, std::size_t len) {
          k().xpay(len, z.data() + i, beta, p2.data() + i);
        };
        team.update_dots(k(), n, xpay, m, qs, ps, fused.data());
        team.each_block(n, [&](std::size_t i, std::size_t len) {
          k().xpay(len, z.data() + i, beta, p3.data() + i);
        });
        if (team.leader()) w1 = mine, w2 = fused;
      });
      const std::string at = "n " + std::to_string(n) + ", " + std::to_string(threads) + " threads";
      EXPECT_TRUE(same_bits(p1, p2)) << at;
      EXPECT_TRUE(same_bits(p1, p3)) << at << " (each_block)";
      for (int i = 0; i < m; ++i) EXPECT_TRUE(same_bits(w1[i], w2[i])) << at << ", dot " << i;
    }
}

// The value of a fused dot does not depend on the team size (one partial per block, summed in
// block order), like team.dot's.
TEST_P(TeamFusedOps, FusedDotsIndependentOfTheTeamSize) {
  const std::size_t n = 24577;
  const std::vector<float> x = random_values<float>(n, 7), y = random_values<float>(n, 8);
  const float* xs[2] = {x.data(), y.data()};
  const float* ys[2] = {y.data(), y.data()};
  std::vector<double> at_size[2];
  for (int threads : kTeams) {
    TeamShared shared(n, 2);
    run_team(threads, shared, [&](Team& team) {
      std::vector<double> out(3);
      team.dots(k(), n, 2, xs, ys, out.data());
      out[2] = team.update_dot(k(), n, [](std::size_t, std::size_t) {}, x.data(), x.data());
      if (team.leader()) at_size[threads - 1] = out;
    });
  }
  for (int d = 0; d < 3; ++d) EXPECT_TRUE(same_bits(at_size[0][d], at_size[1][d])) << "dot " << d;
}

INSTANTIATE_TEST_SUITE_P(Variants, TeamFusedOps, ::testing::ValuesIn(available_variants()),
                         [](const auto& info) { return test_name_of(info.param); });

}  // namespace
}  // namespace fewha
