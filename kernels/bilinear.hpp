// Bilinear interpolation between two square grids: the geometric propagation P_{g,l} of the paper
// (layer -> pupil in a guide star's direction, with the LGS cone), the DM shapes (actuators ->
// pupil) and the mirror fitting F (layer -> actuators). DESIGN.md 2.2.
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

// out += P in
template <class T>
void bilinear_apply_add(const BilinearPlan& plan, const T* in, T* out);

// in += P^T out (the adjoint: scatter with the same weights)
template <class T>
void bilinear_adjoint_add(const BilinearPlan& plan, const T* out, T* in);

}  // namespace fewha::kernels
