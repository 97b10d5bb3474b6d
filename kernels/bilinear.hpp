// Bilinear interpolation between two square grids: the geometric propagation P_{g,l} of the paper
// (layer -> pupil in a guide star's direction, with the LGS cone), the DM shapes (actuators ->
// pupil) and the mirror fitting F (layer -> actuators). docs/mathematics.md, "Geometric propagation P".
//
// The map (1 - h/H) x + h theta acts on x and y separately, so a plan is two 1-D plans and the
// kernel is separable: out[i][j] = sum_{a,b in {0,1}} wy_a[i] wx_b[j] in[ky[i]+a][kx[j]+b].
#pragma once

#include <vector>

namespace fewha::kernels {

// One axis: output sample i reads input samples k[i] and k[i] + 1 with weights w0[i], w1[i].
// A sample outside the input grid has zero weights (and a clamped, valid k), which is how a DM
// is zero beyond its outermost actuators.
struct Interp1D {
  std::vector<int> k;
  std::vector<double> w0, w1;
  int size() const { return static_cast<int>(k.size()); }

  // Derived data for the SIMD and threaded variants, filled by finalize_interp_1d (which
  // make_interp_1d calls). A variant kernel given an axis without it (derived_for_size !=
  // size()) falls back to the reference. Re-run finalize_interp_1d after editing k, w0 or w1.
  int derived_for_size = -1;       // size() when the data below was derived
  int in_n = 0;                    // input nodes of the axis
  std::vector<int> k_padded;       // k, padded to a multiple of 8 with its last value
  std::vector<float> w0f, w1f;     // float weights, padded with zeros
  int k_min = 0, k_max = -1;       // smallest and largest k
  bool window8 = false;            // k ascending, and k[j + 7] - k[j] <= 7 for every j
  bool unit_shift = false;         // w0 = 1, w1 = 0 and k[j] = k[0] + j: a copy (ground layer)
  // The transpose: input node c is read with a non-zero weight by adj_count[c] <= adj_taps
  // samples (ascending); tap t of node c is entry t * adj_stride + c of adj_sample (the sample)
  // and adj_weight (its float weight); unused taps have sample 0 and weight 0.
  int adj_taps = 0;
  int adj_stride = 0;              // in_n rounded up to a multiple of 8
  int adj_begin = 0, adj_end = 0;  // nodes [adj_begin, adj_end) are the ones with taps
  std::vector<int> adj_count;
  std::vector<int> adj_sample;
  std::vector<float> adj_weight;
  // 8 adj_sample: where the tap's sample starts in a scratch of 8 lanes per sample (V^T of the
  // SIMD adjoints), so that their inner loop loads it without scaling an index.
  std::vector<int> adj_sample8;
};

struct BilinearPlan {
  int in_n = 0;   // input grid is in_n x in_n, row-major [y][x]
  int out_n = 0;  // output grid is out_n x out_n
  Interp1D x, y;  // x.size() == y.size() == out_n
};

// Builds the 1-D plan for output coordinates x_i = out_origin + i * out_step (i < out_n) on an
// input grid with node k at in_origin + k * in_step (k < in_n). With `must_fit`, a coordinate
// outside [in_origin, in_origin + (in_n - 1) in_step] throws std::out_of_range; without it such
// samples get zero weight.
Interp1D make_interp_1d(int out_n, double out_origin, double out_step, int in_n, double in_origin,
                        double in_step, bool must_fit);

// Fills the derived fields of `axis` (input grid of in_n nodes) from k, w0 and w1.
void finalize_interp_1d(Interp1D& axis, int in_n);

// out += P in
template <class T>
void bilinear_apply_add(const BilinearPlan& plan, const T* in, T* out);

// in += P^T out (the adjoint: scatter with the same weights)
template <class T>
void bilinear_adjoint_add(const BilinearPlan& plan, const T* out, T* in);

// The same on output rows [i0, i1) of out (P) and on input rows [r0, r1) of in (P^T): the tiles
// of the threaded schedules (kernels/kernel_table.hpp).
template <class T>
void bilinear_apply_add_rows(const BilinearPlan& plan, const T* in, T* out, int i0, int i1);
template <class T>
void bilinear_adjoint_add_rows(const BilinearPlan& plan, const T* out, T* in, int r0, int r1);
// out = P in on output rows [i0, i1) (overwritten): the rows set to 0, then P added.
template <class T>
void bilinear_apply_rows(const BilinearPlan& plan, const T* in, T* out, int i0, int i1);
// in = P^T out on input rows [r0, r1) (overwritten, rows the plan does not reach set to 0): the
// rows set to 0, then P^T added.
template <class T>
void bilinear_adjoint_rows(const BilinearPlan& plan, const T* out, T* in, int r0, int r1);

}  // namespace fewha::kernels
