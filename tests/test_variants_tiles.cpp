// The row tiles of every variant (kernels/kernel_table.hpp): a kernel run as tiles over any split
// of its rows writes exactly the rows it is given and equals the whole kernel bit for bit, on
// MAORY's plans. This is what lets core/schedule.hpp split the operators over any thread count
// without changing a single bit of the result.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <functional>
#include <memory>
#include <vector>

#include "core/config.hpp"
#include "core/system.hpp"
#include "kernels/dwt.hpp"
#include "tests/variant_test_support.hpp"

namespace fewha {
namespace {

const System& maory() {
  static const std::unique_ptr<System> sys = std::make_unique<System>(build_system(load_config("maory")));
  return *sys;
}

// Cut points of [0, n) into `pieces` uneven ranges (the last boundaries pulled forward).
std::vector<int> cuts(int n, int pieces) {
  std::vector<int> c{0};
  for (int p = 1; p < pieces; ++p) c.push_back(std::max(c.back(), n * p / pieces - p % 3));
  c.push_back(n);
  return c;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

class VariantTiles : public testing::VariantTest {
 protected:
  // whole(out) against tile(out, b, e) over every split into 1, 2, 3 and 5 pieces; `out` starts
  // from `start` each time (for the += kernels) and is NaN-free.
  void expect_tiles_equal_whole(const std::string& what, int rows, std::vector<float> start,
                                const std::function<void(float*)>& whole,
                                const std::function<void(float*, int, int)>& tile) {
    std::vector<float> want = start;
    whole(want.data());
    for (int pieces : {1, 2, 3, 5}) {
      std::vector<float> got = start;
      const std::vector<int> c = cuts(rows, pieces);
      for (std::size_t i = 0; i + 1 < c.size(); ++i) tile(got.data(), c[i], c[i + 1]);
      EXPECT_TRUE(bitwise_equal(got, want)) << GetParam() << ": " << what << " in " << pieces
                                            << " tiles differs from the whole kernel";
    }
  }
};

TEST_P(VariantTiles, BilinearTilesEqualTheWholeKernel) {
  const System& sys = maory();
  for (int g : {0, 6}) {  // an LGS (cone) and an NGS
    for (std::size_t l = 0; l < sys.layers.size(); ++l) {
      const kernels::BilinearPlan& plan = sys.layer_to_pupil[g][l];
      const auto in = testing::random_values<float>(static_cast<std::size_t>(plan.in_n) * plan.in_n, 1);
      const auto out = testing::random_values<float>(sys.pupil_size(), 2);
      const std::string name = "P_{" + std::to_string(g) + "," + std::to_string(l) + "}";
      expect_tiles_equal_whole(
          name, plan.out_n, out, [&](float* o) { k.bilinear_apply_add(plan, in.data(), o); },
          [&](float* o, int b, int e) { k.bilinear_apply_add_rows(plan, in.data(), o, b, e); });
      // The overwriting P: every row written (poisoned start), as P added onto zeros.
      expect_tiles_equal_whole(
          name + " overwriting", plan.out_n, testing::poisoned(out.size()),
          [&](float* o) {
            std::fill(o, o + out.size(), 0.f);
            k.bilinear_apply_add(plan, in.data(), o);
          },
          [&](float* o, int b, int e) { k.bilinear_apply_rows(plan, in.data(), o, b, e); });
      const auto layer = testing::random_values<float>(in.size(), 3);
      expect_tiles_equal_whole(
          name + "^T", plan.in_n, layer,
          [&](float* i) { k.bilinear_adjoint_add(plan, out.data(), i); },
          [&](float* i, int b, int e) { k.bilinear_adjoint_add_rows(plan, out.data(), i, b, e); });
      // The overwriting P^T: every row written (poisoned start), as P^T added onto zeros.
      expect_tiles_equal_whole(
          name + "^T overwriting", plan.in_n, testing::poisoned(layer.size()),
          [&](float* i) {
            std::fill(i, i + layer.size(), 0.f);
            k.bilinear_adjoint_add(plan, out.data(), i);
          },
          [&](float* i, int b, int e) { k.bilinear_adjoint_rows(plan, out.data(), i, b, e); });
    }
  }
  const kernels::BilinearPlan& fit = sys.layer_to_dm[0];
  const auto f = testing::random_values<float>(static_cast<std::size_t>(fit.in_n) * fit.in_n, 4);
  expect_tiles_equal_whole(
      "F_0", fit.out_n, std::vector<float>(static_cast<std::size_t>(fit.out_n) * fit.out_n, 0.f),
      [&](float* a) { k.bilinear_apply_add(fit, f.data(), a); },
      [&](float* a, int b, int e) { k.bilinear_apply_add_rows(fit, f.data(), a, b, e); });
  expect_tiles_equal_whole(
      "F_0 overwriting", fit.out_n, testing::poisoned(static_cast<std::size_t>(fit.out_n) * fit.out_n),
      [&](float* a) {
        std::fill(a, a + static_cast<std::size_t>(fit.out_n) * fit.out_n, 0.f);
        k.bilinear_apply_add(fit, f.data(), a);
      },
      [&](float* a, int b, int e) { k.bilinear_apply_rows(fit, f.data(), a, b, e); });
}

TEST_P(VariantTiles, ShackHartmannTilesEqualTheWholeKernel) {
  const System& sys = maory();
  const auto phase = testing::random_values<float>(sys.pupil_size(), 5);
  const auto slopes = testing::random_values<float>(2 * static_cast<std::size_t>(sys.sh.n_active()), 6);
  expect_tiles_equal_whole(
      "Gamma", sys.sh.n_sub, testing::poisoned(slopes.size()),
      [&](float* s) { k.shack_hartmann(sys.sh, phase.data(), s); },
      [&](float* s, int b, int e) { k.shack_hartmann_rows(sys.sh, phase.data(), s, b, e); });
  expect_tiles_equal_whole(
      "Gamma^T", sys.sh.n_sub + 1, testing::poisoned(phase.size()),
      [&](float* p) { k.shack_hartmann_adjoint(sys.sh, slopes.data(), p); },
      [&](float* p, int b, int e) { k.shack_hartmann_adjoint_rows(sys.sh, slopes.data(), p, b, e); });
}

TEST_P(VariantTiles, DwtPassTilesComposeToTheWholeTransform) {
  for (int n : {128, 64, 8}) {
    const std::size_t nn = static_cast<std::size_t>(n) * n;
    const auto in = testing::random_values<float>(nn, 7);
    std::vector<float> work(kernels::dwt2_work_size(n)), line(kernels::dwt_line_size(n));
    std::vector<float> want(nn), got(nn);
    const int levels = __builtin_ctz(n);
    for (int pieces : {1, 2, 3, 5}) {
      // Forward: level m = n .. 2, rows then columns, each pass in `pieces` tiles.
      k.dwt2_forward(n, levels, in.data(), want.data(), work.data());
      std::fill(got.begin(), got.end(), 0.f);
      const float* src = in.data();
      for (int m = n; m >= 2; m /= 2) {
        const std::vector<int> r = cuts(m, std::min(pieces, m)), h = cuts(m / 2, std::min(pieces, m / 2));
        for (std::size_t i = 0; i + 1 < r.size(); ++i)
          k.dwt_analyse_rows(m, src, n, work.data(), r[i], r[i + 1], line.data());
        for (std::size_t i = 0; i + 1 < h.size(); ++i)
          k.dwt_analyse_columns(m, work.data(), got.data(), n, h[i], h[i + 1]);
        src = got.data();
      }
      EXPECT_TRUE(bitwise_equal(got, want)) << GetParam() << ": forward DWT " << n << ", " << pieces << " tiles";
      // Inverse: level m = 2 .. n, columns then rows.
      k.dwt2_inverse(n, levels, in.data(), want.data(), work.data());
      got = in;
      for (int m = 2; m <= n; m *= 2) {
        const std::vector<int> r = cuts(m, std::min(pieces, m));
        for (std::size_t i = 0; i + 1 < r.size(); ++i)
          k.dwt_synthesise_columns(m, got.data(), got.data(), n, work.data(), r[i], r[i + 1]);
        for (std::size_t i = 0; i + 1 < r.size(); ++i)
          k.dwt_synthesise_rows(m, work.data(), got.data(), n, r[i], r[i + 1], line.data());
      }
      EXPECT_TRUE(bitwise_equal(got, want)) << GetParam() << ": inverse DWT " << n << ", " << pieces << " tiles";
      // The same with the details read where they are (in) and each level's approximation from
      // the coarser level's output (the schedules' W^-1, which copies nothing into got first).
      got = testing::poisoned(nn);
      for (int m = 2; m <= n; m *= 2) {
        const std::vector<int> r = cuts(m, std::min(pieces, m));
        for (std::size_t i = 0; i + 1 < r.size(); ++i)
          k.dwt_synthesise_columns(m, m == 2 ? in.data() : got.data(), in.data(), n, work.data(),
                                   r[i], r[i + 1]);
        for (std::size_t i = 0; i + 1 < r.size(); ++i)
          k.dwt_synthesise_rows(m, work.data(), got.data(), n, r[i], r[i + 1], line.data());
      }
      EXPECT_TRUE(bitwise_equal(got, want))
          << GetParam() << ": inverse DWT " << n << ", " << pieces << " tiles, details in place";
    }
  }
}

// The tiles the schedules run are the variant's own where it claims them: a forgotten
// registration would run the reference tiles inside the variant's operators.
TEST_P(VariantTiles, InstallsTheKernelsItClaims) {
  expect_claims_hold(
      {KernelFamily::dwt_tiles, KernelFamily::bilinear_tiles, KernelFamily::shack_hartmann_tiles});
}

FEWHA_INSTANTIATE_VARIANT_TESTS(VariantTiles);

}  // namespace
}  // namespace fewha
