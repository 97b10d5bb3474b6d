// The prior D: a diagonal approximation of C_phi^-1 in the wavelet domain (docs/mathematics.md,
// Wavelets W and the prior D).
//   D_{l,j} = prior_scale / Phi(kappa_j),  kappa_j = 2^j / L_l,  L_l = n_l delta_l,
//   Phi(kappa) = 0.023 gamma_l r0^(-5/3) (kappa^2 + L0^-2)^(-11/6)   (von Karman, cycles/m)
// with j the scale of the coefficient (kernels::dwt2_scale_of).
#pragma once

#include <vector>

#include "core/system.hpp"

namespace fewha {

// Von Karman phase power spectrum, rad^2 m^2 per (cycle/m)^2, at spatial frequency kappa (1/m).
double von_karman_spectrum(double kappa, double r0, double L0, double cn2_fraction);

// D for every coefficient of every layer (size sys.n_coeffs), in the Mallat layout.
std::vector<double> make_prior(const System& sys);

}  // namespace fewha
