// Bilinear interpolation plans and the separable kernel P and its adjoint P^T (docs/mathematics.md, "Geometric propagation P").
#include "kernels/bilinear.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace fewha::kernels {

namespace {

// A coordinate this close to the grid edge (in grid units) is taken as on the edge: the
// footprint of a guide star often ends exactly on a node, up to rounding of (1 - h/H) x + h theta.
constexpr double kEdgeFuzz = 1e-9;

}  // namespace

Interp1D make_interp_1d(int out_n, double out_origin, double out_step, int in_n, double in_origin,
                        double in_step, bool must_fit) {
  if (in_n < 2) throw std::invalid_argument("make_interp_1d: the input grid needs >= 2 nodes");
  if (out_n < 0) throw std::invalid_argument("make_interp_1d: negative output size");
  if (!(in_step > 0)) throw std::invalid_argument("make_interp_1d: input step must be > 0");

  const double u_max = in_n - 1;  // grid units of the last node
  Interp1D plan;
  plan.k.resize(out_n);
  plan.w0.resize(out_n);
  plan.w1.resize(out_n);
  for (int i = 0; i < out_n; ++i) {
    const double x = out_origin + i * out_step;
    double u = (x - in_origin) / in_step;
    if (u < 0 && u > -kEdgeFuzz) u = 0;
    if (u > u_max && u < u_max + kEdgeFuzz) u = u_max;

    if (!(u >= 0 && u <= u_max)) {
      if (must_fit) {
        std::ostringstream msg;
        msg.precision(17);
        msg << "make_interp_1d: output sample " << i << " at coordinate " << x
            << " lies outside the input grid [" << in_origin << ", "
            << in_origin + u_max * in_step << "]";
        throw std::out_of_range(msg.str());
      }
      // Zero beyond the outermost nodes (no extrapolation); k is clamped so k + 1 < in_n.
      plan.k[i] = u < 0 ? 0 : in_n - 2;
      plan.w0[i] = 0;
      plan.w1[i] = 0;
      continue;
    }
    int k = static_cast<int>(std::floor(u));
    if (k > in_n - 2) k = in_n - 2;  // u == in_n - 1 exactly: the last cell with w1 = 1
    const double w1 = u - k;
    plan.k[i] = k;
    plan.w1[i] = w1;
    plan.w0[i] = 1.0 - w1;
  }
  finalize_interp_1d(plan, in_n);
  return plan;
}

void finalize_interp_1d(Interp1D& axis, int in_n) {
  const int n = axis.size();
  if (static_cast<int>(axis.w0.size()) != n || static_cast<int>(axis.w1.size()) != n)
    throw std::invalid_argument("finalize_interp_1d: k, w0 and w1 differ in length");
  for (int i = 0; i < n; ++i)
    if (axis.k[i] < 0 || axis.k[i] + 1 >= in_n)
      throw std::invalid_argument("finalize_interp_1d: k[" + std::to_string(i) + "] = " +
                                  std::to_string(axis.k[i]) + " is not in [0, in_n - 2]");
  const int padded = (n + 7) / 8 * 8;
  axis.in_n = in_n;
  axis.k_padded.assign(padded, n > 0 ? axis.k[n - 1] : 0);
  axis.w0f.assign(padded, 0.0f);
  axis.w1f.assign(padded, 0.0f);
  for (int i = 0; i < n; ++i) {
    axis.k_padded[i] = axis.k[i];
    axis.w0f[i] = static_cast<float>(axis.w0[i]);
    axis.w1f[i] = static_cast<float>(axis.w1[i]);
  }
  axis.k_min = n > 0 ? *std::min_element(axis.k.begin(), axis.k.end()) : 0;
  axis.k_max = n > 0 ? *std::max_element(axis.k.begin(), axis.k.end()) : -1;
  // Sample steps no longer than the node spacing keep any 8 consecutive samples within 8 nodes
  // of the first of them.
  axis.window8 = true;
  for (int i = 0; i + 1 < padded; ++i)
    if (axis.k_padded[i + 1] < axis.k_padded[i]) axis.window8 = false;
  for (int i = 0; i + 7 < padded; ++i)
    if (axis.k_padded[i + 7] - axis.k_padded[i] > 7) axis.window8 = false;

  // The ground layer seen on its own grid: every sample is a node.
  axis.unit_shift = true;
  for (int i = 0; i < n; ++i)
    if (axis.w0f[i] != 1.0f || axis.w1f[i] != 0.0f || axis.k[i] != axis.k[0] + i)
      axis.unit_shift = false;

  // Transpose: node c gets the samples with k = c (weight w0) and k + 1 = c (weight w1), in
  // ascending sample order; float weights that are zero are left out (they add nothing).
  axis.adj_stride = (in_n + 7) / 8 * 8;
  axis.adj_count.assign(in_n, 0);
  for (int i = 0; i < n; ++i) {
    if (axis.w0f[i] != 0.0f) ++axis.adj_count[axis.k[i]];
    if (axis.w1f[i] != 0.0f) ++axis.adj_count[axis.k[i] + 1];
  }
  axis.adj_taps = in_n > 0 ? *std::max_element(axis.adj_count.begin(), axis.adj_count.end()) : 0;
  axis.adj_sample.assign(static_cast<std::size_t>(axis.adj_taps) * axis.adj_stride, 0);
  axis.adj_weight.assign(static_cast<std::size_t>(axis.adj_taps) * axis.adj_stride, 0.0f);
  std::vector<int> filled(in_n, 0);
  auto add_tap = [&](int c, int sample, float weight) {
    const std::size_t at = static_cast<std::size_t>(filled[c]++) * axis.adj_stride + c;
    axis.adj_sample[at] = sample;
    axis.adj_weight[at] = weight;
  };
  for (int i = 0; i < n; ++i) {  // ascending sample order within every node
    if (axis.w0f[i] != 0.0f) add_tap(axis.k[i], i, axis.w0f[i]);
    if (axis.w1f[i] != 0.0f) add_tap(axis.k[i] + 1, i, axis.w1f[i]);
  }
  axis.adj_sample8.resize(axis.adj_sample.size());
  for (std::size_t t = 0; t < axis.adj_sample.size(); ++t) axis.adj_sample8[t] = 8 * axis.adj_sample[t];
  axis.adj_begin = 0;
  axis.adj_end = 0;
  for (int c = 0; c < in_n; ++c)
    if (axis.adj_count[c] > 0) {
      if (axis.adj_end == 0) axis.adj_begin = c;
      axis.adj_end = c + 1;
    }
  axis.derived_for_size = n;
}

// Direct separable form, one output row at a time: the row reads input rows ky and ky + 1,
// each interpolated along x, then blended along y. No scratch buffer is needed.
template <class T>
void bilinear_apply_add_rows(const BilinearPlan& plan, const T* in, T* out, int i0, int i1) {
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const int* kx = plan.x.k.data();
  const double* wx0 = plan.x.w0.data();
  const double* wx1 = plan.x.w1.data();
  for (int i = i0; i < i1; ++i) {
    const T wy0 = static_cast<T>(plan.y.w0[i]);
    const T wy1 = static_cast<T>(plan.y.w1[i]);
    if (wy0 == T(0) && wy1 == T(0)) continue;  // row outside the input grid: contributes 0
    const T* row0 = in + static_cast<std::size_t>(plan.y.k[i]) * n_in;
    const T* row1 = row0 + n_in;
    T* out_row = out + static_cast<std::size_t>(i) * n_out;
    for (int j = 0; j < n_out; ++j) {
      const T a = static_cast<T>(wx0[j]);
      const T b = static_cast<T>(wx1[j]);
      const int k = kx[j];
      const T v0 = a * row0[k] + b * row0[k + 1];
      const T v1 = a * row1[k] + b * row1[k + 1];
      out_row[j] += wy0 * v0 + wy1 * v1;
    }
  }
}

template <class T>
void bilinear_apply_rows(const BilinearPlan& plan, const T* in, T* out, int i0, int i1) {
  const std::size_t n_out = static_cast<std::size_t>(plan.out_n);
  for (std::size_t e = i0 * n_out; e < i1 * n_out; ++e) out[e] = T(0);
  bilinear_apply_add_rows(plan, in, out, i0, i1);
}

template <class T>
void bilinear_apply_add(const BilinearPlan& plan, const T* in, T* out) {
  bilinear_apply_add_rows(plan, in, out, 0, plan.out_n);
}

// The exact transpose of bilinear_apply_add: every product weight * value of the forward map
// becomes a scatter of the same weight. On input rows [r0, r1) the scatters into other rows are
// left out; each element still receives its terms in the same order.
template <class T>
void bilinear_adjoint_add_rows(const BilinearPlan& plan, const T* out, T* in, int r0, int r1) {
  const int n_in = plan.in_n;
  const int n_out = plan.out_n;
  const int* kx = plan.x.k.data();
  const double* wx0 = plan.x.w0.data();
  const double* wx1 = plan.x.w1.data();
  for (int i = 0; i < n_out; ++i) {
    const T wy0 = static_cast<T>(plan.y.w0[i]);
    const T wy1 = static_cast<T>(plan.y.w1[i]);
    if (wy0 == T(0) && wy1 == T(0)) continue;
    const int ky = plan.y.k[i];
    const bool use0 = ky >= r0 && ky < r1, use1 = ky + 1 >= r0 && ky + 1 < r1;
    if (!use0 && !use1) continue;
    T* row0 = in + static_cast<std::size_t>(ky) * n_in;
    T* row1 = row0 + n_in;
    const T* out_row = out + static_cast<std::size_t>(i) * n_out;
    for (int j = 0; j < n_out; ++j) {
      const T a = static_cast<T>(wx0[j]);
      const T b = static_cast<T>(wx1[j]);
      const int k = kx[j];
      const T v0 = wy0 * out_row[j];
      const T v1 = wy1 * out_row[j];
      if (use0) {
        row0[k] += a * v0;
        row0[k + 1] += b * v0;
      }
      if (use1) {
        row1[k] += a * v1;
        row1[k + 1] += b * v1;
      }
    }
  }
}

template <class T>
void bilinear_adjoint_rows(const BilinearPlan& plan, const T* out, T* in, int r0, int r1) {
  const std::size_t n_in = static_cast<std::size_t>(plan.in_n);
  for (std::size_t e = r0 * n_in; e < r1 * n_in; ++e) in[e] = T(0);
  bilinear_adjoint_add_rows(plan, out, in, r0, r1);
}

template <class T>
void bilinear_adjoint_add(const BilinearPlan& plan, const T* out, T* in) {
  bilinear_adjoint_add_rows(plan, out, in, 0, plan.in_n);
}

template void bilinear_apply_rows<float>(const BilinearPlan&, const float*, float*, int, int);
template void bilinear_apply_rows<double>(const BilinearPlan&, const double*, double*, int, int);
template void bilinear_apply_add_rows<float>(const BilinearPlan&, const float*, float*, int, int);
template void bilinear_apply_add_rows<double>(const BilinearPlan&, const double*, double*, int,
                                              int);
template void bilinear_adjoint_add_rows<float>(const BilinearPlan&, const float*, float*, int,
                                               int);
template void bilinear_adjoint_add_rows<double>(const BilinearPlan&, const double*, double*, int,
                                                int);
template void bilinear_apply_add<float>(const BilinearPlan&, const float*, float*);
template void bilinear_apply_add<double>(const BilinearPlan&, const double*, double*);
template void bilinear_adjoint_rows<float>(const BilinearPlan&, const float*, float*, int, int);
template void bilinear_adjoint_rows<double>(const BilinearPlan&, const double*, double*, int,
                                            int);
template void bilinear_adjoint_add<float>(const BilinearPlan&, const float*, float*);
template void bilinear_adjoint_add<double>(const BilinearPlan&, const double*, double*);

}  // namespace fewha::kernels
