// Noise weighting C_g^-1 of one WFS (docs/mathematics.md, "Noise C_eta"; paper eq. 6 and section 3.2):
//   out = inv_sigma2 (I - T) W (I - T) in,
// W the per-subaperture 2 x 2 block acting on (x_i, y_i) (identity when the plan has none) and
// (I - T) removing the mean of the x slopes and the mean of the y slopes when remove_tip_tilt.
#include "kernels/noise_weight.hpp"

namespace fewha::kernels {
namespace {

// Means of the x block [0, n) and the y block [n, 2n), accumulated in double.
template <class T>
void block_means(const T* v, int n, double& mean_x, double& mean_y) {
  double sx = 0.0, sy = 0.0;
  for (int i = 0; i < n; ++i) {
    sx += v[i];
    sy += v[n + i];
  }
  mean_x = sx / n;
  mean_y = sy / n;
}

}  // namespace

template <class T>
void noise_weight(const NoiseWeightPlan& plan, const T* in, T* out) {
  const int n = plan.n_active;
  if (n <= 0) return;
  const double s = plan.inv_sigma2;
  double mx = 0.0, my = 0.0;
  if (plan.remove_tip_tilt) block_means(in, n, mx, my);
  // Entry i of both blocks is read before it is written, so in == out is safe.
  if (plan.wxx.empty()) {
    for (int i = 0; i < n; ++i) {
      out[i] = static_cast<T>(s * (in[i] - mx));
      out[n + i] = static_cast<T>(s * (in[n + i] - my));
    }
  } else {
    const double* wxx = plan.wxx.data();
    const double* wxy = plan.wxy.data();
    const double* wyy = plan.wyy.data();
    for (int i = 0; i < n; ++i) {
      const double x = in[i] - mx, y = in[n + i] - my;
      out[i] = static_cast<T>(s * (wxx[i] * x + wxy[i] * y));
      out[n + i] = static_cast<T>(s * (wxy[i] * x + wyy[i] * y));
    }
  }
  if (!plan.remove_tip_tilt) return;
  // The second (I - T): W does not preserve zero-mean blocks.
  block_means(out, n, mx, my);
  for (int i = 0; i < n; ++i) {
    out[i] = static_cast<T>(out[i] - mx);
    out[n + i] = static_cast<T>(out[n + i] - my);
  }
}

template void noise_weight<float>(const NoiseWeightPlan&, const float*, float*);
template void noise_weight<double>(const NoiseWeightPlan&, const double*, double*);

}  // namespace fewha::kernels
