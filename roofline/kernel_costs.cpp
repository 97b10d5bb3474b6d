// Per-kernel FLOP and compulsory-byte model (conventions in roofline/kernel_costs.hpp). Every
// count below follows the loops of the scalar reference in kernels/*.cpp and the call sequence
// of core/tomography.cpp, core/augmented_pcg.cpp and core/reconstructor.cpp; the comments name
// the loop that each term comes from.
#include "roofline/kernel_costs.hpp"

#include <vector>

namespace fewha {
namespace {

constexpr double kFloat = 4;  // bytes of one float32 element (or int32 / float32 plan entry)

// The reference casts the plan's double weights to T before testing them, so a row is skipped
// exactly when both float weights are zero.
bool row_is_computed(const kernels::Interp1D& y, int i) {
  return static_cast<float>(y.w0[i]) != 0.0f || static_cast<float>(y.w1[i]) != 0.0f;
}

int computed_rows(const kernels::BilinearPlan& plan) {
  int rows = 0;
  for (int i = 0; i < plan.out_n; ++i) rows += row_is_computed(plan.y, i);
  return rows;
}

// Distinct input nodes {k, k + 1} that the samples in use read along one axis.
int distinct_nodes(const kernels::Interp1D& axis, int in_n, const std::vector<bool>& in_use) {
  std::vector<bool> seen(in_n, false);
  for (int i = 0; i < axis.size(); ++i)
    if (in_use[i]) seen[axis.k[i]] = seen[axis.k[i] + 1] = true;
  int count = 0;
  for (bool s : seen) count += s;
  return count;
}

// Input nodes that P reads (P^T writes): the rows of the computed output rows times the columns
// of all output columns (the reference computes every column, zero weight or not).
double touched_input_nodes(const kernels::BilinearPlan& plan) {
  std::vector<bool> rows(plan.out_n), cols(plan.out_n, true);
  for (int i = 0; i < plan.out_n; ++i) rows[i] = row_is_computed(plan.y, i);
  return static_cast<double>(distinct_nodes(plan.y, plan.in_n, rows)) *
         distinct_nodes(plan.x, plan.in_n, cols);
}

// Corners of the active subapertures on the (n_sub + 1)^2 phase grid.
double touched_corners(const kernels::ShackHartmannPlan& plan) {
  const int side = plan.n_sub + 1;
  std::vector<bool> seen(static_cast<std::size_t>(side) * side, false);
  for (int s : plan.active) {
    const int i = s / plan.n_sub, j = s % plan.n_sub;
    for (int di = 0; di < 2; ++di)
      for (int dj = 0; dj < 2; ++dj) seen[static_cast<std::size_t>(i + di) * side + j + dj] = true;
  }
  double count = 0;
  for (bool s : seen) count += s;
  return count;
}

// Tomography's layer_to_nodal / layer_to_wavelet scaling by 1 / delta_l, in place.
KernelCost scale_cost(std::size_t n) { return {double(n), 2 * kFloat * n}; }

// project_coefficients: the m dot products B^T x in one multi-dot (x read once), then the two
// triangular solves with the Cholesky factor: row i of L u = w is i multiply-subtracts and a
// division, row i of L^T y = u is (m - 1 - i) of them and a division, 2 m^2 FLOPs together
// (scalars, no compulsory bytes).
KernelCost projection_coefficients_cost(std::size_t n, int m) {
  KernelCost c = multi_dot_cost(n, m, m);
  c.flops += 2.0 * m * m;
  return c;
}

// factor_gram: the diagonal G_ii is each step's curvature p_i^T q_i (no work); the m (m - 1) / 2
// entries below it, G_ij = (p_i^T q_j + p_j^T q_i) / 2 (an add and a multiply each), from one
// multi-dot of the m (m - 1) products p_i^T q_j, i != j (one block_dots per p_i, against the
// m - 1 other q_j); the coupling |G_ij| / sqrt(G_ii G_jj) of the m (m - 1) / 2 pairs (a
// multiply, a sqrt and a division each); then Cholesky: column j subtracts j squares (2 j),
// takes a sqrt, and each of the m - 1 - j rows below subtracts j products (2 j) and divides (1).
KernelCost factor_gram_cost(std::size_t n, int m) {
  KernelCost c;
  const double pairs = 0.5 * m * (m - 1);
  if (m > 1) c += double(m) * multi_dot_cost(n, m - 1, m - 1);
  c.flops += 2 * pairs;
  c.flops += 3 * pairs;
  for (int j = 0; j < m; ++j) c.flops += 2.0 * j + 1 + (m - 1 - j) * (2.0 * j + 1);
  return c;
}

// wfs_forward(g): fill the pupil, P_{g,l} (or P_{g,m} of the DMs) of every layer, Gamma, and
// the NGS binning for an NGS.
KernelCost wfs_forward_cost(const System& sys, std::size_t g, bool from_dms) {
  KernelCost c = fill_cost(sys.pupil_size());
  const auto& plans = from_dms ? sys.dm_to_pupil[g] : sys.layer_to_pupil[g];
  for (const auto& p : plans) c += bilinear_cost(p);
  c += shack_hartmann_cost(sys.sh);
  if (!sys.wfs[g].is_lgs()) c += ngs_bin_cost(sys.ngs_binning);
  return c;
}

// adjoint_all, serial path: zero f, then per WFS (B^T for an NGS,) Gamma^T and P_{g,l}^T of
// every layer.
KernelCost adjoint_all_cost(const System& sys) {
  KernelCost c = fill_cost(sys.n_coeffs);
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    if (!sys.wfs[g].is_lgs()) c += ngs_bin_adjoint_cost(sys.ngs_binning);
    c += shack_hartmann_adjoint_cost(sys.sh);
    for (const auto& p : sys.layer_to_pupil[g]) c += bilinear_adjoint_cost(p);
  }
  return c;
}

// W^-1 or W^-T of all layers: one DWT and the 1 / delta_l scaling per layer.
KernelCost all_layers_dwt_cost(const System& sys) {
  KernelCost c;
  for (const LayerGrid& l : sys.layers) c += dwt2_cost(l.n, l.levels) + scale_cost(l.size());
  return c;
}

}  // namespace

// Level m = n, n/2, ..., 2 (kernels/dwt.cpp): analyse_rows computes m rows x m/2 outputs x 6 taps
// x 2 filters, a multiply and an add each: 12 m^2; analyse_columns m/2 output rows x 6 taps x m
// columns x 2 filters x 2: 12 m^2. The synthesis passes have the same trip counts (lo a + hi d
// then +=: 4 FLOPs per tap and column, per half-row). 24 sum m^2 = 32 (n^2 - 1) FLOPs.
// Bytes: n^2 read and n^2 written (the work array stays in cache).
KernelCost dwt2_cost(int n, int levels) {
  KernelCost c;
  for (int m = n; m >= 2; m /= 2) c.flops += 24.0 * m * m;
  c.bytes = 2 * kFloat * double(n) * n;
  return c;
}

// bilinear_apply_add: per computed row and column, v0 = a r0[k] + b r0[k+1] (3), v1 (3), and
// out += wy0 v0 + wy1 v1 (4): 10 FLOPs. Reads the touched input nodes and the computed output
// rows, writes those rows.
KernelCost bilinear_cost(const kernels::BilinearPlan& plan) {
  const double samples = double(computed_rows(plan)) * plan.out_n;
  return {10 * samples, kFloat * (touched_input_nodes(plan) + 2 * samples)};
}

// bilinear_adjoint_add: per computed row and column, v0 = wy0 o, v1 = wy1 o (2) and four
// scatters row[k] += a v (8): 10 FLOPs. Reads the computed rows of `out`, reads and writes the
// touched input nodes.
KernelCost bilinear_adjoint_cost(const kernels::BilinearPlan& plan) {
  const double samples = double(computed_rows(plan)) * plan.out_n;
  return {10 * samples, kFloat * (samples + 2 * touched_input_nodes(plan))};
}

namespace {
double flops_per_sample(const kernels::BilinearPlan& plan) {
  return plan.x.unit_shift && plan.y.unit_shift ? 1.0 : 10.0;
}
}  // namespace

std::vector<double> bilinear_row_flops(const kernels::BilinearPlan& plan) {
  std::vector<double> rows(plan.out_n, 0.0);
  for (int i = 0; i < plan.out_n; ++i)
    if (row_is_computed(plan.y, i)) rows[i] = flops_per_sample(plan) * plan.out_n;
  return rows;
}

std::vector<double> bilinear_adjoint_row_flops(const kernels::BilinearPlan& plan) {
  std::vector<double> rows(plan.in_n, 0.0);
  const double half = 0.5 * flops_per_sample(plan) * plan.out_n;
  for (int i = 0; i < plan.out_n; ++i)
    if (row_is_computed(plan.y, i)) {
      rows[plan.y.k[i]] += half;
      rows[plan.y.k[i] + 1] += half;
    }
  return rows;
}

std::vector<double> shack_hartmann_row_flops(const kernels::ShackHartmannPlan& plan) {
  std::vector<double> rows(plan.n_sub, 0.0);
  for (int s : plan.active) rows[s / plan.n_sub] += 8.0;
  return rows;
}

std::vector<double> shack_hartmann_adjoint_row_flops(const kernels::ShackHartmannPlan& plan) {
  std::vector<double> rows(plan.n_sub + 1, 0.0);
  for (int s : plan.active) {
    rows[s / plan.n_sub] += 5.0;
    rows[s / plan.n_sub + 1] += 5.0;
  }
  return rows;
}

double dwt_pass_row_flops(int m, bool analysis_columns) {
  return (analysis_columns ? 24.0 : 12.0) * m;
}

// shack_hartmann: per active subaperture, s = half ((t1 - t0) + (b1 - b0)) for x and y: 4 + 4.
// Reads the active corners, writes 2 n_active slopes.
KernelCost shack_hartmann_cost(const kernels::ShackHartmannPlan& plan) {
  const double n = plan.n_active();
  return {8 * n, kFloat * (touched_corners(plan) + 2 * n)};
}

// shack_hartmann_adjoint: zero the grid; per active subaperture a = half sx, b = half sy (2) and
// four corner updates of two operations each (top0 += -a - b: the negation is free): 10 FLOPs.
// Reads 2 n_active slopes, writes the whole (n_sub + 1)^2 grid (its contract overwrites it).
KernelCost shack_hartmann_adjoint_cost(const kernels::ShackHartmannPlan& plan) {
  const double n = plan.n_active();
  const double grid = double(plan.n_sub + 1) * (plan.n_sub + 1);
  return {10 * n, kFloat * (2 * n + grid)};
}

// ngs_bin: per big subaperture, sum_x and sum_y over the members (2 per member), inv = 1 / count
// (1, skipped when empty) and two products. Reads the members' x and y slopes, writes the coarse.
KernelCost ngs_bin_cost(const kernels::NgsBinningPlan& plan) {
  KernelCost c;
  std::vector<bool> read(plan.n_fine_active, false);
  for (const auto& members : plan.members) {
    c.flops += 2.0 * members.size() + 2 + (members.empty() ? 0 : 1);
    for (int m : members) read[m] = true;
  }
  double distinct = 0;
  for (bool r : read) distinct += r;
  c.bytes = kFloat * (2 * distinct + 2.0 * plan.n_big_active());
  return c;
}

// ngs_bin_adjoint: zero the fine slopes; per non-empty big subaperture 1 / count and two
// products (3), then one add per member and axis (2). Reads the coarse, writes the fine slopes.
KernelCost ngs_bin_adjoint_cost(const kernels::NgsBinningPlan& plan) {
  KernelCost c;
  for (const auto& members : plan.members)
    if (!members.empty()) c.flops += 3 + 2.0 * members.size();
  c.bytes = kFloat * (2.0 * plan.n_big_active() + 2.0 * plan.n_fine_active);
  return c;
}

// noise_weight with n = n_active: the tip-tilt means are 2 n adds and 2 divisions; the identity
// path does s (in - mean) per slope (2 each, 4 n); the weighted path does 2 subtracts and
// s (w x + w y) twice (2 + 4 + 4 per subaperture); the second (I - T) is another set of means and
// 2 n subtracts. Bytes: 2 n in, 2 n out, and 3 n weights when the plan has them.
KernelCost noise_weight_cost(const kernels::NoiseWeightPlan& plan) {
  const double n = plan.n_active;
  if (n <= 0) return {};
  const bool weighted = !plan.wxx.empty();
  KernelCost c;
  c.flops = weighted ? 10 * n : 4 * n;
  if (plan.remove_tip_tilt) c.flops += 2 * (2 * n + 2) + 2 * n;
  c.bytes = kFloat * (4 * n + (weighted ? 3 * n : 0));
  return c;
}

KernelCost dot_cost(std::size_t n) { return multi_dot_cost(n, 1, 1); }             // x, y read
KernelCost multi_dot_cost(std::size_t n, int dots, int other_vectors) {
  return {2.0 * n * dots, kFloat * n * (1.0 + other_vectors)};
}
KernelCost self_dot_cost(std::size_t n) { return multi_dot_cost(n, 1, 0); }         // x read
KernelCost axpy_cost(std::size_t n) { return {2.0 * n, 3 * kFloat * n}; }            // y read+write
KernelCost xpay_cost(std::size_t n) { return {2.0 * n, 3 * kFloat * n}; }            // y read+write
KernelCost pointwise_mult_cost(std::size_t n) { return {1.0 * n, 3 * kFloat * n}; }  // d, x; y
KernelCost copy_cost(std::size_t n) { return {0, 2 * kFloat * n}; }
KernelCost fill_cost(std::size_t n) { return {0, kFloat * n}; }

// apply_M (Tomography::apply_operator): W^-1 of every layer; per WFS the forward model and its
// in-place noise weight; the adjoint of all WFSs; per layer the W^-T DWT, then one pass
// out = out / delta + alpha D c (a multiply, a * prior * c and the add: 4 FLOPs; reads out,
// prior and c, writes out).
KernelCost apply_M_cost(const System& sys) {
  KernelCost c = all_layers_dwt_cost(sys);
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    c += wfs_forward_cost(sys, g, false) + noise_weight_cost(sys.wfs[g].noise);
  c += adjoint_all_cost(sys);
  for (const LayerGrid& l : sys.layers) c += dwt2_cost(l.n, l.levels);
  c += KernelCost{4.0 * sys.n_coeffs, 4 * kFloat * sys.n_coeffs};
  return c;
}

// rhs: C^-1 s of every WFS, the adjoint of all WFSs, W^-T of every layer.
KernelCost rhs_cost(const System& sys) {
  KernelCost c;
  for (const WavefrontSensor& g : sys.wfs) c += noise_weight_cost(g.noise);
  return c + adjoint_all_cost(sys) + all_layers_dwt_cost(sys);
}

KernelCost dm_slopes_cost(const System& sys) {
  KernelCost c;
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) c += wfs_forward_cost(sys, g, true);
  return c;
}

// fit_dms: per DM, zero its actuators and add F_l f_l.
KernelCost fit_dms_cost(const System& sys) {
  KernelCost c;
  for (std::size_t l = 0; l < sys.dms.size(); ++l)
    c += fill_cost(sys.dms[l].size()) + bilinear_cost(sys.layer_to_dm[l]);
  return c;
}

// Reconstructor::reconstruct_frame and AugmentedPcg::solve on a healthy frame with the default
// options (strict bad-frame policy, no periodic residual refresh; augment on, rel_tol 0): the
// projection is accepted, nothing breaks down, no recovery is needed. The solve's own directions
// replace the stored ones, min(iterations, capacity) = iterations of them (the reconstructor's
// capacity is its iteration count), and their Gram matrix is factored.
KernelCost frame_cost(const System& sys, int iterations, int stored, bool closed_loop) {
  const std::size_t n_s = sys.n_slopes, n_c = sys.n_coeffs, n_a = sys.n_actuators;
  KernelCost c{0, kFloat * n_s};  // first_non_finite reads the slopes (no FLOPs)
  if (closed_loop)                // line 4: Gamma P a^(i-1) into s_pol, + s
    c += dm_slopes_cost(sys) + axpy_cost(n_s);
  c += rhs_cost(sys);                                  // line 6
  c += self_dot_cost(n_c) + KernelCost{1, 0};          // |b| (dot and sqrt)
  c += 2.0 * axpy_cost(n_c);                           // line 7 in place: r -= b_prev, r += b
  const KernelCost norm = self_dot_cost(n_c) + KernelCost{1, 0};
  c += norm;                                           // |r| on entry
  if (stored > 0) {                                    // c += P y, r -= Q y
    c += projection_coefficients_cost(n_c, stored) + (2.0 * stored) * axpy_cost(n_c);
    c += norm + KernelCost{2, 0};                      // |r|, its growth and the growth bound
  }
  for (int it = 0; it < iterations; ++it) {
    c += pointwise_mult_cost(n_c) + dot_cost(n_c);     // z = J^-1 r (in p's column), r^T z
    if (it > 0)                                        // p = z + (rz_new / rz) p_prev, in place
      c += axpy_cost(n_c) + KernelCost{1, 0};
    if (stored > 0)                                    // p -= P G^-1 Q^T p
      c += projection_coefficients_cost(n_c, stored) + double(stored) * axpy_cost(n_c);
    c += apply_M_cost(sys);                            // q = M p
    c += dot_cost(n_c) + KernelCost{1, 0};             // p^T q, alpha = rz / pq
    c += 2.0 * axpy_cost(n_c);                         // c += alpha p, r -= alpha q
    c += norm;                                         // |r| (p and q were formed in P and Q)
  }
  c += KernelCost{1, 0};                               // the residual growth bound
  if (iterations > 0) c += factor_gram_cost(n_c, iterations);
  c += self_dot_cost(n_c);                             // recover_after_solve: is c finite?
  c += all_layers_dwt_cost(sys) + fit_dms_cost(sys);   // line 9: a~ = F W^-1 c
  // Control law, per actuator: closed a + g (a~ - a_seen) reads 3 and writes 1, 3 FLOPs; open
  // (1 - g) a + g a~ reads 2 and writes 1, 3 FLOPs with (1 - g) hoisted.
  c += closed_loop ? KernelCost{3.0 * n_a, 4 * kFloat * n_a} : KernelCost{3.0 * n_a, 3 * kFloat * n_a};
  c += KernelCost{0, kFloat * n_a};                    // are the commands finite?
  c += copy_cost(n_a);                                 // into the delay line
  return c;
}

}  // namespace fewha
