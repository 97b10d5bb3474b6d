// Noise weighting C_eta^-1 of one WFS (docs/mathematics.md, "Noise C_eta", paper eqs. 5, 6 and section 3.2).
//
// NGS: C^-1 = sigma^-2 I. LGS, per subaperture, with the elongation vector beta:
//   C_ij = sigma^2 (I + (alpha_eta^2 / f^2) beta beta^T), inverted in closed form (Sherman-Morrison):
//   C_ij^-1 = sigma^-2 (I - k beta beta^T / (1 + k |beta|^2)), k = alpha_eta^2 / f^2.
// Tip-tilt: C^-1 <- (I - T) C^-1 (I - T), (I - T) removing the mean of the x and of the y slopes.
#pragma once

#include <vector>

namespace fewha::kernels {

struct NoiseWeightPlan {
  int n_active = 0;          // slopes are [x (n_active); y (n_active)]
  double inv_sigma2 = 1.0;   // 1 / sigma^2 (changes with the photon flux)
  // Per-subaperture 2 x 2 inverse covariance at unit sigma; empty means the identity (NGS).
  std::vector<double> wxx, wxy, wyy;
  bool remove_tip_tilt = false;
};

// out = C^-1 in (overwritten); in and out may alias.
template <class T>
void noise_weight(const NoiseWeightPlan& plan, const T* in, T* out);

}  // namespace fewha::kernels
