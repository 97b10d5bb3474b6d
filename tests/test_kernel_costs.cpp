// Tests of the per-kernel FLOP and compulsory-byte model (roofline/kernel_costs.hpp) on the tiny
// configuration, against counts made by hand from the loops of kernels/*.cpp, and sanity
// figures on MAORY (docs/mathematics.md, Cost of one frame). Bytes are float32 (4 per element).
#include "roofline/kernel_costs.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "kernels/bilinear.hpp"
#include "kernels/kernel_table.hpp"
#include "kernels/shack_hartmann.hpp"
#include "sim/model_stream.hpp"

using namespace fewha;

namespace {

const System& tiny() {
  static const System sys = build_system(load_config("tiny"));
  return sys;
}

const System& maory() {
  static const System sys = build_system(Config{});
  return sys;
}

void expect_cost(const KernelCost& got, double flops, double bytes, const char* what) {
  EXPECT_EQ(got.flops, flops) << what << ": model " << got.flops << " FLOPs, by hand " << flops;
  EXPECT_EQ(got.bytes, bytes) << what << ": model " << got.bytes << " bytes, by hand " << bytes;
}

// Input nodes that a reference P actually reads, measured: a NaN at a node that is read (even
// with a zero weight) turns some output NaN.
int measured_read_nodes(const kernels::BilinearPlan& plan) {
  const int n_in = plan.in_n * plan.in_n, n_out = plan.out_n * plan.out_n;
  int read = 0;
  for (int node = 0; node < n_in; ++node) {
    std::vector<double> in(n_in, 1.0), out(n_out, 0.0);
    in[node] = std::numeric_limits<double>::quiet_NaN();
    kernels::bilinear_apply_add(plan, in.data(), out.data());
    for (double v : out)
      if (std::isnan(v)) {
        ++read;
        break;
      }
  }
  return read;
}

// A kernel table that adds the model cost of every call it dispatches (with that call's own
// plan or size) to `tally`, then runs the reference: the cost of what the code really calls.
KernelCost tally;
const KernelTable<float>& ref() { return reference_kernels<float>(); }
const KernelTable<float>& tallying_kernels() {
  static const KernelTable<float> t = [] {
    KernelTable<float> k = ref();
    k.name = "tally";
    k.dwt2_forward = [](int n, int l, const float* in, float* out, float* w) {
      tally += dwt2_cost(n, l);
      ref().dwt2_forward(n, l, in, out, w);
    };
    k.dwt2_inverse = [](int n, int l, const float* in, float* out, float* w) {
      tally += dwt2_cost(n, l);
      ref().dwt2_inverse(n, l, in, out, w);
    };
    k.bilinear_apply_add = [](const kernels::BilinearPlan& p, const float* in, float* out) {
      tally += bilinear_cost(p);
      ref().bilinear_apply_add(p, in, out);
    };
    k.bilinear_adjoint_add = [](const kernels::BilinearPlan& p, const float* out, float* in) {
      tally += bilinear_adjoint_cost(p);
      ref().bilinear_adjoint_add(p, out, in);
    };
    k.shack_hartmann = [](const kernels::ShackHartmannPlan& p, const float* ph, float* s) {
      tally += shack_hartmann_cost(p);
      ref().shack_hartmann(p, ph, s);
    };
    k.shack_hartmann_adjoint = [](const kernels::ShackHartmannPlan& p, const float* s, float* ph) {
      tally += shack_hartmann_adjoint_cost(p);
      ref().shack_hartmann_adjoint(p, s, ph);
    };
    k.ngs_bin = [](const kernels::NgsBinningPlan& p, const float* f, float* c) {
      tally += ngs_bin_cost(p);
      ref().ngs_bin(p, f, c);
    };
    k.ngs_bin_adjoint = [](const kernels::NgsBinningPlan& p, const float* c, float* f) {
      tally += ngs_bin_adjoint_cost(p);
      ref().ngs_bin_adjoint(p, c, f);
    };
    k.noise_weight = [](const kernels::NoiseWeightPlan& p, const float* in, float* out) {
      tally += noise_weight_cost(p);
      ref().noise_weight(p, in, out);
    };
    // The row tiles the operators call: whole-kernel costs for full ranges (one thread), a DWT
    // once at its full-size row pass (the first of the forward, the last of the inverse).
    k.dwt_analyse_rows = [](int m, const float* src, int stride, float* dst, int r0, int r1,
                            float* line) {
      if (m == stride && r0 == 0) tally += dwt2_cost(m, __builtin_ctz(m));
      ref().dwt_analyse_rows(m, src, stride, dst, r0, r1, line);
    };
    k.dwt_synthesise_rows = [](int m, const float* src, float* dst, int stride, int y0, int y1,
                               float* line) {
      if (m == stride && y0 == 0) tally += dwt2_cost(m, __builtin_ctz(m));
      ref().dwt_synthesise_rows(m, src, dst, stride, y0, y1, line);
    };
    k.bilinear_apply_add_rows = [](const kernels::BilinearPlan& p, const float* in, float* out,
                                   int b, int e) {
      EXPECT_TRUE(b == 0 && e == p.out_n) << "one thread: whole rows";
      tally += bilinear_cost(p);
      ref().bilinear_apply_add_rows(p, in, out, b, e);
    };
    k.bilinear_apply_rows = [](const kernels::BilinearPlan& p, const float* in, float* out,
                               int b, int e) {
      EXPECT_TRUE(b == 0 && e == p.out_n) << "one thread: whole rows";
      tally += bilinear_cost(p);
      ref().bilinear_apply_rows(p, in, out, b, e);
    };
    k.bilinear_adjoint_add_rows = [](const kernels::BilinearPlan& p, const float* out, float* in,
                                     int b, int e) {
      EXPECT_TRUE(b == 0 && e == p.in_n) << "one thread: whole rows";
      tally += bilinear_adjoint_cost(p);
      ref().bilinear_adjoint_add_rows(p, out, in, b, e);
    };
    k.bilinear_adjoint_rows = [](const kernels::BilinearPlan& p, const float* out, float* in,
                                 int b, int e) {
      EXPECT_TRUE(b == 0 && e == p.in_n) << "one thread: whole rows";
      tally += bilinear_adjoint_cost(p);
      ref().bilinear_adjoint_rows(p, out, in, b, e);
    };
    k.shack_hartmann_rows = [](const kernels::ShackHartmannPlan& p, const float* ph, float* s,
                               int b, int e) {
      EXPECT_TRUE(b == 0 && e == p.n_sub) << "one thread: whole rows";
      tally += shack_hartmann_cost(p);
      ref().shack_hartmann_rows(p, ph, s, b, e);
    };
    k.shack_hartmann_adjoint_rows = [](const kernels::ShackHartmannPlan& p, const float* s,
                                       float* ph, int b, int e) {
      EXPECT_TRUE(b == 0 && e == p.n_sub + 1) << "one thread: whole rows";
      tally += shack_hartmann_adjoint_cost(p);
      ref().shack_hartmann_adjoint_rows(p, s, ph, b, e);
    };
    k.dot = [](std::size_t n, const float* x, const float* y) {
      tally += dot_cost(n);
      return ref().dot(n, x, y);
    };
    k.block_dots = [](std::size_t b, std::size_t e, std::size_t block, const float* x, int count,
                      const float* const* y, double* out, std::size_t stride) {
      int other_vectors = 0;  // x is read once for all its dots, x^T x reads x alone
      for (int d = 0; d < count; ++d) other_vectors += y[d] != x;
      for (std::size_t i = b; i < e; i += block)
        tally += multi_dot_cost(std::min(block, e - i), count, other_vectors);
      ref().block_dots(b, e, block, x, count, y, out, stride);
    };
    k.axpy = [](std::size_t n, float a, const float* x, float* y) {
      tally += axpy_cost(n);
      ref().axpy(n, a, x, y);
    };
    k.axpys = [](std::size_t b, std::size_t e, int count, const float* a, const float* const* x,
                 float* y) {
      for (int j = 0; j < count; ++j) tally += axpy_cost(e - b);
      ref().axpys(b, e, count, a, x, y);
    };
    k.xpay = [](std::size_t n, const float* x, float a, float* y) {
      tally += xpay_cost(n);
      ref().xpay(n, x, a, y);
    };
    k.pointwise_mult = [](std::size_t n, const float* d, const float* x, float* y) {
      tally += pointwise_mult_cost(n);
      ref().pointwise_mult(n, d, x, y);
    };
    k.copy = [](std::size_t n, const float* x, float* y) {
      tally += copy_cost(n);
      ref().copy(n, x, y);
    };
    return k;
  }();
  return t;
}

}  // namespace

// The tiny system (configs/tiny.toml): 8 x 8 subapertures of 0.5 m on a 4 m pupil, 9 x 9 pupil
// corners; layers 16 x 16 (0.5 m, ground) and 8 x 8 (1 m, 4 km); DMs 9 x 9 (0.5 m) and 5 x 5 (1 m);
// 4 LGS at 15 arcsec (azimuths 0, 90, 180, 270), 2 NGS at 20 arcsec (45, 225) with 2 x 2 big
// subapertures. These are the inputs of every hand count below.
TEST(KernelCosts, TinyGeometryUsedByTheHandCounts) {
  const System& sys = tiny();
  // Active mask (>= half the area inside r = 2 m, outside the obstruction r = 0.664 m): the full
  // 64 minus 3 in each corner (12) minus the 2 x 2 centre (4) = 48.
  ASSERT_EQ(sys.sh.n_active(), 48);
  ASSERT_EQ(sys.pupil_n, 9);
  ASSERT_EQ(sys.n_coeffs, 320u);     // 16^2 + 8^2
  ASSERT_EQ(sys.n_slopes, 400u);     // 4 LGS x 96 + 2 NGS x 8
  ASSERT_EQ(sys.n_actuators, 106u);  // 9^2 + 5^2
  ASSERT_EQ(sys.ngs_binning.n_big_active(), 4);
  for (const auto& m : sys.ngs_binning.members) ASSERT_EQ(m.size(), 12u);  // 48 / 4 by symmetry
  ASSERT_EQ(sys.wfs.size(), 6u);
}

TEST(KernelCosts, DwtByHand) {
  // dwt2 on 16 x 16, 4 levels: per level m the rows pass is m rows x m/2 outputs x 2 filters x
  // 6 taps x 2 FLOP = 12 m^2, the columns pass m/2 output rows x 2 filters x 6 taps x m x 2 =
  // 12 m^2; m = 16, 8, 4, 2: 24 (256 + 64 + 16 + 4) = 24 x 340 = 8160 FLOPs.
  // Bytes: 256 read + 256 written = 512 x 4 = 2048.
  expect_cost(dwt2_cost(16, 4), 8160, 2048, "dwt2 16/4");
  // 8 x 8, 3 levels: 24 (64 + 16 + 4) = 2016; (64 + 64) x 4 = 512.
  expect_cost(dwt2_cost(8, 3), 2016, 512, "dwt2 8/3");
  // MAORY 128 / 7: 24 (128^2 + 64^2 + ... + 2^2) = 32 (128^2 - 1) = 524,256; 2 x 16384 x 4 bytes.
  expect_cost(dwt2_cost(128, 7), 524256, 131072, "dwt2 128/7");
  expect_cost(dwt2_cost(64, 6), 32.0 * (64 * 64 - 1), 32768, "dwt2 64/6");
}

TEST(KernelCosts, BilinearByHand) {
  const System& sys = tiny();
  // Fitting F of the ground layer, out_n = 9: DM0 actuators x = -2 + 0.5 i on the layer nodes
  // -4 + 0.5 k, so u = 4 + i: k = 4..12, w0 = 1, w1 = 0. All 9 rows are computed (w0 != 0):
  // 9 rows x 9 columns x 10 FLOPs = 810. Nodes read: rows {4..13} x columns {4..13} = 10 x 10 =
  // 100 (k and k + 1 are both read even with w1 = 0). P: 100 read + 81 out read + 81 out written
  // = 262 x 4 = 1048 bytes; P^T: 81 read + 100 read + 100 written = 281 x 4 = 1124.
  const auto& fit0 = sys.layer_to_dm[0];
  ASSERT_EQ(fit0.out_n, 9);
  expect_cost(bilinear_cost(fit0), 810, 1048, "F ground layer");
  expect_cost(bilinear_adjoint_cost(fit0), 810, 1124, "F^T ground layer");

  // LGS1 (azimuth 0: theta_x = 15 arcsec) on the 4 km layer (8 nodes of 1 m from -4): cone scale
  // 1 - 4/90, x shifted by 4000 m x 15 arcsec = 0.291 m. x: u = 0.956 (-2 + 0.5 p) + 0.291 + 4
  // runs 2.38 .. 6.20, k = 2..6, nodes {2..7} = 6; y (no shift): u = 2.09 .. 5.91, k = 2..5,
  // nodes {2..6} = 5. All rows computed: 810 FLOPs; P bytes (30 + 2 x 81) x 4 = 768.
  expect_cost(bilinear_cost(sys.layer_to_pupil[0][1]), 810, 768, "P LGS1 layer 4 km");
  // NGS1 (45 deg, 20 arcsec: 0.274 m shift in x and y, scale 1): u = 2.27 .. 6.27 on both axes,
  // nodes {2..7} x {2..7} = 36: P^T bytes (81 + 2 x 36) x 4 = 612.
  expect_cost(bilinear_adjoint_cost(sys.layer_to_pupil[4][1]), 810, 612, "P^T NGS1 layer 4 km");

  // LGS4 (azimuth 270: y shifted by -0.291 m) onto DM1 (5 actuators of 1 m from -2, zero beyond):
  // pupil corner p = 0 lands at y = -1.911 - 0.291 = -2.20 m, outside: both weights zero, so
  // the reference skips that row; rows p = 1..8 are computed: 8 x 9 x 10 = 720 FLOPs. Their k
  // are 0,0,1,1,2,2,3,3 -> rows {0..4} = 5; x (no shift, u = 0.09 .. 3.91): nodes {0..4} = 5.
  // P: (25 + 2 x 72) x 4 = 676; P^T: (72 + 2 x 25) x 4 = 488.
  const auto& dm_plan = sys.dm_to_pupil[3][1];
  expect_cost(bilinear_cost(dm_plan), 720, 676, "P_dm LGS4 DM 4 km");
  expect_cost(bilinear_adjoint_cost(dm_plan), 720, 488, "P_dm^T LGS4 DM 4 km");
}

TEST(KernelCosts, BilinearReadNodesMatchWhatTheReferenceReads) {
  // The model's "touched input nodes" against a NaN probe of the reference kernel, on every
  // plan of the tiny system (P bytes = 4 (touched + 2 computed samples)).
  const System& sys = tiny();
  std::vector<const kernels::BilinearPlan*> plans;
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    for (const auto& p : sys.layer_to_pupil[g]) plans.push_back(&p);
    for (const auto& p : sys.dm_to_pupil[g]) plans.push_back(&p);
  }
  for (const auto& p : sys.layer_to_dm) plans.push_back(&p);
  for (std::size_t i = 0; i < plans.size(); ++i) {
    const kernels::BilinearPlan& p = *plans[i];
    int rows = 0;
    for (int r = 0; r < p.out_n; ++r)
      rows += static_cast<float>(p.y.w0[r]) != 0.0f || static_cast<float>(p.y.w1[r]) != 0.0f;
    const double touched = bilinear_cost(p).bytes / 4 - 2.0 * rows * p.out_n;
    EXPECT_EQ(touched, measured_read_nodes(p)) << "plan " << i << " (in_n " << p.in_n << ")";
  }
}

TEST(KernelCosts, ShackHartmannAndBinningByHand) {
  const System& sys = tiny();
  // Gamma: 48 active x (4 + 4) FLOPs = 384. Corners read, per corner row r (subaperture rows
  // r - 1 and r; active columns by row: 2-5, 1-6, 0-7, 0-2 5-7, 0-2 5-7, 0-7, 1-6, 2-5):
  // r0: 2..6 = 5, r1: 1..7 = 7, r2: 9, r3: 9, r4: 0..3 and 5..8 = 8, r5: 9, r6: 9, r7: 7, r8: 5;
  // total 68. Bytes (68 + 96 slopes) x 4 = 656.
  expect_cost(shack_hartmann_cost(sys.sh), 384, 656, "Gamma");
  // Gamma^T: 48 x (2 + 8) = 480 FLOPs; 96 slopes read, 81 corners written: 177 x 4 = 708.
  expect_cost(shack_hartmann_adjoint_cost(sys.sh), 480, 708, "Gamma^T");
  // NGS binning, 4 big subapertures of 12 members: 4 x (2 x 12 + 1 division + 2 products) = 108;
  // reads x and y of the 48 fine = 96, writes 8: 104 x 4 = 416. The adjoint: same FLOPs, reads
  // 8 and writes all 96 fine slopes: 416.
  expect_cost(ngs_bin_cost(sys.ngs_binning), 108, 416, "B");
  expect_cost(ngs_bin_adjoint_cost(sys.ngs_binning), 108, 416, "B^T");
}

TEST(KernelCosts, NoiseWeightAndVectorOpsByHand) {
  const System& sys = tiny();
  // LGS, n = 48, weighted, tip-tilt removed: means 2 x 48 + 2; per subaperture 2 subtracts and
  // s (wxx x + wxy y), s (wxy x + wyy y) = 2 + 8; means again 98; 2 x 48 subtracts:
  // 98 + 480 + 98 + 96 = 772. Bytes: 96 in + 96 out + 3 x 48 weights = 336 x 4 = 1344.
  expect_cost(noise_weight_cost(sys.wfs[0].noise), 772, 1344, "C^-1 LGS");
  // NGS, n = 4 big subapertures, identity, no tip-tilt removal: s (in - 0) per slope, 2 x 8 = 16;
  // (8 + 8) x 4 = 64 bytes.
  expect_cost(noise_weight_cost(sys.wfs[4].noise), 16, 64, "C^-1 NGS");
  // On n = 320: dot 640 FLOPs, 2 x 320 x 4 = 2560 bytes; axpy/xpay 640, 3 x 1280 = 3840;
  // pointwise 320, 3840; copy 0, 2560; fill 0, 1280.
  expect_cost(dot_cost(320), 640, 2560, "dot");
  expect_cost(axpy_cost(320), 640, 3840, "axpy");
  expect_cost(xpay_cost(320), 640, 3840, "xpay");
  expect_cost(pointwise_mult_cost(320), 320, 3840, "pointwise_mult");
  expect_cost(copy_cost(320), 0, 2560, "copy");
  expect_cost(fill_cost(320), 0, 1280, "fill");
}

// Pieces of the composites, from the tests above (FLOPs / bytes):
//   W^-1 or W^-T of both layers: DWTs 8160 + 2016 and the 1/delta scaling 256 + 64 (one multiply,
//     a read and a write per node): 10496 FLOPs; 2048 + 2048 + 512 + 512 = 5120 bytes.
//   P of the ground layer (any guide star: no shift, scale 1, same as F above): 810 / 1048;
//     P^T 810 / 1124. P of the 4 km layer: 810 / 768 for the LGS (30 nodes), 810 / 792 for the
//     NGS (36 nodes); P^T 810 / 564 (LGS) and 810 / 612 (NGS).
TEST(KernelCosts, ApplyMAndRhsByHand) {
  const System& sys = tiny();
  // Forward per LGS: fill pupil 81 (324 B), P 810 + 810 (1048 + 768), Gamma 384 (656), C^-1 772
  // (1344): 2776 FLOPs, 4140 bytes; x 4 = 11104 / 16560.
  // Forward per NGS: fill 324 B, P (1048 + 792), Gamma 384 (656), B 108 (416), C^-1 16 (64):
  // 2128 / 3300; x 2 = 4256 / 6600.
  // Adjoint: fill 320 (1280 B); per LGS Gamma^T 480 (708), P^T 1620 (1124 + 564): 2100 / 2396,
  // x 4 = 8400 / 9584; per NGS B^T 108 (416), Gamma^T 480 (708), P^T 1620 (1124 + 612):
  // 2208 / 2860, x 2 = 4416 / 5720.
  // W^-T: the DWTs 10176 (2560 B), then out = out / delta + a D c in one pass, 4 FLOPs and 4
  // elements per coefficient: 1280 / 5120.
  // apply_M = 10496 + 11104 + 4256 + 8400 + 4416 + 10176 + 1280 = 50128 FLOPs;
  //           5120 + 16560 + 6600 + 1280 + 9584 + 5720 + 2560 + 5120 = 52544 bytes.
  expect_cost(apply_M_cost(sys), 50128, 52544, "apply_M tiny");
  // rhs: C^-1 of all WFSs 4 x 772 + 2 x 16 = 3120 (4 x 1344 + 2 x 64 = 5504), the adjoint
  // 12816 (16584), W^-T 10496 (5120): 26432 FLOPs, 27208 bytes.
  expect_cost(rhs_cost(sys), 26432, 27208, "rhs tiny");
}

TEST(KernelCosts, DmSlopesAndFittingByHand) {
  const System& sys = tiny();
  // DM0 (9 x 9 of 0.5 m, ground) onto the pupil: k = 0..7, 7 (last sample w1 = 1), all rows:
  // 810 FLOPs, nodes 9 x 9: (81 + 162) x 4 = 972 bytes, for every WFS.
  // DM1 (5 x 5, 4 km): 9 computed rows for LGS1 and LGS3 (x shifts only; a zero-weight column is
  // still computed): 810 / (25 + 162) x 4 = 748; 8 rows for LGS2, LGS4 (y shifts push one corner
  // row off the DM), NGS1, NGS2 (0.274 m diagonal shifts, 0.274 + 4 > 4 at p = 8 or
  // -0.274 + 0 < 0 at p = 0): 720 / 676.
  // dm_slopes = fills 6 x 324 = 1944 B; DM0 6 x 810 = 4860 (6 x 972 = 5832 B); DM1 2 x 810 +
  // 4 x 720 = 4500 (2 x 748 + 4 x 676 = 4200 B); Gamma 6 x 384 = 2304 (6 x 656 = 3936 B);
  // B 2 x 108 = 216 (2 x 416 = 832 B): 11880 FLOPs, 16744 bytes.
  expect_cost(dm_slopes_cost(sys), 11880, 16744, "dm_slopes tiny");
  // fit_dms: fill 81 (324 B) + F ground 810 (1048); fill 25 (100 B) + F at 4 km, out_n 5 with
  // actuators -2..2 on nodes -4..3: k = 2..6, 5 rows x 5 x 10 = 250 FLOPs, nodes {2..7}^2 = 36,
  // (36 + 50) x 4 = 344 B: 1060 FLOPs, 1816 bytes.
  expect_cost(fit_dms_cost(sys), 1060, 1816, "fit_dms tiny");
}

TEST(KernelCosts, FrameByHand) {
  const System& sys = tiny();
  // A healthy frame with the default options (core/reconstructor.cpp, core/augmented_pcg.cpp).
  // Closed loop, 2 iterations, 2 stored directions; n_s = 400, n_c = 320, n_a = 106.
  double f = 0, b = 0;
  f += 0;       b += 1600;       // finiteness check reads the slopes
  f += 11880;   b += 16744;      // Gamma P_dm a^(i-1)
  f += 800;     b += 4800;       // + s: an axpy on 400 (the DM term went into s_pol)
  f += 26432;   b += 27208;      // rhs
  // A dot reads each vector once: x^T x (the norms) 1280 bytes, x^T y 2560, the m dots of a
  // multi-dot that share x (m + 1) x 1280.
  f += 641;     b += 1280;       // |b|: dot + sqrt
  f += 1280;    b += 7680;       // r += b, r -= b_prev
  f += 641;     b += 1280;       // |r| on entry
  // Projection with m = 2: 2 dots sharing r (1280 / 3840), triangular solves 2 m^2 = 8, 4 axpys
  // (2560 / 15360).
  f += 1288 + 2560; b += 3840 + 15360;
  f += 643;     b += 1280;       // |r| after the projection (641), its growth ratio and bound
  // Iteration 0: z = J^-1 r 320 (3840) into p's column of the new P (so p = z is no work),
  // r^T z 640 (2560), p -= P G^-1 Q^T p 1288 (3840) + 2 axpys 1280 (7680), M p 50128 (52544)
  // into q's column of the new Q, p^T q and alpha 641 (2560), 2 axpys 1280 (7680), |r| 641
  // (1280): 56218 / 81984.
  f += 56218;   b += 81984;
  // Iteration 1: p = z + beta p_prev is an axpy 640 (3840) plus the division for beta:
  // 56859 / 85824.
  f += 56859;   b += 85824;
  f += 1;                        // the residual growth bound
  // Gram matrix of the 2 new directions: the diagonal is the steps' p^T q; one multi-dot of the
  // 2 products p_0^T q_1, p_1^T q_0 (1280 / 5120 B), 1 entry x (add + multiply) = 2; coupling of
  // the one pair: multiply, sqrt, division = 3; Cholesky 2 x 2: sqrt, division; subtract a
  // square, sqrt = 5.
  f += 1290;    b += 5120;
  f += 640;     b += 1280;       // c^T c: is c finite?
  f += 10496;   b += 5120;       // W^-1 c
  f += 1060;    b += 1816;       // F
  f += 318;     b += 1696;       // a + g (a~ - a_seen): 3 FLOPs, 4 elements per actuator
  f += 0;       b += 424;        // are the 106 commands finite?
  f += 0;       b += 848;        // copy into the delay line
  expect_cost(frame_cost(sys, 2, 2, true), f, b, "frame tiny, 2 iterations, closed loop");
  // Open loop without stored directions and 1 iteration: no Gamma P_dm a, no projection (so no
  // second |r|), no orthogonalisation; control law (1 - g) a + g a~ reads 2 elements; Gram 1 x 1
  // (its diagonal is the step's p^T q: no dot, no pair, a sqrt = 1 / 0); line 7 in place (no
  // copies).
  const double open_f = 26432 + 641 + 1280 + 641 +
                        (320 + 640 + 0 + 50128 + 641 + 1280 + 641 + 0) + 1 + 1 + 640 + 10496 +
                        1060 + 318;
  const double open_b = 1600 + 27208 + 1280 + 7680 + 1280 +
                        (3840 + 2560 + 0 + 52544 + 2560 + 7680 + 1280 + 0) + 0 + 1280 + 5120 +
                        1816 + 1272 + 424 + 848;
  expect_cost(frame_cost(sys, 1, 0, false), open_f, open_b, "frame tiny, 1 iteration, open loop");
}

TEST(KernelCosts, FrameModelMatchesTheKernelsTheReconstructorCalls) {
  // A closed loop on the tiny model stream; the third frame (2 stored directions at entry) is
  // tallied through the table. frame_cost must equal that tally plus the work done outside the
  // table, counted by hand (n_c = 320: layers 256 + 64; 6 WFSs with 81-node pupils):
  //   FLOPs: the 1 / delta scaling 320 in rhs, in each of 2 M applies twice, in line 9: 6 x 320
  //     (in M, W^-T's scaling and the prior term are one pass of 4 FLOPs a coefficient);
  //     the prior term 2 x 960; control law 318; scalars 45 (sqrt of |b| and of 4 residual norms,
  //     growth ratio and bound 2, alpha 2, beta 1, triangular solves 3 x 8, residual bound 1,
  //     Gram 2 + 3 + 5 less the 2 dots per entry). 1920 + 1920 + 318 + 45 = 4203.
  //   bytes: slope check 1600; pupil fills 81 x 4 x 6 = 1944 in dm_slopes and in each M apply;
  //     coefficient fills 1280 in rhs and each M apply; scaling alone 2560 in W^-1 (3 times)
  //     and rhs's W^-T; scaling and prior in one pass 5120 in each M apply; actuator fills 424;
  //     control law 1696; command check 424:
  //     1600 + 3 x 1944 + 3 x 1280 + 4 x 2560 + 2 x 5120 + 424 + 1696 + 424 = 34296.
  const System& sys = tiny();
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.iterations = 2;
  opt.loop = LoopMode::closed;
  Reconstructor rec(sys, tallying_kernels(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  CommandDelayLine delay(sys.n_actuators, opt.delay_frames);
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
  for (int frame = 0; frame < 3; ++frame) {
    stream.closed_loop_slopes(frame, delay.applied().data(), slopes.data());
    tally = {};
    const FrameReport r = rec.reconstruct_frame(slopes.data(), commands.data());
    delay.push(commands.data());
    ASSERT_EQ(r.pcg.iterations, 2) << "frame " << frame;
    ASSERT_FALSE(r.pcg.directions_dropped() || r.pcg.broke_down() || r.recovered())
        << "frame " << frame << " left the healthy path the model counts";
  }
  const KernelCost model = frame_cost(sys, 2, 2, true);
  EXPECT_EQ(model.flops, tally.flops + 4203)
      << "model " << model.flops << " FLOPs, table calls " << tally.flops << " + 4203 by hand";
  EXPECT_EQ(model.bytes, tally.bytes + 34296)
      << "model " << model.bytes << " bytes, table calls " << tally.bytes << " + 34296 by hand";
}

TEST(KernelCosts, MaorySanity) {
  const System& sys = maory();
  const KernelCost m = apply_M_cost(sys);
  // docs/mathematics.md, Cost of one frame: about 5 MFLOP per M apply, two DWT sets of about 0.8
  // MFLOP each.
  KernelCost dwts;
  for (const LayerGrid& l : sys.layers) dwts += dwt2_cost(l.n, l.levels);
  EXPECT_NEAR(dwts.flops, 32.0 * (16384 - 1 + 2 * (4096 - 1)), 0.5);  // 786,336
  EXPECT_GT(m.flops, 3e6) << "apply_M " << m.flops
                          << " FLOP, docs/mathematics.md (Cost of one frame) says about 5e6";
  EXPECT_LT(m.flops, 8e6) << "apply_M " << m.flops
                          << " FLOP, docs/mathematics.md (Cost of one frame) says about 5e6";
  // Gamma on 3836 active subapertures: 8 FLOPs each.
  EXPECT_EQ(shack_hartmann_cost(sys.sh).flops, 8.0 * 3836);
  // LGS onto the ground layer: the full 75 x 75 pupil computed, 10 FLOPs per sample.
  EXPECT_EQ(bilinear_cost(sys.layer_to_pupil[0][0]).flops, 10.0 * 75 * 75);
  // A frame with 2 iterations is about 3 M-apply equivalents (docs/mathematics.md, Cost of one
  // frame).
  const KernelCost frame2 = frame_cost(sys, 2, 2, true);
  const double ratio = frame2.flops / m.flops;
  EXPECT_GT(ratio, 2.5) << "frame(2) / apply_M = " << ratio;
  EXPECT_LT(ratio, 4.0) << "frame(2) / apply_M = " << ratio;
  // Intensities: the DWT is compute-heavy for a float stream (32 FLOP per 8 bytes ~ 4), the
  // vector ops are not (dot 0.25).
  EXPECT_NEAR(dwt2_cost(128, 7).intensity(), 4.0, 0.01);
  EXPECT_DOUBLE_EQ(dot_cost(24576).intensity(), 0.25);
  std::printf("MAORY apply_M %.3f MFLOP, %.3f MB (%.2f FLOP/B); rhs %.3f MFLOP; frame(2) %.3f "
              "MFLOP (%.2f x apply_M), frame(4) %.3f MFLOP\n",
              m.flops / 1e6, m.bytes / 1e6, m.intensity(), rhs_cost(sys).flops / 1e6,
              frame2.flops / 1e6, ratio, frame_cost(sys, 4, 4, true).flops / 1e6);
}
