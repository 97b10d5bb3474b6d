// Every available variant's 2-D periodic db3 DWT (forward W and inverse W^T, kernels/dwt.hpp,
// docs/mathematics.md, Wavelets W and the prior D) against the float64 reference
// kernels::dwt2_forward<double> / dwt2_inverse<double> on fresh random inputs, for n = 1, 2, 4,
// ..., 256 (full decomposition, levels = log2 n; the small sizes are below the AVX2 vector width
// and exercise the scalar tails).
//
// Checks and thresholds:
//   forward, inverse   relative 2-norm error <= 1e-5 against the double reference
//   round trip         |W^T W x - x|_2 / |x|_2 <= 1e-5 (W is orthonormal)
//   coverage           out and work are poisoned with NaN before every call, so an output element
//                      left unwritten makes the error infinite; guard floats past the end of out
//                      and work must stay untouched
//   threads            bitwise identical results for 1, 2 and 3 threads: the kernels have no
//                      reductions, each output element is one thread's fixed expression
//   registry           openmp, avx2 and hybrid really install their own DWT (not the reference)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/dwt.hpp"
#include "kernels/kernel_table.hpp"
#include "tests/variant_test_support.hpp"

namespace {

using fewha::KernelTable;
namespace testing_support = fewha::testing;

constexpr double kTolerance = 1e-5;
constexpr std::size_t kGuard = 16;       // floats past the end of out and work
constexpr float kGuardValue = 98765.0f;  // a value no transform of N(0,1) data produces

const std::vector<int> kSizes = {1, 2, 4, 8, 16, 32, 64, 128, 256};

class ReportUnavailable : public ::testing::Environment {
 public:
  void SetUp() override { testing_support::report_unavailable_variants(); }
};
const auto* const kReportEnvironment =
    ::testing::AddGlobalTestEnvironment(new ReportUnavailable);

int log2_of(int n) {
  int levels = 0;
  while ((1 << levels) < n) ++levels;
  return levels;
}

std::vector<double> widened(const std::vector<float>& v) { return {v.begin(), v.end()}; }

enum class Direction { kForward, kInverse };

const char* name_of(Direction dir) { return dir == Direction::kForward ? "forward" : "inverse"; }

// One call of the variant with NaN-poisoned out and work, each followed by guard floats.
// Returns the n*n outputs; `guards_intact` tells whether anything was written past either end.
std::vector<float> run_poisoned(const KernelTable<float>& k, Direction dir, int n,
                                const std::vector<float>& in, bool* guards_intact) {
  const std::size_t count = static_cast<std::size_t>(n) * n;
  const std::size_t work_count = fewha::kernels::dwt2_work_size(n);
  std::vector<float> out = testing_support::poisoned(count + kGuard);
  std::vector<float> work = testing_support::poisoned(work_count + kGuard);
  for (std::size_t i = 0; i < kGuard; ++i) out[count + i] = work[work_count + i] = kGuardValue;
  auto* fn = dir == Direction::kForward ? k.dwt2_forward : k.dwt2_inverse;
  fn(n, log2_of(n), in.data(), out.data(), work.data());
  *guards_intact = true;
  for (std::size_t i = 0; i < kGuard; ++i)
    if (out[count + i] != kGuardValue || work[work_count + i] != kGuardValue)
      *guards_intact = false;
  out.resize(count);
  return out;
}

std::vector<double> reference(Direction dir, int n, const std::vector<double>& in) {
  std::vector<double> out(in.size()), work(fewha::kernels::dwt2_work_size(n));
  if (dir == Direction::kForward)
    fewha::kernels::dwt2_forward<double>(n, log2_of(n), in.data(), out.data(), work.data());
  else
    fewha::kernels::dwt2_inverse<double>(n, log2_of(n), in.data(), out.data(), work.data());
  return out;
}

using fewha::testing::ThreadCountGuard;

class VariantDwt : public ::testing::TestWithParam<std::string> {
 protected:
  const KernelTable<float>& k = fewha::select_variant(GetParam());

  // Relative error of one direction at size n on fresh random input (seeded by n and dir).
  void expect_matches_reference(Direction dir, int n, unsigned seed) {
    const std::size_t count = static_cast<std::size_t>(n) * n;
    const std::vector<float> in = testing_support::random_values<float>(count, seed);
    bool guards_intact = false;
    const std::vector<float> got = run_poisoned(k, dir, n, in, &guards_intact);
    const std::vector<double> want = reference(dir, n, widened(in));
    const double err = testing_support::relative_error(got, want);
    EXPECT_LE(err, kTolerance) << GetParam() << " " << name_of(dir) << " n = " << n
                               << ": relative error " << err << " (infinite: an element was "
                               << "left unwritten or is not finite)";
    EXPECT_TRUE(guards_intact) << GetParam() << " " << name_of(dir) << " n = " << n
                               << " wrote past the end of out or work";
  }

  void expect_round_trip(int n, unsigned seed) {
    const std::size_t count = static_cast<std::size_t>(n) * n;
    const std::vector<float> x = testing_support::random_values<float>(count, seed);
    bool guards_forward = false, guards_inverse = false;
    const std::vector<float> c = run_poisoned(k, Direction::kForward, n, x, &guards_forward);
    const std::vector<float> back = run_poisoned(k, Direction::kInverse, n, c, &guards_inverse);
    const double err = testing_support::relative_error(back, widened(x));
    EXPECT_LE(err, kTolerance) << GetParam() << " n = " << n << ": |W^T W x - x| / |x| = " << err;
    EXPECT_TRUE(guards_forward && guards_inverse) << GetParam() << " n = " << n;
  }
};

TEST_P(VariantDwt, ForwardMatchesDoubleReference) {
  for (int n : kSizes) expect_matches_reference(Direction::kForward, n, 1000 + n);
}

TEST_P(VariantDwt, InverseMatchesDoubleReference) {
  for (int n : kSizes) expect_matches_reference(Direction::kInverse, n, 2000 + n);
}

TEST_P(VariantDwt, InverseUndoesForward) {
  for (int n : kSizes) expect_round_trip(n, 3000 + n);
}

// The MAORY layer grids: 128 x 128 with 7 levels and 64 x 64 with 6 (docs/mathematics.md, The MAORY
// default configuration).
TEST_P(VariantDwt, MaorySizes) {
  for (int n : {128, 64}) {
    SCOPED_TRACE("MAORY n = " + std::to_string(n) + ", levels = " + std::to_string(log2_of(n)));
    expect_matches_reference(Direction::kForward, n, 4000 + n);
    expect_matches_reference(Direction::kInverse, n, 5000 + n);
    expect_round_trip(n, 6000 + n);
  }
}

// No reductions: every output element is computed by one thread with the same arithmetic, so
// 1, 2 and 3 threads (3 oversubscribes this machine) must agree bit for bit.
TEST_P(VariantDwt, BitwiseIdenticalForAnyThreadCount) {
  ThreadCountGuard restore;
  for (Direction dir : {Direction::kForward, Direction::kInverse}) {
    for (int n : kSizes) {
      const std::vector<float> in =
          testing_support::random_values<float>(static_cast<std::size_t>(n) * n, 7000 + n);
      std::vector<float> first;
      int first_threads = 0;
      for (int threads : testing_support::determinism_thread_counts()) {
        fewha::set_threads(threads);
        bool guards_intact = false;
        const std::vector<float> got = run_poisoned(k, dir, n, in, &guards_intact);
        EXPECT_TRUE(guards_intact);
        if (first.empty()) {
          first = got;
          first_threads = threads;
          continue;
        }
        EXPECT_EQ(0, std::memcmp(first.data(), got.data(), got.size() * sizeof(float)))
            << GetParam() << " " << name_of(dir) << " n = " << n << ": " << threads
            << " threads differ from " << first_threads;
      }
    }
  }
}

TEST_P(VariantDwt, RejectsSizesThatAreNotPowersOfTwo) {
  std::vector<float> in(36, 1.0f), out(36), work(fewha::kernels::dwt2_work_size(6));
  EXPECT_THROW(k.dwt2_forward(6, 2, in.data(), out.data(), work.data()), std::invalid_argument);
  EXPECT_THROW(k.dwt2_inverse(6, 2, in.data(), out.data(), work.data()), std::invalid_argument);
  EXPECT_THROW(k.dwt2_forward(4, 3, in.data(), out.data(), work.data()), std::invalid_argument);
}

INSTANTIATE_TEST_SUITE_P(AllAvailable, VariantDwt,
                         ::testing::ValuesIn(testing_support::available_variants()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           return testing_support::test_name_of(info.param);
                         });

// A variant whose registration forgot the DWT would silently test the reference above.
TEST(VariantDwtRegistry, NonScalarVariantsInstallTheirOwnDwt) {
  const KernelTable<float>& ref = fewha::reference_kernels<float>();
  int checked = 0;
  for (const fewha::VariantInfo& v : fewha::variants()) {
    if (!v.available) continue;
    const KernelTable<float>& t = fewha::select_variant(v.name);
    if (v.name == "scalar") {
      EXPECT_EQ(t.dwt2_forward, ref.dwt2_forward);
      EXPECT_EQ(t.dwt2_inverse, ref.dwt2_inverse);
      continue;
    }
    EXPECT_NE(t.dwt2_forward, ref.dwt2_forward) << v.name << " kept the reference dwt2_forward";
    EXPECT_NE(t.dwt2_inverse, ref.dwt2_inverse) << v.name << " kept the reference dwt2_inverse";
    ++checked;
  }
  EXPECT_GE(checked, 1) << "openmp is always available, so at least one table must be checked";
}

}  // namespace
